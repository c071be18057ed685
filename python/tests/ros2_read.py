#!/usr/bin/env python3
"""Reads every message of an npd-rt log of format 2 (ROS 2 conventions)
twice, with two ROS 2 readers that need no ROS install and share no code
with npd-rt or with each other, and prints what each read.

    ros2_read.py LOG.mcap

Readers:

* ``rosbags``: ``rosbags.rosbag2.Reader`` on the file (its MCAP storage),
  the types registered from the ``ros2msg`` schemas found in the file
  (``rosbags.typesys.get_types_from_msg``) into an empty type store, and
  ``Typestore.deserialize_cdr``. It reads in log-time order.
* ``mcap_ros2``: ``mcap.reader.make_reader`` with
  ``mcap_ros2.decoder.DecoderFactory``, ``iter_decoded_messages`` in file
  order, chunk CRCs checked.

Nothing of npd's types is written here: both readers know only what the
file's schemas say.

Output: one JSON object per reader, one line each, on stdout:

    {"reader": "rosbags" | "mcap_ros2",
     "topics": {topic: {"schema": name, "count": n}},
     "messages": {topic: [message, ...]},
     "log_times": {topic: [ns, ...]}}

with every topic of the file in "messages", each message as a plain JSON
object of all its fields in the schema's order (nested messages as
objects, arrays as lists; floats printed by Python's repr, which
round-trips exactly; a non-finite float is null, as serde_json writes it),
and in "log_times" the MCAP log time of each message, in the same order.

Exit 1, with one line on stderr, when the file is not a ROS 2 log (profile
not "ros2", a channel not "cdr", a schema not "ros2msg"), when two schemas
define a nested type differently, when a standard ROS 2 type
(sensor_msgs, std_msgs, builtin_interfaces, rcl_interfaces) is defined
unlike ROS 2's own, or when a reader fails.
"""

import json
import math
import sys
from pathlib import Path

from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.records import Channel, Schema
from mcap_ros2.decoder import DecoderFactory
from rosbags.interfaces import Nodetype
from rosbags.rosbag2 import Reader as Rosbag2Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore


class NotRos2(Exception):
    """The file breaks ROS 2's conventions, or a reader failed on it."""


# --- the file's conventions, checked with the mcap library's records -------


