//! A cause for every deadline miss: the machine, the plant, the delivery of
//! the state, or the controller.
//!
//! The plant records each miss ([`MissRecord`]): when its state went out,
//! how late the plant itself woke for that step, and, if the controller's
//! answer came after all, what the answer's timestamps say
//! ([`LateAnswer`]). The launcher samples, every few milliseconds, each
//! CPU's hypervisor steal time and the processes' involuntary context
//! switches ([`MachineSample`]). [`classify`] gives each miss one
//! [`MissCause`], by the first rule that holds:
//!
//! 1. [`MissCause::Machine`]: the machine did not run us. Steal time on the
//!    plant's or the controller's CPU rose around the miss by enough to
//!    explain its episode (the consecutive misses it belongs to), or the
//!    plant's own clock jumped (it woke late by at least the torque budget)
//!    while the state also reached the controller late: both processes
//!    stopped together. Also (checked after rules 2-5): the controller took
//!    longer between receiving the state and publishing its answer than all
//!    the CPU time it used around the episode, so it was not run then (for a
//!    gap shorter than the steal counter's resolution: a longer one the
//!    counter would have shown, so the controller was blocked or stopped in
//!    its own code, rule 6), unless most samples around the episode (at
//!    least two) found it asleep in the kernel (`S` or `D`): then it slept
//!    or blocked in its own code, rule 6.
//! 2. [`MissCause::PlantLate`]: the plant itself woke late by at least the
//!    budget (it was catching up on a backlog), in a short episode that the
//!    controller ended by answering.
//! 3. [`MissCause::Preempted`]: the controller was switched out
//!    involuntarily around the miss of a short episode that it ended by
//!    answering again, or waited, runnable, for a CPU for half
//!    the episode (its scheduler run delay, which also grows while the
//!    hypervisor does not run its CPU).
//! 4. [`MissCause::StateLate`]: the answer shows the state reached the
//!    controller after the budget, or that the controller published its
//!    answer within the budget and the plant took it late, or that the
//!    state's delivery took longer than the controller's own part: a wake-up
//!    or the IPC was late, one way or the other.
//! 5. [`MissCause::ControllerCompute`]: the control law took at least half
//!    the budget.
//! 6. [`MissCause::ControllerLate`]: the controller had the state in time
//!    and computed fast, but its answer still came late (it published late).
//!
//! 3b. [`MissCause::ControllerWrongSeq`]: while the plant waited for this
//!    step's answer, torques came that answered nothing in need of an
//!    answer (duplicates of answers already given, seqs of states not yet
//!    published), or the late answer says the controller took this state a
//!    period or more after its publication: the next state was out by then,
//!    and a controller that answers the newest state, as it must, would
//!    have answered that one (a stale seq).
//!
//! 3c. [`MissCause::ControllerLate`]: an answer to an earlier state came
//!    after this state's publication: the controller was still busy with
//!    that one when this one went out (a backlog of its own, not a late
//!    wake-up). The plant's clock says so, not the answer's claims.
//!
//! Rules 4-6 read the late answer's timestamps, rule 7 applies when there is
//! none. The episode's CPU time, run delay and involuntary switches come
//! from /proc/PID/schedstat and /proc/PID/status of the controller's
//! process.
//! 7. With no answer to that state: [`MissCause::ControllerLate`] if the
//!    controller ran for most of the episode (busy in its own code),
//!    [`MissCause::StateLate`] if the episode was short (at most
//!    [`SHORT_EPISODE_NS`]) and ended with the controller answering again
//!    (it was woken late and answered the newest state), else
//!    [`MissCause::ControllerSilent`] (dead, stopped or hung).
//!
//! A miss in an episode that another miss of the same episode shows to be
//! the machine's is the machine's too: a controller that was not run skips
//! the states that queued up meanwhile.
//!
//! Where it can be wrong: steal time is counted in ticks of 10 ms in
//! /proc/stat, so a stall shorter than a tick may go unseen (the miss is then
//! blamed on the controller), and a tick that happens to fall in an episode
//! is credited to the machine only when it is long enough to explain it.
//! Hypervisors that do not report steal leave only the "both clocks jumped"
//! rule. The controller's answer to a state it skipped never comes, so such
//! misses are classified by the rest of their episode. A controller that
//! blocks in its own code (a lock, a synchronous write) for less than
//! [`SHORT_EPISODE_NS`] and then answers looks like a late wake-up
//! ([`MissCause::StateLate`]) from outside.
//!
//! Timer wake-ups of the plant later than the torque budget get a cause too
//! ([`classify_wakeups`]): the machine (steal on the plant's CPU as long as
//! the lateness, within the counter's resolution), preemption (the plant
//! waited, runnable, for half the lateness, or was switched out), or the
//! timer (nothing sampled explains it).
//!
//! Pure: no clock, no I/O; the process shells gather the inputs.

