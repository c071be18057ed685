//! A first task and PD gains for an arm of one's own, from its chain alone
//! (`npd robot FILE.urdf --write-config`): somewhere to start before
//! `npd tune`.
//!
//! Each joint, its gravity compensated (eq. (10)) and the others held, is
//! M_jj q̈_j = k_p e_j − (k_d + b_j) q̇_j − c_j sign(q̇_j) with e = q_d − q: a
//! mass on a spring and a damper, M_jj the diagonal of M(q₀), b_j and c_j
//! the joint's viscous and Coulomb friction (the URDF's `<dynamics>`). The
//! gains:
//! - k_p = M_jj ω², or more where the Coulomb friction would hold the joint
//!   more than 1 % of its step from the target (c_j / k_p ≤ 0.01 |Δq|), but
//!   never so much that the step's first torque k_p |Δq| takes more than
//!   half of what the torque limit leaves after G_j(q₀);
//! - k_d = 2 √(k_p M_jj) − b_j (critical damping with the joint's own, and
//!   0 where that alone is more).
//!
//! The integration must be stable too: viscous friction over an inertia is
//! a decay rate the RK4 substeps of one period must resolve, so the
//! substeps are chosen from Σ_j b_j (M⁻¹)_jj, a bound on the largest rate.
//! Pure: computes numbers.

use nalgebra::DMatrix;
use npd_robot::{Chain, JointKind, Workspace};

/// A step of this many rad on each revolute joint.
pub const STEP_RAD: f64 = 0.2;
/// The step of a prismatic joint, m.
pub const STEP_M: f64 = 0.05;
/// The most RK4 substeps a config takes (`[loop] integrator_substeps`).
pub const MAX_SUBSTEPS: u32 = 1000;
/// The substeps a config gets where fewer would do.
pub const MIN_SUBSTEPS: u32 = 10;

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
    /// √(k_p / M_jj), rad/s.
    pub omega: Vec<f64>,
    /// RK4 substeps per period that integrate the arm's damping stably.
    pub substeps: u32,
    /// What the gains could not do, a line per joint.
    pub notes: Vec<String>,
}

/// Why an arm gets no starter.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StarterError {
    /// Gravity alone takes the joint's whole torque limit at q₀.
    #[error(
        "joint `{joint}` needs {needed:.3e} N m to hold itself at this pose, and its limit is {limit:.3e} N m; start from another pose (--at)"
    )]
    CannotHold {
        /// The joint.
        joint: String,
        /// |G_j(q₀)|.
        needed: f64,
        /// Its effort limit.
        limit: f64,
    },
    /// A joint the torque of whose actuator is not bounded: the config needs a limit.
    #[error(
        "joint `{0}` has no finite <limit effort>; give it one in the URDF (the plant saturates at it)"
    )]
    NoEffort(String),
    /// A joint that cannot step from q₀ (no room within its limits, or a
    /// position so large that q₀ + step is q₀).
    #[error(
        "joint `{0}` cannot take a step from {1} within its limits; start from another pose (--at)"
    )]
    NoStep(String, f64),
    /// The damping over the inertia decays faster than the most substeps
    /// can follow at this rate.
    #[error(
        "the arm's viscous friction over its inertia (a decay rate of {rate:.3e}/s, joint `{joint}` the largest) needs more than {MAX_SUBSTEPS} RK4 substeps per period of {period_s} s"
    )]
    TooStiff {
        /// Σ_j b_j (M⁻¹)_jj, 1/s.
        rate: f64,
        /// The joint of the largest b_j (M⁻¹)_jj.
        joint: String,
        /// The control period, s.
        period_s: f64,
    },
}

