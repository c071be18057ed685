//! Eqs. (3)-(6) (NPD) and (9)-(10) (PD) for n joints, with gravity
//! compensation on the controller's own model of the arm: the closed form
//! of section 4 for the paper's arm, RNEA on a URDF chain for any other.

use nalgebra::Vector2;
use npd_model::config::{ArmModel, ControlLawConfig, ControllerConfig};
use npd_model::{Arm, ConfigError, JointVec};
use npd_robot::{Chain, Workspace};

use crate::law::{ControlLaw, ControlOutput};

/// Gains of the NPD law, per joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NpdGains {
    /// a_p of eq. (3).
    pub ap: JointVec,
    /// b_p of eq. (3).
    pub bp: JointVec,
    /// a_d of eq. (4).
    pub ad: JointVec,
    /// Denominator constant of eq. (4) (0.001 in the paper).
    pub epsilon: f64,
}

/// Gains of the conventional PD law, per joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PdGains {
    /// k_p.
    pub kp: JointVec,
    /// k_d.
    pub kd: JointVec,
}

/// Eq. (6) for one joint, with eqs. (3)-(4): k_p = a_p + b_p e²,
/// k_d = a_d / (ε + e²), τ = k_p e − k_d q̇ + g. Returns (τ, k_p, k_d).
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

/// NPD with gravity compensation, eq. (6) without the friction term (the
/// controllers here do not model friction):
/// τ_j = (a_pj + b_pj e_j²) e_j − a_dj / (ε + e_j²) q̇_j + g_j(q).
pub fn npd_torque(gains: &NpdGains, e: &[f64], dq: &[f64], gravity: &[f64]) -> ControlOutput {
    let mut out = ControlOutput::zeros(e.len());
    out.e.copy_from_slice(e);
    for j in 0..e.len() {
        let g = gains;
        (out.tau_cmd[j], out.kp[j], out.kd[j]) = npd_joint(
            g.ap[j], g.bp[j], g.ad[j], g.epsilon, e[j], dq[j], gravity[j],
        );
    }
    out
}

/// PD with gravity compensation, eqs. (9)-(10): τ_j = k_pj e_j − k_dj q̇_j + g_j(q).
pub fn pd_torque(gains: &PdGains, e: &[f64], dq: &[f64], gravity: &[f64]) -> ControlOutput {
    let mut out = ControlOutput::zeros(e.len());
    out.e.copy_from_slice(e);
    out.kp = gains.kp;
    out.kd = gains.kd;
    for j in 0..e.len() {
        out.tau_cmd[j] = gains.kp[j] * e[j] - gains.kd[j] * dq[j] + gravity[j];
    }
    out
}

/// Which built-in law a controller runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BuiltinLaw {
    /// Eq. (6).
    Npd(NpdGains),
    /// Eqs. (9)-(10).
    Pd(PdGains),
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
                ap,
                bp,
                ad,
                epsilon,
            }),
            ControlLawConfig::Pd { kp, kd } => BuiltinLaw::Pd(PdGains { kp, kd }),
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

/// The controller's model of the arm, for G(q).
#[derive(Debug, Clone)]
pub enum GravityModel {
    /// The closed form of section 4 (eqs. (7)-(8) with the paper's values).
    Paper(Arm),
    /// RNEA on a serial chain (a URDF's), with its scratch.
    Chain(Box<(Chain, Workspace)>),
}

impl GravityModel {
    /// The model `[controller] gravity_model` names: the closed form of the
    /// paper's arm, or RNEA on `chain` (the config's URDF chain).
    pub fn of_config(model: &ArmModel, chain: Option<Chain>) -> Result<GravityModel, ConfigError> {
        match (model, chain) {
            (ArmModel::Paper(a), _) => Ok(GravityModel::Paper(Arm::new(a))),
            (ArmModel::Urdf { .. }, Some(chain)) => Ok(GravityModel::of_chain(chain)),
            (ArmModel::Urdf { .. }, None) => Err(ConfigError::Invalid {
                path: "config".into(),
                field: "robot.urdf".into(),
                message: "the URDF arm's chain was not loaded (npd_model::config::robot_chain)"
                    .into(),
            }),
        }
    }

