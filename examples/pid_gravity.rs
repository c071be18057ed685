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
use nalgebra::Vector2;
use npd_control::ControlLaw;
use npd_control::ControlOutput;
use npd_model::config::ControlLawConfig;
use npd_model::{Arm, Config};
use npd_nodes::control::main_with;

/// Integral gains, N·m/(rad·s).
pub const KI: [f64; 2] = [300.0, 60.0];

/// The integral only runs within this error band, rad (integral
/// separation): integrating the large error of the rise would wind it up
/// and overshoot.
pub const INTEGRAL_BAND_RAD: f64 = 0.05;

/// The law: per-joint PID with integral separation, plus G(q) of the
/// controller's own model.
pub struct PidGravity {
    kp: Vector2<f64>,
    ki: Vector2<f64>,
    kd: Vector2<f64>,
    target: Vector2<f64>,
    model: Arm,
    period_s: f64,
    /// Σ e Δt over the states answered so far inside the band, this one included.
    integral: Vector2<f64>,
}

impl ControlLaw for PidGravity {
    fn compute(&mut self, _t: f64, q: &Vector2<f64>, dq: &Vector2<f64>) -> ControlOutput<2> {
        let e = self.target - q;
        for j in 0..2 {
            if e[j].abs() < INTEGRAL_BAND_RAD {
                self.integral[j] += e[j] * self.period_s;
            }
        }
        let tau_cmd = self.kp.component_mul(&e) + self.ki.component_mul(&self.integral)
            - self.kd.component_mul(dq)
            + self.model.gravity(q);
        ControlOutput {
            tau_cmd,
            kp: self.kp,
            kd: self.kd,
            e,
        }
    }

    fn name(&self) -> &str {
        "pid_gravity"
    }
}

/// The law for a run's validated config (a PD config: K_p, K_d, target,
/// gravity model); also what `npd_sim::simulate_law` takes offline.
pub fn law(cfg: &Config) -> anyhow::Result<PidGravity> {
    let ControlLawConfig::Pd { kp, kd } = cfg.controller.law else {
        bail!("pid_gravity takes K_p and K_d from a PD config ([controller] kind = \"pd\")");
    };
    Ok(PidGravity {
        kp: kp.into(),
        ki: KI.into(),
        kd: kd.into(),
        target: cfg.target_q.into(),
        model: Arm::new(&cfg.controller.gravity_model),
        period_s: cfg.loop_.period_s(),
        integral: Vector2::zeros(),
    })
}

fn main() -> std::process::ExitCode {
    main_with("pid_gravity", law)
}
