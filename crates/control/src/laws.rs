//! Eqs. (3)-(6) (NPD) and (9)-(10) (PD) for n joints.

use nalgebra::{SVector, Vector2};
use npd_model::Arm;
use npd_model::ConfigError;
use npd_model::config::{ControlLawConfig, ControllerConfig, JOINTS};

/// Gains of the NPD law, per joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NpdGains<const N: usize> {
    /// a_p of eq. (3).
    pub ap: SVector<f64, N>,
    /// b_p of eq. (3).
    pub bp: SVector<f64, N>,
    /// a_d of eq. (4).
    pub ad: SVector<f64, N>,
    /// Denominator constant of eq. (4) (0.001 in the paper).
    pub epsilon: f64,
}

/// Gains of the conventional PD law, per joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PdGains<const N: usize> {
    /// k_p.
    pub kp: SVector<f64, N>,
    /// k_d.
    pub kd: SVector<f64, N>,
}

/// A control law's output for one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput<const N: usize> {
    /// Commanded torque before saturation, N·m.
    pub tau_cmd: SVector<f64, N>,
    /// Proportional gain in force, k_p(e) for NPD.
    pub kp: SVector<f64, N>,
    /// Derivative gain in force, k_d(e) for NPD.
    pub kd: SVector<f64, N>,
    /// Position error e = q_d − q, rad.
    pub e: SVector<f64, N>,
}

/// NPD with gravity compensation, eq. (6) without the friction term (the
/// controllers here do not model friction):
/// τ_j = (a_pj + b_pj e_j²) e_j − a_dj / (ε + e_j²) q̇_j + g_j(q).
pub fn npd_torque<const N: usize>(
    gains: &NpdGains<N>,
    e: &SVector<f64, N>,
    dq: &SVector<f64, N>,
    gravity: &SVector<f64, N>,
) -> ControlOutput<N> {
    let mut out = ControlOutput {
        tau_cmd: SVector::zeros(),
        kp: SVector::zeros(),
        kd: SVector::zeros(),
        e: *e,
    };
    for j in 0..N {
        let g = gains;
        (out.tau_cmd[j], out.kp[j], out.kd[j]) = crate::serial::npd_joint(
            g.ap[j], g.bp[j], g.ad[j], g.epsilon, e[j], dq[j], gravity[j],
        );
    }
    out
}

/// PD with gravity compensation, eqs. (9)-(10): τ_j = k_pj e_j − k_dj q̇_j + g_j(q).
pub fn pd_torque<const N: usize>(
    gains: &PdGains<N>,
    e: &SVector<f64, N>,
    dq: &SVector<f64, N>,
    gravity: &SVector<f64, N>,
) -> ControlOutput<N> {
    let tau_cmd = gains.kp.component_mul(e) - gains.kd.component_mul(dq) + gravity;
    ControlOutput {
        tau_cmd,
        kp: gains.kp,
        kd: gains.kd,
        e: *e,
    }
}

/// Which built-in law a controller runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BuiltinLaw {
    /// Eq. (6).
    Npd(NpdGains<JOINTS>),
    /// Eqs. (9)-(10).
    Pd(PdGains<JOINTS>),
}

impl BuiltinLaw {
    /// From validated config gains; fails for `kind = "external"`, which
    /// names a program, not a built-in law.
    pub fn from_config(c: &ControlLawConfig) -> Result<BuiltinLaw, ConfigError> {
        Ok(match *c {
            ControlLawConfig::Npd {
                ap,
                bp,
                ad,
                epsilon,
            } => BuiltinLaw::Npd(NpdGains {
                ap: ap.into(),
                bp: bp.into(),
                ad: ad.into(),
                epsilon,
            }),
            ControlLawConfig::Pd { kp, kd } => BuiltinLaw::Pd(PdGains {
                kp: kp.into(),
                kd: kd.into(),
            }),
            ControlLawConfig::External => {
                return Err(ConfigError::Invalid {
                    path: "config".into(),
                    field: "controller.kind".into(),
                    message: "\"external\" names a program of yours, not a built-in law: only `npd run` can run it".into(),
                });
            }
        })
    }
}

/// A set-point controller of the two-link arm: a law, a target and the
/// controller's own model of G(q).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Controller {
    law: BuiltinLaw,
    target: Vector2<f64>,
    model: Arm,
}

impl Controller {
    /// A controller driving the arm to `target`.
    pub fn new(law: BuiltinLaw, target: Vector2<f64>, model: Arm) -> Controller {
        Controller { law, target, model }
    }

    /// From a validated experiment config (not `kind = "external"`).
    pub fn from_config(c: &npd_model::Config) -> Result<Controller, ConfigError> {
        Controller::from_parts(&c.controller, c.target_q)
    }

    /// From a validated `[controller]` and a target (not `kind = "external"`).
    pub fn from_parts(
        c: &ControllerConfig,
        target: [f64; JOINTS],
    ) -> Result<Controller, ConfigError> {
        Ok(Controller::new(
            BuiltinLaw::from_config(&c.law)?,
            target.into(),
            Arm::new(&c.gravity_model),
        ))
    }

    /// The law in use.
    pub fn law(&self) -> &BuiltinLaw {
        &self.law
    }

