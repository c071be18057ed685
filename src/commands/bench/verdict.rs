//! The bench's verdicts in words, on the intervals of
//! [`npd_analysis::stats`].

use npd_analysis::stats::Interval;

/// Does the interval exclude 1 (a ratio that differs measurably from 1)?
pub fn significant(i: &Interval) -> bool {
    !i.contains(1.0)
}

/// The verdict on a ratio in words: "no measurable difference" when its
/// interval contains 1, else the factor and its interval.
pub fn ratio_verdict(i: &Interval) -> String {
    let [lo, hi] = i.ci95;
    if significant(i) {
        let word = if i.estimate > 1.0 { "higher" } else { "lower" };
        format!("{:.2}x, {word} (95 % CI {lo:.2}-{hi:.2})", i.estimate)
    } else {
        format!(
            "no measurable difference ({:.2}, 95 % CI {lo:.2}-{hi:.2})",
            i.estimate
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn verdicts() {
        let same = Interval {
            estimate: 1.02,
            ci95: [0.9, 1.1],
        };
        assert!(!significant(&same));
        assert!(ratio_verdict(&same).starts_with("no measurable difference"));
        let more = Interval {
            estimate: 1.83,
            ci95: [1.52, 2.1],
        };
        assert_eq!(ratio_verdict(&more), "1.83x, higher (95 % CI 1.52-2.10)");
        let less = Interval {
            estimate: 0.5,
            ci95: [0.4, 0.6],
        };
        assert!(ratio_verdict(&less).contains("lower"));
    }
}
