//! The paired Wilcoxon signed-rank test, with an exact p-value.

use serde::Serialize;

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

/// Doubled average ranks of |d| for `d` sorted by |d|: a tie group occupying
/// positions i..=k (0-based) has rank (i + 1 + k + 1) / 2, doubled an integer.
fn doubled_ranks(sorted_by_abs: &[f64]) -> Vec<usize> {
    let n = sorted_by_abs.len();
    let mut rank2 = vec![0usize; n];
    let mut i = 0;
    while i < n {
        let mut k = i;
        while k + 1 < n && sorted_by_abs[k + 1].abs() == sorted_by_abs[i].abs() {
            k += 1;
        }
        for r in &mut rank2[i..=k] {
            *r = i + 1 + k + 1;
        }
        i = k + 1;
    }
    rank2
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
    let rank2 = doubled_ranks(&nz);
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
    use rand::{Rng, SeedableRng};

    /// P-value by enumerating all 2^n sign patterns (independent of the DP).
    fn brute_force(d: &[f64]) -> f64 {
        let d: Vec<f64> = d.iter().copied().filter(|x| *x != 0.0).collect();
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
    fn hand_values() {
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
    fn published_critical_values() {
        // Two-sided 5 % critical values of T = min(W+, W−) from the standard
        // tables (e.g. Siegel 1956, table G): n = 6 → 0, n = 8 → 3,
        // n = 12 → 13, n = 20 → 52. At T the p-value is at most 0.05, at
        // T + 1 above it.
        for (n, t) in [(6usize, 0usize), (8, 3), (12, 13), (20, 52)] {
            let p = |t: usize| {
                // Ranks 1..=n; negative signs on a set of ranks summing to t.
                let mut neg = vec![false; n];
                let mut left = t;
                for r in (1..=n).rev() {
                    if r <= left {
                        neg[r - 1] = true;
                        left -= r;
                    }
                }
                let d: Vec<f64> = (1..=n)
                    .map(|r| if neg[r - 1] { -(r as f64) } else { r as f64 })
                    .collect();
                let w = wilcoxon_signed_rank(&d);
                assert_eq!(w.w_minus, t as f64);
                w.p_two_sided
            };
            assert!(p(t) <= 0.05, "n = {n}, T = {t}: {}", p(t));
            assert!(p(t + 1) > 0.05, "n = {n}, T = {}: {}", t + 1, p(t + 1));
        }
    }

    #[test]
    fn matches_enumeration_of_every_sign_pattern() {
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
}
