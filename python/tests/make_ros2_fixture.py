#!/usr/bin/env python3
"""Writes a small npd-rt log of format 3 (or 2), ROS 2 conventions, by the
spec alone and with a writer that is not npd's: mcap-ros2-support's
``mcap_ros2.writer.Writer``, which does the ``ros2msg`` parsing and the
CDR encoding itself.

    make_ros2_fixture.py OUT.mcap [--steps N] [--format 3|2]

Format 3 writes each step as one ``/npd/step`` message
(``npd_msgs/msg/Step``: the state, torque and timing below in one), and
two steps with a part missing, as the recorder writes a step it did not
get whole: step 9 without its report (no torque, no timing), step 10
without its state. Format 2, described below, writes them on three topics.

It is the executable example of log format 2 (ROS 2 conventions):
profile ``ros2``, zstd chunks (small ones, so that the file has several),
every channel ``cdr`` with a ``ros2msg`` schema, the metadata record
``npd-run`` with ``log_format = "2"``, and the seven topics:

    /npd/state          npd_msgs/msg/State        every step k, at the state's log time
    /npd/torque         npd_msgs/msg/Torque       every step
    /npd/timing         npd_msgs/msg/StepTiming   every step
    /npd/events         npd_msgs/msg/Event        every event
    /joint_states       sensor_msgs/msg/JointState 100 Hz (first step of each 10 ms): q, dq, tau
    /robot_description  std_msgs/msg/String       once, first: the URDF
    /rosout             rcl_interfaces/msg/Log    every event, as a log line

The values are chosen to catch encoding slips: steps without a controller
message (empty kp/kd/e, has_command false) before and after steps with
one, bools just before a uint64, negative int64, a uint64 above 2^63,
floats that need all 17 digits, -0.0 and a subnormal, empty strings and
non-ASCII ones.

On stdout it prints what ``npd export OUT.mcap`` must print for it: one
JSON object per line, ``{"topic": ..., "record": {...}}``, for each message
of /npd/state, /npd/torque, /npd/timing and /npd/events in file order, with
the records' JSON view (Torque: kp, kd, e and command_seq absent when
has_command is false).

Standard library and mcap-ros2-support only.
"""

import argparse
import math
import json
import sys
from pathlib import Path

from mcap_ros2.writer import Writer

SEPARATOR = "=" * 80

# --- npd_msgs, as the spec defines them -------------------------------------

STATE_MSG = """\
uint64 seq
float64 t
float64[] q
float64[] dq
float64[] q_target
"""

TORQUE_MSG = """\
uint64 seq
float64 t
float64[] tau_cmd
float64[] tau
float64[] tau_max
float64[] kp        # empty when no controller message was applied
float64[] kd        # empty likewise
float64[] e         # empty likewise
bool has_command    # false: no controller message applied (none yet, or the safe action)
uint64 command_seq  # seq of the controller message applied (0 when has_command is false)
"""

TIMING_MSG = """\
uint64 seq
float64 t
int64 wake_late_ns
uint64 round_trip_ns
uint64 compute_ns
uint64 physics_ns
uint64 state_latency_ns
bool deadline_miss
bool torque_rejected
bool safe_action
"""

STEP_MSG = """\
uint64 seq
float64 t
float64[] q             # empty: the state was not recorded
float64[] dq
float64[] q_target
float64[] tau_cmd       # empty: the step's report was not recorded
float64[] tau
float64[] tau_max
float64[] kp            # empty without a controller message
float64[] kd
float64[] e
bool has_command
uint64 command_seq
int64 wake_late_ns
uint64 round_trip_ns
uint64 compute_ns
uint64 physics_ns
uint64 state_latency_ns
bool deadline_miss
bool torque_rejected
bool safe_action
"""

EVENT_MSG = """\
uint64 seq
float64 t
string kind
string source
string message
"""

# --- the standard types, with their nested types as rosbag2 writes them -----

TIME_MSG = "int32 sec\nuint32 nanosec\n"
HEADER_MSG = "builtin_interfaces/Time stamp\nstring frame_id\n"


