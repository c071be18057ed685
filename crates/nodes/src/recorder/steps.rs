//! The step joiner: pairs each step report with the controller torque it
//! applied (by the report's `command_seq`), so that a step is written once,
//! whole. Pure: the messages and the clock are handed in.

use std::collections::{BTreeMap, VecDeque};

use npd_protocol::wire::{self, STEP_LAST, StepReport, Torque};

/// How long a step report waits for the controller torque it applied
/// before it is written without it (the controller never sent it).
const TORQUE_PATIENCE_NS: u64 = 50_000_000;

/// Pairs each step report with the controller torque it applied (by the
/// report's `command_seq`), so that a step is written once, whole.
#[derive(Default)]
pub(super) struct StepJoiner {
    /// Controller torques by the seq of the state they answer.
    torques: BTreeMap<u64, Torque>,
    /// Step reports not yet written, with the monotonic time each came.
    pending: VecDeque<(StepReport, u64)>,
}

/// A step ready to be written: its report, the seq of the controller
/// message it applied (`None`: none yet, or the safe action) and that
/// message, if it came.
pub(super) type ReadyStep = (StepReport, Option<u64>, Option<Torque>);

impl StepJoiner {
    /// Keeps a controller torque until the step that applied it is written.
    pub(super) fn keep(&mut self, t: Torque) {
        // Answers to warm-up states belong to no step.
        if !wire::is_warmup_seq(t.seq) {
            self.torques.insert(t.seq, t);
        }
    }

    /// Queues a step report that came at monotonic time `seen_ns`.
    pub(super) fn push_report(&mut self, r: StepReport, seen_ns: u64) {
        self.pending.push_back((r, seen_ns));
    }

    /// No step report is waiting.
    pub(super) fn is_empty(&self) -> bool {
        self.pending.is_empty()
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
        Some((r, applied, torque))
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

    #[test]
    fn a_step_waits_for_its_torque_then_goes_without_it() {
        let mut j = StepJoiner::default();
        j.push_report(report(0, 0, 0), 0);
        // Not here yet, and within the patience: wait.
        assert!(j.next_ready(|| None, || 1).is_none());
        // It comes from the topic while the step waits.
        let mut more = vec![torque(0)];
        let (r, applied, t) = j.next_ready(|| more.pop(), || 1).unwrap();
        assert_eq!((r.seq, applied, t.map(|t| t.seq)), (0, Some(0), Some(0)));
        j.retire(&r, applied);
        // Never sent: written without it once the patience is over.
        j.push_report(report(1, 1, 0), 10);
        assert!(
            j.next_ready(|| None, || 10 + TORQUE_PATIENCE_NS - 1)
                .is_none()
        );
        let (r, applied, t) = j.next_ready(|| None, || 10 + TORQUE_PATIENCE_NS).unwrap();
        assert_eq!((r.seq, applied, t), (1, Some(1), None));
        // The safe action applied no controller message: no wait.
        j.push_report(report(2, u64::MAX, STEP_LAST), 20);
        let (_, applied, t) = j.next_ready(|| None, || 20).unwrap();
        assert_eq!((applied, t), (None, None));
        assert!(j.is_empty());
    }
}
