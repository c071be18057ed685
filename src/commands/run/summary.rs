//! What `npd run` reports of a run (`--json` gives every field): the
//! summary, its outcome and the kinds of fault.

use std::path::PathBuf;

use npd_protocol::names::exit;
use npd_report::report::{LatencyLine, MetricsReport};
use serde::Serialize;

/// The summary `npd run` prints.
#[derive(Debug, Default, Serialize)]
pub struct RunSummary {
    /// The run id (iceoryx2 namespace).
    pub run_id: String,
    /// `realtime` or `lockstep`.
    pub mode: String,
    /// The log.
    pub mcap: PathBuf,
    /// Steps stepped by the plant.
    pub steps_run: u64,
    /// Steps planned.
    pub steps_planned: u64,
    /// The loop's rate, Hz.
    pub rate_hz: f64,
    /// Deadline misses.
    pub deadline_misses: u64,
    /// One cause per deadline miss (see `npd_analysis::causes`), counted by
    /// name; the counts sum to `deadline_misses`.
    pub miss_causes: std::collections::BTreeMap<String, u64>,
    /// Timer wake-ups of the plant later than the torque budget.
    pub late_wakeups: u64,
    /// One cause per late wake-up (`machine`, `preempted`, `timer`), counted
    /// by name; the counts sum to `late_wakeups`.
    pub wakeup_causes: std::collections::BTreeMap<String, u64>,
    /// Watchdog trips none of whose misses was the controller's doing (the
    /// machine's, the plant's, or a late wake-up): these do not make the run
    /// a controller fault.
    pub watchdog_trips_not_controllers: u64,
    /// Torques rejected by the plant.
    pub torques_rejected: u64,
    /// The rejected torques by cause: `controller_bad_value` (NaN, ±∞, or
    /// beyond `absurd_torque_multiple` × the limit), `controller_wrong_seq`
    /// (the seq of a state not yet published); the counts sum to
    /// `torques_rejected`.
    pub rejection_causes: std::collections::BTreeMap<String, u64>,
    /// Answers to a state already answered, dropped by the plant.
    pub duplicate_answers: u64,
    /// Steps in the log (`/joint_state` messages).
    pub recorded_steps: u64,
    /// Steps whose state the recorder missed: missing from the log.
    pub recorder_gaps: u64,
    /// Step reports the recorder missed (a stall loses them with the states
    /// of the same steps).
    pub recorder_report_gaps: u64,
    /// Stopped by a signal.
    pub interrupted: bool,
    /// Lockstep steps per second (wall time of the plant's loop).
    pub steps_per_second: f64,
    /// Peak RSS per process, bytes.
    pub peak_rss_bytes: std::collections::BTreeMap<String, u64>,
    /// Peak RSS minus the RSS at the loop's start, per process, bytes.
    pub rss_growth_bytes: std::collections::BTreeMap<String, u64>,
    /// SCHED_FIFO granted (plant, controller).
    pub fifo: [bool; 2],
    /// Step metrics from the recorded trajectory.
    pub metrics: MetricsReport,
    /// Latency percentiles, ns.
    pub latency: Vec<LatencyLine>,
    /// Exit status of plant, controller, recorder.
    pub process_status: [Option<i32>; 3],
    /// Steps at which the plant's watchdog took the controller for lost.
    pub controller_lost_at: Vec<u64>,
    /// Steps at which closed-loop control resumed.
    pub controller_resumed_at: Vec<u64>,
    /// Steps under the safe action.
    pub safe_action_steps: u64,
    /// Times the controller was restarted.
    pub controller_restarts: u32,
    /// The controller processes whose CPU time, run delay and switches the
    /// miss-cause sampler read: npd's controller, or for an external one the
    /// process holding its iceoryx2 node (not a wrapper such as `sh -c`).
    #[serde(default)]
    pub controller_sampled_pids: Vec<u32>,
    /// Step at which the state became non-finite.
    pub non_finite_at: Option<u64>,
    /// Every step run is in the log.
    pub recording_complete: bool,
    /// Watchdog trips with at least one of the controller's own misses
    /// (all of them when its process died): these make a controller fault.
    pub watchdog_trips_controllers: u64,
    /// The causes of the misses that tripped the watchdog in the trips that
    /// were not the controller's, counted by name.
    pub watchdog_trip_causes: std::collections::BTreeMap<String, u64>,
    /// How the run ended, which decides the exit status.
    pub outcome: Outcome,
    /// Which kinds of fault the run had (the `faults` lines say what).
    pub fault_kinds: FaultKinds,
    /// One line per kind of fault, in words: the `FAULT:` lines of the
    /// summary. Empty for a run without a fault.
    pub faults: Vec<String>,
    /// What else happened that a user should know, in words (a watchdog
    /// trip that was the machine's, a restart): not faults.
    pub notes: Vec<String>,
    /// The external controller's command line, when one ran.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub controller_command: Option<Vec<String>>,
}

/// How a run ended; [`Outcome::exit_status`] is `npd run`'s exit status.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Every step run and recorded, no fault: 0.
    #[default]
    Ok,
    /// Stopped by a signal: 130.
    Interrupted,
    /// The plant failed or a process ended badly without a fault of the
    /// kinds below: 1.
    Failed,
    /// The state became non-finite: 5.
    Unstable,
    /// The log misses steps, or the recorder failed: 4.
    RecordingIncomplete,
    /// The controller's own doing put the arm under the safe action, or
    /// the plant rejected its torques: 3.
    ControllerFault,
}

impl Outcome {
    /// The exit status of `npd run` (README, docs/loop.md).
    pub fn exit_status(self) -> u8 {
        match self {
            Outcome::Ok => exit::OK,
            Outcome::Interrupted => exit::INTERRUPTED,
            Outcome::Failed => exit::FAILURE,
            Outcome::Unstable => exit::UNSTABLE,
            Outcome::RecordingIncomplete => exit::RECORDING_INCOMPLETE,
            Outcome::ControllerFault => exit::CONTROLLER_FAULT,
        }
    }
}

/// Which kinds of fault a run had, as fields for `--json`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct FaultKinds {
    /// The controller's: a trip of its own, a rejected torque, a failure.
    pub controller: bool,
    /// The log misses steps or the recorder failed.
    pub recording_incomplete: bool,
    /// The state became non-finite.
    pub unstable: bool,
    /// The plant failed (for another reason than an unstable state).
    pub plant_failed: bool,
    /// Most steps ran under the safe action, whoever's doing that was.
    pub mostly_safe_action: bool,
}

#[cfg(test)]
mod tests {
    use super::FaultKinds;
    use npd_analysis::causes::MissCause;
    use npd_protocol::names::hist;

    /// docs/loop.md names every field of `fault_kinds`, every miss cause
    /// and every histogram a run writes, in backticks.
    #[test]
    fn loop_md_names_every_fault_kind_miss_cause_and_histogram() {
        let md = include_str!("../../../docs/loop.md");
        let kinds = serde_json::to_value(FaultKinds::default()).unwrap();
        let kinds = kinds.as_object().unwrap().keys().map(String::as_str);
        let causes = MissCause::ALL.iter().map(|c| c.name());
        let missing: Vec<&str> = kinds
            .chain(causes)
            .chain(hist::ALL)
            .filter(|name| !md.contains(&format!("`{name}`")))
            .collect();
        assert!(missing.is_empty(), "docs/loop.md lacks {missing:?}");
    }
}
