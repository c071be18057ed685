//! The statistics of `npd bench`, pure: quantiles of histograms merged over
//! rounds, a percentile bootstrap over rounds, and verdicts in words.
//!
//! No I/O, no clock, no IPC: the rounds come in as bucket counts, the
//! randomness from a seed, so every figure and interval is reproducible.
//!
//! The experimental unit is the round (every condition once, in a shuffled
//! order): a stall of the machine hits one condition of one round, so the
//! rounds, not the individual wake-ups, are the independent samples. A
//! bootstrap replicate draws rounds with replacement (as multiplicities) and
//! recomputes the figure on the rounds drawn; for a ratio of two conditions
//! the same rounds are drawn for both (they shared the time slot).

use rand::SeedableRng;
use rand::rngs::StdRng;
use rand::{Rng, seq::SliceRandom};
use serde::{Deserialize, Serialize};

/// Bootstrap replicates per interval.
pub const REPLICATES: usize = 2000;

/// A distribution measured once per round: bucket values (the highest value
/// of each HdrHistogram bucket, ns) shared by all rounds, and each round's
/// cumulative counts over them.
#[derive(Debug, Clone)]
pub struct RoundSet {
    grid: Vec<u64>,
    cum: Vec<Vec<u64>>,
}

impl RoundSet {
    /// From each round's `(value, count)` pairs (any order, repeats allowed).
    pub fn new(rounds: &[Vec<(u64, u64)>]) -> RoundSet {
        let mut grid: Vec<u64> = rounds.iter().flatten().map(|&(v, _)| v).collect();
        grid.sort_unstable();
        grid.dedup();
        let cum = rounds
            .iter()
            .map(|r| {
                let mut c = vec![0u64; grid.len()];
                for &(v, n) in r {
                    let i = grid.binary_search(&v).expect("value is in the grid");
                    c[i] += n;
                }
                let mut total = 0;
                for x in &mut c {
                    total += *x;
                    *x = total;
                }
                c
            })
            .collect();
        RoundSet { grid, cum }
    }

    /// Number of rounds.
    pub fn rounds(&self) -> usize {
        self.cum.len()
    }

    fn merged_cum(&self, weights: &[u32], i: usize) -> u64 {
        self.cum
            .iter()
            .zip(weights)
            .map(|(c, &w)| u64::from(w) * c[i])
            .sum()
    }

    /// Quantile `q` of the rounds merged with multiplicities `weights` (one
    /// per round), with HdrHistogram's definition (`value_at_quantile`):
    /// the smallest value whose cumulative count reaches ⌈q·N⌉ (at least 1).
    /// `None` when the merged rounds are empty.
    pub fn quantile(&self, weights: &[u32], q: f64) -> Option<u64> {
        let g = self.grid.len();
        if g == 0 {
            return None;
        }
        let total = self.merged_cum(weights, g - 1);
        if total == 0 {
            return None;
        }
        let target = ((q.min(1.0) * total as f64).ceil() as u64).max(1);
        // First grid index whose merged cumulative count reaches the target.
        let (mut lo, mut hi) = (0, g - 1);
        while lo < hi {
            let mid = (lo + hi) / 2;
            if self.merged_cum(weights, mid) >= target {
                hi = mid;
            } else {
                lo = mid + 1;
            }
        }
        Some(self.grid[lo])
    }
}

/// Every round once: the weights of the full experiment.
pub fn all_rounds(n: usize) -> Vec<u32> {
    vec![1; n]
}

/// Overall rate of rounds of equal work with rates `x` (e.g. steps/s), with
/// multiplicities `weights`: total work over total time, the harmonic mean.
pub fn rate(x: &[f64], weights: &[u32]) -> Option<f64> {
    let (mut n, mut t) = (0.0, 0.0);
    for (&r, &w) in x.iter().zip(weights) {
        if !(r.is_finite() && r > 0.0) {
            return None;
        }
        n += f64::from(w);
        t += f64::from(w) / r;
    }
    (n > 0.0).then(|| n / t)
}

