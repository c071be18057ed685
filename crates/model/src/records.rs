//! What the plant records of a deadline miss and of a late timer wake-up:
//! the evidence the miss-cause classifier (`npd-analysis`) reads.

use serde::{Deserialize, Serialize};

/// One deadline miss, as the plant saw it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct MissRecord {
    /// Step k whose torque missed its deadline.
    pub step: u64,
    /// CLOCK_MONOTONIC of the state's publication, ns.
    pub publish_mono_ns: u64,
    /// How late the plant started step k, ns.
    pub plant_late_ns: i64,
    /// The controller's answer, if it came after the deadline.
    pub answer: Option<LateAnswer>,
    /// Torques that came while the plant waited for this step's answer
    /// but answered no state in need of one: duplicates of answers already
    /// given, seqs of states not yet published. The plant's own evidence
    /// that the controller was answering, wrongly.
    #[serde(default)]
    pub wrong_answers: u32,
    /// Answers to earlier states that came after this state's publication:
    /// the controller was still busy with an earlier state when this one
    /// went out (the plant's evidence of a backlog of its own).
    #[serde(default)]
    pub earlier_answers: u32,
}

/// What a late answer's timestamps say.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct LateAnswer {
    /// State publication → controller reception, ns (`None`: the
    /// controller's timestamp fell outside the round trip, not believed).
    pub state_latency_ns: Option<u64>,
    /// The control law's compute time, ns.
    pub compute_ns: u64,
    /// State publication → answer reception by the plant, ns.
    pub round_trip_ns: u64,
    /// State publication → the answer's publication by the controller, ns
    /// (`None` when not believed or not given).
    #[serde(default)]
    pub answer_published_ns: Option<u64>,
}

/// A timer wake-up of the plant later than the threshold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct LateWakeup {
    /// Step k.
    pub step: u64,
    /// CLOCK_MONOTONIC the plant was to wake at, ns.
    pub scheduled_mono_ns: u64,
    /// How late it woke, ns.
    pub late_ns: u64,
}
