//! `npd bench --vs CONFIG_B` / `--vs-controller-cmd CMD_B`: condition B's
//! loop runs beside condition A's in the same rounds (both once per round,
//! in the round's shuffled order), and every loop figure gets its B/A with
//! a paired interval over rounds.
//!
//! Pure: the rows are a function of the rounds' measurements ([`Sets`]) and
//! a seed, no I/O, no clock. The pairing is what makes the comparison
//! trustworthy: A and B of one round shared its time slot, so whatever the
//! machine did in that round (a neighbour compiling, a stall) falls on both,
//! and a bootstrap replicate draws the *same* rounds for A and B, so that
//! drift between rounds moves numerator and denominator together and
//! cancels in B/A. The figure is the ratio of the figures of the merged
//! rounds (B's p99 over the same rounds' A p99), not a mean of per-round
//! ratios: a p99 of one short round rests on a handful of wake-ups, a
//! per-round ratio of them would be mostly noise.

use serde::{Deserialize, Serialize};

use super::figures::Figure;
use super::judged::Judged;
use super::rounds::{Sets, VS, loop_label, vs_loop_label};
use npd_analysis::stats;

/// What `--vs` compared, figure by figure.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct VsReport {
    /// Condition A: `--config` and its controller.
    pub a: String,
    /// Condition B: `--vs` and/or `--vs-controller-cmd`.
    pub b: String,
    /// Every loop figure, A, B and B/A (or B − A).
    pub figures: Vec<VsRow>,
    /// How many figures' intervals contain "no change" (1 for a ratio, 0
    /// for a difference).
    pub no_measurable_difference: usize,
}

/// One loop figure of both conditions.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct VsRow {
    /// E.g. `plant_round_trip/spin p99 [us]`, `deadline misses/spin [per
    /// round]`, `lockstep/spin [steps/s]`.
    pub figure: String,
    /// The figure of A on all rounds.
    pub a: Option<f64>,
    /// The figure of B on all rounds.
    pub b: Option<f64>,
    /// B / A with its paired interval (latencies, lockstep rate).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub b_over_a: Option<Judged>,
    /// B − A with its paired interval (deadline misses per round, which
    /// may be 0 in both).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub b_minus_a: Option<Judged>,
}

impl VsRow {
    /// The interval of the change, whichever kind the figure has.
    pub fn change(&self) -> Option<&Judged> {
        self.b_over_a.as_ref().or(self.b_minus_a.as_ref())
    }

    /// The interval contains "no change".
    pub fn no_difference(&self) -> bool {
        self.change()
            .is_some_and(|j| j.verdict.starts_with("no measurable difference"))
    }
}

/// Quantiles of every loop distribution that are compared.
pub const QUANTILES: [f64; 2] = [0.5, 0.99];

/// A's distributions of mechanism `wake` (`loop_*/WAKE`) and B's of the
/// same name (`vs_loop_*/WAKE`), for every distribution either has.
fn pairs(sets: &Sets, wake: &str) -> Vec<(String, String, String)> {
    let suffix = format!("/{wake}");
    let b_prefix = format!("{VS}_loop_");
    let mut what: Vec<String> = sets
        .dist
        .keys()
        .filter_map(|k| {
            let k = k.strip_suffix(&suffix)?;
            k.strip_prefix("loop_")
                .or_else(|| k.strip_prefix(&b_prefix))
                .map(str::to_owned)
        })
        .collect();
    what.sort();
    what.dedup();
    what.into_iter()
        .map(|w| {
            (
                format!("{w}/{wake}"),
                format!("loop_{w}/{wake}"),
                format!("{b_prefix}{w}/{wake}"),
            )
        })
        .collect()
}

fn quantile_rows(sets: &Sets, wake: &str, seed: u64, rows: &mut Vec<VsRow>) {
    let all = stats::all_rounds(sets.rounds);
    for (name, a, b) in pairs(sets, wake) {
        for q in QUANTILES {
            let value = |d: &str| {
                sets.eval(&Figure::Quantile { dist: d.into(), q }, &all)
                    .map(|ns| ns / 1000.0)
            };
            let ratio = Figure::Ratio {
                num: b.clone(),
                den: a.clone(),
                q,
            };
            rows.push(VsRow {
                figure: format!("{name} p{} [us]", (q * 100.0).round()),
                a: value(&a),
                b: value(&b),
                b_over_a: sets.interval(&ratio, seed).map(Judged::ratio),
                b_minus_a: None,
            });
        }
    }
}