    /// RNEA on `chain`.
    pub fn of_chain(chain: Chain) -> GravityModel {
        let w = Workspace::new(&chain);
        GravityModel::Chain(Box::new((chain, w)))
    }

    /// G(q), one entry per joint. No allocation.
    pub fn gravity(&mut self, q: &[f64]) -> JointVec {
        match self {
            GravityModel::Paper(arm) => arm.gravity(&Vector2::new(q[0], q[1])).into(),
            GravityModel::Chain(c) => {
                let (chain, w) = &mut **c;
                JointVec::try_from_slice(chain.gravity_torques(w, q)).expect("dof ≤ MAX_JOINTS")
            }
        }
    }
}

/// A set-point controller: a law, a target and the controller's own model
/// of G(q).
#[derive(Debug, Clone)]
pub struct Controller {
    law: BuiltinLaw,
    target: JointVec,
    model: GravityModel,
}

impl Controller {
    /// A controller driving the arm to `target`.
    pub fn new(law: BuiltinLaw, target: JointVec, model: GravityModel) -> Controller {
        Controller { law, target, model }
    }

    /// From a validated experiment config of the paper's arm (not
    /// `kind = "external"`; a URDF arm needs [`Controller::for_arm`]).
    pub fn from_config(c: &npd_model::Config) -> Result<Controller, ConfigError> {
        Controller::for_arm(c, None)
    }

    /// From a validated experiment config and, for a URDF arm, its chain
    /// (`npd_model::config::robot_chain`), the controller's model of G(q).
    pub fn for_arm(c: &npd_model::Config, chain: Option<Chain>) -> Result<Controller, ConfigError> {
        Controller::from_parts(&c.controller, c.target_q, chain)
    }

    /// From a validated `[controller]`, a target and, for a URDF arm, its
    /// chain (not `kind = "external"`).
    pub fn from_parts(
        c: &ControllerConfig,
        target: JointVec,
        chain: Option<Chain>,
    ) -> Result<Controller, ConfigError> {
        Ok(Controller::new(
            BuiltinLaw::from_config(&c.law)?,
            target,
            GravityModel::of_config(&c.gravity_model, chain)?,
        ))
    }

    /// The law in use.
    pub fn law(&self) -> &BuiltinLaw {
        &self.law
    }

    /// The set point q_d.
    pub fn target(&self) -> JointVec {
        self.target
    }

    /// Torque command for the measured state (q, q̇).
    pub fn compute(&mut self, q: &[f64], dq: &[f64]) -> ControlOutput {
        let mut e = self.target;
        for (e, q) in e.iter_mut().zip(q) {
            *e -= q;
        }
        let g = self.model.gravity(q);
        match &self.law {
            BuiltinLaw::Npd(gains) => npd_torque(gains, &e, dq, &g),
            BuiltinLaw::Pd(gains) => pd_torque(gains, &e, dq, &g),
        }
    }
}

impl ControlLaw for Controller {
    fn compute(&mut self, _t: f64, q: &[f64], dq: &[f64]) -> ControlOutput {
        Controller::compute(self, q, dq)
    }

