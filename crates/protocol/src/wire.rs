//! The messages the three processes exchange, defined once.
//!
//! Each is `#[repr(C)]`, fixed size, scalars and fixed arrays only, so it
//! travels through iceoryx2 shared memory without serialisation. Strings
//! never cross the wire: events carry a code and numbers, and the recorder
//! renders the text.
//!
//! Protocol v2: every per-joint array holds [`MAX_JOINTS`] values, of which
//! the first `dof` are the arm's joints in the chain's order and the rest
//! zero. Read them through the accessors (`q()`, `tau_cmd()`, …), which
//! never index past [`MAX_JOINTS`] whatever `dof` a peer sent.

use iceoryx2::prelude::*;
use npd_model::JointVec;

/// Version of the loop protocol these types and the services implement
/// (docs/protocol.md). A breaking change gets a new version and new payload
/// type names; the recorder writes it into every log's metadata.
pub const PROTOCOL_VERSION: u32 = 2;

/// Values in each per-joint array on the wire: the most joints an arm may
/// have.
pub const MAX_JOINTS: usize = npd_model::MAX_JOINTS;

/// A wire array: `dof` values, then zeros.
pub type WireJoints = [f64; MAX_JOINTS];

/// The first `dof` values of a wire array (all of them if `dof` is larger).
#[inline]
fn first(a: &WireJoints, dof: u32) -> JointVec {
    JointVec::from_padded(a, (dof as usize).min(MAX_JOINTS))
}

/// A wire array of `v`: its values, then zeros.
#[inline]
pub fn wire(v: &[f64]) -> WireJoints {
    let mut a = [0.0; MAX_JOINTS];
    a[..v.len()].copy_from_slice(v);
    a
}

/// Flag in [`JointState::flags`]: this is the last step of the run; the
/// controller answers it and stops.
pub const STATE_LAST: u32 = 1;

/// Flag in [`JointState::flags`]: a warm-up state, sent before step 0 in
/// real time (docs/protocol.md, "Warm-up"). It carries x_0 and a seq of
/// [`WARMUP_SEQ_BASE`] or more; the controller answers it with that seq
/// like any state, and must not take it for a step of the run.
pub const STATE_WARMUP: u32 = 2;

/// The seq of the i-th warm-up state is `WARMUP_SEQ_BASE + i`: no step of
/// a run has a seq this large, so a late answer to a warm-up state is never
/// taken for an answer to a step, nor rejected as one from the future.
pub const WARMUP_SEQ_BASE: u64 = 1 << 63;

/// True for the seq of a warm-up state (or of an answer to one).
pub fn is_warmup_seq(seq: u64) -> bool {
    seq >= WARMUP_SEQ_BASE && seq != u64::MAX
}

/// x_k: the plant's state at step k, published at the start of period k.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("npd::v2::JointState")]
#[repr(C)]
pub struct JointState {
    /// Step index k.
    pub seq: u64,
    /// Simulated time t_k = k / rate, s.
    pub t: f64,
    /// q(t_k), rad (first `dof`).
    pub q: WireJoints,
    /// q̇(t_k), rad/s (first `dof`).
    pub dq: WireJoints,
    /// CLOCK_MONOTONIC at publication, ns.
    pub publish_mono_ns: u64,
    /// CLOCK_REALTIME at publication, ns since the UNIX epoch (the MCAP log time).
    pub publish_wall_ns: u64,
    /// [`STATE_LAST`], [`STATE_WARMUP`] or 0.
    pub flags: u32,
    /// Joints of the arm, ≤ [`MAX_JOINTS`].
    pub dof: u32,
}

impl JointState {
    /// q(t_k), one value per joint.
    #[inline]
    pub fn q(&self) -> JointVec {
        first(&self.q, self.dof)
    }

    /// q̇(t_k), one value per joint.
    #[inline]
    pub fn dq(&self) -> JointVec {
        first(&self.dq, self.dof)
    }
}

/// τ_k: the controller's answer to state k.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("npd::v2::Torque")]
#[repr(C)]
pub struct Torque {
    /// The seq of the state this answers.
    pub seq: u64,
    /// Joints the arrays hold: the state's `dof` (the plant rejects any other).
    pub dof: u32,
    /// Reserved, zero.
    pub _pad: u32,
    /// Commanded torque before saturation, N·m (first `dof`).
    pub tau_cmd: WireJoints,
    /// Proportional gain in force, k_p(e) for NPD.
    pub kp: WireJoints,
    /// Derivative gain in force, k_d(e) for NPD.
    pub kd: WireJoints,
    /// Position error e = q_d − q, rad.
    pub e: WireJoints,
    /// CLOCK_MONOTONIC when the state was taken from the subscriber, ns.
    pub state_received_mono_ns: u64,
    /// CLOCK_MONOTONIC at publication of this torque, ns.
    pub publish_mono_ns: u64,
    /// Time spent in the control law, ns.
    pub compute_ns: u64,
    /// States the controller skipped because a newer one was already queued.
    pub skipped_states: u64,
}

