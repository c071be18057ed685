//! Percentile bootstrap intervals, resampling with replacement from a seed.
//!
//! A replicate is a vector of multiplicities, one per sample (round or
//! task), drawn as n draws with replacement; a figure is a function of the
//! multiplicities, so a figure over histograms of rounds and a median of
//! plain values are resampled alike. The ends of an interval are
//! [`quantile`]s (linear) of the replicates.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use super::quantile::{median, quantile};
use super::rounds::all_rounds;

/// Bootstrap replicates per interval of [`bootstrap`].
pub const REPLICATES: usize = 2000;

/// A figure with its 95 % interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    /// The figure on all samples.
    pub estimate: f64,
    /// Expanded percentile bootstrap 95 % interval.
    pub ci95: [f64; 2],
}

impl Interval {
    /// Does the interval (ends included) contain `x`?
    pub fn contains(&self, x: f64) -> bool {
        self.ci95[0] <= x && x <= self.ci95[1]
    }
}

/// Multiplicities of `n` samples drawn with replacement.
fn draw(rng: &mut StdRng, n: usize, w: &mut [u32]) {
    w.fill(0);
    for _ in 0..n {
        w[rng.gen_range(0..n)] += 1;
    }
}

/// `f` on `replicates` resamples of `n` samples, seeded.
fn replicate<T>(n: usize, replicates: usize, seed: u64, mut f: impl FnMut(&[u32]) -> T) -> Vec<T> {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut w = vec![0u32; n];
    (0..replicates)
        .map(|_| {
            draw(&mut rng, n, &mut w);
            f(&w)
        })
        .collect()
}

/// The lower tail probability at which the expanded percentile interval
/// (Hesterberg 2015) of `n` samples takes its lower end, for 95 %: the plain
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

/// The expanded 95 % interval of `n` samples from the finite replicates
/// `reps`; `None` when the estimate is not finite or fewer than half of the
/// `asked` replicates are.
fn expanded_interval(
    estimate: f64,
    mut reps: Vec<f64>,
    asked: usize,
    n: usize,
) -> Option<Interval> {
    if !estimate.is_finite() || reps.len() < asked / 2 {
        return None;
    }
    reps.sort_by(f64::total_cmp);
    let tail = expanded_tail(n);
    Some(Interval {
        estimate,
        ci95: [quantile(&reps, tail), quantile(&reps, 1.0 - tail)],
    })
}

/// `f` on all `n` samples, with an expanded percentile bootstrap 95 %
/// interval from [`REPLICATES`] resamples (seeded). `None` when `f` is
/// undefined on all samples or on more than half the resamples.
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
    let reps = replicate(n, replicates, seed, |w| f(w).filter(|x| x.is_finite()));
    expanded_interval(
        estimate,
        reps.into_iter().flatten().collect(),
        replicates,
        n,
    )
}

/// `f` on two independent experiments of `na` and `nb` samples (e.g. two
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
    expanded_interval(estimate, reps, REPLICATES, na.min(nb))
}

