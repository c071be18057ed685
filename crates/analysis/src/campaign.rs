//! A campaign of step tasks over the arm's workspace, and the statistics of
//! a paired comparison of two controllers on them.
//!
//! The paper compares NPD and PD on one step (q = 0 → q_d = [1, 1.5] rad).
//! [`draw_tasks`] draws further start and target poses over the workspace
//! (the paper's step is task 0); [`wilcoxon_signed_rank`],
//! [`bootstrap_median_ci`] and [`median`] turn per-task settling times into
//! a verdict. Pure computation: no I/O, no clock; randomness only from
//! explicit seeds.

use npd_model::{Config, JOINTS};
use rand::{Rng, SeedableRng};
use serde::Serialize;

use crate::tune::{check_holdable, quantile_sorted};

/// Joint ranges the tasks are drawn from, rad: joint 1 from below the
/// horizontal to near the vertical, joint 2 folded either way. The paper's
/// step (0 → 1 and 0 → 1.5) lies inside.
pub const WORKSPACE: [(f64, f64); JOINTS] = [(-0.5, 1.5), (-1.5, 2.0)];

/// Smallest and largest step per joint, rad: a smaller step makes the 2 %
/// band narrower than the arm's steady-state error; a larger one is not
/// what a set-point controller is for.
pub const STEP_RANGE: (f64, f64) = (0.2, 1.8);

/// One step task: from rest at `start` to `target`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Task {
    /// q(0), rad.
    pub start: [f64; JOINTS],
    /// q_d, rad.
    pub target: [f64; JOINTS],
}

impl Task {
    /// `cfg` with this task's start (at rest) and target.
    pub fn apply(&self, cfg: &Config) -> Config {
        let mut c = *cfg;
        c.initial_q = self.start;
        c.initial_dq = [0.0; JOINTS];
        c.target_q = self.target;
        c
    }
}

/// `n` tasks: the config's own step first, then start and target drawn
/// uniformly over [`WORKSPACE`] with every joint's step within
/// [`STEP_RANGE`] and the target holdable within the torque limits.
pub fn draw_tasks(cfg: &Config, n: usize, seed: u64) -> Vec<Task> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut tasks = vec![Task {
        start: cfg.initial_q,
        target: cfg.target_q,
    }];
    while tasks.len() < n {
        let pose = |rng: &mut rand::rngs::StdRng| -> [f64; JOINTS] {
            std::array::from_fn(|j| rng.gen_range(WORKSPACE[j].0..WORKSPACE[j].1))
        };
        let t = Task {
            start: pose(&mut rng),
            target: pose(&mut rng),
        };
        let steps_ok = (0..JOINTS).all(|j| {
            let d = (t.target[j] - t.start[j]).abs();
            (STEP_RANGE.0..=STEP_RANGE.1).contains(&d)
        });
        if steps_ok && check_holdable(&t.apply(cfg)).is_ok() {
            tasks.push(t);
        }
    }
    tasks.truncate(n);
    tasks
}

/// The sample median (mean of the two middle values for an even count);
/// NaN for no values.
pub fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    match n {
        0 => f64::NAN,
        _ if n % 2 == 1 => v[n / 2],
        _ => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// Percentile-bootstrap confidence interval of the median: `resamples`
/// resamples with replacement (seeded), the interval between the
/// (1 − level)/2 and (1 + level)/2 quantiles of their medians.
pub fn bootstrap_median_ci(values: &[f64], resamples: usize, level: f64, seed: u64) -> (f64, f64) {
    if values.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut buf = vec![0.0; values.len()];
    let mut medians: Vec<f64> = (0..resamples.max(1))
        .map(|_| {
            for b in buf.iter_mut() {
                *b = values[rng.gen_range(0..values.len())];
            }
            median(&buf)
        })
        .collect();
    medians.sort_by(f64::total_cmp);
    let tail = (1.0 - level) / 2.0;
    (
        quantile_sorted(&medians, tail),
        quantile_sorted(&medians, 1.0 - tail),
    )
}

/// A paired Wilcoxon signed-rank test.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Wilcoxon {
    /// Pairs with a non-zero difference (zeros are dropped, Wilcoxon's method).
    pub n: usize,
    /// Sum of the ranks of the positive differences.
    pub w_plus: f64,
    /// Sum of the ranks of the negative differences.
    pub w_minus: f64,
    /// Two-sided p-value of "the differences are symmetric about 0".
    pub p_two_sided: f64,
}

