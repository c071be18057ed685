#!/usr/bin/env python3
"""A controller for the fault tests of tests/external_controller.rs.

    misbehave.py MODE [N]

prints its NPD_* environment as one JSON line and its pid, then holds the arm against
gravity (tau = G(q)) and, from state N on, misbehaves: `die` exits 7,
`nan` sends NaN torques, `hang` stops answering but stays alive,
`die-once` exits 7 unless NPD_OUT/died-once exists (which it leaves
behind), `mute-warmup` never answers a warm-up state (docs/protocol.md,
"Warm-up"), `stale` answers each state with the previous state's seq,
`flood` sends each answer 16 times and then 16 torques with future seqs,
`duplicate` sends each answer 16 times, `future` answers each state with
the next state's seq (one not yet published),
`sleep` sleeps 3 ms in its own code before answering, `busy` computes
(spins) 3 ms before answering, `lie` sleeps 3 ms and then claims it has
just received the state, `well` never misbehaves.
"""

import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "python"))

from npd_rt import JointState, Loop, State, gravity  # noqa: E402

mode = sys.argv[1]
n = int(sys.argv[2]) if len(sys.argv) > 2 else 0
print("env " + json.dumps({k: v for k, v in os.environ.items() if k.startswith("NPD_")}), flush=True)
print(f"pid {os.getpid()}", flush=True)
with Loop.from_env() as loop:
    if mode == "mute-warmup":
        loop._answer_warm_up = lambda state: None
    robot = loop.config["robot"]
    for s in loop.states():
        if s.seq >= n and mode == "die":
            print(f"dying at state {s.seq}", flush=True)
            sys.exit(7)
        marker = Path(os.environ["NPD_OUT"]) / "died-once"
        if s.seq >= n and mode == "die-once" and not marker.exists():
            marker.touch()
            print(f"dying once at state {s.seq}", flush=True)
            sys.exit(7)
        if s.seq >= n and mode == "hang":
            print(f"hanging at state {s.seq}", flush=True)
            time.sleep(3600)
        tau = gravity(s.q, robot["masses_kg"], robot["lengths_m"], robot["gravity_mps2"])
        if s.seq >= n and mode == "nan":
            tau = (float("nan"), tau[1])
        if s.seq >= n and mode in ("sleep", "lie"):
            time.sleep(0.003)
        if s.seq >= n and mode == "lie":
            loop._received_ns = time.monotonic_ns()
        if s.seq >= n and mode == "busy":
            until = time.monotonic_ns() + 3_000_000
            while time.monotonic_ns() < until:
                pass
        if s.seq >= n and mode in ("stale", "flood", "duplicate", "future"):
            wrong = State(JointState.from_buffer_copy(s.raw))
            seqs = {
                "stale": [s.seq - 1],
                "flood": [s.seq] * 16 + [s.seq + i for i in range(1, 17)],
                "duplicate": [s.seq] * 16,
                "future": [s.seq + 1],
            }[mode]
            for q in seqs:
                wrong.seq = q
                loop._state = wrong
                loop.send(tau)
            continue
        loop.send(tau)
print(f"answered {loop.answered}, ended by {loop.ended_by}", flush=True)
