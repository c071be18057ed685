//! The figures of a bench result as functions of the rounds drawn, so that
//! one definition serves the estimate, its bootstrap interval and
//! `--compare`: a quantile of a distribution, a ratio of two conditions'
//! quantiles, the lockstep rate.

use super::rounds::Sets;
use super::stats;

/// One figure of a bench result.
#[derive(Debug, Clone, PartialEq)]
pub enum Figure {
    /// Quantile `q` of a distribution, ns.
    Quantile {
        /// Distribution name, e.g. `timer_wake_late`.
        dist: String,
        /// Quantile in [0, 1].
        q: f64,
    },
    /// Quantile `q` of `num` over the same quantile of `den`.
    Ratio {
        /// Numerator distribution (the loop).
        num: String,
        /// Denominator distribution (the baseline).
        den: String,
        /// Quantile in [0, 1].
        q: f64,
    },
    /// Lockstep steps per second of a wake-up mechanism.
    Rate {
        /// The mechanism.
        wake: String,
    },
}

impl Figure {
    /// A short name for tables, e.g. `timer_wake_late p99`.
    pub fn label(&self) -> String {
        let pct = |q: f64| format!("p{}", (q * 100.0).round());
        match self {
            Figure::Quantile { dist, q } => format!("{dist} {} [us]", pct(*q)),
            Figure::Ratio { num, den, q } => format!("{num} / {den} {}", pct(*q)),
            Figure::Rate { wake } => format!("lockstep/{wake} [steps/s]"),
        }
    }

    /// Is this figure a ratio of two conditions (its verdict against 1)?
    pub fn is_ratio(&self) -> bool {
        matches!(self, Figure::Ratio { .. })
    }
}

impl Sets {
    /// The figure on the rounds drawn with multiplicities `w`.
    pub fn eval(&self, f: &Figure, w: &[u32]) -> Option<f64> {
        let q = |d: &str, q: f64| self.dist.get(d)?.quantile(w, q).map(|v| v as f64);
        match f {
            Figure::Quantile { dist, q: p } => q(dist, *p),
            Figure::Ratio { num, den, q: p } => {
                let d = q(den, *p)?;
                (d > 0.0).then_some(q(num, *p)? / d)
            }
            Figure::Rate { wake } => stats::rate(self.lockstep.get(wake)?, w),
        }
    }

    /// The figure with its bootstrap interval over these rounds.
    pub fn interval(&self, f: &Figure, seed: u64) -> Option<stats::Interval> {
        stats::bootstrap(self.rounds, seed, |w| self.eval(f, w))
    }

    /// Every figure these rounds can give: p50 and p99 of each
    /// distribution, the loop/baseline ratios and lockstep rates of each
    /// mechanism.
    pub fn figures(&self, wakes: &[String]) -> Vec<Figure> {
        let mut v = Vec::new();
        for d in self.dist.keys() {
            for q in [0.5, 0.99] {
                v.push(Figure::Quantile { dist: d.clone(), q });
            }
        }
        for w in wakes {
            for (_, f) in ratios(w) {
                if self.eval(&f, &stats::all_rounds(self.rounds)).is_some() {
                    v.push(f);
                }
            }
            if self.lockstep.contains_key(w) {
                v.push(Figure::Rate { wake: w.clone() });
            }
        }
        v
    }
}

/// The ratios of one mechanism and their JSON names: wake-up lateness of
/// the loop's plant over the timer baseline, the loop's round trip over the
/// IPC baseline's, at p50 and p99.
pub fn ratios(wake: &str) -> [(&'static str, Figure); 4] {
    let r = |num: &str, den: &str, q: f64| Figure::Ratio {
        num: num.to_owned(),
        den: den.to_owned(),
        q,
    };
    let late = format!("loop_plant_wake_late/{wake}");
    let rtt = format!("loop_plant_round_trip/{wake}");
    let ipc = format!("ipc_round_trip/{wake}");
    [
        ("wake_late_p50_ratio", r(&late, "timer_wake_late", 0.5)),
        ("wake_late_p99_ratio", r(&late, "timer_wake_late", 0.99)),
        ("round_trip_p50_ratio", r(&rtt, &ipc, 0.5)),
        ("round_trip_p99_ratio", r(&rtt, &ipc, 0.99)),
    ]
}