/// A figure with its 95 % interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    /// The figure on all rounds.
    pub estimate: f64,
    /// Percentile bootstrap 95 % interval over rounds.
    pub ci95: [f64; 2],
}

/// Multiplicities of `n` rounds drawn with replacement.
fn draw(rng: &mut StdRng, n: usize, w: &mut [u32]) {
    w.fill(0);
    for _ in 0..n {
        w[rng.gen_range(0..n)] += 1;
    }
}

/// The lower tail probability at which the expanded percentile interval
/// (Hesterberg 2015) of `n` rounds takes its lower end, for 95 %: the plain
/// percentile interval is too narrow for few samples by about √((n−1)/n) and
/// by using z instead of t; the expansion takes the bootstrap quantiles at
/// Φ(±√(n/(n−1))·t₀.₉₇₅,ₙ₋₁) instead of 2.5 % and 97.5 %.
pub fn expanded_tail(n: usize) -> f64 {
    use statrs::distribution::{ContinuousCDF, Normal, StudentsT};
    if n < 2 {
        return 0.0;
    }
    let df = (n - 1) as f64;
    let t = StudentsT::new(0.0, 1.0, df)
        .expect("valid degrees of freedom")
        .inverse_cdf(0.975);
    Normal::standard().cdf(-(n as f64 / df).sqrt() * t)
}

fn percentile_interval(
    estimate: f64,
    mut reps: Vec<f64>,
    asked: usize,
    n: usize,
) -> Option<Interval> {
    if !estimate.is_finite() || reps.len() < asked / 2 {
        return None;
    }
    reps.sort_by(f64::total_cmp);
    let at = |p: f64| reps[((p * (reps.len() - 1) as f64).round() as usize).min(reps.len() - 1)];
    let tail = expanded_tail(n);
    Some(Interval {
        estimate,
        ci95: [at(tail), at(1.0 - tail)],
    })
}

/// `f` on all `n` rounds, with an expanded percentile bootstrap 95 %
/// interval from [`REPLICATES`] resamples of the rounds (seeded). `None`
/// when `f` is undefined on all rounds or on more than half the resamples.
pub fn bootstrap(n: usize, seed: u64, f: impl Fn(&[u32]) -> Option<f64>) -> Option<Interval> {
    bootstrap_with(n, REPLICATES, seed, f)
}

/// [`bootstrap`] with `replicates` resamples.
pub fn bootstrap_with(
    n: usize,
    replicates: usize,
    seed: u64,
    f: impl Fn(&[u32]) -> Option<f64>,
) -> Option<Interval> {
    let estimate = f(&all_rounds(n))?;
    let mut rng = StdRng::seed_from_u64(seed);
    let mut w = vec![0u32; n];
    let reps = (0..replicates)
        .filter_map(|_| {
            draw(&mut rng, n, &mut w);
            f(&w).filter(|x| x.is_finite())
        })
        .collect();
    percentile_interval(estimate, reps, replicates, n)
}

/// `f` on two independent experiments of `na` and `nb` rounds (e.g. two
/// saved bench results), each resampled on its own.
pub fn bootstrap_two(
    na: usize,
    nb: usize,
    seed: u64,
    f: impl Fn(&[u32], &[u32]) -> Option<f64>,
) -> Option<Interval> {
    let estimate = f(&all_rounds(na), &all_rounds(nb))?;
    let mut rng = StdRng::seed_from_u64(seed);
    let (mut wa, mut wb) = (vec![0u32; na], vec![0u32; nb]);
    let reps = (0..REPLICATES)
        .filter_map(|_| {
            draw(&mut rng, na, &mut wa);
            draw(&mut rng, nb, &mut wb);
            f(&wa, &wb).filter(|x| x.is_finite())
        })
        .collect();
    // The smaller experiment sets how wide the interval must be.
    percentile_interval(estimate, reps, REPLICATES, na.min(nb))
}

