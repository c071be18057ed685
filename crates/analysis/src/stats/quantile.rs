//! Order statistics of a sample of reals.

/// The values sorted ascending (NaN last, by [`f64::total_cmp`]).
pub fn sorted(values: &[f64]) -> Vec<f64> {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    v
}

/// The q-quantile (0-1, clamped) of sorted values, by linear interpolation
/// between order statistics (type 7 of Hyndman and Fan, numpy's default);
/// NaN for no values.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let h = (sorted.len() - 1) as f64 * q.clamp(0.0, 1.0);
    let lo = h.floor() as usize;
    let hi = h.ceil() as usize;
    if lo == hi || sorted[lo] == sorted[hi] {
        // Exact for infinite values too (no ∞ − ∞).
        return sorted[lo];
    }
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// The sample median of unsorted values: the middle value, or the mean of
/// the two middle values for an even count ([`quantile`] at ½ up to the last
/// bit); NaN for no values.
pub fn median(values: &[f64]) -> f64 {
    let v = sorted(values);
    let n = v.len();
    match n {
        0 => f64::NAN,
        _ if n % 2 == 1 => v[n / 2],
        _ => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// The nearest-rank q-quantile (0-1) of sorted values: the smallest value
/// with at least ⌈q·n⌉ (and at least one) of the n values at or below it,
/// HdrHistogram's rule. `None` for no values.
pub fn nearest_rank(sorted: &[f64], q: f64) -> Option<f64> {
    let n = sorted.len();
    if n == 0 {
        return None;
    }
    let rank = ((q.clamp(0.0, 1.0) * n as f64).ceil() as usize).clamp(1, n);
    Some(sorted[rank - 1])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_quantile_between_two_infinities_is_infinite_not_nan() {
        let v = [1.0, 2.0, f64::INFINITY, f64::INFINITY, f64::INFINITY];
        // h = 4 · 0.6 = 2.4, between two ∞ (numpy 2.x gives NaN there, ∞ − ∞).
        assert_eq!(quantile(&v, 0.6), f64::INFINITY);
        // h = 4 · 0.3 = 1.2: 2 + 0.2 · (∞ − 2) = ∞.
        assert_eq!(quantile(&v, 0.3), f64::INFINITY);
        assert_eq!(quantile(&v, 0.25), 2.0);
    }

    #[test]
    fn linear_quantile_by_hand() {
        // 1, 2, 3, 4: h = 3q; q = ¼ → 1 + 0.75 · (2 − 1) = 1.75 (numpy 1.75).
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile(&v, 0.25), 1.75);
        assert_eq!(quantile(&v, 0.5), 2.5);
        assert_eq!(quantile(&v, 0.9), 3.7);
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&v, 1.0), 4.0);
        assert_eq!(quantile(&v, 2.0), 4.0, "clamped");
        assert!(quantile(&[], 0.5).is_nan());
        assert_eq!(quantile(&[1.0, f64::INFINITY], 1.0), f64::INFINITY);
    }

    #[test]
    fn median_by_hand() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median(&[7.0]), 7.0);
        assert!(median(&[]).is_nan());
    }

    #[test]
    fn nearest_rank_by_hand() {
        // Ten values 10, 20, …, 100: ⌈0.9 · 10⌉ = 9th → 90; ⌈0.5 · 10⌉ = 5th
        // → 50 (the lower middle); ⌈0.91 · 10⌉ = 10th → 100.
        let v: Vec<f64> = (1..=10).map(|i| f64::from(i) * 10.0).collect();
        assert_eq!(nearest_rank(&v, 0.9), Some(90.0));
        assert_eq!(nearest_rank(&v, 0.5), Some(50.0));
        assert_eq!(nearest_rank(&v, 0.91), Some(100.0));
        assert_eq!(nearest_rank(&v, 1.0), Some(100.0));
        assert_eq!(nearest_rank(&v, 0.0), Some(10.0), "at least one value");
        // Odd count: ⌈0.5 · 5⌉ = 3rd, the median.
        assert_eq!(nearest_rank(&[1.0, 2.0, 3.0, 4.0, 5.0], 0.5), Some(3.0));
        assert_eq!(nearest_rank(&[], 0.5), None);
        // Infinite values (not settled) are ranked last, like any large value.
        let s = sorted(&[f64::INFINITY, 1.0, 2.0]);
        assert_eq!(nearest_rank(&s, 0.9), Some(f64::INFINITY));
        assert_eq!(nearest_rank(&s, 0.5), Some(2.0));
    }
}
