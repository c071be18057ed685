//! What `npd bench` reports (`bench.json`).

use std::collections::BTreeMap;

use npd_realtime::latency::Percentiles;
use serde::{Deserialize, Serialize};

use super::judged::Judged;
use super::rounds::RoundsData;
use super::vs;

/// One measured distribution, merged over the rounds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Measurement {
    /// What was measured, e.g. `timer_wake_late`, `ipc_round_trip/event`.
    pub name: String,
    /// Percentiles, ns.
    #[serde(flatten)]
    pub p: Percentiles,
    /// Periods without an answer in time.
    pub deadline_misses: u64,
}

/// A wake-up mechanism's figures.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct MechanismResult {
    /// `event`, `spin` or `spin-then-block`.
    pub wake: String,
    /// CPU use of the two ping-pong processes, % of one core, mean of rounds.
    pub ipc_cpu_pct: Option<f64>,
    /// CPU use of plant + controller in the realtime loop, % of one core.
    pub loop_cpu_pct: Option<f64>,
    /// Loop wake-up lateness p50 / timer baseline p50.
    pub wake_late_p50_ratio: Option<Judged>,
    /// Loop wake-up lateness p99 / timer baseline p99.
    pub wake_late_p99_ratio: Option<Judged>,
    /// Loop round trip p50 / IPC baseline round trip p50.
    pub round_trip_p50_ratio: Option<Judged>,
    /// Loop round trip p99 / IPC baseline round trip p99.
    pub round_trip_p99_ratio: Option<Judged>,
    /// Lockstep steps per second (all rounds' steps over their time).
    pub lockstep_steps_per_second: Option<Judged>,
    /// Causes of the realtime loop's deadline misses, all rounds
    /// (`npd run`'s `miss_causes` summed; they sum to the misses).
    pub miss_causes: BTreeMap<String, u64>,
    /// Causes of the lockstep loop's deadline misses, all rounds.
    pub lockstep_miss_causes: BTreeMap<String, u64>,
    /// Causes of the IPC baseline's deadline misses, all rounds (the same
    /// rules, the ping in the plant's place and the pong in the controller's).
    #[serde(default)]
    pub ipc_miss_causes: BTreeMap<String, u64>,
    /// Largest peak RSS of each process of the realtime loop, bytes.
    pub peak_rss_bytes: BTreeMap<String, u64>,
    /// How far the loop is from the machine's limits.
    #[serde(default)]
    pub limits: Limits,
    /// What the live view changed (`--live`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub live: Option<LiveEffect>,
}

/// The loop with its live view serving a viewer, over the same loop without
/// (`npd bench --live`), from the same rounds.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct LiveEffect {
    /// Wake-up lateness p50, live / plain.
    pub wake_late_p50_ratio: Option<Judged>,
    /// Wake-up lateness p99, live / plain.
    pub wake_late_p99_ratio: Option<Judged>,
    /// Round trip p50, live / plain.
    pub round_trip_p50_ratio: Option<Judged>,
    /// Round trip p99, live / plain.
    pub round_trip_p99_ratio: Option<Judged>,
    /// Deadline misses of the live loop, all rounds.
    pub deadline_misses: u64,
    /// Deadline misses of the plain loop, all rounds.
    pub plain_deadline_misses: u64,
    /// Messages the viewer received, all rounds.
    pub viewer_messages: u64,
}

/// How far the loop is from each limit, from the same rounds.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Limits {
    /// Loop wake-up lateness p50 minus the timer baseline's, µs.
    pub wake_late_p50_over_timer_us: Option<Judged>,
    /// Loop round trip p50 minus two IPC one-way hops p50 and the
    /// controller's compute p50, µs (target with `spin`: at most 2).
    pub round_trip_p50_over_hops_and_compute_us: Option<Judged>,
    /// Controller compute p50 and p99.9 in the loop, µs.
    pub compute_us: Option<[f64; 2]>,
    /// Physics step (10 RK4 substeps) p50 and p99.9 in the loop, µs.
    pub physics_us: Option<[f64; 2]>,
    /// Lockstep wall time per step, µs.
    pub lockstep_us_per_step: Option<f64>,
    /// The IPC baseline's round trip p50 plus the paced loop's physics p50,
    /// µs, for comparison. Not a floor: lockstep runs its steps back to back,
    /// with warm caches and both peers awake, and has come out below it
    /// (23.7 against 59.0 µs with `event`).
    #[serde(alias = "lockstep_floor_us_per_step")]
    pub lockstep_reference_us_per_step: Option<f64>,
}

/// The result of `npd bench`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BenchReport {
    /// Rounds: every condition once per round.
    pub rounds: u32,
    /// Seed of the round order and of the bootstrap.
    pub seed: u64,
    /// Machine description.
    pub machine: String,
    /// Rate, Hz.
    pub rate_hz: f64,
    /// Seconds per measurement, over all rounds.
    pub duration_s: f64,
    /// CPU-hog threads.
    pub load: usize,
    /// SCHED_FIFO was granted to the baselines.
    pub fifo: bool,
    /// Every distribution, merged over the rounds.
    pub measurements: Vec<Measurement>,
    /// Per mechanism.
    pub mechanisms: Vec<MechanismResult>,
    /// The run ids (iceoryx2 namespaces) the measurements used.
    pub run_ids: Vec<String>,
    /// The controller in the loop runs: `npd`'s own law, or the command line
    /// of an external one.
    pub controller: String,
    /// Every round's measurements, for `--compare` and re-analysis.
    pub rounds_data: RoundsData,
    /// Condition B against A in the same rounds (`--vs`,
    /// `--vs-controller-cmd`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vs: Option<vs::VsReport>,
}
