//! The step joiner: pairs each step report with the state of its step (by
//! seq) and the controller torque it applied (by the report's
//! `command_seq`), so that a step is written once, whole, as one message.
//! Pure: the messages and the clock are handed in.

use std::collections::{BTreeMap, VecDeque};

use npd_protocol::wire::{self, JointState, STEP_LAST, StepReport, Torque};

/// How long a step report waits for the controller torque it applied, or
/// for its step's state, before it is written without it (the controller
/// never sent it; the recorder lost the state).
const TORQUE_PATIENCE_NS: u64 = 50_000_000;

/// The most states kept waiting for their step reports (16 s at 1 kHz);
/// beyond it the oldest is written alone, as a step whose report never came.
const MAX_STATES_KEPT: usize = 16_384;

/// Pairs each step report with its state and the controller torque it
/// applied, so that a step is written once, whole.
#[derive(Default)]
pub(super) struct StepJoiner {
    /// Controller torques by the seq of the state they answer.
    torques: BTreeMap<u64, Torque>,
    /// States not yet written, in seq order (they come in order: a
    /// VecDeque, with no allocation a step once it has grown).
    states: VecDeque<JointState>,
    /// The highest state seq kept so far.
    newest_state: Option<u64>,
    /// Step reports not yet written, with the monotonic time each came.
    pending: VecDeque<(StepReport, u64)>,
}

/// A step ready to be written: its report, the seq of the controller
/// message it applied (`None`: none yet, or the safe action), that
/// message, if it came, and the step's state, if it came.
pub(super) type ReadyStep = (StepReport, Option<u64>, Option<Torque>, Option<JointState>);

/// A part of the log the joiner hands out: a whole step, or a state whose
/// step report never comes (a later step's did, or the run ended). Not
/// boxed: it lives on the stack until it is written, and a box would cost
/// an allocation per step.
#[allow(clippy::large_enum_variant)]
pub(super) enum Joined {
    /// A step report with what it joins.
    Step(ReadyStep),
    /// A state alone.
    State(JointState),
}

impl StepJoiner {
    /// Keeps a controller torque until the step that applied it is written.
    pub(super) fn keep(&mut self, t: Torque) {
        // Answers to warm-up states belong to no step.
        if !wire::is_warmup_seq(t.seq) {
            self.torques.insert(t.seq, t);
        }
    }

    /// Keeps a state until its step report is written; the oldest kept is
    /// handed back when too many wait.
    pub(super) fn keep_state(&mut self, s: JointState) -> Option<JointState> {
        self.newest_state = Some(self.newest_state.map_or(s.seq, |n| n.max(s.seq)));
        match self.state_index(s.seq) {
            Ok(i) => self.states[i] = s,
            Err(i) => self.states.insert(i, s),
        }
        if self.states.len() > MAX_STATES_KEPT {
            return self.states.pop_front();
        }
        None
    }

    /// Where the state of `seq` is kept (`Err`: where it would go).
    fn state_index(&self, seq: u64) -> Result<usize, usize> {
        self.states.binary_search_by_key(&seq, |s| s.seq)
    }

    /// A state kept whose report can no longer come: older than the oldest
    /// waiting report, or any when `all` (the run ended) and none waits.
    pub(super) fn orphan_state(&mut self, all: bool) -> Option<JointState> {
        let seq = self.states.front()?.seq;
        let orphan = match self.pending.front() {
            Some((r, _)) => seq < r.seq,
            None => all,
        };
        if orphan {
            self.states.pop_front()
        } else {
            None
        }
    }

    /// Queues a step report that came at monotonic time `seen_ns`.
    pub(super) fn push_report(&mut self, r: StepReport, seen_ns: u64) {
        self.pending.push_back((r, seen_ns));
    }

    /// No step report and no state is waiting.
    pub(super) fn is_empty(&self) -> bool {
        self.pending.is_empty() && self.states.is_empty()
    }

    /// The next part of the log to write, in seq order: a state whose
    /// report cannot come, then the oldest step once it is ready
    /// ([`StepJoiner::next_ready`]); with `end`, every state left.
    pub(super) fn next_joined(
        &mut self,
        more: impl FnMut() -> Option<Torque>,
        now_ns: impl Fn() -> u64,
        end: bool,
    ) -> Option<Joined> {
        if let Some(s) = self.orphan_state(end) {
            return Some(Joined::State(s));
        }
        self.next_ready(more, now_ns).map(Joined::Step)
    }

