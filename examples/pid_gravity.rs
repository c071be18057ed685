//! A controller of your own in Rust: PID with gravity compensation,
//!
//! ```text
//! τ = K_p e + K_i Σ e Δt − K_d q̇ + G(q),   e = q_d − q,
//! ```
//!
//! the paper's PD of eqs. (9)-(10) plus an integral term that removes the
//! steady-state error the unmodelled friction and disturbance leave; the
//! sum runs over the periods with |e_j| < [`INTEGRAL_BAND_RAD`]. One
//! `compute`; [`main_with`] makes it a whole controller process. K_p, K_d,
//! the target and the gravity model come from the run's config (a PD
//! config); K_i is [`KI`].
//!
//! ```text
//! cargo build --release --example pid_gravity
//! npd run configs/paper-pd.toml --controller-cmd target/release/examples/pid_gravity
//! ```

use anyhow::bail;
use npd_control::{ControlLaw, ControlOutput, GravityModel};
use npd_model::config::ControlLawConfig;
use npd_model::{Config, JointVec};
use npd_nodes::control::main_with;
use npd_robot::Chain;

/// Integral gains of the paper's arm, N·m/(rad·s).
pub const KI: [f64; 2] = [300.0, 60.0];

/// Integral gains of any other arm, as a fraction of K_p, 1/s.
pub const KI_PER_KP: f64 = 0.5;

/// The integral only runs within this error band, rad (integral
/// separation): integrating the large error of the rise would wind it up
/// and overshoot.
pub const INTEGRAL_BAND_RAD: f64 = 0.05;

/// The law: per-joint PID with integral separation, plus G(q) of the
/// controller's own model, for any number of joints.
pub struct PidGravity {
    kp: JointVec,
    ki: JointVec,
    kd: JointVec,
    target: JointVec,
    model: GravityModel,
    period_s: f64,
    /// Σ e Δt over the states answered so far inside the band, this one included.
    integral: JointVec,
}

impl ControlLaw for PidGravity {
    fn compute(&mut self, _t: f64, q: &[f64], dq: &[f64]) -> ControlOutput {
        let g = self.model.gravity(q);
        let mut out = ControlOutput::zeros(q.len());
        for j in 0..q.len() {
            let e = self.target[j] - q[j];
            if e.abs() < INTEGRAL_BAND_RAD {
                self.integral[j] += e * self.period_s;
            }
            out.tau_cmd[j] =
                self.kp[j] * e + self.ki[j] * self.integral[j] - self.kd[j] * dq[j] + g[j];
            out.e[j] = e;
        }
        out.kp = self.kp;
        out.kd = self.kd;
        out
    }

    fn name(&self) -> &str {
        "pid_gravity"
    }
}

/// The law for a run's validated config (a PD config: K_p, K_d, target,
/// gravity model) and, for a URDF arm, its chain (G(q) by RNEA on it);
/// also what `npd_sim::simulate_law` takes offline.
pub fn law(cfg: &Config, chain: Option<Chain>) -> anyhow::Result<PidGravity> {
    let ControlLawConfig::Pd { kp, kd } = cfg.controller.law else {
        bail!("pid_gravity takes K_p and K_d from a PD config ([controller] kind = \"pd\")");
    };
    let ki = if kp.len() == 2 {
        JointVec::from(KI)
    } else {
        kp.map(|k| k * KI_PER_KP)
    };
    Ok(PidGravity {
        kp,
        ki,
        kd,
        target: cfg.target_q,
        model: GravityModel::of_config(&cfg.controller.gravity_model, chain)?,
        period_s: cfg.loop_.period_s(),
        integral: JointVec::zeros(kp.len()),
    })
}

fn main() -> std::process::ExitCode {
    main_with("pid_gravity", law)
}
