//! Step-response metrics of section 5, computed from a sampled trajectory.
//!
//! One sample per control step, the first at t = 0, scored online by
//! [`JointScore`] (the slices of [`joint_metrics`] go through it too). The
//! same code scores `npd sim`, `npd run` and `npd report`, so the three
//! agree whenever their trajectories do. Pure: no I/O.

use serde::{Deserialize, Serialize};

/// Width of the settling band as a fraction of the step amplitude (the
/// paper's "2 % of the step input amplitude", section 5).
pub const SETTLING_BAND: f64 = 0.02;

/// Metrics of one joint's step response.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JointMetrics {
    /// Earliest sample time after which |e| stays within 2 % of the step
    /// amplitude until the end; `None` when the last sample is outside.
    pub settling_time_s: Option<f64>,
    /// Largest excursion past the target, in % of the step amplitude (≥ 0).
    pub overshoot_pct: f64,
    /// Time from first reaching 10 % to first reaching 90 % of the step;
    /// `None` when 90 % is never reached.
    pub rise_time_s: Option<f64>,
    /// e(T) = q_d − q(T) at the last sample, rad.
    pub final_error_rad: f64,
    /// Integral of |e| dt (rectangle rule at the sample period), rad·s.
    pub iae: f64,
    /// Largest |τ_cmd| over the run (before saturation), N·m.
    pub max_abs_torque_cmd_nm: f64,
    /// Number of steps whose command exceeded the actuator limit.
    pub saturated_steps: u64,
}

/// The samples of one joint needed to score it.
#[derive(Debug, Clone, Copy)]
pub struct JointSamples<'a> {
    /// Sample times in s, increasing, one per control step.
    pub t: &'a [f64],
    /// Joint position at each sample, rad.
    pub q: &'a [f64],
    /// Commanded torque (before saturation) at each step, N·m.
    pub tau_cmd: &'a [f64],
    /// Set point q_d, rad.
    pub target: f64,
    /// Actuator limit, N·m.
    pub torque_limit: f64,
    /// Sample period in s (for the IAE).
    pub dt: f64,
}

/// Scores one joint. Empty input gives NaN/None fields rather than a panic.
pub fn joint_metrics(s: JointSamples<'_>) -> JointMetrics {
    let n = s.t.len().min(s.q.len());
    let mut acc = JointScore::new(s.target, s.torque_limit, s.dt);
    for i in 0..n {
        acc.sample(s.t[i], s.q[i]);
    }
    for &tau in s.tau_cmd {
        acc.command(tau);
    }
    acc.finish()
}

/// The metrics of one joint, scored online: one sample at a time, in memory
/// that does not grow with their number (a log of hours streams through
/// this). Whole-trajectory metrics keep only what they need: the settling
/// time the last exit from the band, the rise time the first crossings.
#[derive(Debug, Clone, Copy)]
pub struct JointScore {
    target: f64,
    torque_limit: f64,
    dt: f64,
    /// q(0), the first sample: sets the step's amplitude and direction.
    q0: Option<f64>,
    /// Time of the sample after the last one outside the band (or of the
    /// first sample, while none was outside).
    settled_from: f64,
    /// The latest sample was outside the band.
    outside: bool,
    overshoot: f64,
    t10: Option<f64>,
    t90: Option<f64>,
    last_q: f64,
    abs_error_sum: f64,
    max_abs_torque: f64,
    saturated: u64,
}

impl JointScore {
    /// Before the first sample, for set point `target`, actuator limit
    /// `torque_limit` (N·m) and sample period `dt` (s).
    pub fn new(target: f64, torque_limit: f64, dt: f64) -> JointScore {
        JointScore {
            target,
            torque_limit,
            dt,
            q0: None,
            settled_from: f64::NAN,
            outside: true,
            overshoot: 0.0,
            t10: None,
            t90: None,
            last_q: f64::NAN,
            // The sum of an empty f64 iterator: -0.0.
            abs_error_sum: -0.0,
            max_abs_torque: 0.0,
            saturated: 0,
        }
    }

    /// The joint's position `q` at sample time `t` (increasing).
    pub fn sample(&mut self, t: f64, q: f64) {
        let q0 = *self.q0.get_or_insert(q);
        let step = self.target - q0;
        let amplitude = step.abs();
        let direction = if step >= 0.0 { 1.0 } else { -1.0 };
        let band = SETTLING_BAND * amplitude;
        // Written so that a NaN sample counts as outside.
        let inside = (self.target - q).abs() <= band;
        if inside && self.outside {
            self.settled_from = t;
        }
        self.outside = !inside;
        self.overshoot = f64::max(self.overshoot, (q - self.target) * direction);
        if amplitude > 0.0 {
            let progress = (q - q0) * direction / amplitude;
            if self.t10.is_none() && progress >= 0.1 {
                self.t10 = Some(t);
            }
            if self.t90.is_none() && progress >= 0.9 {
                self.t90 = Some(t);
            }
        }
        self.last_q = q;
        self.abs_error_sum += (self.target - q).abs();
    }