/// Plain percentile-bootstrap confidence interval of the median of
/// `values`: `resamples` resamples with replacement (seeded), the interval
/// between the (1 − level)/2 and (1 + level)/2 [`quantile`]s of their
/// medians. NaN ends for no values.
pub fn bootstrap_median_ci(values: &[f64], resamples: usize, level: f64, seed: u64) -> (f64, f64) {
    if values.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let mut drawn = Vec::with_capacity(values.len());
    let mut medians = replicate(values.len(), resamples.max(1), seed, |w| {
        drawn.clear();
        for (&x, &k) in values.iter().zip(w) {
            drawn.extend(std::iter::repeat_n(x, k as usize));
        }
        median(&drawn)
    });
    medians.sort_by(f64::total_cmp);
    let tail = (1.0 - level) / 2.0;
    (quantile(&medians, tail), quantile(&medians, 1.0 - tail))
}

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn expansion_matches_hesterberg() {
        // n = 10: √(10/9)·t₀.₉₇₅,₉ = 1.0541·2.2622 = 2.3846, Φ(−2.3846) = 0.00855.
        assert!(
            (expanded_tail(10) - 0.00855).abs() < 5e-5,
            "{}",
            expanded_tail(10)
        );
        // Many samples: the plain 2.5 %.
        assert!((expanded_tail(100_000) - 0.025).abs() < 1e-4);
        assert!(expanded_tail(2) < 1e-9);
    }

    #[test]
    fn a_resample_is_n_draws_with_replacement() {
        // Multiplicities sum to n; the same seed draws the same resamples.
        let a = replicate(9, 50, 3, |w| w.to_vec());
        assert!(a.iter().all(|w| w.iter().sum::<u32>() == 9));
        assert_eq!(a, replicate(9, 50, 3, |w| w.to_vec()));
        // Over many resamples each sample is drawn once on average.
        let mut total = [0u64; 9];
        for w in replicate(9, 20_000, 4, |w| w.to_vec()) {
            for (t, k) in total.iter_mut().zip(w) {
                *t += u64::from(k);
            }
        }
        for t in total {
            assert!((t as f64 / 20_000.0 - 1.0).abs() < 0.03, "{total:?}");
        }
    }

    #[test]
    fn median_interval() {
        assert_eq!(bootstrap_median_ci(&[2.0; 7], 500, 0.95, 1), (2.0, 2.0));
        assert!(bootstrap_median_ci(&[], 500, 0.95, 1).0.is_nan());
        // For n = 50 the distribution-free 95 % interval of the median is
        // [x(18), x(33)] (binomial(50, ½) order statistics, 1-based); the
        // percentile bootstrap of the median lands within a rank or two of it.
        let mut rng = StdRng::seed_from_u64(4);
        let mut x: Vec<f64> = (0..50)
            .map(|_| rng.gen_range(0.0..1.0f64).powi(2))
            .collect();
        let (lo, hi) = bootstrap_median_ci(&x, 4000, 0.95, 11);
        assert_eq!(bootstrap_median_ci(&x, 4000, 0.95, 11), (lo, hi), "seeded");
        x.sort_by(f64::total_cmp);
        assert!(lo >= x[15] && lo <= x[19], "{lo} vs {:?}", &x[15..20]);
        assert!(hi >= x[30] && hi <= x[34], "{hi} vs {:?}", &x[30..35]);
    }

    #[test]
    fn median_interval_of_two_values_by_enumeration() {
        // Values 0 and 1: a resample is {0,0}, {0,1}, {1,0} or {1,1}, median
        // 0, ½, ½, 1 with probabilities ¼, ½, ¼. The 2.5 % and 97.5 %
        // quantiles of many replicates are therefore 0 and 1, the 40 % one ½.
        let (lo, hi) = bootstrap_median_ci(&[0.0, 1.0], 4000, 0.95, 2);
        assert_eq!((lo, hi), (0.0, 1.0));
        let (lo, hi) = bootstrap_median_ci(&[0.0, 1.0], 4000, 0.2, 2);
        assert_eq!((lo, hi), (0.5, 0.5));
    }

    #[test]
    fn median_interval_equals_resampling_the_values_themselves() {
        // The multiplicities stand for the resample: drawing the values one
        // by one with the same generator gives the same medians, bit for bit.
        let mut rng = StdRng::seed_from_u64(8);
        let x: Vec<f64> = (0..23).map(|_| rng.gen_range(0.1..3.0)).collect();
        let (resamples, seed) = (999, 5);
        let mut rng = StdRng::seed_from_u64(seed);
        let mut medians: Vec<f64> = (0..resamples)
            .map(|_| {
                let drawn: Vec<f64> = (0..x.len()).map(|_| x[rng.gen_range(0..x.len())]).collect();
                median(&drawn)
            })
            .collect();
        medians.sort_by(f64::total_cmp);
        let expected = (quantile(&medians, 0.025), quantile(&medians, 0.975));
        assert_eq!(bootstrap_median_ci(&x, resamples, 0.95, seed), expected);
    }
}