def with_nested(main, nested):
    """A ``ros2msg`` schema: the type's text, then each nested type after a
    line of 80 '=' and ``MSG: pkg/Type``."""
    text = main
    for name, definition in nested:
        text += f"{SEPARATOR}\nMSG: {name}\n{definition}"
    return text


JOINT_STATE_MSG = with_nested(
    "std_msgs/Header header\nstring[] name\nfloat64[] position\n"
    "float64[] velocity\nfloat64[] effort\n",
    [("std_msgs/Header", HEADER_MSG), ("builtin_interfaces/Time", TIME_MSG)],
)
STRING_MSG = "string data\n"
LOG_MSG = with_nested(
    "byte DEBUG=10\nbyte INFO=20\nbyte WARN=30\nbyte ERROR=40\nbyte FATAL=50\n"
    "builtin_interfaces/Time stamp\nuint8 level\nstring name\nstring msg\n"
    "string file\nstring function\nuint32 line\n",
    [("builtin_interfaces/Time", TIME_MSG)],
)

TF_MSG = with_nested(
    "geometry_msgs/TransformStamped[] transforms\n",
    [
        (
            "geometry_msgs/TransformStamped",
            "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n",
        ),
        ("std_msgs/Header", HEADER_MSG),
        ("builtin_interfaces/Time", TIME_MSG),
        (
            "geometry_msgs/Transform",
            "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
        ),
        ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n"),
        ("geometry_msgs/Quaternion", "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"),
    ],
)
LINK1_M = 0.45

STEP_TOPICS = {
    2: [
        ("/npd/state", "npd_msgs/msg/State", STATE_MSG, False),
        ("/npd/torque", "npd_msgs/msg/Torque", TORQUE_MSG, False),
        ("/npd/timing", "npd_msgs/msg/StepTiming", TIMING_MSG, False),
    ],
    3: [("/npd/step", "npd_msgs/msg/Step", STEP_MSG, False)],
}

OTHER_TOPICS = [
    # (topic, schema name, schema text, latched)
    ("/npd/events", "npd_msgs/msg/Event", EVENT_MSG, False),
    ("/joint_states", "sensor_msgs/msg/JointState", JOINT_STATE_MSG, False),
    ("/robot_description", "std_msgs/msg/String", STRING_MSG, True),
    ("/rosout", "rcl_interfaces/msg/Log", LOG_MSG, False),
    ("/tf", "tf2_msgs/msg/TFMessage", TF_MSG, False),
]

JOINTS = ["joint1", "joint2"]

URDF = """\
<?xml version="1.0"?>
<robot name="npd_paper_arm">
  <link name="world"/>
  <joint name="joint1" type="continuous"><parent link="world"/><child link="link1"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 -1 0"/></joint>
  <link name="link1"/>
  <joint name="joint2" type="continuous"><parent link="link1"/><child link="link2"/><origin xyz="0.45 0 0" rpy="0 0 0"/><axis xyz="0 -1 0"/></joint>
  <link name="link2"/>
</robot>
"""

LEVEL = {"info": 20, "warn": 30, "error": 40, "fatal": 50}


def qos(latched):
    """The offered_qos_profiles channel metadata rosbag2 writes (YAML):
    reliable, keep-last; transient-local for a latched topic."""
    depth, durability = (1, 1) if latched else (1000, 2)
    forever = "\n    sec: 2147483647\n    nsec: 4294967295"
    return (
        f"- history: 1\n  depth: {depth}\n  reliability: 1\n  durability: {durability}\n"
        f"  deadline:{forever}\n  lifespan:{forever}\n  liveliness: 1\n"
        f"  liveliness_lease_duration:{forever}\n  avoid_ros_namespace_conventions: false\n"
    )


def stamp(ns):
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def config_text():
    path = Path(__file__).resolve().parents[2] / "configs" / "paper-npd.toml"
    return path.read_text()