    fn name(&self) -> &str {
        match self.law() {
            BuiltinLaw::Npd(_) => "npd",
            BuiltinLaw::Pd(_) => "pd",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn jv(xs: &[f64]) -> JointVec {
        JointVec::try_from_slice(xs).unwrap()
    }

    fn paper_arm() -> GravityModel {
        GravityModel::Paper(Arm::paper())
    }

    fn table_1_npd() -> BuiltinLaw {
        BuiltinLaw::Npd(NpdGains {
            ap: jv(&[90.0, 20.0]),
            bp: jv(&[560.0, 950.0]),
            ad: jv(&[14.0, 0.6]),
            epsilon: 0.001,
        })
    }

    #[test]
    fn npd_matches_hand_computation_eq_7_8() {
        // Table 1 gains, state q = (0.5, 1.0), q̇ = (0.2, -0.4), q_d = (1, 1.5).
        let mut c = Controller::new(table_1_npd(), jv(&[1.0, 1.5]), paper_arm());
        let out = c.compute(&[0.5, 1.0], &[0.2, -0.4]);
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
        assert_eq!(out.e, jv(&[0.5, 0.5]));
    }

    #[test]
    fn pd_matches_hand_computation_eq_9_10() {
        let law = BuiltinLaw::Pd(PdGains {
            kp: jv(&[460.0, 115.0]),
            kd: jv(&[160.0, 28.0]),
        });
        let mut c = Controller::new(law, jv(&[1.0, 1.5]), paper_arm());
        let out = c.compute(&[0.0, 0.0], &[0.0, 0.0]);
        // At q = 0: τ1 = 460 + 23.52 + 140.14, τ2 = 115·1.5 + 23.52.
        assert_relative_eq!(out.tau_cmd[0], 460.0 + 23.52 + 140.14, epsilon = 1e-9);
        assert_relative_eq!(out.tau_cmd[1], 172.5 + 23.52, epsilon = 1e-9);
        assert_eq!(out.kp, jv(&[460.0, 115.0]));
    }

    #[test]
    fn npd_is_written_for_n_joints() {
        let gains = NpdGains {
            ap: jv(&[1.0, 2.0, 3.0]),
            bp: jv(&[1.0, 0.0, 2.0]),
            ad: jv(&[0.001, 0.0, 0.002]),
            epsilon: 0.001,
        };
        let out = npd_torque(&gains, &[0.0, 1.0, -1.0], &[1.0, 1.0, 1.0], &[0.0; 3]);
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
            let BuiltinLaw::Npd(g) = table_1_npd() else { unreachable!() };
            let small = npd_torque(&g, &[e * 0.5; 2], &[0.0; 2], &[0.0; 2]);
            let big = npd_torque(&g, &[e; 2], &[0.0; 2], &[0.0; 2]);
            proptest::prop_assert!(big.kp[0] >= small.kp[0]);
            proptest::prop_assert!(big.kd[1] <= small.kd[1]);
            proptest::prop_assert!(big.kd[0] <= 14.0 / 0.001);
        }

        /// On the paper's arm, RNEA on its chain gives the closed form's
        /// torques to 1e-12 (section 4's G against `npd-robot`'s).
        #[test]
        fn on_the_paper_chain_it_is_the_closed_form_controller(
            q1 in -3.2f64..3.2, q2 in -3.2f64..3.2, v1 in -5.0f64..5.0, v2 in -5.0f64..5.0, npd in proptest::bool::ANY
        ) {
            let law = if npd { table_1_npd() } else {
                BuiltinLaw::Pd(PdGains { kp: jv(&[460.0, 115.0]), kd: jv(&[160.0, 28.0]) })
            };
            let target = jv(&[1.0, 1.5]);
            let (q, dq) = ([q1, q2], [v1, v2]);
            let closed = Controller::new(law, target, paper_arm()).compute(&q, &dq);
            let chain = Chain::planar_two_link([10.0, 3.0], [1.1, 0.8], 9.8);
            let rnea = Controller::new(law, target, GravityModel::of_chain(chain)).compute(&q, &dq);
            proptest::prop_assert_eq!(rnea.e, closed.e);
            proptest::prop_assert_eq!(rnea.kd, closed.kd);
            for j in 0..2 {
                proptest::prop_assert!((rnea.tau_cmd[j] - closed.tau_cmd[j]).abs() <= 1e-12 * closed.tau_cmd[j].abs().max(1.0));
            }
        }
    }
}