/// The starter for `chain` from the pose `q0` (one value per joint,
/// within the limits), with natural frequencies of about `omega` rad/s, for
/// a loop of period `period_s`.
pub fn starter(
    chain: &Chain,
    q0: &[f64],
    omega: f64,
    period_s: f64,
) -> Result<Starter, StarterError> {
    let mut w = Workspace::new(chain);
    let gravity = chain.gravity_torques(&mut w, q0).to_vec();
    let m = chain.mass_matrix(&mut w, q0).clone();
    let mut s = Starter {
        initial: q0.to_vec(),
        target: Vec::new(),
        kp: Vec::new(),
        kd: Vec::new(),
        omega: Vec::new(),
        substeps: substeps(chain, &m, period_s)?,
        notes: Vec::new(),
    };
    // A controller held over a period h samples a joint of natural
    // frequency ω well only while ω h is small: at most 0.5.
    let fastest = 0.5 / period_s;
    for (j, joint) in chain.joints.iter().enumerate() {
        let l = &joint.limits;
        if !l.effort.is_finite() {
            return Err(StarterError::NoEffort(joint.name.clone()));
        }
        let spare = l.effort - gravity[j].abs();
        if spare <= 0.0 {
            return Err(StarterError::CannotHold {
                joint: joint.name.clone(),
                needed: gravity[j].abs(),
                limit: l.effort,
            });
        }
        let target = stepped(q0[j], joint.kind, l.range());
        let inertia = m[(j, j)];
        let step = (target - q0[j]).abs();
        if step.is_nan() || step <= 0.0 {
            return Err(StarterError::NoStep(joint.name.clone(), q0[j]));
        }
        let most = (0.5 * spare / step).min(inertia * fastest * fastest);
        let kp = (inertia * omega * omega)
            .max(l.friction / (0.01 * step))
            .min(most);
        if l.friction / kp > 0.02 * step {
            s.notes.push(format!(
                "joint `{}`: its Coulomb friction of {} N m holds it up to {:.3e} of its {:.3e} step from the target (k_p is at its bound: the torque limit, or {:.0} Hz, the most the loop's period samples)",
                joint.name,
                l.friction,
                l.friction / kp,
                step,
                fastest / std::f64::consts::TAU
            ));
        }
        s.target.push(target);
        s.kp.push(kp);
        s.kd.push((2.0 * (kp * inertia).sqrt() - l.damping).max(0.0));
        s.omega.push((kp / inertia).sqrt());
    }
    if s.substeps > MANY_SUBSTEPS {
        s.notes.push(format!(
            "the arm's damping over its inertia needs {} RK4 substeps a period, and its physics may take longer than the period (npd run says so when it does)",
            s.substeps
        ));
    }
    Ok(s)
}

/// Substeps above which a period's physics is likely to outlast 1 ms: 100
/// RK4 substeps of the Panda take about 0.7 ms hot on this project's 2-core
/// VM (10 take 68 µs, docs/dynamics.md), and the loop runs them colder.
pub const MANY_SUBSTEPS: u32 = 100;

/// RK4 substeps that resolve the arm's viscous decay: h λ ≤ 1.39, half of
/// RK4's stability limit of 2.78 on the negative real axis, with λ bounded
/// by Σ_j b_j (M⁻¹)_jj, which is at least the largest eigenvalue of M⁻¹ B.
fn substeps(chain: &Chain, m: &DMatrix<f64>, period_s: f64) -> Result<u32, StarterError> {
    let inverse = m
        .clone()
        .try_inverse()
        .unwrap_or_else(|| m.map(|_| f64::INFINITY));
    let rates: Vec<f64> = (chain.joints.iter().enumerate())
        .map(|(j, joint)| joint.limits.damping * inverse[(j, j)])
        .collect();
    let rate: f64 = rates.iter().sum();
    let need = (period_s * rate / 1.39).ceil();
    if need <= f64::from(MAX_SUBSTEPS) {
        return Ok((need as u32).max(MIN_SUBSTEPS));
    }
    let largest = (0..rates.len())
        .max_by(|&a, &b| rates[a].total_cmp(&rates[b]))
        .unwrap_or(0);
    Err(StarterError::TooStiff {
        rate,
        joint: chain.joints[largest].name.clone(),
        period_s,
    })
}