/// Mean of `x` over the rounds drawn with multiplicities `w`.
fn mean(x: &[u64], w: &[u32]) -> Option<f64> {
    let n: u32 = w.iter().sum();
    (n > 0).then(|| {
        x.iter()
            .zip(w)
            .map(|(&v, &k)| v as f64 * f64::from(k))
            .sum::<f64>()
            / f64::from(n)
    })
}

fn misses_row(sets: &Sets, wake: &str, seed: u64) -> Option<VsRow> {
    let a = sets.misses.get(&loop_label(wake))?;
    let b = sets.misses.get(&vs_loop_label(wake))?;
    let all = stats::all_rounds(sets.rounds);
    let d = stats::bootstrap(sets.rounds, seed, |w| Some(mean(b, w)? - mean(a, w)?));
    Some(VsRow {
        figure: format!("deadline misses/{wake} [per round]"),
        a: mean(a, &all),
        b: mean(b, &all),
        b_over_a: None,
        b_minus_a: d.map(|i| {
            let [lo, hi] = i.ci95;
            let e = i.estimate;
            Judged {
                estimate: e,
                ci95: i.ci95,
                verdict: if lo <= 0.0 && 0.0 <= hi {
                    format!("no measurable difference ({e:+.1}, 95 % CI {lo:+.1} to {hi:+.1})")
                } else {
                    let word = if e > 0.0 { "more" } else { "fewer" };
                    format!("{e:+.1} per round, {word} (95 % CI {lo:+.1} to {hi:+.1})")
                },
            }
        }),
    })
}

fn lockstep_row(sets: &Sets, wake: &str, seed: u64) -> Option<VsRow> {
    let a = Figure::Rate { wake: wake.into() };
    let b = Figure::Rate {
        wake: format!("{VS}/{wake}"),
    };
    sets.lockstep.get(wake)?;
    sets.lockstep.get(&format!("{VS}/{wake}"))?;
    let all = stats::all_rounds(sets.rounds);
    let d = stats::bootstrap(sets.rounds, seed, |w| {
        let x = sets.eval(&a, w)?;
        (x > 0.0).then_some(sets.eval(&b, w)? / x)
    });
    Some(VsRow {
        figure: format!("lockstep/{wake} [steps/s]"),
        a: sets.eval(&a, &all),
        b: sets.eval(&b, &all),
        b_over_a: d.map(Judged::ratio),
        b_minus_a: None,
    })
}

/// Every loop figure of A and B in these rounds, per mechanism: p50 and
/// p99 of each loop distribution (B/A), the realtime deadline misses per
/// round (B − A) and the lockstep rate (B/A), each with its paired
/// interval seeded from `seed`. Figures neither condition measured are
/// left out; one only one measured has no interval.
pub fn rows(sets: &Sets, wakes: &[String], seed: u64) -> Vec<VsRow> {
    let mut rows = Vec::new();
    for w in wakes {
        quantile_rows(sets, w, seed, &mut rows);
        rows.extend(misses_row(sets, w, seed));
        rows.extend(lockstep_row(sets, w, seed));
    }
    rows.retain(|r| r.a.is_some() || r.b.is_some());
    rows
}

/// The report of `--vs` for these rounds.
pub fn report(sets: &Sets, wakes: &[String], seed: u64, names: [String; 2]) -> VsReport {
    let figures = rows(sets, wakes, seed);
    let [a, b] = names;
    VsReport {
        a,
        b,
        no_measurable_difference: figures.iter().filter(|r| r.no_difference()).count(),
        figures,
    }
}

