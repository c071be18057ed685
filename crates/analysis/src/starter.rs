//! A first task and PD gains for an arm of one's own, from its chain alone
//! (`npd robot FILE.urdf --write-config`): somewhere to start before
//! `npd tune`.
//!
//! Each joint, its gravity compensated (eq. (10)) and the others held, is
//! M_jj q̈_j = k_p e_j − k_d q̇_j with e = q_d − q: a mass on a spring and a
//! damper, M_jj the diagonal of M(q₀). The gains make it critically damped at a natural
//! frequency ω_j: k_p = M_jj ω_j², k_d = 2 M_jj ω_j (ζ = 1). ω_j is the
//! asked-for ω, lowered where the step's first torque k_p |Δq| would take
//! more than half of what the joint's torque limit leaves after G_j(q₀).
//! Pure: computes numbers.

use npd_robot::{Chain, JointKind, Workspace};

/// A step of this many rad on each revolute joint, m on a prismatic one.
pub const STEP_RAD: f64 = 0.2;
/// The step of a prismatic joint, m.
pub const STEP_M: f64 = 0.05;

/// The task and the gains, one value per joint of the chain.
#[derive(Debug, Clone, PartialEq)]
pub struct Starter {
    /// q(0), the pose asked for.
    pub initial: Vec<f64>,
    /// q_d: each joint moved by its step, within its limits.
    pub target: Vec<f64>,
    /// k_p, N·m/rad.
    pub kp: Vec<f64>,
    /// k_d, N·m·s/rad.
    pub kd: Vec<f64>,
    /// The natural frequency each joint got, rad/s.
    pub omega: Vec<f64>,
}

/// Why an arm gets no starter.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StarterError {
    /// Gravity alone takes the joint's whole torque limit at q₀.
    #[error(
        "joint `{joint}` needs {needed:.1} N m to hold itself at this pose, and its limit is {limit:.1} N m; start from another pose (--at)"
    )]
    CannotHold {
        /// The joint.
        joint: String,
        /// |G_j(q₀)|.
        needed: f64,
        /// Its effort limit.
        limit: f64,
    },
}

/// The starter for `chain` from the pose `q0` (one value per joint,
/// within the limits), with natural frequencies of at most `omega` rad/s.
pub fn starter(chain: &Chain, q0: &[f64], omega: f64) -> Result<Starter, StarterError> {
    let mut w = Workspace::new(chain);
    let gravity = chain.gravity_torques(&mut w, q0).to_vec();
    let m = chain.mass_matrix(&mut w, q0);
    let mut s = Starter {
        initial: q0.to_vec(),
        target: Vec::new(),
        kp: Vec::new(),
        kd: Vec::new(),
        omega: Vec::new(),
    };
    for (j, joint) in chain.joints.iter().enumerate() {
        let limit = joint.limits.effort;
        let spare = limit - gravity[j].abs();
        if spare <= 0.0 {
            return Err(StarterError::CannotHold {
                joint: joint.name.clone(),
                needed: gravity[j].abs(),
                limit,
            });
        }
        let target = stepped(q0[j], joint.kind, joint.limits.lower, joint.limits.upper);
        let inertia = m[(j, j)];
        let step = (target - q0[j]).abs().max(f64::MIN_POSITIVE);
        let w_j = omega.min((0.5 * spare / (inertia * step)).sqrt());
        s.target.push(target);
        s.kp.push(inertia * w_j * w_j);
        s.kd.push(2.0 * inertia * w_j);
        s.omega.push(w_j);
    }
    Ok(s)
}

/// `q` moved by the joint's step: up, or down where up leaves the limits,
/// or to the nearer limit where neither fits.
fn stepped(q: f64, kind: JointKind, lower: f64, upper: f64) -> f64 {
    let step = match kind {
        JointKind::Revolute => STEP_RAD,
        JointKind::Prismatic => STEP_M,
    };
    if q + step <= upper {
        q + step
    } else if q - step >= lower {
        q - step
    } else if upper - q >= q - lower {
        upper
    } else {
        lower
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_arm_gets_critically_damped_gains_from_its_inertia() {
        // M_11(q = 0) = (m1 + m2) l1² + m2 l2² + 2 m2 l1 l2 cos q2 = 13 + 3 + 6
        // = 22 kg m², M_22 = m2 l2² = 3 kg m² (section 4, l = 1 m), worked
        // out by hand; G(0) = ((m1 + m2) g l1 + m2 g l2, m2 g l2) with g = 9.8.
        // Joint 1: (2000 − 156.8) / 2 / (22 × 0.2) = 209 ≥ ω² = 100.
        let mut chain = Chain::planar_two_link([10.0, 3.0], [1.0, 1.0], 9.8);
        for (j, limit) in chain.joints.iter_mut().zip([2000.0, 500.0]) {
            j.limits.effort = limit;
        }
        let s = starter(&chain, &[0.0, 0.0], 10.0).unwrap();
        assert_eq!(s.target, [0.2, 0.2]);
        assert!((s.kp[0] - 2200.0).abs() < 1e-9, "{:?}", s.kp);
        assert!((s.kd[0] - 440.0).abs() < 1e-9, "{:?}", s.kd);
        // Joint 2: 500 − 29.4 N m spare, half of it over a 0.2 rad step
        // allows k_p = 1176.5, above 3 × 10² = 300: ω stays 10.
        assert!((s.kp[1] - 300.0).abs() < 1e-9, "{:?}", s.kp);
        // With 40 N m, joint 2 has (40 − 29.4) / 2 / 0.2 = 26.5 N m/rad.
        chain.joints[1].limits.effort = 40.0;
        let s = starter(&chain, &[0.0, 0.0], 10.0).unwrap();
        assert!((s.kp[1] - 26.5).abs() < 1e-9, "{:?}", s.kp);
        assert!((s.kd[1] - 2.0 * (3.0 * 26.5_f64).sqrt()).abs() < 1e-9);
        // With 20 N m it cannot hold itself.
        chain.joints[1].limits.effort = 20.0;
        let e = starter(&chain, &[0.0, 0.0], 10.0).unwrap_err();
        assert!(
            e.to_string().contains("joint `joint2` needs 29.4 N m"),
            "{e}"
        );
    }

    #[test]
    fn a_step_stays_within_the_limits() {
        let r = JointKind::Revolute;
        assert_eq!(stepped(0.0, r, -1.0, 1.0), 0.2);
        assert_eq!(stepped(0.9, r, -1.0, 1.0), 0.7);
        assert_eq!(stepped(0.0, r, -0.05, 0.1), 0.1);
        assert_eq!(stepped(0.0, JointKind::Prismatic, 0.0, 0.04), 0.04);
        assert_eq!(stepped(0.0, r, f64::NEG_INFINITY, f64::INFINITY), 0.2);
    }
}