    /// The oldest step, once its torque message is here (it always is,
    /// unless the controller never sent it: then after
    /// [`TORQUE_PATIENCE_NS`] without). Before giving up on it, takes every
    /// torque `more` has. `None`: no step, or the oldest must wait.
    pub(super) fn next_ready(
        &mut self,
        mut more: impl FnMut() -> Option<Torque>,
        now_ns: impl Fn() -> u64,
    ) -> Option<ReadyStep> {
        let (r, seen) = self.pending.front().copied()?;
        // A state is published before its step's report: one not here yet
        // is still in its queue, unless a later one came (then it was lost).
        let state_due = self.state_index(r.seq).is_err()
            && self.newest_state.is_none_or(|n| n < r.seq)
            && now_ns() < seen + TORQUE_PATIENCE_NS;
        if state_due {
            return None;
        }
        let applied = (r.command_seq != u64::MAX).then_some(r.command_seq);
        let torque = match applied {
            Some(c) => {
                if !self.torques.contains_key(&c) {
                    while let Some(t) = more() {
                        self.keep(t);
                    }
                }
                match self.torques.get(&c) {
                    Some(t) => Some(*t),
                    None if now_ns() < seen + TORQUE_PATIENCE_NS => return None,
                    None => None,
                }
            }
            None => None,
        };
        self.pending.pop_front();
        let state = self
            .state_index(r.seq)
            .ok()
            .and_then(|i| self.states.remove(i));
        Some((r, applied, torque, state))
    }

    /// Forgets the torques no later step can apply, once step `r` is written.
    pub(super) fn retire(&mut self, r: &StepReport, applied: Option<u64>) {
        if r.flags & STEP_LAST != 0 {
            // The last step: nothing older can still come.
            self.torques.clear();
        }
        if let Some(c) = applied {
            // Keep a few older torques for steps that held one. Removed one
            // at a time from the front, not by `split_off`, which copies
            // every torque kept (64 × 560 bytes a step).
            let floor = c.saturating_sub(64);
            while let Some(oldest) = self.torques.first_entry() {
                if *oldest.key() >= floor {
                    break;
                }
                oldest.remove();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(seq: u64, command_seq: u64, flags: u32) -> StepReport {
        StepReport {
            seq,
            command_seq,
            flags,
            ..StepReport::default()
        }
    }

    fn torque(seq: u64) -> Torque {
        Torque {
            seq,
            ..Torque::default()
        }
    }

    fn state(seq: u64) -> JointState {
        JointState {
            seq,
            ..JointState::default()
        }
    }

    #[test]
    fn a_step_waits_for_its_torque_then_goes_without_it() {
        let mut j = StepJoiner::default();
        for k in 0..3 {
            assert!(j.keep_state(state(k)).is_none());
        }
        j.push_report(report(0, 0, 0), 0);
        // Not here yet, and within the patience: wait.
        assert!(j.next_ready(|| None, || 1).is_none());
        // It comes from the topic while the step waits.
        let mut more = vec![torque(0)];
        let (r, applied, t, s) = j.next_ready(|| more.pop(), || 1).unwrap();
        assert_eq!((r.seq, applied, t.map(|t| t.seq)), (0, Some(0), Some(0)));
        assert_eq!(s.map(|s| s.seq), Some(0));
        j.retire(&r, applied);
        // Never sent: written without it once the patience is over.
        j.push_report(report(1, 1, 0), 10);
        assert!(
            j.next_ready(|| None, || 10 + TORQUE_PATIENCE_NS - 1)
                .is_none()
        );
        let (r, applied, t, _) = j.next_ready(|| None, || 10 + TORQUE_PATIENCE_NS).unwrap();
        assert_eq!((r.seq, applied, t), (1, Some(1), None));
        // The safe action applied no controller message: no wait.
        j.push_report(report(2, u64::MAX, STEP_LAST), 20);
        let (_, applied, t, _) = j.next_ready(|| None, || 20).unwrap();
        assert_eq!((applied, t), (None, None));
        assert!(j.is_empty());
    }

    #[test]
    fn a_step_waits_for_its_state_unless_a_later_one_came_and_lone_states_go_in_order() {
        let mut j = StepJoiner::default();
        j.push_report(report(0, u64::MAX, 0), 0);
        // The state of step 0 is still to come: the step waits for it.
        assert!(j.next_joined(|| None, || 1, false).is_none());
        j.keep_state(state(0));
        let Some(Joined::Step((r, _, _, s))) = j.next_joined(|| None, || 1, false) else {
            panic!("step 0 with its state");
        };
        assert_eq!((r.seq, s.map(|s| s.seq)), (0, Some(0)));
        // State 1 was lost (state 2 came): step 1 goes at once, without it.
        j.keep_state(state(2));
        j.keep_state(state(3));
        j.push_report(report(1, u64::MAX, 0), 2);
        let Some(Joined::Step((r, _, _, s))) = j.next_joined(|| None, || 2, false) else {
            panic!("step 1 without its state");
        };
        assert_eq!((r.seq, s), (1, None));
        // Report 2 was lost: state 2 goes alone, before step 3.
        j.push_report(report(3, u64::MAX, STEP_LAST), 3);
        let Some(Joined::State(s)) = j.next_joined(|| None, || 3, false) else {
            panic!("state 2 alone");
        };
        assert_eq!(s.seq, 2);
        assert!(matches!(
            j.next_joined(|| None, || 3, false),
            Some(Joined::Step(_))
        ));
        // A state after the last report waits until the end.
        j.keep_state(state(4));
        assert!(j.next_joined(|| None, || 4, false).is_none());
        assert!(!j.is_empty());
        assert!(matches!(j.next_joined(|| None, || 4, true), Some(Joined::State(s)) if s.seq == 4));
        assert!(j.is_empty());
    }
}