def steps(n):
    """The records of n steps and the events, in the records' JSON view."""
    dt = 0.001
    q_target = [0.785, 1.57]
    tau_max = [150.0, 15.0]
    out = []
    for k in range(n):
        t = k * dt  # 0.003 is 0.0030000000000000001: needs 17 digits
        q = [0.1 + 0.2 * k, -0.0 if k == 0 else 1.0 / 3.0 + k]
        dq = [5e-324 if k == 1 else 1e-300 * k, -(k**0.5)]
        tau_cmd = [1.5 * k - 7.25, -300.25 + k]
        tau = [max(-tau_max[j], min(tau_max[j], tau_cmd[j])) for j in range(2)]
        state = {"seq": k, "t": t, "q": q, "dq": dq, "q_target": q_target}
        torque = {"seq": k, "t": t, "tau_cmd": tau_cmd, "tau": tau, "tau_max": tau_max}
        # No controller message in steps 0, 1 (none yet) and 7 (the safe action).
        command = k >= 2 and k != 7
        if command:
            torque["kp"] = [30.0 + k, 0.1 * k]
            torque["kd"] = [2.0, 0.3]
            torque["e"] = [q_target[0] - q[0], q_target[1] - q[1]]
            torque["command_seq"] = k - 1 if k != 5 else (1 << 63) + 5
        timing = {
            "seq": k,
            "t": t,
            "wake_late_ns": -1234 + 1000 * k,
            "round_trip_ns": 120_000 + k,
            "compute_ns": 4_000 + k,
            "physics_ns": 900,
            "state_latency_ns": (1 << 63) + 1 if k == 3 else 30_000,
            "deadline_miss": k in (4, 7),
            "torque_rejected": k == 7,
            "safe_action": k == 7,
        }
        out.append((state, torque, timing))
    return out


def torque_msg(torque):
    """The torque's fields as the .msg has them: the optional ones as
    empty arrays, and has_command/command_seq."""
    msg = dict(torque)
    for key in ("kp", "kd", "e"):
        msg.setdefault(key, [])
    msg["has_command"] = "command_seq" in torque
    msg.setdefault("command_seq", 0)
    return msg