def check_conventions(path):
    """Checks the profile and every channel's and schema's encoding.
    Returns {topic: schema name}. Uses the summary when the file has one,
    else every record of the file."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        profile = reader.get_header().profile
        if profile != "ros2":
            raise NotRos2(f'profile is "{profile}", not "ros2"')
        summary = reader.get_summary()
        if summary is not None:
            schemas = dict(summary.schemas)
            channels = dict(summary.channels)
        else:
            f.seek(0)
            schemas, channels = {}, {}
            for r in StreamReader(f, skip_magic=False).records:
                if isinstance(r, Schema):
                    schemas[r.id] = r
                elif isinstance(r, Channel):
                    channels[r.id] = r
    topics = {}
    for c in sorted(channels.values(), key=lambda c: c.id):
        if c.message_encoding != "cdr":
            raise NotRos2(f'channel {c.topic} has message encoding "{c.message_encoding}", not "cdr"')
        s = schemas.get(c.schema_id)
        if s is None:
            raise NotRos2(f"channel {c.topic} has no schema (schema id {c.schema_id})")
        if s.encoding != "ros2msg":
            raise NotRos2(f'schema {s.name} of {c.topic} has encoding "{s.encoding}", not "ros2msg"')
        topics[c.topic] = s.name
    return topics


# --- plain JSON ------------------------------------------------------------


def number(x):
    """A float as serde_json writes it: non-finite ones are null."""
    return x if math.isfinite(x) else None


def plain_rosbags(value, store):
    """A rosbags message (a dataclass, numpy arrays for numeric sequences)
    as plain JSON values. Its fields are the type store's, in the schema's
    order (the dataclass also holds the constants and ``__msgtype__``);
    rosbags renames a field that is a Python keyword (``from`` -> ``from_``)."""
    msgtype = getattr(value, "__msgtype__", None)
    if msgtype is not None:
        out = {}
        for name, _ in store.fielddefs[msgtype][1]:
            attr = name if hasattr(value, name) else name + "_"
            out[name] = plain_rosbags(getattr(value, attr), store)
        return out
    if hasattr(value, "tolist"):  # numpy array or scalar
        return plain_rosbags(value.tolist(), store)
    if isinstance(value, (list, tuple)):
        return [plain_rosbags(v, store) for v in value]
    if isinstance(value, float):
        return number(value)
    if isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, (bytes, bytearray, memoryview)):
        return list(bytes(value))
    raise NotRos2(f"rosbags gave a {type(value).__name__}, which this script does not convert")


def plain_mcap_ros2(value):
    """An mcap_ros2 message (a SimpleNamespace with ``__slots__`` in field
    order; bytes for uint8[]) as plain JSON values."""
    if hasattr(value, "__slots__") and hasattr(value, "_type"):
        return {name: plain_mcap_ros2(getattr(value, name)) for name in value.__slots__}
    if isinstance(value, (list, tuple)):
        return [plain_mcap_ros2(v) for v in value]
    if isinstance(value, float):
        return number(value)
    if isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, (bytes, bytearray, memoryview)):
        return list(bytes(value))
    raise NotRos2(f"mcap_ros2 gave a {type(value).__name__}, which this script does not convert")


# --- the readers -------------------------------------------------------------

# Packages whose types ROS 2 defines: a log's schema for one of them must
# say what ROS 2's says (else ROS 2 tools would read other fields).
STANDARD_PACKAGES = ("builtin_interfaces", "std_msgs", "sensor_msgs", "rcl_interfaces")


def ros2_store():
    for name in ("ROS2_JAZZY", "ROS2_HUMBLE"):
        if hasattr(Stores, name):
            return get_typestore(getattr(Stores, name))
    raise NotRos2("rosbags has no ROS 2 type store")


def register_file_types(connections):
    """The types of the file's schemas, every nested type once: an empty
    type store with them registered."""
    types, source = {}, {}
    for c in connections:
        if c.msgdef.format.name != "MSG":
            raise NotRos2(f"schema {c.msgtype} of {c.topic} is not a .msg definition ({c.msgdef.format.name})")
        for name, definition in get_types_from_msg(c.msgdef.data, c.msgtype).items():
            if name in types and types[name] != definition:
                raise NotRos2(
                    f"schema {c.msgtype} of {c.topic} defines {name} unlike schema {source[name]}: "
                    f'"{msg_text(definition)}" vs "{msg_text(types[name])}"'
                )
            types[name] = definition
            source.setdefault(name, c.msgtype)
    ros2 = ros2_store().fielddefs
    for name, definition in types.items():
        if name.split("/")[0] in STANDARD_PACKAGES:
            if name not in ros2:
                raise NotRos2(f"schema {source[name]} defines {name}, which ROS 2 has not")
            if msg_text(definition) != msg_text(ros2[name]):
                raise NotRos2(
                    f"schema {source[name]} defines {name} unlike ROS 2: "
                    f'"{msg_text(definition)}", ROS 2\'s is "{msg_text(ros2[name])}"'
                )
    store = get_typestore(Stores.EMPTY)
    store.register(types)
    return store


def type_name(desc):
    """A rosbags field type as .msg text: ``float64[]``, ``std_msgs/msg/Header``."""
    kind, rest = desc
    if kind.name == "BASE":
        name, bound = rest
        return f"{name}<={bound}" if bound else name
    if kind.name == "NAME":
        return rest
    sub, n = rest
    if kind.name == "ARRAY":
        return f"{type_name(sub)}[{n}]"
    return f"{type_name(sub)}[<={n}]" if n else f"{type_name(sub)}[]"


def msg_text(definition):
    """A type's (constants, fields) as one line of .msg text, ``byte`` and
    ``uint8`` alike (ROS 2's own store has them from IDL, where both are
    octets)."""
    consts, fields = definition
    parts = [f"{type_name((Nodetype.BASE, (t, 0)))} {n}={v}" for n, t, v in consts]
    parts += [f"{type_name(d)} {n}" for n, d in fields]
    return "; ".join(parts).replace("byte ", "uint8 ")


def read_rosbags(path):
    topics, messages, times = {}, {}, {}
    with Rosbag2Reader(Path(path)) as reader:
        conns = reader.connections
        store = register_file_types(conns)
        for c in conns:
            topics[c.topic] = {"schema": c.msgtype, "count": 0}
            messages[c.topic], times[c.topic] = [], []
        for c, log_time, raw in reader.messages():
            msg = store.deserialize_cdr(raw, c.msgtype)
            messages[c.topic].append(plain_rosbags(msg, store))
            times[c.topic].append(log_time)
            topics[c.topic]["count"] += 1
    return {"reader": "rosbags", "topics": topics, "messages": messages, "log_times": times}


def read_mcap_ros2(path):
    topics, messages, times = {}, {}, {}
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        if summary is not None:
            for c in sorted(summary.channels.values(), key=lambda c: c.id):
                topics[c.topic] = {"schema": summary.schemas[c.schema_id].name, "count": 0}
                messages[c.topic], times[c.topic] = [], []
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            t = topics.setdefault(channel.topic, {"schema": schema.name, "count": 0})
            messages.setdefault(channel.topic, []).append(plain_mcap_ros2(decoded))
            times.setdefault(channel.topic, []).append(message.log_time)
            t["count"] += 1
    return {"reader": "mcap_ros2", "topics": topics, "messages": messages, "log_times": times}


def main(argv):
    if len(argv) != 2:
        print("usage: ros2_read.py LOG.mcap", file=sys.stderr)
        return 2
    path = argv[1]
    try:
        check_conventions(path)
        results = []
        for name, read in (("rosbags", read_rosbags), ("mcap_ros2", read_mcap_ros2)):
            try:
                results.append(read(path))
            except NotRos2:
                raise
            except Exception as e:  # a reader's own error: say which reader
                raise NotRos2(f"{name}: {type(e).__name__}: {e}") from e
    except NotRos2 as e:
        print(f"ros2_read.py: {path}: " + " ".join(str(e).split()), file=sys.stderr)
        return 1
    except Exception as e:
        print(f"ros2_read.py: {path}: {type(e).__name__}: " + " ".join(str(e).split()), file=sys.stderr)
        return 1
    for r in results:
        print(json.dumps(r, separators=(",", ":"), ensure_ascii=False, allow_nan=False))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