/// `q` moved by the joint's step: up, or down where up leaves the limits,
/// or to the nearer limit where neither fits (`range` none: no limits).
fn stepped(q: f64, kind: JointKind, range: Option<(f64, f64)>) -> f64 {
    let step = match kind {
        JointKind::Revolute => STEP_RAD,
        JointKind::Prismatic => STEP_M,
    };
    let (lower, upper) = range.unwrap_or((f64::NEG_INFINITY, f64::INFINITY));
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

    /// The paper's arm (section 4, l = 1 m) with torque limits.
    fn paper(limits: [f64; 2]) -> Chain {
        let mut chain = Chain::planar_two_link([10.0, 3.0], [1.0, 1.0], 9.8);
        for (j, limit) in chain.joints.iter_mut().zip(limits) {
            j.limits.effort = limit;
        }
        chain
    }

    #[test]
    fn the_paper_arm_gets_critically_damped_gains_from_its_inertia() {
        // M_11(q = 0) = (m1 + m2) l1² + m2 l2² + 2 m2 l1 l2 cos q2 = 13 + 3 + 6
        // = 22 kg m², M_22 = m2 l2² = 3 kg m², worked out by hand; G(0) =
        // ((m1 + m2) g l1 + m2 g l2, m2 g l2) with g = 9.8.
        // Joint 1: (2000 − 156.8) / 2 / (22 × 0.2) = 209 ≥ ω² = 100.
        let mut chain = paper([2000.0, 500.0]);
        let s = starter(&chain, &[0.0, 0.0], 10.0, 1e-3).unwrap();
        assert_eq!(s.target, [0.2, 0.2]);
        assert_eq!(s.substeps, MIN_SUBSTEPS, "no damping");
        assert!((s.kp[0] - 2200.0).abs() < 1e-9, "{:?}", s.kp);
        assert!((s.kd[0] - 440.0).abs() < 1e-9, "{:?}", s.kd);
        // Joint 2: 500 − 29.4 N m spare, half of it over a 0.2 rad step
        // allows k_p = 1176.5, above 3 × 10² = 300: ω stays 10.
        assert!((s.kp[1] - 300.0).abs() < 1e-9, "{:?}", s.kp);
        // With 40 N m, joint 2 has (40 − 29.4) / 2 / 0.2 = 26.5 N m/rad.
        chain.joints[1].limits.effort = 40.0;
        let s = starter(&chain, &[0.0, 0.0], 10.0, 1e-3).unwrap();
        assert!((s.kp[1] - 26.5).abs() < 1e-9, "{:?}", s.kp);
        assert!((s.kd[1] - 2.0 * (3.0 * 26.5_f64).sqrt()).abs() < 1e-9);
        // With 20 N m it cannot hold itself.
        chain.joints[1].limits.effort = 20.0;
        let e = starter(&chain, &[0.0, 0.0], 10.0, 1e-3).unwrap_err();
        assert!(
            e.to_string().contains("joint `joint2` needs 2.940e1 N m"),
            "{e}"
        );
    }

    #[test]
    fn friction_raises_k_p_and_takes_its_share_of_the_damping() {
        // Joint 2: c = 1.2 N m needs k_p ≥ 1.2 / (0.01 × 0.2) = 600 > 300,
        // within its bound of 1176.5; b = 10 of the 2 √(600 × 3) = 84.85.
        let mut chain = paper([2000.0, 500.0]);
        chain.joints[1].limits.friction = 1.2;
        chain.joints[1].limits.damping = 10.0;
        let s = starter(&chain, &[0.0, 0.0], 10.0, 1e-3).unwrap();
        assert!((s.kp[1] - 600.0).abs() < 1e-9, "{:?}", s.kp);
        let kd = 2.0 * 1800.0_f64.sqrt() - 10.0;
        assert!((s.kd[1] - kd).abs() < 1e-9, "{:?}", s.kd);
        assert!(s.notes.is_empty(), "{:?}", s.notes);
        // c = 5 N m would need 2500, above the bound: noted.
        chain.joints[1].limits.friction = 5.0;
        let s = starter(&chain, &[0.0, 0.0], 10.0, 1e-3).unwrap();
        let bound = 0.5 * (500.0 - 3.0 * 9.8) / 0.2;
        assert!((s.kp[1] - bound).abs() < 1e-9, "{:?}", s.kp);
        assert_eq!(s.notes.len(), 1, "{:?}", s.notes);
        assert!(s.notes[0].contains("joint `joint2`"), "{:?}", s.notes);
    }

    #[test]
    fn damping_over_a_light_inertia_gets_the_substeps_it_needs() {
        // At q = 0, by hand: M = [[22, 6], [6, 3]] (M_12 = m2 l2² + m2 l1 l2
        // cos q2 = 6), det = 66 − 36 = 30, (M⁻¹)_11 = 3/30, (M⁻¹)_22 = 22/30.
        let mut chain = paper([1e6, 1e6]);
        for j in &mut chain.joints {
            j.limits.damping = 3000.0;
        }
        // λ = 3000 (0.1 + 22/30) = 2500/s; h = 1 ms: 2.5 / 1.39 → 2, so 10.
        let s = starter(&chain, &[0.0, 0.0], 10.0, 1e-3).unwrap();
        assert_eq!(s.substeps, MIN_SUBSTEPS);
        // At 0.1 s a period: 250 / 1.39 = 179.9 → 180, which is noted.
        let s = starter(&chain, &[0.0, 0.0], 10.0, 0.1).unwrap();
        assert_eq!(s.substeps, 180);
        assert!(
            s.notes.iter().any(|n| n.contains("needs 180 RK4 substeps")),
            "{:?}",
            s.notes
        );
        // At 1 s: 1799 > 1000.
        let e = starter(&chain, &[0.0, 0.0], 10.0, 1.0).unwrap_err();
        assert!(matches!(e, StarterError::TooStiff { .. }), "{e}");
    }

    #[test]
    fn a_light_joint_with_friction_stays_slow_enough_for_the_period() {
        // Joint 2 of 0.01 kg: c = 1 N m asks k_p = 1 / 0.002 = 500, ω = √(500
        // / 0.01) = 224 rad/s; at 10 ms a period the bound is 0.5 / 0.01 =
        // 50 rad/s: k_p = 0.01 × 50² = 25, and a note.
        let mut chain = Chain::planar_two_link([10.0, 0.01], [1.0, 1.0], 9.8);
        for j in &mut chain.joints {
            j.limits.effort = 1000.0;
        }
        chain.joints[1].limits.friction = 1.0;
        let s = starter(&chain, &[0.0, 0.0], 10.0, 0.01).unwrap();
        assert!((s.kp[1] - 25.0).abs() < 1e-9, "{:?}", s.kp);
        assert!((s.omega[1] - 50.0).abs() < 1e-9, "{:?}", s.omega);
        assert_eq!(s.notes.len(), 1, "{:?}", s.notes);
        // No finite effort, or no room to step: refused, naming the joint.
        chain.joints[1].limits.effort = f64::INFINITY;
        let e = starter(&chain, &[0.0, 0.0], 10.0, 1e-3).unwrap_err();
        assert_eq!(e, StarterError::NoEffort("joint2".into()));
        chain.joints[1].limits.effort = 1000.0;
        let e = starter(&chain, &[0.0, 1e17], 10.0, 1e-3).unwrap_err();
        assert_eq!(e, StarterError::NoStep("joint2".into(), 1e17));
    }

    #[test]
    fn a_step_stays_within_the_limits() {
        let r = JointKind::Revolute;
        assert_eq!(stepped(0.0, r, Some((-1.0, 1.0))), 0.2);
        assert_eq!(stepped(0.9, r, Some((-1.0, 1.0))), 0.7);
        assert_eq!(stepped(0.0, r, Some((-0.05, 0.1))), 0.1);
        assert_eq!(stepped(0.0, JointKind::Prismatic, Some((0.0, 0.04))), 0.04);
        assert_eq!(stepped(0.0, r, None), 0.2);
    }
}
