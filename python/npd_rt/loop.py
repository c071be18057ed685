"""Joining an npd-rt loop as its controller (protocol v2, docs/protocol.md).

    from npd_rt import Loop

    with Loop.from_env() as loop:
        for state in loop.states():
            loop.send(tau_cmd=my_law(state.q, state.dq))

`Loop.from_env()` reads the run's coordinates that `npd run --controller-cmd`
puts in the environment. `states()` blocks on the `state_ready` event (no
core is burnt while waiting), yields the newest state, and ends after the
run's last state, when the plant stays silent for `liveness_timeout_ms` and
its iceoryx2 node is gone too (a plant that is stopped or stalled but alive
is waited for, as npd's own controller does), or on SIGINT/SIGTERM.
"""

import ctypes
import math
import os
import signal
import time
import tomllib

import iceoryx2 as iox

from . import names
from .wire import MAX_JOINTS, PROTOCOL_VERSION, STATE_LAST, STATE_WARMUP, JointState, Torque


class LoopError(RuntimeError):
    """The loop could not be joined (bad environment, services never appeared),
    or an answer does not fit the state (one value per joint)."""


class State:
    """A state to answer: seq, t (s), flags, dof, and q (rad) and dq (rad/s)
    as tuples of `dof` floats. `raw` is the JointState as received."""

    __slots__ = ("seq", "t", "flags", "dof", "q", "dq", "raw")

    def __init__(self, raw):
        n = min(raw.dof, MAX_JOINTS)
        self.raw = raw
        self.seq, self.t, self.flags, self.dof = raw.seq, raw.t, raw.flags, n
        self.q = tuple(raw.q[:n])
        self.dq = tuple(raw.dq[:n])