/// Does the interval exclude 1 (a ratio that differs measurably from 1)?
pub fn significant(i: &Interval) -> bool {
    !(i.ci95[0] <= 1.0 && 1.0 <= i.ci95[1])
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

/// A seeded shuffle of `0..n`: the order of the conditions in one round.
pub fn shuffled(n: usize, rng: &mut StdRng) -> Vec<usize> {
    let mut v: Vec<usize> = (0..n).collect();
    v.shuffle(rng);
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use hdrhistogram::Histogram;

    fn pairs(h: &Histogram<u64>) -> Vec<(u64, u64)> {
        h.iter_recorded()
            .map(|v| (v.value_iterated_to(), v.count_at_value()))
            .collect()
    }

    fn hist(values: impl IntoIterator<Item = u64>) -> Histogram<u64> {
        let mut h = Histogram::new_with_bounds(1, 60_000_000_000, 3).unwrap();
        for v in values {
            h.record(v).unwrap();
        }
        h
    }

    #[test]
    fn merged_quantile_equals_hdrhistogram_of_the_merged_histogram() {
        let mut rng = StdRng::seed_from_u64(1);
        let rounds: Vec<Histogram<u64>> = (0..7)
            .map(|r| hist((0..301 + 50 * r).map(|_| rng.gen_range(1_000..500_000u64))))
            .collect();
        let set = RoundSet::new(&rounds.iter().map(pairs).collect::<Vec<_>>());
        let weights = [2, 0, 1, 3, 0, 1, 0];
        let mut merged = hist([]);
        for (h, &w) in rounds.iter().zip(&weights) {
            for _ in 0..w {
                merged.add(h).unwrap();
            }
        }
        for q in [0.0, 0.001, 0.25, 0.5, 0.9, 0.99, 0.999, 0.9995, 1.0] {
            assert_eq!(
                set.quantile(&weights, q),
                Some(merged.value_at_quantile(q)),
                "q = {q}"
            );
        }
        assert_eq!(set.quantile(&[0; 7], 0.5), None);
    }

    #[test]
    fn quantile_of_known_values() {
        // Values 1..=100 in two rounds: the median of round 0 alone is 25,
        // of both 50, of round 1 twice and round 0 once 67 (⌈0.5·150⌉ = 75th
        // of 1..50, 51..100, 51..100).
        let r0: Vec<(u64, u64)> = (1..=50).map(|v| (v, 1)).collect();
        let r1: Vec<(u64, u64)> = (51..=100).map(|v| (v, 1)).collect();
        let set = RoundSet::new(&[r0, r1]);
        assert_eq!(set.quantile(&[1, 0], 0.5), Some(25));
        assert_eq!(set.quantile(&[1, 1], 0.5), Some(50));
        assert_eq!(set.quantile(&[1, 2], 0.5), Some(63));
        assert_eq!(set.quantile(&[1, 1], 0.99), Some(99));
        // ⌈0.995·100⌉ = 100: the count reached rounds up.
        assert_eq!(set.quantile(&[1, 1], 0.995), Some(100));
        assert_eq!(set.quantile(&[1, 1], 0.0), Some(1));
    }

    #[test]
    fn rate_is_total_work_over_total_time() {
        // Two rounds of 1000 steps at 1000/s and 500/s: 2000 steps in 3 s.
        let r = rate(&[1000.0, 500.0], &[1, 1]).unwrap();
        assert!((r - 2000.0 / 3.0).abs() < 1e-9);
        assert_eq!(rate(&[1000.0, 500.0], &[0, 3]), Some(500.0));
        assert_eq!(rate(&[1000.0, 0.0], &[1, 1]), None);
    }

    #[test]
    fn bootstrap_is_seeded_and_brackets_its_estimate() {
        let x = [10.0, 12.0, 9.0, 11.0, 10.5, 9.5, 13.0, 8.0];
        let mean = |w: &[u32]| {
            let n: u32 = w.iter().sum();
            Some(x.iter().zip(w).map(|(a, &k)| a * f64::from(k)).sum::<f64>() / f64::from(n))
        };
        let a = bootstrap(x.len(), 7, mean).unwrap();
        assert_eq!(a, bootstrap(x.len(), 7, mean).unwrap());
        assert_ne!(a, bootstrap(x.len(), 8, mean).unwrap());
        assert!((a.estimate - 10.375).abs() < 1e-12);
        assert!(a.ci95[0] < a.estimate && a.estimate < a.ci95[1], "{a:?}");
        // The standard error of the mean is s/√n = 1.62/√8 = 0.57: the
        // expanded interval is about ±t₀.₉₇₅,₇·0.57 = ±1.36 wide.
        let half = (a.ci95[1] - a.ci95[0]) / 2.0;
        assert!((1.1..1.6).contains(&half), "{a:?}");
    }

    /// Synthetic experiment: `rounds` rounds, each with a baseline and a
    /// condition `true_ratio` times slower, each of lognormal wake-ups times a
    /// round effect of its own (a stall hits one condition of one round).
    fn experiment(rng: &mut StdRng, rounds: usize, true_ratio: f64) -> (RoundSet, RoundSet) {
        let mut draw_round = |scale: f64| {
            let effect = (0.3 * normal(rng)).exp();
            let h = hist(
                (0..100)
                    .map(|_| (scale * effect * 20_000.0 * (0.5 * normal(rng)).exp()) as u64 + 1),
            );
            pairs(&h)
        };
        let base: Vec<_> = (0..rounds).map(|_| draw_round(1.0)).collect();
        let cond: Vec<_> = (0..rounds).map(|_| draw_round(true_ratio)).collect();
        (RoundSet::new(&base), RoundSet::new(&cond))
    }

    fn normal(rng: &mut StdRng) -> f64 {
        // Box-Muller.
        let (u, v): (f64, f64) = (rng.gen_range(1e-12..1.0), rng.gen_range(0.0..1.0));
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }

    fn coverage(true_ratio: f64, q: f64, rounds: usize) -> f64 {
        let mut rng = StdRng::seed_from_u64(42);
        let trials = 200;
        let covered = (0..trials)
            .filter(|&t| {
                let (base, cond) = experiment(&mut rng, rounds, true_ratio);
                let i = bootstrap_with(rounds, 1000, t as u64, |w| {
                    Some(cond.quantile(w, q)? as f64 / base.quantile(w, q)? as f64)
                })
                .unwrap();
                i.ci95[0] <= true_ratio && true_ratio <= i.ci95[1]
            })
            .count();
        covered as f64 / trials as f64
    }

    #[test]
    fn the_95_interval_covers_a_known_ratio_about_95_times_in_100() {
        for (ratio, q) in [(1.0, 0.5), (1.5, 0.5), (1.5, 0.99)] {
            let c = coverage(ratio, q, 10);
            eprintln!("coverage, ratio {ratio}, q {q}: {c}");
            // 200 experiments: the standard error of a 95 % coverage is 1.5 %.
            assert!((0.92..=0.99).contains(&c), "ratio {ratio}, q {q}: {c}");
        }
    }

    #[test]
    fn expansion_matches_hesterberg() {
        // n = 10: √(10/9)·t₀.₉₇₅,₉ = 1.0541·2.2622 = 2.3846, Φ(−2.3846) = 0.00855.
        assert!(
            (expanded_tail(10) - 0.00855).abs() < 5e-5,
            "{}",
            expanded_tail(10)
        );
        // Many rounds: the plain 2.5 %.
        assert!((expanded_tail(100_000) - 0.025).abs() < 1e-4);
        assert!(expanded_tail(2) < 1e-9);
    }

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

    #[test]
    fn shuffles_are_seeded_permutations() {
        let a = shuffled(10, &mut StdRng::seed_from_u64(5));
        let mut sorted = a.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..10).collect::<Vec<_>>());
        assert_eq!(a, shuffled(10, &mut StdRng::seed_from_u64(5)));
        assert_ne!(a, shuffled(10, &mut StdRng::seed_from_u64(6)));
    }
}