    /// The set point q_d.
    pub fn target(&self) -> Vector2<f64> {
        self.target
    }

    /// Torque command for the measured state (q, q̇).
    pub fn compute(&self, q: &Vector2<f64>, dq: &Vector2<f64>) -> ControlOutput<JOINTS> {
        let e = self.target - q;
        let g = self.model.gravity(q);
        match &self.law {
            BuiltinLaw::Npd(gains) => npd_torque(gains, &e, dq, &g),
            BuiltinLaw::Pd(gains) => pd_torque(gains, &e, dq, &g),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::{Vector2, Vector3};

    fn paper_arm() -> Arm {
        Arm::paper()
    }

    #[test]
    fn npd_matches_hand_computation_eq_7_8() {
        // Table 1 gains, state q = (0.5, 1.0), q̇ = (0.2, -0.4), q_d = (1, 1.5).
        let law = BuiltinLaw::Npd(NpdGains {
            ap: Vector2::new(90.0, 20.0),
            bp: Vector2::new(560.0, 950.0),
            ad: Vector2::new(14.0, 0.6),
            epsilon: 0.001,
        });
        let c = Controller::new(law, Vector2::new(1.0, 1.5), paper_arm());
        let out = c.compute(&Vector2::new(0.5, 1.0), &Vector2::new(0.2, -0.4));
        // e = (0.5, 0.5): k_p = 90 + 560·0.25 = 230, 20 + 950·0.25 = 257.5;
        // k_d = 14 / 0.251, 0.6 / 0.251.
        assert_relative_eq!(out.kp[0], 230.0);
        assert_relative_eq!(out.kp[1], 257.5);
        assert_relative_eq!(out.kd[0], 14.0 / 0.251);
        assert_relative_eq!(out.kd[1], 0.6 / 0.251);
        let c12 = 1.5_f64.cos();
        let tau1 = 230.0 * 0.5 - 14.0 / 0.251 * 0.2 + 23.52 * c12 + 140.14 * 0.5_f64.cos();
        let tau2 = 257.5 * 0.5 + 0.6 / 0.251 * 0.4 + 23.52 * c12;
        assert_relative_eq!(out.tau_cmd[0], tau1, epsilon = 1e-9);
        assert_relative_eq!(out.tau_cmd[1], tau2, epsilon = 1e-9);
        assert_eq!(out.e, Vector2::new(0.5, 0.5));
    }

    #[test]
    fn pd_matches_hand_computation_eq_9_10() {
        let law = BuiltinLaw::Pd(PdGains {
            kp: Vector2::new(460.0, 115.0),
            kd: Vector2::new(160.0, 28.0),
        });
        let c = Controller::new(law, Vector2::new(1.0, 1.5), paper_arm());
        let out = c.compute(&Vector2::new(0.0, 0.0), &Vector2::new(0.0, 0.0));
        // At q = 0: τ1 = 460 + 23.52 + 140.14, τ2 = 115·1.5 + 23.52.
        assert_relative_eq!(out.tau_cmd[0], 460.0 + 23.52 + 140.14, epsilon = 1e-9);
        assert_relative_eq!(out.tau_cmd[1], 172.5 + 23.52, epsilon = 1e-9);
        assert_eq!(out.kp, Vector2::new(460.0, 115.0));
    }

    #[test]
    fn npd_is_written_for_n_joints() {
        let gains = NpdGains {
            ap: Vector3::new(1.0, 2.0, 3.0),
            bp: Vector3::new(1.0, 0.0, 2.0),
            ad: Vector3::new(0.001, 0.0, 0.002),
            epsilon: 0.001,
        };
        let e = Vector3::new(0.0, 1.0, -1.0);
        let out = npd_torque(&gains, &e, &Vector3::new(1.0, 1.0, 1.0), &Vector3::zeros());
        // Joint 0 at e = 0: k_d = a_d / ε = 1, τ = −1.
        assert_relative_eq!(out.tau_cmd[0], -1.0);
        assert_relative_eq!(out.tau_cmd[1], 2.0);
        // k_p = 3 + 2 = 5, τ = −5 − 0.002/1.001.
        assert_relative_eq!(out.tau_cmd[2], -5.0 - 0.002 / 1.001);
    }

    proptest::proptest! {
        #[test]
        fn npd_gains_follow_figs_1_and_2(e in -3.0f64..3.0) {
            // k_p grows with |e| (Fig. 1), k_d shrinks with |e| (Fig. 2).
            let g = NpdGains { ap: Vector2::new(90.0, 20.0), bp: Vector2::new(560.0, 950.0),
                               ad: Vector2::new(14.0, 0.6), epsilon: 0.001 };
            let small = npd_torque(&g, &Vector2::repeat(e * 0.5), &Vector2::zeros(), &Vector2::zeros());
            let big = npd_torque(&g, &Vector2::repeat(e), &Vector2::zeros(), &Vector2::zeros());
            proptest::prop_assert!(big.kp[0] >= small.kp[0]);
            proptest::prop_assert!(big.kd[1] <= small.kd[1]);
            proptest::prop_assert!(big.kd[0] <= 14.0 / 0.001);
        }
    }
}