class Loop:
    """The four ports of a controller: state subscriber, torque publisher,
    `state_ready` listener, `torque_ready` notifier."""

    def __init__(
        self,
        run_id,
        runs_root=names.RUNS_ROOT,
        config=None,
        config_path=None,
        mode="realtime",
        wake="event",
        startup_timeout_s=10.0,
        liveness_timeout_s=1.0,
        node_name=names.NODE_CONTROLLER,
    ):
        self.run_id = run_id
        self.config = config or {}
        #: The run's config file (a URDF arm's file is named relative to it).
        self.config_path = config_path
        self.mode = mode
        # With `wake = "spin"` the plant does not notify: poll instead of blocking.
        self.spin = wake == "spin"
        self.startup_timeout_s = startup_timeout_s
        self.liveness_timeout_s = liveness_timeout_s
        self.answered = 0
        self.skipped = 0
        self.warm_up_answered = 0
        self.ended_by = None
        self._state = None
        self._received_ns = 0
        self._stop = False
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._on_signal)

        iox.set_log_level(iox.LogLevel.Error)
        cfg = iox.config.default()
        cfg.global_cfg.prefix = iox.FileName.new(names.shm_prefix(run_id))
        cfg.global_cfg.root_path = iox.Path.new(f"{runs_root.rstrip('/')}/{run_id}/")
        self._cfg = cfg
        self._node = (
            iox.NodeBuilder.new()
            .name(iox.NodeName.new(node_name))
            .config(cfg)
            .signal_handling_mode(iox.SignalHandlingMode.Disabled)
            .create(iox.ServiceType.Ipc)
        )
        deadline = time.monotonic() + startup_timeout_s

        def name(s):
            return iox.ServiceName.new(names.service_name(run_id, s))

        def pubsub(s, t):
            return self._open(
                lambda: self._node.service_builder(name(s)).publish_subscribe(t).open(),
                s,
                deadline,
            )

        def event(s):
            return self._open(
                lambda: self._node.service_builder(name(s)).event().open(), s, deadline
            )

        # Listener before the subscriber: no wake-up can be lost between them.
        self._listener = event("state_ready").listener_builder().create()
        self._notifier = event("torque_ready").notifier_builder().create()
        self._sub = pubsub("state", JointState).subscriber_builder().buffer_size(8).create()
        # In real time a full queue must never stall the controller; in
        # lockstep every torque must reach the recorder.
        strategy = (
            iox.BackpressureStrategy.RetryUntilDelivered
            if mode == "lockstep"
            else iox.BackpressureStrategy.DiscardData
        )
        self._pub = (
            pubsub("torque", Torque).publisher_builder().backpressure_strategy(strategy).create()
        )

    @staticmethod
    def from_env(node_name=names.NODE_CONTROLLER):
        """The loop of the run that `npd run` started this program for."""
        return Loop(**settings_from_env(os.environ), node_name=node_name)

    def _open(self, open_fn, what, deadline):
        # The plant and the recorder create the services; wait for them.
        while True:
            try:
                return open_fn()
            except Exception as e:  # iceoryx2 raises its own error types
                if self._stop or time.monotonic() > deadline:
                    raise LoopError(f"service npd/{self.run_id}/{what} did not appear: {e}")
                time.sleep(0.005)

    def plant_alive(self):
        """True while the run has a live iceoryx2 node named `plant`. Silence
        alone does not tell a gone plant from a stopped or stalled one; a
        node whose process died is listed as dead, not alive."""
        try:
            nodes = iox.Node.list(iox.ServiceType.Ipc, self._cfg)
        except Exception:  # iceoryx2 raises its own error types
            return False
        for state in nodes:
            if isinstance(state, iox.NodeState.Alive):
                details = state[0].details
                if details is not None and details.name.as_str() == "plant":
                    return True
        return False

    def _on_signal(self, signum, frame):
        self._stop = True

    def _take_newest(self):
        newest = None
        while True:
            sample = self._sub.receive()
            if sample is None:
                break
            # A skipped warm-up state is not a skipped step of the run.
            if newest is not None and not newest.flags & STATE_WARMUP:
                self.skipped += 1
            # Copy out of shared memory, then release the sample.
            newest = JointState.from_buffer_copy(sample.payload().contents)
            sample.delete()
        return newest

    def states(self):
        """Yields each state to answer (the newest one queued); blocks on
        `state_ready` in between. Answer each with `send` before the next."""
        first = True
        while not self._stop:
            timeout = self.startup_timeout_s if first else self.liveness_timeout_s
            deadline = time.monotonic() + timeout
            state = self._take_newest()
            while state is None and not self._stop:
                left = deadline - time.monotonic()
                if left <= 0:
                    if first or not self.plant_alive():
                        self.ended_by = "plant_silent"
                        return
                    # Silent but alive (stopped, or stalled by the machine):
                    # wait another liveness timeout.
                    deadline = time.monotonic() + timeout
                    continue
                if not self.spin:
                    # Wake at least every 50 ms to look at the signal flag.
                    ms = int(min(left, 0.05) * 1000) + 1
                    try:
                        self._listener.timed_wait(iox.Duration.from_millis(ms))
                    except iox.ListenerWaitError as e:
                        # A signal interrupts the wait (InterruptSignal): wait
                        # on. Python runs our handler (which sets the stop
                        # flag for SIGINT/SIGTERM) only after this returns.
                        if "InterruptSignal" not in str(e):
                            raise
                state = self._take_newest()
            if state is None:
                break
            first = False
            if state.flags & STATE_WARMUP:
                # Answered here, never yielded: the law sees only the run's states.
                self._answer_warm_up(state)
                continue
            self._received_ns = time.monotonic_ns()
            self._state = State(state)
            yield self._state
            if state.flags & STATE_LAST:
                self.ended_by = "last_step"
                return
        self.ended_by = "signal"

    def _answer_warm_up(self, state):
        """Answers a warm-up state with its seq and zero torque."""
        now = time.monotonic_ns()
        self._pub.send_copy(
            Torque(seq=state.seq, dof=state.dof, state_received_mono_ns=now, publish_mono_ns=now)
        )
        self._notifier.notify()
        self.warm_up_answered += 1

    def send(self, tau_cmd, kp=None, kd=None, e=None):
        """Publishes the answer to the state last yielded and wakes the plant:
        one torque per joint (N m, before saturation) and, for the log, k_p,
        k_d and e (zeros when not given)."""
        s = self._state
        if s is None:
            raise LoopError("send() before any state was received")
        now = time.monotonic_ns()
        t = Torque(
            seq=s.seq,
            dof=s.dof,
            state_received_mono_ns=self._received_ns,
            publish_mono_ns=now,
            compute_ns=now - self._received_ns,
            skipped_states=self.skipped,
        )
        for name, values in (("tau_cmd", tau_cmd), ("kp", kp), ("kd", kd), ("e", e)):
            if values is None:
                continue
            values = list(values)
            if len(values) != s.dof:
                raise LoopError(f"send(): {name} has {len(values)} values, the arm {s.dof} joints")
            getattr(t, name)[: s.dof] = [float(x) for x in values]
        self._pub.send_copy(t)
        self._notifier.notify()
        self.answered += 1

    def close(self):
        """Releases the ports and the node (their shared memory)."""
        for port in ("_pub", "_sub", "_notifier", "_listener"):
            p = getattr(self, port, None)
            if p is not None:
                p.delete()
                setattr(self, port, None)
        # The node goes with its last reference.
        self._node = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def settings_from_env(env):
    """The arguments of `Loop` for the run whose coordinates `npd run
    --controller-cmd` put in `env`; raises `LoopError` naming a variable
    whose value cannot be used. `config` is the run's config file with
    `[loop] rate_hz` and `duration_s` as the run uses them (after
    `npd run --rate/--duration`, from NPD_RATE_HZ and NPD_DURATION_S)."""
    if names.ENV_RUN_ID not in env:
        raise LoopError(
            "NPD_RUN_ID is not set: start this controller with "
            "`npd run CONFIG --controller-cmd \"...\"`"
        )
    raw = env.get(names.ENV_PROTOCOL_VERSION, str(PROTOCOL_VERSION))
    try:
        version = int(raw)
    except ValueError:
        raise LoopError(f"NPD_PROTOCOL_VERSION={raw!r}: expected a protocol version number") from None
    for var, allowed in (
        (names.ENV_MODE, ("realtime", "lockstep")),
        (names.ENV_WAKE, ("event", "spin", "spin-then-block")),
    ):
        if env.get(var, allowed[0]) not in allowed:
            choices = ", ".join(allowed[:-1]) + " or " + allowed[-1]
            raise LoopError(f"{var}={env[var]!r}: expected {choices}")
    if version != PROTOCOL_VERSION:
        raise LoopError(f"npd speaks protocol {version}; npd_rt speaks {PROTOCOL_VERSION}")
    config = {}
    if env.get(names.ENV_CONFIG):
        with open(env[names.ENV_CONFIG], "rb") as f:
            config = tomllib.load(f)
    # `npd run --rate/--duration` override the config's [loop]; the
    # environment says what this run uses, never the file in silence.
    for var, key, what in (
        (names.ENV_RATE_HZ, "rate_hz", "a rate in Hz"),
        (names.ENV_DURATION_S, "duration_s", "a duration in s"),
    ):
        if var in env:
            try:
                value = float(env[var])
            except ValueError:
                value = float("nan")
            if not math.isfinite(value) or value <= 0:
                raise LoopError(f"{var}={env[var]!r}: expected {what}")
            config.setdefault("loop", {})[key] = value
    runtime = config.get("runtime", {})
    return dict(
        run_id=env[names.ENV_RUN_ID],
        runs_root=env.get(names.ENV_RUNS_ROOT, names.RUNS_ROOT),
        config=config,
        config_path=env.get(names.ENV_CONFIG),
        mode=env.get(names.ENV_MODE, "realtime"),
        wake=env.get(names.ENV_WAKE, "event"),
        startup_timeout_s=runtime.get("startup_timeout_ms", 10000) / 1000.0,
        liveness_timeout_s=runtime.get("liveness_timeout_ms", 1000) / 1000.0,
    )
