//! [`ArmPlant`]: the plant of a config, whichever arm it is: the paper's
//! two links in closed form ([`Plant`]) or a serial chain by ABA
//! ([`SerialPlant`]), behind one interface of per-joint slices. The paper's
//! arm keeps its closed form, so its runs stay bit for bit.

use nalgebra::Vector2;
use npd_model::JointVec;

use crate::dynamics::Plant;
use crate::serial::SerialPlant;

/// What one control period applied: the torque after saturation and the
/// saturated joints (bit j for joint j).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Applied {
    /// Torque applied over the period, N·m.
    pub tau: JointVec,
    /// Bit j set when joint j was clamped to its limit.
    pub saturated: u32,
}

/// The simulated arm of a config.
#[derive(Debug, Clone)]
pub enum ArmPlant {
    /// Section 4's two-link arm, closed form.
    Paper(Plant),
    /// Any serial arm (a URDF's).
    Serial(Box<SerialPlant>),
}

impl ArmPlant {
    /// Number of joints.
    pub fn dof(&self) -> usize {
        match self {
            ArmPlant::Paper(_) => 2,
            ArmPlant::Serial(p) => p.model().dof(),
        }
    }

    /// Joint positions q, rad.
    pub fn q(&self) -> JointVec {
        match self {
            ArmPlant::Paper(p) => p.q().into(),
            ArmPlant::Serial(p) => JointVec::try_from_slice(p.q()).expect("dof ≤ MAX_JOINTS"),
        }
    }

    /// Joint velocities q̇, rad/s.
    pub fn dq(&self) -> JointVec {
        match self {
            ArmPlant::Paper(p) => p.dq().into(),
            ArmPlant::Serial(p) => JointVec::try_from_slice(p.dq()).expect("dof ≤ MAX_JOINTS"),
        }
    }

    /// The actuator limits τ_max, N·m.
    pub fn torque_limits(&self) -> JointVec {
        match self {
            ArmPlant::Paper(p) => p.model().torque_limits.into(),
            ArmPlant::Serial(p) => {
                JointVec::try_from_slice(&p.model().torque_limits).expect("dof ≤ MAX_JOINTS")
            }
        }
    }

    /// Puts the arm at (q, q̇) (one value per joint): where a log that
    /// misses steps takes up again. Integration depends on nothing else.
    pub fn set_state(&mut self, q: &[f64], dq: &[f64]) {
        match self {
            ArmPlant::Paper(p) => p.set_state(Vector2::new(q[0], q[1]), Vector2::new(dq[0], dq[1])),
            ArmPlant::Serial(p) => p.set_state(q, dq),
        }
    }

    /// True while q and q̇ are finite.
    pub fn state_is_finite(&self) -> bool {
        match self {
            ArmPlant::Paper(p) => p.state_is_finite(),
            ArmPlant::Serial(p) => p.state_is_finite(),
        }
    }

    /// Applies `tau_cmd` (one value per joint, saturated here) over one
    /// control period. No allocation.
    pub fn step(&mut self, tau_cmd: &[f64]) -> Applied {
        match self {
            ArmPlant::Paper(p) => {
                let out = p.step(&Vector2::new(tau_cmd[0], tau_cmd[1]));
                let bits = out.saturated[0] as u32 | (out.saturated[1] as u32) << 1;
                Applied {
                    tau: out.tau_applied.into(),
                    saturated: bits,
                }
            }
            ArmPlant::Serial(p) => {
                let saturated = p.step(tau_cmd);
                Applied {
                    tau: JointVec::try_from_slice(p.tau_applied()).expect("dof ≤ MAX_JOINTS"),
                    saturated,
                }
            }
        }
    }
}

impl ArmPlant {
    /// The plant a config asks for, at its initial state: `chain` is the
    /// config's [`npd_model::config::robot_chain`], `None` for the paper's
    /// arm.
    ///
    /// # Panics
    /// For a URDF config without its chain (a programming error).
    pub fn of_config(c: &npd_model::Config, chain: Option<npd_robot::Chain>) -> ArmPlant {
        match (c.robot.arm, chain) {
            (npd_model::config::ArmModel::Paper(_), _) => ArmPlant::paper(c),
            (npd_model::config::ArmModel::Urdf { .. }, Some(chain)) => ArmPlant::serial(c, chain),
            (npd_model::config::ArmModel::Urdf { .. }, None) => {
                panic!("a URDF config's plant needs its chain")
            }
        }
    }

    /// The paper's arm of a config, at its initial state.
    pub fn paper(c: &npd_model::Config) -> ArmPlant {
        ArmPlant::Paper(Plant::from_config(c))
    }

    /// A serial arm: `chain` with the config's limits, friction,
    /// disturbance and `mass_scale` (one per joint of the chain), at its
    /// initial state.
    pub fn serial(c: &npd_model::Config, chain: npd_robot::Chain) -> ArmPlant {
        let r = &c.robot;
        let chain = chain.with_mass_scale(&r.mass_scale);
        let model = crate::serial::SerialModel {
            viscous: r.viscous_friction.to_vec(),
            coulomb: r.coulomb_friction_nm.to_vec(),
            disturbance: r.disturbance_amplitude_nm.to_vec(),
            torque_limits: r.torque_limits_nm.to_vec(),
            chain,
        };
        ArmPlant::Serial(Box::new(SerialPlant::new(
            model,
            &c.initial_q,
            &c.initial_dq,
            c.loop_.period_s(),
            c.loop_.integrator_substeps,
        )))
    }
}
