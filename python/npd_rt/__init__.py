"""npd_rt: write a controller for an npd-rt loop in Python.

A small layer over the iceoryx2 Python bindings (PyPI `iceoryx2`, the same
0.10 as the Rust side) that speaks protocol v2 (docs/protocol.md):

    from npd_rt import Loop

    with Loop.from_env() as loop:
        for state in loop.states():
            loop.send(tau_cmd=[0.0] * state.dof)

Run it with `npd run CONFIG --controller-cmd "python3 my_controller.py"`.
"""

from .arm import gravity
from .loop import Loop, LoopError, State, settings_from_env
from .wire import (
    MAX_JOINTS,
    PROTOCOL_VERSION,
    STATE_LAST,
    STATE_WARMUP,
    WARMUP_SEQ_BASE,
    Event,
    JointState,
    StepReport,
    Torque,
)

__all__ = [
    "Event",
    "MAX_JOINTS",
    "JointState",
    "Loop",
    "LoopError",
    "PROTOCOL_VERSION",
    "STATE_LAST",
    "STATE_WARMUP",
    "WARMUP_SEQ_BASE",
    "State",
    "StepReport",
    "Torque",
    "gravity",
    "settings_from_env",
]
