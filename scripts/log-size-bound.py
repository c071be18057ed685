#!/usr/bin/env python3
"""How small a log's steps can get: /npd/step compressed row-wise (as MCAP
chunks hold it) and column-wise (each field's values of the whole run side by
side, bytes shuffled, zstd level 19), the best a general-purpose compressor
does with every field kept at full precision.

Reads the log with mcap-ros2-support, not with npd-rt's reader, so the bound
does not rest on the code it bounds. Usage (the tests' virtual environment
has the readers):

    target/npd-py/bin/python3 scripts/log-size-bound.py out/run/run.mcap

The figures are payload bytes per step only; MCAP adds its own framing (31 B
of record header a message, compressed with it, and a 16 B message index
entry a message, not compressed). docs/logs.md gives the measured figures.
"""

import sys

import numpy as np
import zstandard
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

CHUNK = 256 * 1024  # the recorder's chunk size (crates/log)


def steps(path):
    raw, decoded = [], []
    try:
        f = open(path, "rb")
    except OSError as e:
        sys.exit(f"{path}: {e.strerror}")
    with f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, _, msg, step in reader.iter_decoded_messages(topics=["/npd/step"]):
            raw.append(msg.data)
            decoded.append(step)
    if not raw:
        sys.exit(f"{path}: no /npd/step messages (a format-3 log is needed)")
    return raw, decoded


def zstd(data, level):
    return len(zstandard.ZstdCompressor(level=level).compress(data))


def row_wise(raw, level):
    """The messages back to back, compressed in chunks of the recorder's size."""
    total, buf = 0, bytearray()
    for data in raw:
        buf += data
        if len(buf) >= CHUNK:
            total += zstd(bytes(buf), level)
            buf.clear()
    return total + (zstd(bytes(buf), level) if buf else 0)


def column(values):
    """One field over the run as a 2-D array (arrays padded with zeros)."""
    if isinstance(values[0], (bool, int, float)):
        return np.array(values)
    width = max(len(v) for v in values)
    return np.array([list(v) + [0.0] * (width - len(v)) for v in values], dtype=np.float64)


def column_wise(decoded):
    """Each field compressed alone, plain or byte-shuffled, whichever is smaller."""
    sizes = {}
    for field in decoded[0].__slots__:
        a = column([getattr(s, field) for s in decoded])
        plain = a.tobytes()
        shuffled = np.frombuffer(plain, np.uint8).reshape(-1, a.itemsize).T.tobytes()
        sizes[field] = min(zstd(plain, 19), zstd(shuffled, 19))
    return sizes


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: log-size-bound.py RUN.mcap")
    raw, decoded = steps(sys.argv[1])
    n = len(raw)
    print(f"{n} steps, {sum(map(len, raw)) / n:.1f} B/step of CDR uncompressed")
    for level in (1, 19):
        print(f"row-wise, zstd {level}, {CHUNK // 1024} KiB chunks: {row_wise(raw, level) / n:.1f} B/step")
    sizes = column_wise(decoded)
    for field, size in sizes.items():
        print(f"  {field:18s} {size / n:6.2f} B/step")
    print(f"column-wise, byte-shuffled, zstd 19: {sum(sizes.values()) / n:.1f} B/step")


if __name__ == "__main__":
    main()
