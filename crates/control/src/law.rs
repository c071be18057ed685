//! The [`ControlLaw`] trait: what `npd sim`, `npd tune`, the batched
//! simulator and the controller process call, for the built-in laws and for
//! a law of your own alike.

use nalgebra::Vector2;
use npd_model::config::JOINTS;

use crate::laws::{ControlOutput, Controller};

/// A control law: one torque per measured state. Called once per control
/// period on the loop's hot path, so it must not block, and should not
/// allocate.
pub trait ControlLaw {
    /// The torque command (before saturation) for state (q, q̇) at simulated
    /// time `t` (s); `kp`, `kd` and `e` of the output are only logged.
    fn compute(&mut self, t: f64, q: &Vector2<f64>, dq: &Vector2<f64>) -> ControlOutput<JOINTS>;

    /// Name in the controller's summary.
    fn name(&self) -> &str {
        "custom"
    }
}

impl ControlLaw for Controller {
    fn compute(&mut self, _t: f64, q: &Vector2<f64>, dq: &Vector2<f64>) -> ControlOutput<JOINTS> {
        Controller::compute(self, q, dq)
    }

    fn name(&self) -> &str {
        match self.law() {
            crate::laws::BuiltinLaw::Npd(_) => "npd",
            crate::laws::BuiltinLaw::Pd(_) => "pd",
        }
    }
}