use std::collections::BTreeMap;

pub use npd_model::records::{LateAnswer, LateWakeup, MissRecord};
use serde::{Deserialize, Serialize};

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

/// Why a deadline was missed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MissCause {
    /// The machine did not run the loop (steal time, or both clocks jumped).
    Machine,
    /// The plant woke late (catching up after a stall of its own).
    PlantLate,
    /// Another task took the controller's CPU.
    Preempted,
    /// The state reached the controller late (wake-up or IPC).
    StateLate,
    /// The control law computed for too long.
    ControllerCompute,
    /// The controller published its answer late.
    ControllerLate,
    /// No answer came (dead, hung, or skipped).
    ControllerSilent,
    /// The controller answered, but not with the seq of the state in need
    /// of an answer: it sent duplicates or seqs from the future while the
    /// plant waited, or answered a state after it had taken a newer one.
    ControllerWrongSeq,
}

impl MissCause {
    /// Every cause, in the order of the rules.
    pub const ALL: [MissCause; 8] = [
        MissCause::Machine,
        MissCause::PlantLate,
        MissCause::Preempted,
        MissCause::StateLate,
        MissCause::ControllerCompute,
        MissCause::ControllerLate,
        MissCause::ControllerSilent,
        MissCause::ControllerWrongSeq,
    ];

