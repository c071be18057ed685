//! The figures of a bench result as functions of the rounds drawn, so that
//! one definition serves the estimate, its bootstrap interval and
//! `--compare`: a quantile of a distribution, a ratio of two conditions'
//! quantiles, the lockstep rate.

use super::rounds::Sets;
use npd_analysis::stats;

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
    /// Quantile `q` of `dist` minus a sum of other distributions' quantiles
    /// `q`, each with its factor, ns: how far a figure is from a limit.
    Excess {
        /// The distribution measured (the loop's).
        dist: String,
        /// `(factor, distribution)` of the limit's parts.
        limit: Vec<(f64, String)>,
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
            Figure::Excess { dist, limit, q } => {
                let parts: Vec<String> = limit.iter().map(|(c, d)| format!("{c} {d}")).collect();
                format!("{dist} - ({}) {} [us]", parts.join(" + "), pct(*q))
            }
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
            Figure::Excess { dist, limit, q: p } => {
                let mut x = q(dist, *p)?;
                for (c, d) in limit {
                    x -= c * q(d, *p)?;
                }
                Some(x)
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
            for (_, f) in ratios(w).into_iter().chain(live_ratios(w)) {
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

/// The loop with its live view serving a viewer over the same loop without
/// (`npd bench --live`): wake-up lateness and round trip at p50 and p99.
pub fn live_ratios(wake: &str) -> [(&'static str, Figure); 4] {
    let r = |what: &str, q: f64| Figure::Ratio {
        num: format!("live_loop_{what}/{wake}"),
        den: format!("loop_{what}/{wake}"),
        q,
    };
    [
        ("wake_late_p50_ratio", r("plant_wake_late", 0.5)),
        ("wake_late_p99_ratio", r("plant_wake_late", 0.99)),
        ("round_trip_p50_ratio", r("plant_round_trip", 0.5)),
        ("round_trip_p99_ratio", r("plant_round_trip", 0.99)),
    ]
}

/// How far the loop is from the machine's limits, per mechanism: its
/// wake-up lateness p50 over the timer baseline's, and its round trip p50
/// over two one-way hops of the IPC baseline plus the controller's compute
/// (issue 11's target with `spin`: within 2 µs).
pub fn limits(wake: &str) -> [(&'static str, Figure); 2] {
    [
        (
            "wake_late_p50_over_timer_us",
            Figure::Excess {
                dist: format!("loop_plant_wake_late/{wake}"),
                limit: vec![(1.0, "timer_wake_late".into())],
                q: 0.5,
            },
        ),
        (
            "round_trip_p50_over_hops_and_compute_us",
            Figure::Excess {
                dist: format!("loop_plant_round_trip/{wake}"),
                limit: vec![
                    (2.0, format!("ipc_one_way/{wake}")),
                    (1.0, format!("loop_controller_compute/{wake}")),
                ],
                q: 0.5,
            },
        ),
    ]
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use super::*;
    use npd_analysis::stats::RoundSet;

    fn sets() -> Sets {
        // Two rounds; every value of a distribution the same, so every
        // quantile is known.
        let one = |v: u64| RoundSet::new(&[vec![(v, 10)], vec![(v, 10)]]);
        let mut dist = BTreeMap::new();
        dist.insert("loop_plant_round_trip/spin".to_owned(), one(10_000));
        dist.insert("ipc_one_way/spin".to_owned(), one(3_000));
        dist.insert("ipc_round_trip/spin".to_owned(), one(8_000));
        dist.insert("loop_controller_compute/spin".to_owned(), one(1_000));
        Sets {
            rounds: 2,
            dist,
            lockstep: [("spin".to_owned(), vec![100_000.0, 50_000.0])].into(),
            misses: BTreeMap::new(),
        }
    }

    #[test]
    fn figures_of_known_rounds() {
        let s = sets();
        let all = [1, 1];
        let [_, (_, rtt)] = limits("spin");
        // 10 µs − (2 · 3 µs + 1 µs) = 3 µs.
        assert_eq!(s.eval(&rtt, &all), Some(3_000.0));
        let [_, _, (_, p50), _] = ratios("spin");
        assert_eq!(s.eval(&p50, &all), Some(1.25));
        // 2 rounds of equal steps at 100,000 and 50,000 steps/s: 66,667.
        let r = s
            .eval(
                &Figure::Rate {
                    wake: "spin".into(),
                },
                &all,
            )
            .unwrap();
        assert!((r - 200_000.0 / 3.0).abs() < 1e-6);
        // A figure of a distribution not measured is undefined.
        let [(_, late), _] = limits("spin");
        assert_eq!(s.eval(&late, &all), None);
        assert!(s.figures(&["spin".into()]).contains(&Figure::Rate {
            wake: "spin".into()
        }));
    }
}
