//! What the classifier reads besides the plant's records: the machine's
//! samples and the loop's timing.

use serde::{Deserialize, Serialize};

/// One sample of what the machine did, taken by the launcher.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct MachineSample {
    /// CLOCK_MONOTONIC of the sample, ns.
    pub mono_ns: u64,
    /// Hypervisor steal time of the plant's CPU so far, ns (tick-grained).
    pub plant_cpu_steal_ns: u64,
    /// The same for the controller's CPU.
    pub controller_cpu_steal_ns: u64,
    /// Involuntary context switches of the controller process so far.
    pub controller_involuntary_switches: u64,
    /// CPU time of the controller's loop thread so far, ns.
    pub controller_cpu_ns: u64,
    /// Time the controller's loop thread waited, runnable, for a CPU so
    /// far, ns (the scheduler's run delay).
    pub controller_run_delay_ns: u64,
    /// The same run delay for the plant's loop thread, ns.
    #[serde(default)]
    pub plant_run_delay_ns: u64,
    /// Involuntary context switches of the plant process so far.
    #[serde(default)]
    pub plant_involuntary_switches: u64,
    /// Samples so far (this one included) that read the controller's
    /// process.
    #[serde(default)]
    pub controller_samples: u64,
    /// Of them, those that found it asleep in the kernel (`S` or `D` in
    /// /proc/PID/status), a count so far.
    #[serde(default)]
    pub controller_asleep_samples: u64,
}

/// What [`classify`] needs to know of the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Timing {
    /// Control period, ns.
    pub period_ns: u64,
    /// Torque budget from the state's publication, ns.
    pub budget_ns: u64,
    /// Resolution of the steal counters, ns (10 ms for /proc/stat).
    pub steal_resolution_ns: u64,
    /// The last step the plant ran: an episode that ends before it ended
    /// with the controller answering again.
    pub last_step: u64,
}

/// Episodes of idle silence up to this long (or three periods, if longer)
/// are taken for late wake-ups: no IPC wake-up takes longer, and a
/// controller that is stopped or hung for longer is the controller's fault.
pub const SHORT_EPISODE_NS: u64 = 10_000_000;