/// The `--vs` table, without a title line.
pub fn render(r: &VsReport) -> String {
    let cell = |x: Option<f64>| x.map_or_else(|| "-".into(), |v| format!("{v:.2}"));
    let mut o = format!(
        "A: {}\nB: {}\nB vs A in the same rounds, paired 95 % CI over rounds\n{:<44}{:>12}{:>12}{:>24}  verdict\n",
        r.a, r.b, "figure", "A", "B", "B/A or B-A"
    );
    for row in &r.figures {
        let (change, verdict) = row.change().map_or_else(
            || {
                (
                    "-".to_owned(),
                    "no interval (too few rounds measured it)".to_owned(),
                )
            },
            |j| {
                (
                    format!("{:.2} [{:.2}, {:.2}]", j.estimate, j.ci95[0], j.ci95[1]),
                    j.verdict.clone(),
                )
            },
        );
        o += &format!(
            "{:<44}{:>12}{:>12}{:>24}  {verdict}\n",
            row.figure,
            cell(row.a),
            cell(row.b),
            change
        );
    }
    o += &format!(
        "{} of {} figures: no measurable difference\n",
        r.no_measurable_difference,
        r.figures.len()
    );
    o
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use hdrhistogram::Histogram;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

    use super::*;
    use crate::commands::bench::rounds::pairs as hist_pairs;
    use npd_analysis::stats::RoundSet;

    fn normal(rng: &mut StdRng) -> f64 {
        // Box-Muller.
        let (u, v): (f64, f64) = (rng.gen_range(1e-12..1.0), rng.gen_range(0.0..1.0));
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }

    const ROUNDS: usize = 10;
    const WAKE: &str = "spin";

    /// One synthetic `--vs` experiment: `ROUNDS` rounds in which the
    /// machine's state multiplies everything by a drift of its own (log-sd
    /// 0.4 between rounds, a factor of 1.5 either way is common), shared by
    /// A and B because they ran in the same round, plus each condition's
    /// own noise in that round (log-sd 0.05) and 150 lognormal samples per
    /// round; B is `b_scale` times A. Two latency distributions, deadline
    /// misses and lockstep rates.
    fn experiment(rng: &mut StdRng, b_scale: f64) -> Sets {
        let mut dist: BTreeMap<String, Vec<Vec<(u64, u64)>>> = BTreeMap::new();
        let mut misses: BTreeMap<String, Vec<u64>> = BTreeMap::new();
        let mut lockstep: BTreeMap<String, Vec<f64>> = BTreeMap::new();
        for _ in 0..ROUNDS {
            let drift = (0.4 * normal(rng)).exp();
            for (prefix, scale, label, key) in [
                ("loop", 1.0, format!("loop/{WAKE}"), WAKE.to_owned()),
                (
                    "vs_loop",
                    b_scale,
                    format!("vs-loop/{WAKE}"),
                    format!("vs/{WAKE}"),
                ),
            ] {
                let own = (0.05 * normal(rng)).exp();
                for (what, median) in [("plant_round_trip", 20_000.0), ("plant_wake_late", 8_000.0)]
                {
                    let mut h = Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3).unwrap();
                    for _ in 0..150 {
                        let x = median * drift * own * scale * (0.5 * normal(rng)).exp();
                        h.record(x as u64 + 1).unwrap();
                    }
                    dist.entry(format!("{prefix}_{what}/{WAKE}"))
                        .or_default()
                        .push(hist_pairs(&h));
                }
                // 1000 periods, each missed with a probability that drifts.
                let p = (0.01 * drift * own * scale).min(1.0);
                let n = (0..1000).filter(|_| rng.gen_bool(p)).count() as u64;
                misses.entry(label).or_default().push(n);
                lockstep
                    .entry(key)
                    .or_default()
                    .push(50_000.0 / (drift * own * scale));
            }
        }
        Sets {
            rounds: ROUNDS,
            dist: dist
                .iter()
                .map(|(k, v)| (k.clone(), RoundSet::new(v)))
                .collect(),
            lockstep,
            misses,
        }
    }

    /// Per figure, the fraction of `seeds` experiments with B `b_scale`
    /// times A in which it says "no measurable difference".
    fn no_difference_rates(b_scale: f64, seeds: u64) -> BTreeMap<String, f64> {
        let mut rng = StdRng::seed_from_u64(20);
        let mut same: BTreeMap<String, u64> = BTreeMap::new();
        for seed in 0..seeds {
            let sets = experiment(&mut rng, b_scale);
            for r in rows(&sets, &[WAKE.to_owned()], seed) {
                assert!(r.change().is_some(), "{r:?}");
                *same.entry(r.figure.clone()).or_default() += u64::from(r.no_difference());
            }
        }
        same.into_iter()
            .map(|(k, n)| (k, n as f64 / seeds as f64))
            .collect()
    }

    fn overall(rates: &BTreeMap<String, f64>) -> f64 {
        rates.values().sum::<f64>() / rates.len() as f64
    }

    #[test]
    fn a_against_a_with_drift_between_rounds_says_no_difference_at_the_nominal_rate() {
        let rates = no_difference_rates(1.0, 200);
        let all = overall(&rates);
        eprintln!("A/A, no measurable difference over 200 experiments: {all:.3}, {rates:?}");
        // 4 quantiles, misses, lockstep.
        assert_eq!(rates.len(), 6, "{rates:?}");
        // Nominal 95 %: at least 90 % of the 1200 verdicts.
        assert!(all >= 0.9, "{all}");
        // And no figure's interval so wide that it never sees a difference
        // (200 experiments at 95 %: 199 or 200 of them would be a 1-in-20
        // chance... of 0.04 % and below).
        for (f, r) in &rates {
            assert!(*r <= 0.99, "{f}: {r}");
        }
    }

    #[test]
    fn a_true_difference_of_1_3x_is_detected_despite_the_drift() {
        // The drift between rounds (log-sd 0.4) is far larger than 1.3x; an
        // unpaired interval could not see through it.
        let rates = no_difference_rates(1.3, 60);
        let all = overall(&rates);
        eprintln!("1.3x, no measurable difference over 60 experiments: {all:.3}, {rates:?}");
        assert!(all <= 0.2, "{all}");
    }

    #[test]
    fn rows_of_known_rounds() {
        // Every value the same in a round: B's round trip is 1.5x A's in
        // both rounds, its misses 3 more per round.
        let one = |v: u64| RoundSet::new(&[vec![(v, 10)], vec![(v, 10)]]);
        let dist = [
            ("loop_plant_round_trip/spin", one(10_000)),
            ("vs_loop_plant_round_trip/spin", one(15_000)),
            ("loop_plant_physics/spin", one(2_000)),
        ]
        .map(|(k, v)| (k.to_owned(), v))
        .into();
        let sets = Sets {
            rounds: 2,
            dist,
            lockstep: BTreeMap::new(),
            misses: [
                ("loop/spin".to_owned(), vec![1, 2]),
                ("vs-loop/spin".to_owned(), vec![4, 5]),
            ]
            .into(),
        };
        let r = rows(&sets, &["spin".into()], 1);
        let names: Vec<&str> = r.iter().map(|r| r.figure.as_str()).collect();
        assert_eq!(
            names,
            [
                "plant_physics/spin p50 [us]",
                "plant_physics/spin p99 [us]",
                "plant_round_trip/spin p50 [us]",
                "plant_round_trip/spin p99 [us]",
                "deadline misses/spin [per round]",
            ]
        );
        // B did not measure the physics: no interval, no verdict.
        assert_eq!((r[0].a, r[0].b), (Some(2.0), None));
        assert!(r[0].change().is_none() && !r[0].no_difference());
        let rtt = r[2].b_over_a.as_ref().unwrap();
        assert_eq!((rtt.estimate, rtt.ci95), (1.5, [1.5, 1.5]));
        assert!(rtt.verdict.starts_with("1.50x, higher"), "{}", rtt.verdict);
        let m = r[4].b_minus_a.as_ref().unwrap();
        assert_eq!((r[4].a, r[4].b), (Some(1.5), Some(4.5)));
        assert_eq!((m.estimate, m.ci95), (3.0, [3.0, 3.0]));
        assert!(m.verdict.contains("more"), "{}", m.verdict);
    }
}