impl Torque {
    /// The commanded torque, one value per joint of `dof`.
    #[inline]
    pub fn tau_cmd(&self) -> JointVec {
        first(&self.tau_cmd, self.dof)
    }

    /// k_p, one value per joint.
    #[inline]
    pub fn kp(&self) -> JointVec {
        first(&self.kp, self.dof)
    }

    /// k_d, one value per joint.
    #[inline]
    pub fn kd(&self) -> JointVec {
        first(&self.kd, self.dof)
    }

    /// e, one value per joint.
    #[inline]
    pub fn e(&self) -> JointVec {
        first(&self.e, self.dof)
    }

    /// An answer to state `seq` carrying `tau_cmd`, `kp`, `kd` and `e` (one
    /// value per joint each); timestamps zero.
    pub fn answer(
        seq: u64,
        tau_cmd: &JointVec,
        kp: &JointVec,
        kd: &JointVec,
        e: &JointVec,
    ) -> Torque {
        Torque {
            seq,
            dof: tau_cmd.len() as u32,
            tau_cmd: tau_cmd.padded(),
            kp: kp.padded(),
            kd: kd.padded(),
            e: e.padded(),
            ..Torque::default()
        }
    }
}

/// Flag in [`StepReport::flags`]: the torque of this step did not arrive by
/// the deadline; the plant held the last good one (or the safe action).
pub const STEP_DEADLINE_MISS: u32 = 1;
/// Flag: this is the last step of the run.
pub const STEP_LAST: u32 = 2;
/// Flag: the received torque was rejected (non-finite, absurd or wrong seq).
pub const STEP_TORQUE_REJECTED: u32 = 4;
/// Flag: the plant applied its safe action (controller lost or torque rejected).
pub const STEP_SAFE_ACTION: u32 = 16;
/// Flag: joint j saturated, bit 8 + j.
pub const STEP_SATURATED_SHIFT: u32 = 8;

/// What the plant did in step k, published after it stepped the physics.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("npd::v2::StepReport")]
#[repr(C)]
pub struct StepReport {
    /// Step index k.
    pub seq: u64,
    /// The command the plant applied, before saturation, N·m (first `dof`).
    pub tau_cmd: WireJoints,
    /// The torque applied over [t_k, t_k+1] after saturation, N·m.
    pub tau: WireJoints,
    /// Seq of the controller message whose command was applied
    /// (`u64::MAX` when none was: the safe action or zero torque at start).
    pub command_seq: u64,
    /// Actual minus scheduled wake-up, ns (0 in lockstep).
    pub wake_late_ns: i64,
    /// State publication to torque reception, ns (0 on a miss).
    pub round_trip_ns: u64,
    /// Physics step (10 RK4 substeps), ns.
    pub physics_ns: u64,
    /// Controller's compute time for the applied command, ns.
    pub compute_ns: u64,
    /// One-way state latency seen by the controller, ns.
    pub state_latency_ns: u64,
    /// Deadline misses so far in the run.
    pub misses_total: u64,
    /// CLOCK_REALTIME of the step (its state's publication), ns since the epoch.
    pub step_wall_ns: u64,
    /// `STEP_*` flags.
    pub flags: u32,
    /// Joints of the arm.
    pub dof: u32,
}

impl StepReport {
    /// The command applied, one value per joint.
    #[inline]
    pub fn tau_cmd(&self) -> JointVec {
        first(&self.tau_cmd, self.dof)
    }

    /// The torque applied after saturation, one value per joint.
    #[inline]
    pub fn tau(&self) -> JointVec {
        first(&self.tau, self.dof)
    }
}

/// What an [`Event`] reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum EventKind {
    /// The plant started stepping (a = number of steps, b = mode: 0 realtime, 1 lockstep).
    Start = 1,
    /// The run ended (seq and a = steps run, b = deadline misses).
    Stop = 2,
    /// A torque missed its deadline (a = step).
    DeadlineMiss = 3,
    /// A torque was rejected (a = step, b = reason code).
    TorqueRejected = 4,
    /// The recorder missed messages (a = first missing seq, b = count).
    RecorderGap = 5,
    /// The run was interrupted by a signal (a = signal number).
    Interrupted = 6,
    /// The real-time setup was refused by the OS (a = errno).
    RealtimeRefused = 7,
    /// The state became non-finite (a = step).
    StateNonFinite = 8,
    /// The plant's watchdog switched to the safe action (a = step).
    ControllerLost = 9,
    /// Closed-loop control resumed (a = step).
    ControllerResumed = 10,
    /// The warm-up before step 0 ended (a = warm-up states answered within
    /// the torque budget, b = warm-up states sent).
    WarmUp = 11,
}