def step_msg(state, torque, timing):
    """A step of format 3 from its parts; a part that is None is left
    empty (arrays) or zero."""
    seq, t = (state or torque)["seq"], (state or torque)["t"]
    msg = {"seq": seq, "t": t}
    for key in ("q", "dq", "q_target"):
        msg[key] = state[key] if state else []
    if torque:
        tm = torque_msg(torque)
        for key in ("tau_cmd", "tau", "tau_max", "kp", "kd", "e", "has_command", "command_seq"):
            msg[key] = tm[key]
        for key, value in timing.items():
            if key not in ("seq", "t"):
                msg[key] = value
    else:
        for key in ("tau_cmd", "tau", "tau_max", "kp", "kd", "e"):
            msg[key] = []
        msg.update(has_command=False, command_seq=0, wake_late_ns=0, round_trip_ns=0)
        msg.update(compute_ns=0, physics_ns=0, state_latency_ns=0)
        msg.update(deadline_miss=False, torque_rejected=False, safe_action=False)
    return msg


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--steps", type=int, default=12)
    ap.add_argument("--format", type=int, choices=[2, 3], default=3)
    args = ap.parse_args()
    topics = STEP_TOPICS[args.format] + OTHER_TOPICS

    base = 1_700_000_000_123_456_789  # log time of step 0's state [ns]
    period = 1_000_000
    expected = []

    with open(args.out, "wb") as f:
        w = Writer(f, chunk_size=2048)  # several chunks
        schemas = {}
        for topic, name, text, latched in topics:
            schema = w.register_msgdef(name, text)
            schemas[topic] = schema
            # mcap_ros2's Writer makes a channel without metadata on first
            # use; register it beforehand with rosbag2's QoS metadata.
            w._channel_ids[topic] = w._writer.register_channel(
                topic=topic,
                message_encoding="cdr",
                schema_id=schema.id,
                metadata={"offered_qos_profiles": qos(latched)},
            )
        w.add_metadata(
            "npd-run",
            {
                "config": config_text(),
                "config_path": "configs/paper-npd.toml",
                "mode": "lockstep",
                "log_time": "simulated",
                "wake": "sleep",
                "duration_s": "2",
                "rate_hz": "1000",
                "steps": "2000",
                "controller": "npd",
                "run_id": "fixture",
                "host": "fixture",
                "program": "make_ros2_fixture.py",
                "version": "0",
                "protocol_version": "1",
                "log_format": str(args.format),
            },
        )

        def write(topic, msg, log_time):
            w.write_message(topic, schemas[topic], msg, log_time=log_time)
            if topic.startswith("/npd/"):
                expected.append({"topic": topic, "record": msg})

        def event(seq, t, kind, source, message, level, log_time):
            write(
                "/npd/events",
                {"seq": seq, "t": t, "kind": kind, "source": source, "message": message},
                log_time,
            )
            w.write_message(
                "/rosout",
                schemas["/rosout"],
                {
                    "stamp": stamp(log_time),
                    "level": LEVEL[level],
                    "name": source,
                    "msg": f"{kind}: {message}" if message else kind,
                    "file": "",
                    "function": "",
                    "line": 0,
                },
                log_time=log_time,
            )

        w.write_message("/robot_description", schemas["/robot_description"], {"data": URDF}, log_time=base - 2)
        event(0, 0.0, "warm_up", "plant", "answered 50 of 50 warm-up states ü", "info", base - 1)
        last_slot = None
        for state, torque, timing in steps(args.steps):
            k = state["seq"]
            t_state = base + k * period
            t_step = t_state + 300_000
            if args.format == 3:
                # Step 9's report and step 10's state were not recorded.
                parts = [None if k == 10 else state, None if k == 9 else torque]
                w.write_message(
                    "/npd/step", schemas["/npd/step"], step_msg(parts[0], parts[1], timing), log_time=t_state
                )
                if parts[0]:
                    expected.append({"topic": "/npd/state", "record": state})
                if parts[1]:
                    expected.append({"topic": "/npd/torque", "record": torque})
                    expected.append({"topic": "/npd/timing", "record": timing})
                if None in parts:
                    continue
            else:
                write("/npd/state", state, t_state)
                w.write_message("/npd/torque", schemas["/npd/torque"], torque_msg(torque), log_time=t_step)
                expected.append({"topic": "/npd/torque", "record": torque})
                write("/npd/timing", timing, t_step)
            # For viewers at 100 Hz: the first step of each 10 ms of log
            # time, stamped at its state's time.
            slot = t_state // 10_000_000
            if slot != last_slot:
                last_slot = slot
                w.write_message(
                    "/joint_states",
                    schemas["/joint_states"],
                    {
                        "header": {"stamp": stamp(t_state), "frame_id": ""},
                        "name": JOINTS,
                        "position": state["q"],
                        "velocity": state["dq"],
                        "effort": torque["tau"],
                    },
                    log_time=t_state,
                )
                # The moving joints' frames, as the writer gives them with
                # each /joint_states: a turn by q about -y.
                transforms = []
                for j, (parent, child) in enumerate([("world", "link1"), ("link1", "link2")]):
                    q = state["q"][j]
                    transforms.append(
                        {
                            "header": {"stamp": stamp(t_state), "frame_id": parent},
                            "child_frame_id": child,
                            "transform": {
                                "translation": {"x": 0.0 if j == 0 else LINK1_M, "y": 0.0, "z": 0.0},
                                "rotation": {"x": 0.0, "y": -math.sin(q / 2), "z": 0.0, "w": math.cos(q / 2)},
                            },
                        }
                    )
                w.write_message("/tf", schemas["/tf"], {"transforms": transforms}, log_time=t_state)
            if timing["deadline_miss"]:
                level = "error" if timing["safe_action"] else "warn"
                event(k, state["t"], "deadline_miss", "plant", f"late at step {k}", level, t_step + 1)
        last = args.steps - 1
        event(last, last * 0.001, "stop", "recorder", "", "info", base + last * period + 400_000)
        w.finish()

    for line in expected:
        print(json.dumps(line, separators=(",", ":"), ensure_ascii=False))


if __name__ == "__main__":
    sys.exit(main())
