//! The cause of each timer wake-up of the plant later than the torque budget.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::evidence::rise;
use npd_model::records::LateWakeup;

use super::inputs::{MachineSample, Timing};

/// Why the plant woke late.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WakeupCause {
    /// Steal time on the plant's CPU rose by about the lateness: the
    /// hypervisor did not run it.
    Machine,
    /// The plant waited, runnable, for its CPU for half the lateness, or was
    /// switched out involuntarily: another task had it.
    Preempted,
    /// Nothing sampled explains it: the timer fired late, or a stall too
    /// short for the steal counter's resolution.
    Timer,
}

impl WakeupCause {
    /// Every cause.
    pub const ALL: [WakeupCause; 3] = [
        WakeupCause::Machine,
        WakeupCause::Preempted,
        WakeupCause::Timer,
    ];

    /// The name used in summaries and JSON.
    pub fn name(self) -> &'static str {
        match self {
            WakeupCause::Machine => "machine",
            WakeupCause::Preempted => "preempted",
            WakeupCause::Timer => "timer",
        }
    }
}

/// One cause per late wake-up, from the samples around it (the plant's CPU
/// steal and the plant's own run delay and involuntary switches).
pub fn classify_wakeups(
    late: &[LateWakeup],
    samples: &[MachineSample],
    t: Timing,
) -> Vec<WakeupCause> {
    late.iter()
        .map(|w| {
            let r = rise(
                samples,
                w.scheduled_mono_ns,
                w.scheduled_mono_ns + w.late_ns,
            );
            if r.plant_steal_ns > 0 && r.plant_steal_ns + t.steal_resolution_ns >= w.late_ns {
                WakeupCause::Machine
            } else if 2 * r.plant_run_delay_ns >= w.late_ns || r.plant_switches > 0 {
                WakeupCause::Preempted
            } else {
                WakeupCause::Timer
            }
        })
        .collect()
}

/// Counts per wake-up cause name, every cause present.
pub fn count_wakeups(causes: &[WakeupCause]) -> BTreeMap<String, u64> {
    let mut m: BTreeMap<String, u64> = WakeupCause::ALL
        .iter()
        .map(|c| (c.name().to_owned(), 0))
        .collect();
    for c in causes {
        *m.get_mut(c.name()).expect("every cause is in ALL") += 1;
    }
    m
}
