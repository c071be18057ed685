//! The cause of each deadline miss, by the rules of the module doc, and its
//! evidence.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use npd_model::records::MissRecord;

use super::evidence::{Rise, episodes, rise};
use super::inputs::{MachineSample, SHORT_EPISODE_NS, Timing};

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

/// Rule 3b: torques that answered nothing came while the plant waited, or
/// the late answer says its state was taken after the next one was out.
fn answered_wrongly(m: &MissRecord, next_publish: Option<u64>, t: Timing) -> bool {
    let took_after_next = m.answer.is_some_and(|a| {
        a.state_latency_ns.is_some_and(|l| {
            l >= t.period_ns || next_publish.is_some_and(|p| m.publish_mono_ns + l >= p)
        })
    });
    m.wrong_answers > 0 || took_after_next
}

/// When the plant published the state after `misses[i]`'s, if that step
/// missed too.
fn next_publish(misses: &[MissRecord], i: usize) -> Option<u64> {
    misses
        .get(i + 1)
        .filter(|n| n.step == misses[i].step + 1)
        .map(|n| n.publish_mono_ns)
}

/// The causes of a lockstep run's misses. There the plant waits for every
/// answer, a whole liveness timeout before the first miss of a silence:
/// no stall of the machine or late wake-up explains that, so each miss is
/// the controller's: its wrong seq where the evidence of rule 3b says so,
/// else late (an answer came after all) or silent.
pub fn lockstep(explained: &mut [Explained], t: Timing) {
    let misses: Vec<MissRecord> = explained.iter().map(|e| e.miss).collect();
    for (i, e) in explained.iter_mut().enumerate() {
        e.cause = if answered_wrongly(&e.miss, next_publish(&misses, i), t) {
            MissCause::ControllerWrongSeq
        } else if e.miss.answer.is_some() {
            MissCause::ControllerLate
        } else {
            MissCause::ControllerSilent
        };
    }
}

/// `next_publish`: when the plant published the next step's state, if that
/// step missed too (its record is the evidence; in lockstep the states are
/// not a period apart).
fn one(
    m: &MissRecord,
    next_publish: Option<u64>,
    samples: &[MachineSample],
    t: Timing,
    e: &Episode,
) -> MissCause {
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
    // answer says the controller took this state after the next one was
    // out (a period or more after its publication, or after the next
    // state's publication, which in lockstep comes sooner): a controller
    // that answers the newest state, as it must, never answers this one
    // then. A claim against itself, so believed.
    if answered_wrongly(m, next_publish, t) {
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
        for i in range {
            let m = &misses[i];
            out.push(Explained {
                miss: *m,
                cause: one(m, next_publish(misses, i), samples, t, &e),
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
