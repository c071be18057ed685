//! What the machine samples say over a window, and which samples the
//! classification of a run reads.

use serde::Serialize;

use npd_model::records::{LateWakeup, MissRecord};

use super::inputs::{MachineSample, Timing};

/// How the sampled counters rose over a window.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Rise {
    /// Time between the two samples around the window, ns (0: no samples).
    pub span_ns: u64,
    /// Steal on the plant's CPU, ns.
    pub plant_steal_ns: u64,
    /// Steal on the controller's CPU, ns.
    pub controller_steal_ns: u64,
    /// Involuntary switches of the controller.
    pub switches: u64,
    /// CPU time of the controller, ns.
    pub cpu_ns: u64,
    /// Run delay of the controller, ns.
    pub run_delay_ns: u64,
    /// Run delay of the plant, ns.
    pub plant_run_delay_ns: u64,
    /// Involuntary switches of the plant.
    pub plant_switches: u64,
    /// Samples that read the controller's process.
    pub controller_samples: u64,
    /// Of them, those that found it asleep.
    pub controller_asleep_samples: u64,
}

/// Rises of the sampled counters over [from, to] (between the sample just
/// before `from` and the one just after `to`, so nothing between two
/// samples is missed).
pub(super) fn rise(samples: &[MachineSample], from: u64, to: u64) -> Rise {
    let before = samples.iter().rev().find(|s| s.mono_ns <= from);
    let after = samples.iter().find(|s| s.mono_ns >= to);
    let (Some(a), Some(b)) = (before, after) else {
        return Rise::default();
    };
    Rise {
        span_ns: b.mono_ns - a.mono_ns,
        plant_steal_ns: b.plant_cpu_steal_ns.saturating_sub(a.plant_cpu_steal_ns),
        controller_steal_ns: b
            .controller_cpu_steal_ns
            .saturating_sub(a.controller_cpu_steal_ns),
        switches: b
            .controller_involuntary_switches
            .saturating_sub(a.controller_involuntary_switches),
        cpu_ns: b.controller_cpu_ns.saturating_sub(a.controller_cpu_ns),
        run_delay_ns: b
            .controller_run_delay_ns
            .saturating_sub(a.controller_run_delay_ns),
        plant_run_delay_ns: b.plant_run_delay_ns.saturating_sub(a.plant_run_delay_ns),
        plant_switches: b
            .plant_involuntary_switches
            .saturating_sub(a.plant_involuntary_switches),
        controller_samples: b.controller_samples.saturating_sub(a.controller_samples),
        controller_asleep_samples: b
            .controller_asleep_samples
            .saturating_sub(a.controller_asleep_samples),
    }
}

/// Every window over which [`explain`] (and so [`classify`]) and
/// [`classify_wakeups`] read the counters' rise, for these misses and late
/// wake-ups: with [`evidence`], the samples they need out of a run's.
pub fn windows(misses: &[MissRecord], late: &[LateWakeup], t: Timing) -> Vec<(u64, u64)> {
    let mut w: Vec<(u64, u64)> = episodes(misses, t)
        .into_iter()
        .map(|(_, from, to)| (from, to))
        .collect();
    w.extend(misses.iter().map(|m| {
        (
            m.publish_mono_ns.saturating_sub(t.period_ns),
            m.publish_mono_ns + t.budget_ns,
        )
    }));
    w.extend(
        late.iter()
            .map(|l| (l.scheduled_mono_ns, l.scheduled_mono_ns + l.late_ns)),
    );
    w
}

/// Out of `samples` (in time order, read once as they stream by), the
/// ones a window of `windows` reads: for each, the last sample at or
/// before its start and the first at or after its end. Classifying with
/// these gives what classifying with all of them gives, in memory bounded
/// by the number of windows rather than the run's length.
pub fn evidence(
    samples: impl IntoIterator<Item = MachineSample>,
    windows: &[(u64, u64)],
) -> Vec<MachineSample> {
    let mut starts: Vec<u64> = windows.iter().map(|w| w.0).collect();
    let mut ends: Vec<u64> = windows.iter().map(|w| w.1).collect();
    starts.sort_unstable();
    ends.sort_unstable();
    let (mut si, mut ei) = (0, 0);
    let mut kept: Vec<(usize, MachineSample)> = Vec::new();
    let keep = |kept: &mut Vec<(usize, MachineSample)>, i: usize, s: MachineSample| {
        if kept.last().is_none_or(|k| k.0 != i) {
            kept.push((i, s));
        }
    };
    let mut prev: Option<(usize, MachineSample)> = None;
    for (i, s) in samples.into_iter().enumerate() {
        // Starts before this sample: the previous one is their last at or before.
        let mut before = false;
        while si < starts.len() && starts[si] < s.mono_ns {
            before = true;
            si += 1;
        }
        if before && let Some((pi, p)) = prev {
            keep(&mut kept, pi, p);
        }
        // Ends at or before this sample: it is their first at or after.
        let mut after = false;
        while ei < ends.len() && ends[ei] <= s.mono_ns {
            after = true;
            ei += 1;
        }
        if after {
            keep(&mut kept, i, s);
        }
        prev = Some((i, s));
    }
    if si < starts.len()
        && let Some((pi, p)) = prev
    {
        keep(&mut kept, pi, p);
    }
    kept.into_iter().map(|(_, s)| s).collect()
}

/// The episodes of `misses` (runs of consecutive steps), as index ranges,
/// with the window each spans: from a period before its first state to a
/// budget and a period after its last.
pub(super) fn episodes(
    misses: &[MissRecord],
    t: Timing,
) -> Vec<(std::ops::Range<usize>, u64, u64)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < misses.len() {
        let mut j = i + 1;
        while j < misses.len() && misses[j].step == misses[j - 1].step + 1 {
            j += 1;
        }
        let from = misses[i].publish_mono_ns.saturating_sub(t.period_ns);
        let to = misses[j - 1].publish_mono_ns + t.budget_ns + t.period_ns;
        out.push((i..j, from, to));
        i = j;
    }
    out
}