    /// The name used in summaries and JSON.
    pub fn name(self) -> &'static str {
        match self {
            MissCause::Machine => "machine",
            MissCause::PlantLate => "plant_late",
            MissCause::Preempted => "preempted",
            MissCause::StateLate => "state_late",
            MissCause::ControllerCompute => "controller_compute",
            MissCause::ControllerLate => "controller_late",
            MissCause::ControllerSilent => "controller_silent",
            MissCause::ControllerWrongSeq => "controller_wrong_seq",
        }
    }

    /// True for the causes that are the controller's own doing: these keep
    /// a run's "controller fault" status.
    pub fn is_controllers(self) -> bool {
        matches!(
            self,
            MissCause::ControllerCompute
                | MissCause::ControllerLate
                | MissCause::ControllerSilent
                | MissCause::ControllerWrongSeq
        )
    }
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
fn rise(samples: &[MachineSample], from: u64, to: u64) -> Rise {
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

/// What the samples say of a whole episode.
#[derive(Debug, Clone, Copy)]
struct Episode {
    steal_explains: bool,
    controller_busy: bool,
    controller_waited: bool,
    controller_asleep: bool,
    short_and_resumed: bool,
    rise: Rise,
}

/// The episodes of `misses` (runs of consecutive steps), as index ranges,
/// with the window each spans: from a period before its first state to a
/// budget and a period after its last.
fn episodes(misses: &[MissRecord], t: Timing) -> Vec<(std::ops::Range<usize>, u64, u64)> {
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

fn episode(
    samples: &[MachineSample],
    misses: &[MissRecord],
    from: u64,
    to: u64,
    t: Timing,
) -> Episode {
    let r = rise(samples, from, to);
    // How long the controller failed to answer.
    let d = misses.len() as u64 * t.period_ns;
    Episode {
        // Steal explains the episode when, within the counters'
        // resolution, it lasted as long as the episode beyond one period.
        steal_explains: [r.plant_steal_ns, r.controller_steal_ns]
            .iter()
            .any(|&s| s > 0 && s + t.steal_resolution_ns >= d.saturating_sub(t.period_ns)),
        // It ran for half the samples' span around the episode (the span
        // holds its normal CPU use too, so half the episode is not enough).
        controller_busy: r.span_ns > 0 && 2 * r.cpu_ns >= r.span_ns,
        // It waited, runnable, for a CPU for half the episode.
        controller_waited: r.span_ns > 0 && 2 * r.run_delay_ns >= d,
        // Most samples around the episode found it asleep in the kernel,
        // while states waited for it: it slept or blocked in its own code
        // (a controller waiting for its next state is asleep only between
        // the publication and its wake-up, microseconds, and a stalled
        // machine leaves it running or runnable in the guest's view). At
        // least two samples, so that one unlucky sample does not decide.
        controller_asleep: r.controller_samples >= 2
            && 2 * r.controller_asleep_samples > r.controller_samples,
        short_and_resumed: d <= SHORT_EPISODE_NS.max(3 * t.period_ns)
            && misses.last().is_some_and(|m| m.step < t.last_step),
        rise: r,
    }
}

/// One cause per miss, in the order of `misses` (see the module doc for the
/// rules). `misses` must be in step order; `samples` in time order.
pub fn classify(misses: &[MissRecord], samples: &[MachineSample], t: Timing) -> Vec<MissCause> {
    explain(misses, samples, t)
        .iter()
        .map(|e| e.cause)
        .collect()
}

fn one(m: &MissRecord, samples: &[MachineSample], t: Timing, e: &Episode) -> MissCause {
    let plant_jumped = m.plant_late_ns >= t.budget_ns as i64;
    let state_late = m
        .answer
        .is_some_and(|a| a.state_latency_ns.is_some_and(|l| l >= t.budget_ns));
    if e.steal_explains || (plant_jumped && state_late) {
        return MissCause::Machine;
    }
    // A plant that woke late explains a short episode, not a controller's
    // long or final silence.
    if plant_jumped && e.short_and_resumed {
        return MissCause::PlantLate;
    }
    let r = rise(
        samples,
        m.publish_mono_ns.saturating_sub(t.period_ns),
        m.publish_mono_ns + t.budget_ns,
    );
    // Waiting for a CPU through half the episode explains it; a switch
    // explains only a short episode the controller ended by answering (a
    // preemption does not silence a controller for long, or for good).
    if e.controller_waited || (r.switches > 0 && e.short_and_resumed) {
        return MissCause::Preempted;
    }
    // The plant saw the controller answer while it waited, wrongly; or the
    // answer says the controller took this state a period or more after
    // its publication, when the next one was out: a controller that
    // answers the newest state, as it must, never answers this one then.
    let took_after_next = m
        .answer
        .is_some_and(|a| a.state_latency_ns.is_some_and(|l| l >= t.period_ns));
    if m.wrong_answers > 0 || took_after_next {
        return MissCause::ControllerWrongSeq;
    }
    match m.answer {
        // Running but not answering is the controller's own doing.
        None if e.controller_busy => MissCause::ControllerLate,
        // Still busy with an earlier state when this one went out: its own
        // backlog, not a late wake-up (a long silence stays a silence).
        Some(_) if m.earlier_answers > 0 => MissCause::ControllerLate,
        None if m.earlier_answers > 0 && e.short_and_resumed => MissCause::ControllerLate,
        // Idle, briefly, then answering again: it was woken late and
        // answered the newest state, skipping this one.
        None if e.short_and_resumed => MissCause::StateLate,
        None => MissCause::ControllerSilent,
        Some(_) if state_late => MissCause::StateLate,
        // Published in time but taken late: the torque's way back (the
        // plant's wake-up or the IPC) was late, not the controller.
        Some(a) if a.answer_published_ns.is_some_and(|p| p < t.budget_ns) => MissCause::StateLate,
        // Published late, but the state's delivery took longer than the
        // controller's own part (receipt to publication): the delivery was
        // the larger share of the lateness.
        Some(a)
            if a.answer_published_ns
                .zip(a.state_latency_ns)
                .is_some_and(|(p, l)| l > p.saturating_sub(l)) =>
        {
            MissCause::StateLate
        }
        Some(a) if 2 * a.compute_ns >= t.budget_ns => MissCause::ControllerCompute,
        // Between receiving the state and publishing the answer the
        // controller spent more time than all the CPU it used over the
        // episode's window: it was not running then, nor waiting to run in
        // the guest's view, so its CPU was stalled (a stall below the steal
        // counter's resolution). A longer gap the steal counter would have
        // seen (rule 1 did not): the controller was blocked or stopped in
        // its own code (a lock, SIGSTOP), which is its own doing.
        Some(a)
            if e.rise.span_ns > 0
                && !e.controller_asleep
                && a.answer_published_ns
                    .zip(a.state_latency_ns)
                    .map(|(p, l)| p.saturating_sub(l + a.compute_ns))
                    .is_some_and(|gap| gap > e.rise.cpu_ns && gap < t.steal_resolution_ns) =>
        {
            MissCause::Machine
        }
        Some(_) => MissCause::ControllerLate,
    }
}

/// One miss with its cause and the evidence behind it, for `DIR/misses.json`.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Explained {
    /// The miss.
    #[serde(flatten)]
    pub miss: MissRecord,
    /// Its cause.
    pub cause: MissCause,
    /// The counters' rises over its episode's window.
    pub episode: Rise,
}

/// Each miss with its cause and its episode's counters, in the order of
/// `misses`.
pub fn explain(misses: &[MissRecord], samples: &[MachineSample], t: Timing) -> Vec<Explained> {
    let mut out = Vec::with_capacity(misses.len());
    for (range, from, to) in episodes(misses, t) {
        let e = episode(samples, &misses[range.clone()], from, to, t);
        let first = out.len();
        for m in &misses[range] {
            out.push(Explained {
                miss: *m,
                cause: one(m, samples, t, &e),
                episode: e.rise,
            });
        }
        // A controller that was not run skips the states that queued up
        // meanwhile: its silence near a miss of the machine's, in the same
        // episode, is the machine's. Near: within a short episode's length
        // (a stall explains what it stalled, not a long silence after it).
        let near = SHORT_EPISODE_NS.max(3 * t.period_ns);
        let stalls: Vec<u64> = out[first..]
            .iter()
            .filter(|x| x.cause == MissCause::Machine)
            .map(|x| x.miss.publish_mono_ns)
            .collect();
        for x in &mut out[first..] {
            let p = x.miss.publish_mono_ns;
            // A backlog behind a stalled state is the stall's too.
            let skipped = x.cause == MissCause::ControllerSilent
                || (x.cause == MissCause::ControllerLate && x.miss.earlier_answers > 0);
            if skipped && stalls.iter().any(|&s| p.abs_diff(s) <= near) {
                x.cause = MissCause::Machine;
            }
        }
    }
    out
}

/// Corrects the causes for what the samples cannot see: the controller's
/// process was dead from `a` to `b` (CLOCK_MONOTONIC ns, as its launcher saw
/// it: from its death to its restart, or `u64::MAX` for none) for each
/// `(a, b)` in `dead`. A miss without an answer in an episode whose window
/// overlaps such an interval is [`MissCause::ControllerSilent`]: a dead
/// process was not preempted or stalled, and the counters of a restarted
/// one (its run delay at start-up) are not the dead one's.
pub fn dead_controller(explained: &mut [Explained], dead: &[(u64, u64)], t: Timing) {
    let misses: Vec<MissRecord> = explained.iter().map(|e| e.miss).collect();
    for (range, from, to) in episodes(&misses, t) {
        if dead.iter().any(|&(a, b)| a <= to && from <= b) {
            for x in &mut explained[range] {
                if x.miss.answer.is_none() {
                    x.cause = MissCause::ControllerSilent;
                }
            }
        }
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

/// Counts per cause name, every cause present (zero where none).
pub fn count(causes: &[MissCause]) -> BTreeMap<String, u64> {
    let mut m: BTreeMap<String, u64> = MissCause::ALL
        .iter()
        .map(|c| (c.name().to_owned(), 0))
        .collect();
    for c in causes {
        *m.get_mut(c.name()).expect("every cause is in ALL") += 1;
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;
    const T: Timing = Timing {
        period_ns: MS,
        budget_ns: MS / 2,
        steal_resolution_ns: 10 * MS,
        last_step: 10_000,
    };

    fn miss(step: u64, answer: Option<LateAnswer>) -> MissRecord {
        MissRecord {
            step,
            publish_mono_ns: 1_000 * MS + step * MS,
            plant_late_ns: 20_000,
            answer,
            wrong_answers: 0,
            earlier_answers: 0,
        }
    }

    fn quiet_samples() -> Vec<MachineSample> {
        (0..3000)
            .map(|i| MachineSample {
                mono_ns: i * MS,
                plant_cpu_steal_ns: 0,
                controller_cpu_steal_ns: 0,
                controller_involuntary_switches: 7,
                controller_cpu_ns: i * MS / 100,
                controller_run_delay_ns: 0,
                plant_run_delay_ns: 0,
                plant_involuntary_switches: 3,
                controller_samples: i,
                controller_asleep_samples: 0,
            })
            .collect()
    }

    fn answer(state_latency_ns: u64, compute_ns: u64) -> Option<LateAnswer> {
        Some(LateAnswer {
            state_latency_ns: Some(state_latency_ns),
            compute_ns,
            round_trip_ns: MS,
            answer_published_ns: None,
        })
    }

    #[test]
    fn a_gap_between_state_and_answer_is_the_machines_only_if_the_controller_was_awake() {
        let mut asleep = quiet_samples();
        for (i, s) in asleep.iter_mut().enumerate() {
            s.controller_asleep_samples = i as u64 * 9 / 10;
        }
        // A 2.9 ms gap between receipt and answer with 1 % CPU: the machine's
        // when it was awake (not run), its own sleep when it was asleep.
        let mut gap = answer(50_000, 2_000);
        gap.as_mut().unwrap().answer_published_ns = Some(2_950_000);
        assert_eq!(
            classify(&[miss(30, gap)], &quiet_samples(), T),
            vec![MissCause::Machine]
        );
        assert_eq!(
            classify(&[miss(30, gap)], &asleep, T),
            vec![MissCause::ControllerLate]
        );
        // Asleep, a state that claims it came late is still the delivery's:
        // a controller waiting for its next state is asleep too.
        assert_eq!(
            classify(&[miss(30, answer(MS * 8 / 10, 2_000))], &asleep, T),
            vec![MissCause::StateLate]
        );
    }

    #[test]
    fn a_state_that_went_out_while_the_controller_was_busy_with_an_earlier_one_is_its_own() {
        // Claimed late, but an answer to an earlier state came after this
        // one's publication: the controller's backlog.
        let mut m = miss(33, answer(MS * 8 / 10, 2_000));
        m.earlier_answers = 1;
        assert_eq!(
            classify(&[m], &quiet_samples(), T),
            vec![MissCause::ControllerLate]
        );
        // Without the answer: the same.
        let mut m = miss(33, None);
        m.earlier_answers = 1;
        assert_eq!(
            classify(&[m], &quiet_samples(), T),
            vec![MissCause::ControllerLate]
        );
    }

    #[test]
    fn a_stall_absolves_the_silence_near_it_not_a_long_silence_after_it() {
        // Steps 100-199 miss; step 100's answer says both clocks jumped
        // (the machine); the rest have no answer and the run ends at 199.
        let end = Timing {
            last_step: 199,
            ..T
        };
        let mut first = miss(100, answer(600_000, 2_000));
        first.plant_late_ns = 700_000;
        let misses: Vec<_> = std::iter::once(first)
            .chain((101..200).map(|k| miss(k, None)))
            .collect();
        let causes = classify(&misses, &quiet_samples(), end);
        assert_eq!(causes[0], MissCause::Machine);
        assert!(causes[1..=10].iter().all(|c| *c == MissCause::Machine));
        assert!(
            causes[11..]
                .iter()
                .all(|c| *c == MissCause::ControllerSilent)
        );
        // The backlog behind a stalled state is the stall's too.
        let mut stalled = miss(100, answer(600_000, 2_000));
        stalled.plant_late_ns = 700_000;
        let mut behind = miss(101, answer(MS * 8 / 10, 2_000));
        behind.earlier_answers = 1;
        assert_eq!(
            classify(&[stalled, behind], &quiet_samples(), T),
            vec![MissCause::Machine; 2]
        );
    }

    #[test]
    fn answers_with_the_wrong_seq_are_the_controllers() {
        // Duplicates came while the plant waited for step 30.
        let mut dup = miss(30, None);
        dup.wrong_answers = 3;
        assert_eq!(
            classify(&[dup], &quiet_samples(), T),
            vec![MissCause::ControllerWrongSeq]
        );
        // Its late answer says it took state 30 1.05 periods after it went
        // out, when state 31 was out: it answered a stale seq.
        assert_eq!(
            classify(&[miss(30, answer(MS + 50_000, 2_000))], &quiet_samples(), T),
            vec![MissCause::ControllerWrongSeq]
        );
        // Taken late but within the period: the state's way there.
        assert_eq!(
            classify(&[miss(30, answer(MS - 50_000, 2_000))], &quiet_samples(), T),
            vec![MissCause::StateLate]
        );
        // The machine's evidence comes first: a stalled controller skips.
        let mut stolen = quiet_samples();
        for (i, s) in stolen.iter_mut().enumerate() {
            s.controller_cpu_steal_ns = i as u64 * MS;
        }
        let mut dup = miss(30, None);
        dup.wrong_answers = 3;
        assert_eq!(classify(&[dup], &stolen, T), vec![MissCause::Machine]);
    }

    #[test]
    fn an_answer_published_in_time_but_taken_late_is_not_the_controllers() {
        let mut a = answer(50_000, 2_000);
        a.as_mut().unwrap().answer_published_ns = Some(60_000);
        assert_eq!(
            classify(&[miss(30, a)], &quiet_samples(), T),
            vec![MissCause::StateLate]
        );
        // Published late, the delivery (375 µs) the larger share: the
        // state's way there.
        let mut d = answer(375_000, 0);
        d.as_mut().unwrap().answer_published_ns = Some(524_000);
        assert_eq!(
            classify(&[miss(30, d)], &quiet_samples(), T),
            vec![MissCause::StateLate]
        );
        // Published late, with CPU time to account for the gap: its own doing.
        a.as_mut().unwrap().answer_published_ns = Some(700_000);
        let mut busy = quiet_samples();
        for (i, s) in busy.iter_mut().enumerate() {
            s.controller_cpu_ns = i as u64 * MS / 4;
        }
        assert_eq!(
            classify(&[miss(30, a)], &busy, T),
            vec![MissCause::ControllerLate]
        );
        // Published 2.9 ms after receiving with 1 % CPU: it was not run.
        a.as_mut().unwrap().answer_published_ns = Some(2_950_000);
        assert_eq!(
            classify(&[miss(30, a)], &quiet_samples(), T),
            vec![MissCause::Machine]
        );
    }

    #[test]
    fn a_controller_stopped_between_state_and_answer_is_not_the_machine() {
        // SIGSTOP lands after the controller took state 100 and before it
        // published: its answer comes 300 ms late, then 299 silent steps.
        // Steal (10 ms ticks) saw no stall, so the machine did run it.
        let mut late = answer(60_000, 3_000);
        late.as_mut().unwrap().answer_published_ns = Some(300 * MS);
        let misses: Vec<_> = std::iter::once(miss(100, late))
            .chain((101..400).map(|k| miss(k, None)))
            .collect();
        let causes = classify(&misses, &quiet_samples(), T);
        assert_eq!(causes[0], MissCause::ControllerLate);
        assert!(
            causes[1..]
                .iter()
                .all(|c| *c == MissCause::ControllerSilent),
            "{:?}",
            &causes[..5]
        );
    }

    #[test]
    fn a_dead_controllers_outage_is_its_silence_whatever_a_restart_did_to_the_counters() {
        // Killed at step 100 (seen dead 5 ms later), restarted at step 230,
        // answering again from 237; the restarted process's start-up run
        // delay (100 ms) shows as a rise over the outage.
        let misses: Vec<_> = (100..237).map(|k| miss(k, None)).collect();
        let mut samples = quiet_samples();
        for s in &mut samples[1230..] {
            s.controller_run_delay_ns = 100 * MS;
        }
        let mut explained = explain(&misses, &samples, T);
        assert!(
            explained.iter().all(|e| e.cause == MissCause::Preempted),
            "the samples alone blame the machine"
        );
        let died = 1_000 * MS + 105 * MS;
        let restarted = 1_000 * MS + 230 * MS;
        // An episode elsewhere keeps its cause.
        let mut other = explain(&[miss(900, None)], &quiet_samples(), T);
        let before = other[0].cause;
        dead_controller(&mut other, &[(died, restarted)], T);
        assert_eq!(other[0].cause, before);
        dead_controller(&mut explained, &[(died, restarted)], T);
        assert!(
            explained
                .iter()
                .all(|e| e.cause == MissCause::ControllerSilent)
        );
    }

    #[test]
    fn a_hung_controller_is_silent_even_when_a_steal_tick_falls_in_its_outage() {
        // 300 consecutive misses, no answer; one 10 ms tick of steal in the
        // middle cannot explain 300 ms.
        let misses: Vec<_> = (100..400).map(|k| miss(k, None)).collect();
        let mut samples = quiet_samples();
        for s in &mut samples[1250..] {
            s.controller_cpu_steal_ns = 10 * MS;
        }
        let causes = classify(&misses, &samples, T);
        assert!(
            causes.iter().all(|c| *c == MissCause::ControllerSilent),
            "{causes:?}"
        );
        assert!(causes.iter().all(|c| c.is_controllers()));
    }

    #[test]
    fn steal_that_covers_an_episode_makes_every_miss_of_it_the_machines() {
        // 3 misses in a row (steps 500-502); 20 ms of steal on the
        // controller's CPU in that window; only the last state was answered,
        // taken 0.8 ms after its publication (within its period: taken a
        // period or more late, it would be a stale seq, since the next
        // state was out by then).
        let misses = vec![
            miss(500, None),
            miss(501, None),
            miss(502, answer(8 * MS / 10, 2_000)),
        ];
        let mut samples = quiet_samples();
        for s in &mut samples[1501..] {
            s.controller_cpu_steal_ns = 20 * MS;
        }
        let causes = classify(&misses, &samples, T);
        assert_eq!(causes, vec![MissCause::Machine; 3]);
        // Without the steal, a short idle episode that the controller ends
        // by answering is a late wake-up ...
        let causes = classify(&misses, &quiet_samples(), T);
        assert_eq!(causes, vec![MissCause::StateLate; 3]);
        // ... but one it never ends (the run ended first) is its silence.
        let end = Timing {
            last_step: 502,
            ..T
        };
        let causes = classify(&misses, &quiet_samples(), end);
        assert_eq!(
            causes,
            vec![
                MissCause::ControllerSilent,
                MissCause::ControllerSilent,
                MissCause::StateLate
            ]
        );
    }

    #[test]
    fn both_clocks_jumping_is_the_machine_and_the_plant_alone_is_plant_late() {
        let mut m = miss(10, answer(5 * MS, 2_000));
        m.plant_late_ns = 40 * MS as i64;
        assert_eq!(
            classify(&[m], &quiet_samples(), T),
            vec![MissCause::Machine]
        );
        m.answer = answer(100_000, 2_000);
        assert_eq!(
            classify(&[m], &quiet_samples(), T),
            vec![MissCause::PlantLate]
        );
    }

    #[test]
    fn the_answers_timestamps_tell_state_compute_and_publication_apart() {
        let misses = [
            miss(10, answer(600_000, 2_000)),
            miss(20, answer(50_000, 300_000)),
            miss(30, answer(50_000, 2_000)),
        ];
        assert_eq!(
            classify(&misses, &quiet_samples(), T),
            vec![
                MissCause::StateLate,
                MissCause::ControllerCompute,
                MissCause::ControllerLate
            ]
        );
    }

    #[test]
    fn an_involuntary_switch_of_the_controller_is_preemption() {
        let mut samples = quiet_samples();
        for s in &mut samples[1011..] {
            s.controller_involuntary_switches = 8;
        }
        assert_eq!(
            classify(&[miss(10, None)], &samples, T),
            vec![MissCause::Preempted]
        );
        // A switch does not explain a controller that never answers again.
        let end = Timing { last_step: 10, ..T };
        assert_eq!(
            classify(&[miss(10, None)], &samples, end),
            vec![MissCause::ControllerSilent]
        );
        // A switch long after the miss is not its cause.
        assert_eq!(
            classify(&[miss(500, None)], &samples, T),
            vec![MissCause::StateLate]
        );
    }

    #[test]
    fn waiting_runnable_for_a_cpu_is_preemption() {
        let mut samples = quiet_samples();
        for (i, s) in samples.iter_mut().enumerate() {
            s.controller_run_delay_ns = i as u64 * MS * 9 / 10;
        }
        assert_eq!(
            classify(&[miss(500, None)], &samples, T),
            vec![MissCause::Preempted]
        );
    }

    #[test]
    fn a_controller_that_runs_without_answering_is_late_not_silent() {
        let mut samples = quiet_samples();
        for (i, s) in samples.iter_mut().enumerate() {
            s.controller_cpu_ns = i as u64 * MS;
        }
        let misses: Vec<_> = (100..110).map(|k| miss(k, None)).collect();
        let causes = classify(&misses, &samples, T);
        assert!(
            causes.iter().all(|c| *c == MissCause::ControllerLate),
            "{causes:?}"
        );
    }

    #[test]
    fn a_late_wake_up_is_the_machines_the_preempters_or_the_timers() {
        let late = |k: u64, ns: u64| LateWakeup {
            step: k,
            scheduled_mono_ns: 1_000 * MS + k * MS,
            late_ns: ns,
        };
        let mut samples = quiet_samples();
        // 20 ms of steal on the plant's CPU around step 100.
        for s in &mut samples[1101..] {
            s.plant_cpu_steal_ns = 20 * MS;
        }
        // 3 ms of run delay around step 500.
        for s in &mut samples[1501..] {
            s.plant_run_delay_ns = 3 * MS;
        }
        let w = [late(100, 25 * MS), late(500, 4 * MS), late(900, 2 * MS)];
        assert_eq!(
            classify_wakeups(&w, &samples, T),
            vec![
                WakeupCause::Machine,
                WakeupCause::Preempted,
                WakeupCause::Timer
            ]
        );
        // 20 ms of steal does not explain a wake-up 40 ms late.
        assert_eq!(
            classify_wakeups(&[late(100, 40 * MS)], &samples, T),
            vec![WakeupCause::Timer]
        );
        let c = count_wakeups(&classify_wakeups(&w, &samples, T));
        assert_eq!(c.values().sum::<u64>(), 3);
    }

    #[test]
    fn counts_name_every_cause_and_sum_to_the_misses() {
        let c = count(&[MissCause::Machine, MissCause::Machine, MissCause::StateLate]);
        assert_eq!(c.len(), MissCause::ALL.len());
        assert_eq!(c["machine"], 2);
        assert_eq!(c["state_late"], 1);
        assert_eq!(c.values().sum::<u64>(), 3);
    }

    proptest::proptest! {
        /// The samples `evidence` keeps classify every miss and wake-up as
        /// all of them do (the reference: `explain` on every sample).
        #[test]
        fn the_evidence_classifies_as_every_sample_does(
            gaps in proptest::collection::vec(1u64..8_000_000, 50..400),
            rises in proptest::collection::vec((0u64..3, 0u64..2_000_000, 0u64..3_000_000, 0u64..2), 400),
            steps in proptest::collection::btree_set(0u64..1500, 0..40),
            answers in proptest::collection::vec(proptest::option::of((0u64..900_000, 0u64..600_000)), 40),
            wakes in proptest::collection::vec((0u64..1500, 0u64..30_000_000), 0..10),
        ) {
            let mut samples = Vec::new();
            let (mut mono, mut c) = (900 * MS, [0u64; 4]);
            for (i, g) in gaps.iter().enumerate() {
                let r = rises[i];
                mono += g;
                c[0] += r.0 * 10 * MS;
                c[1] += r.1;
                c[2] += r.2;
                c[3] += r.3;
                samples.push(MachineSample {
                    mono_ns: mono,
                    plant_cpu_steal_ns: c[0],
                    controller_cpu_steal_ns: c[0] / 2,
                    controller_involuntary_switches: c[3],
                    controller_cpu_ns: c[1],
                    controller_run_delay_ns: c[2],
                    plant_run_delay_ns: c[2] / 3,
                    plant_involuntary_switches: c[3] / 2,
                    controller_samples: mono / (5 * MS),
                    controller_asleep_samples: 0,
                });
            }
            let misses: Vec<MissRecord> = steps
                .iter()
                .zip(&answers)
                .map(|(&k, a)| miss(k, a.and_then(|(l, c)| answer(l, c))))
                .collect();
            let late: Vec<LateWakeup> = wakes
                .iter()
                .map(|&(k, ns)| LateWakeup {
                    step: k,
                    scheduled_mono_ns: 1_000 * MS + k * MS,
                    late_ns: ns,
                })
                .collect();
            let kept = evidence(samples.iter().copied(), &windows(&misses, &late, T));
            proptest::prop_assert!(kept.len() <= 2 * (2 * misses.len() + late.len()));
            let all: Vec<(MissCause, Rise)> =
                explain(&misses, &samples, T).iter().map(|e| (e.cause, e.episode)).collect();
            let few: Vec<(MissCause, Rise)> =
                explain(&misses, &kept, T).iter().map(|e| (e.cause, e.episode)).collect();
            proptest::prop_assert_eq!(all, few);
            proptest::prop_assert_eq!(
                classify_wakeups(&late, &samples, T),
                classify_wakeups(&late, &kept, T)
            );
        }
    }
}
