//! A figure with its interval and a verdict in words.

use npd_analysis::stats::Interval;

use super::verdict;
use serde::{Deserialize, Serialize};

/// A figure with its interval and a verdict in words.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Judged {
    /// The figure on all rounds.
    pub estimate: f64,
    /// 95 % percentile bootstrap interval over rounds.
    pub ci95: [f64; 2],
    /// "no measurable difference" or the factor and its interval.
    pub verdict: String,
}

impl Judged {
    pub(super) fn ratio(i: Interval) -> Judged {
        Judged {
            estimate: i.estimate,
            ci95: i.ci95,
            verdict: verdict::ratio_verdict(&i),
        }
    }

    pub(super) fn rate(i: Interval) -> Judged {
        Judged {
            estimate: i.estimate,
            ci95: i.ci95,
            verdict: format!(
                "{:.0} steps/s (95 % CI {:.0}-{:.0})",
                i.estimate, i.ci95[0], i.ci95[1]
            ),
        }
    }

    /// A difference in ns, given in µs; its verdict against 0.
    pub(super) fn excess_us(i: Interval) -> Judged {
        let [lo, hi] = i.ci95.map(|x| x / 1000.0);
        let e = i.estimate / 1000.0;
        Judged {
            estimate: e,
            ci95: [lo, hi],
            verdict: if lo <= 0.0 && 0.0 <= hi {
                format!("no measurable difference ({e:+.1} us, 95 % CI {lo:+.1} to {hi:+.1})")
            } else {
                format!("{e:+.1} us (95 % CI {lo:+.1} to {hi:+.1})")
            },
        }
    }

    /// As an interval again.
    pub fn interval(&self) -> Interval {
        Interval {
            estimate: self.estimate,
            ci95: self.ci95,
        }
    }
}
