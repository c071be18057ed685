//! A distribution measured once per round (bucket counts of a histogram), and
//! its figures on the rounds weighted by multiplicities: the form a bootstrap
//! over rounds resamples.
//!
//! The experimental unit of `npd bench` is the round (every condition once,
//! in a shuffled order): a stall of the machine hits one condition of one
//! round, so the rounds, not the individual wake-ups, are the independent
//! samples. A replicate draws rounds with replacement, as multiplicities.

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
    /// per round), by the nearest-rank rule of [`super::nearest_rank`], which
    /// is HdrHistogram's `value_at_quantile`: the smallest value whose
    /// cumulative count reaches ⌈q·N⌉ (at least 1). `None` when the merged
    /// rounds are empty.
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
/// `None` when a rate is not a positive number or no round is weighted.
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::nearest_rank;
    use hdrhistogram::Histogram;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};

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
        // of both 50, of round 1 twice and round 0 once 63 (⌈0.5·150⌉ = 75th
        // of 1..50, 51..100, 51..100: the 25th of the 100 values from round 1).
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
    fn merged_quantile_is_the_nearest_rank_of_the_pooled_values() {
        // The same rule as `nearest_rank` on the values written out one by one.
        let mut rng = StdRng::seed_from_u64(3);
        let rounds: Vec<Vec<(u64, u64)>> = (0..4)
            .map(|_| {
                (0..20)
                    .map(|_| (rng.gen_range(1..40u64), rng.gen_range(0..4u64)))
                    .collect()
            })
            .collect();
        let set = RoundSet::new(&rounds);
        let weights = [1, 3, 0, 2];
        let mut pooled: Vec<f64> = Vec::new();
        for (r, &w) in rounds.iter().zip(&weights) {
            for _ in 0..w {
                for &(v, n) in r {
                    pooled.extend(std::iter::repeat_n(v as f64, n as usize));
                }
            }
        }
        pooled.sort_by(f64::total_cmp);
        for q in [0.01, 0.1, 0.5, 0.77, 0.9, 0.99, 1.0] {
            assert_eq!(
                set.quantile(&weights, q).map(|v| v as f64),
                nearest_rank(&pooled, q),
                "q = {q}"
            );
        }
    }

    #[test]
    fn rate_is_total_work_over_total_time() {
        // Two rounds of 1000 steps at 1000/s and 500/s: 2000 steps in 3 s.
        let r = rate(&[1000.0, 500.0], &[1, 1]).unwrap();
        assert!((r - 2000.0 / 3.0).abs() < 1e-9);
        assert_eq!(rate(&[1000.0, 500.0], &[0, 3]), Some(500.0));
        assert_eq!(rate(&[1000.0, 0.0], &[1, 1]), None);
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
                let i = crate::stats::bootstrap_with(rounds, 1000, t as u64, |w| {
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
}