/// Wilcoxon signed-rank test of the differences `d` (e.g. PD − NPD
/// settling times). Tied |d| get their average rank. The p-value is exact:
/// the distribution of W+ under the null (each sign + or − with
/// probability ½, given the ranks) is counted by dynamic programming over
/// the doubled ranks, which are integers even with ties; two-sided p =
/// min(1, 2 · min(P(W+ ≤ w), P(W+ ≥ w))).
pub fn wilcoxon_signed_rank(d: &[f64]) -> Wilcoxon {
    let mut nz: Vec<f64> = d.iter().copied().filter(|x| *x != 0.0).collect();
    nz.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
    let n = nz.len();
    // Doubled average ranks: a tie group occupying positions i..k (0-based)
    // has rank (i + 1 + k) / 2, doubled i + 1 + k.
    let mut rank2 = vec![0usize; n];
    let mut i = 0;
    while i < n {
        let mut k = i;
        while k + 1 < n && nz[k + 1].abs() == nz[i].abs() {
            k += 1;
        }
        for r in &mut rank2[i..=k] {
            *r = i + 1 + k + 1;
        }
        i = k + 1;
    }
    let w_plus2: usize = (0..n).filter(|&i| nz[i] > 0.0).map(|i| rank2[i]).sum();
    let total2: usize = rank2.iter().sum();
    // prob[s] = P(sum of the doubled ranks given a + sign = s).
    let mut prob = vec![0.0f64; total2 + 1];
    prob[0] = 1.0;
    let mut reach = 0;
    for &r in &rank2 {
        reach += r;
        for s in (0..=reach).rev() {
            let with = if s >= r { prob[s - r] } else { 0.0 };
            prob[s] = 0.5 * (prob[s] + with);
        }
    }
    let lower: f64 = prob[..=w_plus2].iter().sum();
    let upper: f64 = prob[w_plus2..].iter().sum();
    Wilcoxon {
        n,
        w_plus: w_plus2 as f64 / 2.0,
        w_minus: (total2 - w_plus2) as f64 / 2.0,
        p_two_sided: if n == 0 {
            1.0
        } else {
            (2.0 * lower.min(upper)).min(1.0)
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// P-value by enumerating all 2^n sign patterns (independent of the DP).
    fn brute_force(d: &[f64]) -> f64 {
        let abs: Vec<f64> = d.iter().map(|x| x.abs()).collect();
        // Average ranks, computed directly: 1 + #smaller + (#equal − 1)/2.
        let rank = |i: usize| {
            let smaller = abs.iter().filter(|&&a| a < abs[i]).count() as f64;
            let equal = abs.iter().filter(|&&a| a == abs[i]).count() as f64;
            1.0 + smaller + (equal - 1.0) / 2.0
        };
        let ranks: Vec<f64> = (0..d.len()).map(rank).collect();
        let w: f64 = (0..d.len()).filter(|&i| d[i] > 0.0).map(|i| ranks[i]).sum();
        let n = d.len();
        let (mut le, mut ge) = (0u64, 0u64);
        for mask in 0u64..(1 << n) {
            let s: f64 = (0..n)
                .filter(|i| mask >> i & 1 == 1)
                .map(|i| ranks[i])
                .sum();
            le += u64::from(s <= w + 1e-9);
            ge += u64::from(s >= w - 1e-9);
        }
        let total = (1u64 << n) as f64;
        (2.0 * (le as f64 / total).min(ge as f64 / total)).min(1.0)
    }

    #[test]
    fn wilcoxon_hand_values() {
        // n = 5, all positive: W+ = 15, P(W+ = 15) = 1/32, two-sided 1/16
        // (the smallest p-value five pairs can give, as in the tables).
        let w = wilcoxon_signed_rank(&[0.1, 0.2, 0.3, 0.4, 0.5]);
        assert_eq!((w.n, w.w_plus, w.w_minus), (5, 15.0, 0.0));
        assert_relative_eq!(w.p_two_sided, 0.0625, epsilon = 1e-15);
        // One negative of rank 1: W− = 1, P(W− ≤ 1) = 2/32, two-sided 4/32.
        let w = wilcoxon_signed_rank(&[-1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!((w.w_plus, w.w_minus), (14.0, 1.0));
        assert_relative_eq!(w.p_two_sided, 0.125, epsilon = 1e-15);
        // Ties and a zero: the zero is dropped; |d| = 1, 1, 2, 3 get ranks
        // 1.5, 1.5, 3, 4; W+ = 7. Of the 16 sign patterns 5 give W+ ≥ 7
        // ({1.5, 1.5, 4}, {3, 4}, {1.5, 3, 4} twice, all), so p = 10/16.
        let w = wilcoxon_signed_rank(&[1.0, 1.0, -2.0, 3.0, 0.0]);
        assert_eq!((w.n, w.w_plus, w.w_minus), (4, 7.0, 3.0));
        assert_relative_eq!(w.p_two_sided, 0.625, epsilon = 1e-15);
        // n = 10, W− = 8: P(W ≤ 8) = 25/1024 (table value 0.0244), two-sided 0.0488,
        // just under the table's two-sided 5 % critical value T = 8.
        let w = wilcoxon_signed_rank(&[-1.0, -3.0, -4.0, 2.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0]);
        assert_eq!(w.w_minus, 8.0);
        assert_relative_eq!(w.p_two_sided, 50.0 / 1024.0, epsilon = 1e-15);
        assert_eq!(wilcoxon_signed_rank(&[0.0, 0.0]).p_two_sided, 1.0);
    }

    #[test]
    fn wilcoxon_matches_enumeration_of_every_sign_pattern() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(9);
        for n in 1..=12 {
            // Values on a coarse grid, so ties happen.
            let d: Vec<f64> = (0..n)
                .map(|_| {
                    let x = f64::from(rng.gen_range(-6i32..=6)).max(0.5) * 0.1;
                    if rng.gen_bool(0.5) { -x } else { x }
                })
                .collect();
            let w = wilcoxon_signed_rank(&d);
            assert_relative_eq!(w.p_two_sided, brute_force(&d), epsilon = 1e-12);
        }
    }

    #[test]
    fn median_and_bootstrap_interval() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(median(&[]).is_nan());
        assert_eq!(bootstrap_median_ci(&[2.0; 7], 500, 0.95, 1), (2.0, 2.0));
        // For n = 50 the distribution-free 95 % interval of the median is
        // [x(18), x(33)] (binomial(50, ½) order statistics, 1-based); the
        // percentile bootstrap of the median lands within a rank or two of it.
        let mut rng = rand::rngs::StdRng::seed_from_u64(4);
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
    fn tasks_start_with_the_configs_step_and_respect_the_workspace() {
        let cfg = Config::load(
            &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/paper-npd.toml"),
        )
        .unwrap();
        let tasks = draw_tasks(&cfg, 30, 5);
        assert_eq!(tasks.len(), 30);
        assert_eq!(tasks[0].start, [0.0, 0.0]);
        assert_eq!(tasks[0].target, [1.0, 1.5]);
        for t in &tasks[1..] {
            for j in 0..JOINTS {
                let d = (t.target[j] - t.start[j]).abs();
                assert!((0.2..=1.8).contains(&d), "{t:?}");
                for q in [t.start[j], t.target[j]] {
                    assert!(q >= WORKSPACE[j].0 && q < WORKSPACE[j].1, "{t:?}");
                }
            }
        }
        assert_eq!(draw_tasks(&cfg, 30, 5), tasks, "seeded");
        assert_ne!(draw_tasks(&cfg, 30, 6), tasks);
    }
}