    /// The command (before saturation) of one step, N·m.
    pub fn command(&mut self, tau_cmd: f64) {
        self.max_abs_torque = f64::max(self.max_abs_torque, tau_cmd.abs());
        self.saturated += u64::from(tau_cmd.abs() > self.torque_limit);
    }

    /// The metrics of the samples so far.
    pub fn finish(&self) -> JointMetrics {
        let amplitude = self.q0.map_or(f64::NAN, |q0| (self.target - q0).abs());
        JointMetrics {
            settling_time_s: (self.q0.is_some() && !self.outside).then_some(self.settled_from),
            overshoot_pct: if amplitude > 0.0 {
                100.0 * self.overshoot / amplitude
            } else {
                0.0
            },
            rise_time_s: match (self.t10, self.t90) {
                (Some(t10), Some(t90)) => Some(t90 - t10),
                _ => None,
            },
            final_error_rad: self.target - self.last_q,
            iae: self.abs_error_sum * self.dt,
            max_abs_torque_cmd_nm: self.max_abs_torque,
            saturated_steps: self.saturated,
        }
    }
}

/// Earliest sample time from which every later |q_d − q| is within `band`.
pub fn settling_time(t: &[f64], q: &[f64], target: f64, band: f64) -> Option<f64> {
    // Written so that a NaN sample counts as outside.
    let inside = |i: usize| (target - q[i]).abs() <= band;
    let outside = |i: usize| !inside(i);
    let n = t.len().min(q.len());
    if n == 0 || outside(n - 1) {
        return None;
    }
    let last_outside = (0..n).rev().find(|&i| outside(i));
    Some(match last_outside {
        None => t[0],
        Some(i) => t[i + 1],
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn samples<'a>(t: &'a [f64], q: &'a [f64], tau: &'a [f64], target: f64) -> JointSamples<'a> {
        JointSamples {
            t,
            q,
            tau_cmd: tau,
            target,
            torque_limit: 10.0,
            dt: 0.1,
        }
    }

    #[test]
    fn hand_computed_response() {
        // A step from 0 to 1 that overshoots to 1.05 and settles at 0.99.
        let t = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6];
        let q = [0.0, 0.05, 0.5, 0.95, 1.05, 1.01, 0.99];
        let tau = [12.0, -3.0, 0.0, 1.0, -11.0, 0.0, 0.0];
        let m = joint_metrics(samples(&t, &q, &tau, 1.0));
        assert_eq!(m.settling_time_s, Some(0.5));
        assert_relative_eq!(m.overshoot_pct, 5.0, epsilon = 1e-9);
        // 10 % first reached at 0.2 (0.5), 90 % at 0.3 (0.95).
        assert_relative_eq!(m.rise_time_s.unwrap(), 0.1, epsilon = 1e-12);
        assert_relative_eq!(m.final_error_rad, 0.01, epsilon = 1e-12);
        let iae: f64 = q.iter().map(|q: &f64| (1.0 - q).abs()).sum::<f64>() * 0.1;
        assert_relative_eq!(m.iae, iae, epsilon = 1e-12);
        assert_eq!(m.max_abs_torque_cmd_nm, 12.0);
        assert_eq!(m.saturated_steps, 2);
    }

    #[test]
    fn last_sample_outside_band_is_not_settled() {
        let t = [0.0, 0.1, 0.2];
        let q = [0.0, 1.0, 0.9];
        assert_eq!(settling_time(&t, &q, 1.0, 0.02), None);
    }

    #[test]
    fn negative_step_is_scored_by_its_magnitude() {
        let t = [0.0, 0.1, 0.2, 0.3];
        let q = [1.0, 0.5, -0.1, 0.0];
        let m = joint_metrics(samples(&t, &q, &[0.0; 4], 0.0));
        assert_relative_eq!(m.overshoot_pct, 10.0, epsilon = 1e-9);
        assert_eq!(m.settling_time_s, Some(0.3));
    }

    #[test]
    fn nan_sample_is_outside_the_band() {
        let t = [0.0, 0.1];
        let q = [0.0, f64::NAN];
        assert_eq!(settling_time(&t, &q, 1.0, 0.02), None);
    }

    proptest::proptest! {
        #[test]
        fn settled_suffix_stays_in_band(q in proptest::collection::vec(-2.0f64..2.0, 1..60)) {
            let t: Vec<f64> = (0..q.len()).map(|i| i as f64 * 0.01).collect();
            if let Some(ts) = settling_time(&t, &q, 1.0, 0.1) {
                for (ti, qi) in t.iter().zip(&q) {
                    if *ti >= ts { proptest::prop_assert!((1.0 - qi).abs() <= 0.1); }
                }
                // Minimal: the sample just before is outside (or it is the first).
                let i = t.iter().position(|&x| x == ts).unwrap();
                if i > 0 { proptest::prop_assert!((1.0 - q[i - 1]).abs() > 0.1); }
            }
        }
    }

    /// The batch scoring `joint_metrics` did before it went online: each
    /// metric from the whole slices (the reference for `JointScore`).
    fn batch(s: JointSamples<'_>) -> JointMetrics {
        let n = s.t.len().min(s.q.len());
        let q0 = s.q.first().copied().unwrap_or(f64::NAN);
        let step = s.target - q0;
        let amplitude = step.abs();
        let direction = if step >= 0.0 { 1.0 } else { -1.0 };
        let band = SETTLING_BAND * amplitude;
        let settling_time_s = settling_time(&s.t[..n], &s.q[..n], s.target, band);
        let overshoot = s.q[..n]
            .iter()
            .map(|&q| (q - s.target) * direction)
            .fold(0.0_f64, f64::max);
        let progress = |q: f64| (q - q0) * direction / amplitude;
        let first_reaching = |fraction: f64| {
            (0..n)
                .find(|&i| amplitude > 0.0 && progress(s.q[i]) >= fraction)
                .map(|i| s.t[i])
        };
        JointMetrics {
            settling_time_s,
            overshoot_pct: if amplitude > 0.0 {
                100.0 * overshoot / amplitude
            } else {
                0.0
            },
            rise_time_s: match (first_reaching(0.1), first_reaching(0.9)) {
                (Some(t10), Some(t90)) => Some(t90 - t10),
                _ => None,
            },
            final_error_rad: s.q[..n].last().map_or(f64::NAN, |&q| s.target - q),
            iae: s.q[..n].iter().map(|&q| (s.target - q).abs()).sum::<f64>() * s.dt,
            max_abs_torque_cmd_nm: s.tau_cmd.iter().map(|t| t.abs()).fold(0.0_f64, f64::max),
            saturated_steps: s
                .tau_cmd
                .iter()
                .filter(|t| t.abs() > s.torque_limit)
                .count() as u64,
        }
    }

    fn same(a: &JointMetrics, b: &JointMetrics) -> bool {
        let f = |x: f64| x.to_bits();
        a.settling_time_s.map(f) == b.settling_time_s.map(f)
            && f(a.overshoot_pct) == f(b.overshoot_pct)
            && a.rise_time_s.map(f) == b.rise_time_s.map(f)
            && f(a.final_error_rad) == f(b.final_error_rad)
            && f(a.iae) == f(b.iae)
            && f(a.max_abs_torque_cmd_nm) == f(b.max_abs_torque_cmd_nm)
            && a.saturated_steps == b.saturated_steps
    }

    #[test]
    fn online_scoring_of_nothing_and_of_nan_is_the_batch_scoring() {
        for (t, q) in [
            (vec![], vec![]),
            (vec![0.0, 0.1], vec![f64::NAN, 0.5]),
            (vec![0.0, 0.1, 0.2], vec![0.0, f64::NAN, 1.0]),
            (vec![0.0, 0.1], vec![1.0, 1.0]),
        ] {
            let s = samples(&t, &q, &[], 1.0);
            assert!(same(&joint_metrics(s), &batch(s)), "{q:?}");
        }
    }

    proptest::proptest! {
        /// Scored online, bit for bit what the whole slices give.
        #[test]
        fn online_scoring_is_the_batch_scoring_bit_for_bit(
            q in proptest::collection::vec(-2.0f64..2.0, 0..300),
            tau in proptest::collection::vec(-20.0f64..20.0, 0..300),
            target in -1.5f64..1.5,
        ) {
            let t: Vec<f64> = (0..q.len()).map(|i| i as f64 * 1e-3).collect();
            let s = samples(&t, &q, &tau, target);
            let (online, whole) = (joint_metrics(s), batch(s));
            proptest::prop_assert!(same(&online, &whole), "{:?} != {:?}", online, whole);
        }

        /// The same for responses that settle (and overshoot, and wobble
        /// in and out of the band).
        #[test]
        fn online_scoring_of_settling_responses_is_the_batch_scoring(
            q0 in -1.0f64..1.0,
            target in -1.5f64..1.5,
            decay in 5.0f64..100.0,
            wobble in 0.0f64..0.05,
            n in 1usize..600,
        ) {
            let t: Vec<f64> = (0..n).map(|i| i as f64 * 1e-3).collect();
            let q: Vec<f64> = (0..n)
                .map(|i| {
                    let x = i as f64;
                    target
                        + (q0 - target) * (-x / decay).exp() * (x / 7.0).cos()
                        + wobble * (x * 1.3).sin() * (-x / 200.0).exp()
                })
                .collect();
            let tau: Vec<f64> = q.iter().map(|q| 30.0 * (target - q)).collect();
            let s = samples(&t, &q, &tau, target);
            let (online, whole) = (joint_metrics(s), batch(s));
            proptest::prop_assert!(same(&online, &whole), "{:?} != {:?}", online, whole);
        }
    }
}
