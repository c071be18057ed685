//! The [`ControlLaw`] trait: what `npd sim`, `npd tune`, the batched
//! simulator and the controller process call, for the built-in laws and for
//! a law of your own alike.

use npd_model::JointVec;

/// A control law's output for one step, one entry per joint in the chain's
/// order. Only `tau_cmd` drives the arm; `kp`, `kd` and `e` are logged.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    /// Commanded torque before saturation, N·m.
    pub tau_cmd: JointVec,
    /// Proportional gain in force, k_p(e) for NPD.
    pub kp: JointVec,
    /// Derivative gain in force, k_d(e) for NPD.
    pub kd: JointVec,
    /// Position error e = q_d − q, rad.
    pub e: JointVec,
}

impl ControlOutput {
    /// All zeros, for `n` joints.
    pub fn zeros(n: usize) -> ControlOutput {
        let z = JointVec::zeros(n);
        ControlOutput {
            tau_cmd: z,
            kp: z,
            kd: z,
            e: z,
        }
    }
}

/// A control law: one torque per measured state. Called once per control
/// period on the loop's hot path, so it must not block, and should not
/// allocate.
pub trait ControlLaw {
    /// The torque command (before saturation) for state (q, q̇) at simulated
    /// time `t` (s). `q` and `dq` have one entry per joint; so must the
    /// output.
    fn compute(&mut self, t: f64, q: &[f64], dq: &[f64]) -> ControlOutput;

    /// Name in the controller's summary.
    fn name(&self) -> &str {
        "custom"
    }
}
