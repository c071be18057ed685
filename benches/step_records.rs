//! The records one step of a run writes, from a step of `npd sim`: shared
//! by the benches that write logs (`micro`, `log_size`).

use npd_log::records::{StateRecord, TimingRecord, TorqueRecord};
use npd_model::Config;

/// The records of one step of the paper's NPD run (`npd sim`), so that the
/// writer compresses what a run writes, not a constant; the timing varies
/// as a loop's does (a fixed pseudo-random sequence).
pub fn of(
    s: &npd_model::StepRecord,
    cfg: &Config,
    jitter: u64,
) -> (StateRecord, TorqueRecord, TimingRecord) {
    let state = StateRecord {
        seq: s.k,
        t: s.t,
        q: s.q,
        dq: s.dq,
        q_target: cfg.target_q,
    };
    let torque = TorqueRecord {
        seq: s.k,
        t: s.t,
        tau_cmd: s.tau_cmd,
        tau: s.tau,
        tau_max: cfg.robot.torque_limits_nm,
        kp: Some(s.kp),
        kd: Some(s.kd),
        e: Some(s.e),
        command_seq: Some(s.k),
    };
    let timing = TimingRecord {
        seq: s.k,
        t: s.t,
        wake_late_ns: 40_000 + (jitter % 30_000) as i64,
        round_trip_ns: 90_000 + jitter % 70_000,
        compute_ns: 600 + jitter % 400,
        physics_ns: 2_000 + jitter % 900,
        state_latency_ns: 50_000 + jitter % 40_000,
        deadline_miss: false,
        torque_rejected: false,
        safe_action: false,
    };
    (state, torque, timing)
}
