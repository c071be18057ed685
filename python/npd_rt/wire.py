"""The payloads of protocol v2 (docs/protocol.md) as ctypes structures.

They mirror the `#[repr(C)]` types of crates/protocol/src/wire.rs field by field; the
test suite checks that their offsets and sizes equal the Rust ones.
`type_name()` is the name iceoryx2 matches when a service is opened, so a
structure that drifted from the Rust one fails to open instead of reading
garbage.
"""

import ctypes

#: Version of the loop protocol these structures implement.
PROTOCOL_VERSION = 2

#: Values in each per-joint array on the wire: the most joints an arm may
#: have. The first `dof` are the arm's joints, the rest zero.
MAX_JOINTS = 16

#: Bit in `JointState.flags`: the last step of the run; answer it and stop.
STATE_LAST = 1

#: Bit in `JointState.flags`: a warm-up state before step 0 (docs/protocol.md,
#: "Warm-up"); answer it with its seq, and do not take it for a step.
STATE_WARMUP = 2

#: Warm-up states have seqs WARMUP_SEQ_BASE, WARMUP_SEQ_BASE + 1, ...
WARMUP_SEQ_BASE = 1 << 63

_Vec = ctypes.c_double * MAX_JOINTS


class JointState(ctypes.Structure):
    """x_k, published by the plant at the start of period k."""

    _fields_ = [
        ("seq", ctypes.c_uint64),  # step index k
        ("t", ctypes.c_double),  # simulated time, s
        ("q", _Vec),  # rad
        ("dq", _Vec),  # rad/s
        ("publish_mono_ns", ctypes.c_uint64),  # CLOCK_MONOTONIC, ns
        ("publish_wall_ns", ctypes.c_uint64),  # CLOCK_REALTIME, ns
        ("flags", ctypes.c_uint32),  # STATE_LAST, STATE_WARMUP or 0
        ("dof", ctypes.c_uint32),  # joints of the arm
    ]

    @staticmethod
    def type_name() -> str:
        return "npd::v2::JointState"


class Torque(ctypes.Structure):
    """tau_k, the controller's answer to state k (only seq and tau_cmd act)."""

    _fields_ = [
        ("seq", ctypes.c_uint64),  # seq of the state answered
        ("dof", ctypes.c_uint32),  # the state's dof
        ("_pad", ctypes.c_uint32),
        ("tau_cmd", _Vec),  # N m, before saturation
        ("kp", _Vec),  # logged
        ("kd", _Vec),  # logged
        ("e", _Vec),  # q_d - q, rad, logged
        ("state_received_mono_ns", ctypes.c_uint64),
        ("publish_mono_ns", ctypes.c_uint64),
        ("compute_ns", ctypes.c_uint64),
        ("skipped_states", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "npd::v2::Torque"


class StepReport(ctypes.Structure):
    """What the plant did in step k (for recorders and viewers)."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("tau_cmd", _Vec),
        ("tau", _Vec),
        ("command_seq", ctypes.c_uint64),
        ("wake_late_ns", ctypes.c_int64),
        ("round_trip_ns", ctypes.c_uint64),
        ("physics_ns", ctypes.c_uint64),
        ("compute_ns", ctypes.c_uint64),
        ("state_latency_ns", ctypes.c_uint64),
        ("misses_total", ctypes.c_uint64),
        ("step_wall_ns", ctypes.c_uint64),
        ("flags", ctypes.c_uint32),
        ("dof", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "npd::v2::StepReport"


class Event(ctypes.Structure):
    """A line of /events."""

    _fields_ = [
        ("kind", ctypes.c_uint32),
        ("source", ctypes.c_uint32),
        ("seq", ctypes.c_uint64),
        ("wall_ns", ctypes.c_uint64),
        ("a", ctypes.c_int64),
        ("b", ctypes.c_int64),
    ]

    @staticmethod
    def type_name() -> str:
        return "npd::v2::Event"


def layouts():
    """{type name: (size, [(field, offset, size), ...])} of every payload."""
    out = {}
    for t in (JointState, Torque, StepReport, Event):
        fields = [(n, getattr(t, n).offset, getattr(t, n).size) for n, _ in t._fields_]
        out[t.type_name()] = (ctypes.sizeof(t), fields)
    return out


if __name__ == "__main__":
    # `python3 -m npd_rt.wire` prints the layouts as JSON (used by the tests).
    import json

    print(json.dumps(layouts()))
