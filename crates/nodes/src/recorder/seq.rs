//! Sequence checks: each topic's seqs must follow one another, and every
//! seq skipped is a [`Gap`]. Pure: no IPC, no clock.

use serde::{Deserialize, Serialize};

/// A run of missing sequence numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Gap {
    /// Topic.
    pub topic: &'static str,
    /// First missing seq.
    pub first: u64,
    /// How many.
    pub count: u64,
}

/// The next seq expected on a topic.
pub(super) struct SeqCheck {
    pub(super) topic: &'static str,
    pub(super) next: u64,
}

impl SeqCheck {
    pub(super) fn new(topic: &'static str) -> SeqCheck {
        SeqCheck { topic, next: 0 }
    }

    /// The seqs skipped before `seq`, if any.
    pub(super) fn see(&mut self, seq: u64) -> Option<Gap> {
        let gap = (seq > self.next).then(|| Gap {
            topic: self.topic,
            first: self.next,
            count: seq - self.next,
        });
        self.next = self.next.max(seq + 1);
        gap
    }

    /// The seqs missing at the end of a run of `steps` steps, if any.
    pub(super) fn missing_before(&self, steps: u64) -> Option<Gap> {
        (self.next < steps).then(|| Gap {
            topic: self.topic,
            first: self.next,
            count: steps - self.next,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_skipped_seq_is_a_gap_and_the_end_is_checked_against_the_steps_run() {
        let mut c = SeqCheck::new("/t");
        assert_eq!(c.see(0), None);
        let g = Gap {
            topic: "/t",
            first: 1,
            count: 2,
        };
        assert_eq!(c.see(3), Some(g));
        assert_eq!(c.see(2), None, "late, not a gap");
        assert_eq!(c.missing_before(4), None);
        let g = Gap {
            topic: "/t",
            first: 4,
            count: 6,
        };
        assert_eq!(c.missing_before(10), Some(g));
    }
}
