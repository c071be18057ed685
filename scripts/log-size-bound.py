#!/usr/bin/env python3
"""How small a log's steps can get: /npd/step compressed row-wise (as MCAP
chunks hold it) and column-wise (each field's values of the whole run side by
side, bytes shuffled, zstd level 19), the best a general-purpose compressor
does with every field kept at full precision.

Reads the log with mcap-ros2-support, not with npd-rt's reader, so the bound
does not rest on the code it bounds. Usage (the tests' virtual environment
has the readers):

    target/npd-py/bin/python3 scripts/log-size-bound.py out/run/run.mcap

It also packs the decoded fields in formats npd-rt does not write (single
precision, without the fields the log could recompute) to show what each
would save. The figures are payload bytes per step only; MCAP adds its own framing (31 B
of record header a message, compressed with it, and a 16 B message index
entry a message, not compressed). docs/logs.md gives the measured figures.
"""

import struct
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


ARRAYS = ["q", "dq", "q_target", "tau_cmd", "tau", "tau_max", "kp", "kd", "e"]
INTEGERS = ["seq", "command_seq", "wake_late_ns", "round_trip_ns", "compute_ns", "physics_ns",
            "state_latency_ns"]
FLAGS = ["has_command", "deadline_miss", "torque_rejected", "safe_action"]
# What a smaller format could drop: fields the log can recompute (tau =
# clamp(tau_cmd, tau_max), e = q_target - q, k_p and k_d from e and the gains).
DERIVABLE = ("tau", "e", "kp", "kd")


def packed(step, drop, real):
    """One step's fields back to back in their order, without CDR's
    alignment; `real` is the struct code of every real number."""
    out = bytearray(struct.pack("<q", step.seq) + struct.pack("<" + real, step.t))
    for name in ARRAYS:
        if name not in drop:
            v = list(getattr(step, name))
            out += struct.pack("<I", len(v)) + struct.pack(f"<{len(v)}{real}", *v)
    out += struct.pack(f"<{len(INTEGERS)}q", *(getattr(step, i) for i in INTEGERS))
    return bytes(out + bytes(int(getattr(step, f)) for f in FLAGS))


def variants(decoded):
    """Row-wise zstd 1 sizes of formats npd-rt does not write, for a decision."""
    n = len(decoded)
    for name, drop, real in [
        ("every field, f64 (as written)", (), "d"),
        ("without tau, e, kp, kd (recomputable)", DERIVABLE, "d"),
        ("every field, f32", (), "f"),
        ("f32, without tau, e, kp, kd", DERIVABLE, "f"),
    ]:
        rows = [packed(s, drop, real) for s in decoded]
        print(f"  {name:40s} {row_wise(rows, 1) / n:6.1f} B/step")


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
    print("other formats, packed without alignment, row-wise, zstd 1:")
    variants(decoded)


if __name__ == "__main__":
    main()
