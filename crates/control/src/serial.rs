//! NPD (eq. 6) and PD (eqs. 9-10) with gravity compensation for a serial
//! arm of n joints, with per-joint gains and G(q) by RNEA on the
//! controller's own model of the arm (`npd-robot`). No allocation per step.

use npd_robot::{Chain, Workspace};

/// Eq. (6) for one joint, with eqs. (3)-(4): k_p = a_p + b_p e²,
/// k_d = a_d / (ε + e²), τ = k_p e − k_d q̇ + g. Returns (τ, k_p, k_d).
/// The two-joint law of [`crate::laws::npd_torque`] is the same arithmetic.
pub fn npd_joint(
    ap: f64,
    bp: f64,
    ad: f64,
    epsilon: f64,
    e: f64,
    dq: f64,
    g: f64,
) -> (f64, f64, f64) {
    let e2 = e * e;
    let kp = ap + bp * e2;
    let kd = ad / (epsilon + e2);
    (kp * e - kd * dq + g, kp, kd)
}

/// A built-in law's per-joint gains.
#[derive(Debug, Clone, PartialEq)]
pub enum SerialLaw {
    /// Eq. (6): a_p, b_p, a_d per joint and ε.
    Npd {
        /// a_p of eq. (3).
        ap: Vec<f64>,
        /// b_p of eq. (3).
        bp: Vec<f64>,
        /// a_d of eq. (4).
        ad: Vec<f64>,
        /// ε of eq. (4).
        epsilon: f64,
    },
    /// Eqs. (9)-(10): k_p, k_d per joint.
    Pd {
        /// k_p.
        kp: Vec<f64>,
        /// k_d.
        kd: Vec<f64>,
    },
}

impl SerialLaw {
    fn dof(&self) -> usize {
        match self {
            SerialLaw::Npd { ap, .. } => ap.len(),
            SerialLaw::Pd { kp, .. } => kp.len(),
        }
    }
}

/// One step's output, per joint.
#[derive(Debug, Clone, PartialEq)]
pub struct SerialOutput {
    /// Commanded torque before saturation.
    pub tau_cmd: Vec<f64>,
    /// Proportional gain in force, k_p(e) for NPD.
    pub kp: Vec<f64>,
    /// Derivative gain in force, k_d(e) for NPD.
    pub kd: Vec<f64>,
    /// Position error e = q_d − q.
    pub e: Vec<f64>,
}

/// A set-point controller of a serial arm: a law, a target, and the
/// controller's model of the arm for G(q).
#[derive(Debug, Clone)]
pub struct SerialController {
    law: SerialLaw,
    target: Vec<f64>,
    model: Chain,
    w: Workspace,
    out: SerialOutput,
}

impl SerialController {
    /// A controller driving `model`'s joints to `target`. Panics if the
    /// gains, the target and the model disagree on the number of joints
    /// (a validated config never does).
    pub fn new(law: SerialLaw, target: &[f64], model: Chain) -> SerialController {
        let n = model.dof();
        assert!(
            law.dof() == n && target.len() == n,
            "gains, target and model have one entry per joint"
        );
        let zeros = vec![0.0; n];
        SerialController {
            law,
            target: target.to_vec(),
            w: Workspace::new(&model),
            model,
            out: SerialOutput {
                tau_cmd: zeros.clone(),
                kp: zeros.clone(),
                kd: zeros.clone(),
                e: zeros,
            },
        }
    }

    /// The law in use.
    pub fn law(&self) -> &SerialLaw {
        &self.law
    }

    /// Torque command for the measured state (q, q̇).
    pub fn compute(&mut self, q: &[f64], dq: &[f64]) -> &SerialOutput {
        let g = self.model.gravity_torques(&mut self.w, q);
        let out = &mut self.out;
        for j in 0..self.target.len() {
            let e = self.target[j] - q[j];
            let (tau, kp, kd) = match &self.law {
                SerialLaw::Npd {
                    ap,
                    bp,
                    ad,
                    epsilon,
                } => npd_joint(ap[j], bp[j], ad[j], *epsilon, e, dq[j], g[j]),
                SerialLaw::Pd { kp, kd } => (kp[j] * e - kd[j] * dq[j] + g[j], kp[j], kd[j]),
            };
            (out.tau_cmd[j], out.kp[j], out.kd[j], out.e[j]) = (tau, kp, kd, e);
        }
        &self.out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::laws::{BuiltinLaw, Controller, NpdGains, PdGains};
    use nalgebra::Vector2;
    use npd_model::Arm;
    use proptest::prelude::*;

    fn paper_chain(g: f64) -> Chain {
        Chain::planar_two_link([10.0, 3.0], [1.1, 0.8], g)
    }

    fn table_1_npd() -> SerialLaw {
        SerialLaw::Npd {
            ap: vec![90.0, 20.0],
            bp: vec![560.0, 950.0],
            ad: vec![14.0, 0.6],
            epsilon: 0.001,
        }
    }

    fn two_joint(law: &SerialLaw) -> BuiltinLaw {
        match law {
            SerialLaw::Npd {
                ap,
                bp,
                ad,
                epsilon,
            } => BuiltinLaw::Npd(NpdGains {
                ap: Vector2::from_column_slice(ap),
                bp: Vector2::from_column_slice(bp),
                ad: Vector2::from_column_slice(ad),
                epsilon: *epsilon,
            }),
            SerialLaw::Pd { kp, kd } => BuiltinLaw::Pd(PdGains {
                kp: Vector2::from_column_slice(kp),
                kd: Vector2::from_column_slice(kd),
            }),
        }
    }

    proptest! {
        #[test]
        fn on_the_paper_arm_it_is_the_two_joint_controller(
            q1 in -3.2f64..3.2, q2 in -3.2f64..3.2, v1 in -5.0f64..5.0, v2 in -5.0f64..5.0, npd in proptest::bool::ANY
        ) {
            let law = if npd { table_1_npd() } else { SerialLaw::Pd { kp: vec![460.0, 115.0], kd: vec![160.0, 28.0] } };
            let target = [1.0, 1.5];
            let (q, dq) = ([q1, q2], [v1, v2]);
            // Without gravity the law is the same arithmetic: equal bits.
            let zero_g = Arm::new(&npd_model::config::ArmParams { masses_kg: [10.0, 3.0], lengths_m: [1.1, 0.8], gravity_mps2: 0.0 });
            let two = Controller::new(two_joint(&law), target.into(), zero_g).compute(&q.into(), &dq.into());
            let mut n = SerialController::new(law.clone(), &target, paper_chain(0.0));
            let out = n.compute(&q, &dq).clone();
            prop_assert_eq!(out.tau_cmd.as_slice(), two.tau_cmd.as_slice());
            prop_assert_eq!(out.kd.as_slice(), two.kd.as_slice());
            prop_assert_eq!(out.e.as_slice(), two.e.as_slice());
            // With gravity, G by RNEA against section 4's closed form.
            let two = Controller::new(two_joint(&law), target.into(), Arm::paper()).compute(&q.into(), &dq.into());
            let mut n = SerialController::new(law, &target, paper_chain(9.8));
            let out = n.compute(&q, &dq);
            for j in 0..2 {
                prop_assert!((out.tau_cmd[j] - two.tau_cmd[j]).abs() <= 1e-12 * two.tau_cmd[j].abs().max(1.0));
            }
        }
    }
}