impl EventKind {
    /// From the wire code.
    pub fn from_code(code: u32) -> Option<EventKind> {
        use EventKind::*;
        Some(match code {
            1 => Start,
            2 => Stop,
            3 => DeadlineMiss,
            4 => TorqueRejected,
            5 => RecorderGap,
            6 => Interrupted,
            7 => RealtimeRefused,
            8 => StateNonFinite,
            9 => ControllerLost,
            10 => ControllerResumed,
            11 => WarmUp,
            _ => return None,
        })
    }

    /// Short name for logs.
    pub fn name(self) -> &'static str {
        use EventKind::*;
        match self {
            Start => "start",
            Stop => "stop",
            DeadlineMiss => "deadline_miss",
            TorqueRejected => "torque_rejected",
            RecorderGap => "recorder_gap",
            Interrupted => "interrupted",
            RealtimeRefused => "realtime_refused",
            StateNonFinite => "state_non_finite",
            ControllerLost => "controller_lost",
            ControllerResumed => "controller_resumed",
            WarmUp => "warm_up",
        }
    }
}

/// Which process sent an [`Event`].
pub const SOURCE_PLANT: u32 = 1;
/// See [`SOURCE_PLANT`].
pub const SOURCE_CONTROLLER: u32 = 2;
/// See [`SOURCE_PLANT`].
pub const SOURCE_RECORDER: u32 = 3;

/// Something worth a line in `/events`.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend)]
#[type_name("npd::v2::Event")]
#[repr(C)]
pub struct Event {
    /// [`EventKind`] code.
    pub kind: u32,
    /// `SOURCE_*`.
    pub source: u32,
    /// Step the event belongs to.
    pub seq: u64,
    /// CLOCK_REALTIME, ns since the UNIX epoch.
    pub wall_ns: u64,
    /// Kind-specific.
    pub a: i64,
    /// Kind-specific.
    pub b: i64,
}

impl Event {
    /// The human-readable `message` of the `/events` record.
    pub fn message(&self) -> String {
        match EventKind::from_code(self.kind) {
            Some(EventKind::Start) => format!(
                "plant started: {} steps, {} mode",
                self.a,
                if self.b == 1 { "lockstep" } else { "realtime" }
            ),
            Some(EventKind::Stop) => format!(
                "run ended after {} steps, {} deadline misses",
                self.a, self.b
            ),
            Some(EventKind::DeadlineMiss) => format!(
                "torque of step {} missed its deadline; the last good torque was held",
                self.a
            ),
            Some(EventKind::TorqueRejected) => format!(
                "torque for step {} rejected ({}); safe action applied",
                self.a,
                reject_reason(self.b)
            ),
            Some(EventKind::RecorderGap) => {
                format!("recorder missed {} message(s) from seq {}", self.b, self.a)
            }
            Some(EventKind::Interrupted) => format!("interrupted by signal {}", self.a),
            Some(EventKind::RealtimeRefused) => format!(
                "{} part(s) of the real-time setup refused by the OS (SCHED_FIFO {}); see the process's stderr",
                self.a,
                if self.b == 1 { "granted" } else { "refused" }
            ),
            Some(EventKind::StateNonFinite) => {
                format!("state became non-finite at step {}; run stopped", self.a)
            }
            Some(EventKind::ControllerLost) => format!(
                "no torque for {} periods at step {}: controller lost, safe action engaged",
                self.b, self.a
            ),
            Some(EventKind::ControllerResumed) => {
                format!(
                    "controller back at step {}: closed-loop control resumed",
                    self.a
                )
            }
            Some(EventKind::WarmUp) => format!(
                "warm-up before step 0: the controller answered {} of {} warm-up states within the torque budget",
                self.a, self.b
            ),
            None => format!("unknown event code {}", self.kind),
        }
    }
}

/// `torque_rejected` reason (event field b): a value is NaN or infinite.
pub const REJECT_NOT_FINITE: i64 = 1;
/// `torque_rejected` reason: beyond `absurd_torque_multiple` × the limit.
pub const REJECT_ABSURD: i64 = 2;
/// `torque_rejected` reason: the seq is of a state not yet published.
pub const REJECT_FUTURE_SEQ: i64 = 3;

/// `torque_rejected` reason: the message's `dof` is not the arm's.
pub const REJECT_WRONG_DOF: i64 = 4;

/// Why the plant rejected a torque message.
pub fn reject_reason(code: i64) -> &'static str {
    match code {
        REJECT_NOT_FINITE => "not finite",
        REJECT_ABSURD => "beyond the allowed multiple of the torque limit",
        REJECT_FUTURE_SEQ => "sequence number of a state not yet published",
        REJECT_WRONG_DOF => "dof is not the arm's number of joints",
        _ => "unknown reason",
    }
}
