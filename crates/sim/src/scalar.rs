//! The experiment in one process: controller and plant in lock step, no IPC.
//!
//! This is the reference every other path is checked against: the
//! three-process loop must reproduce it bit for bit. Any [`ControlLaw`]
//! runs here, npd's NPD and PD as well as a law of your own
//! ([`simulate_law`]).

use npd_control::{ControlLaw, Controller};
use npd_model::config::ArmModel;
use npd_model::metrics::JointMetrics;
use npd_model::{Config, JOINTS, JointVec, StepRecord, StepScore, Trajectory};
use npd_plant::ArmPlant;
use npd_robot::Chain;
use rand::Rng;

/// Why a simulation stopped early.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SimError {
    /// q or q̇ became NaN or infinite (gains too high for the rate, say).
    #[error(
        "the state became non-finite at step {step} (t = {t_s} s): the closed loop is unstable with these gains at this rate"
    )]
    Diverged {
        /// First step whose state is not finite.
        step: u64,
        /// Its simulated time.
        t_s: f64,
    },
    /// `[controller] kind = "external"`: no built-in law to simulate.
    #[error(
        "[controller] kind = \"external\" names a program of yours, not a built-in law: only `npd run` can run it"
    )]
    External,
    /// A URDF arm's config simulated without its chain.
    #[error(
        "a URDF arm is simulated with its chain (npd_model::config::robot_chain), not as the paper's arm"
    )]
    NoChain,
}

/// The built-in controller of `cfg`, or why there is none.
fn controller_of(cfg: &Config, chain: Option<Chain>) -> Result<Controller, SimError> {
    Controller::for_arm(cfg, chain).map_err(|_| {
        if cfg.controller.law.is_external() {
            SimError::External
        } else {
            SimError::NoChain
        }
    })
}

/// One step of the closed loop: the law answers state x_k at simulated
/// time t, the plant holds that torque over the period. Returns the record
/// of step k.
pub fn closed_loop_step(
    law: &mut impl ControlLaw,
    plant: &mut ArmPlant,
    k: u64,
    t: f64,
) -> StepRecord {
    let (q, dq) = (plant.q(), plant.dq());
    let out = law.compute(t, &q, &dq);
    let applied = plant.step(&out.tau_cmd);
    StepRecord {
        k,
        t,
        q,
        dq,
        tau_cmd: out.tau_cmd,
        tau: applied.tau,
        kp: out.kp,
        kd: out.kd,
        e: out.e,
    }
}

/// Runs the configured experiment of the paper's arm and returns every step.
pub fn simulate(cfg: &Config) -> Result<Trajectory, SimError> {
    simulate_arm(cfg, None)
}

/// Runs the configured experiment and returns every step: `chain` is the
/// config's URDF chain (`npd_model::config::robot_chain`), `None` for the
/// paper's arm. The plant and the controller's G(q) both use it.
pub fn simulate_arm(cfg: &Config, chain: Option<Chain>) -> Result<Trajectory, SimError> {
    let controller = controller_of(cfg, chain.clone())?;
    simulate_with(cfg, controller, ArmPlant::of_config(cfg, chain))
}

/// Runs `law` (a law of your own, say) against the configured plant: the
/// trajectory the three-process loop gives in lockstep with that law as
/// its controller.
/// `chain` is the config's URDF chain, `None` for the paper's arm.
pub fn simulate_law<L: ControlLaw>(
    cfg: &Config,
    chain: Option<Chain>,
    law: L,
) -> Result<Trajectory, SimError> {
    simulate_with(cfg, law, ArmPlant::of_config(cfg, chain))
}

/// Runs `law` against `plant` for the steps of `cfg.loop_`.
pub fn simulate_with<L: ControlLaw>(
    cfg: &Config,
    law: L,
    plant: ArmPlant,
) -> Result<Trajectory, SimError> {
    let steps = ClosedLoop::with(cfg, law, plant).collect::<Result<Vec<_>, _>>()?;
    Ok(Trajectory {
        steps,
        target: cfg.target_q,
        torque_limits: cfg.robot.torque_limits_nm,
        period_s: cfg.loop_.period_s(),
    })
}

/// The configured experiment one step at a time, for a caller that holds
/// no trajectory (`npd replay --resim` beside a streaming log): the steps
/// of [`simulate`], then `None`; or the error, then `None`.
pub struct ClosedLoop<L: ControlLaw = Controller> {
    loop_: npd_model::config::LoopConfig,
    law: L,
    plant: ArmPlant,
    k: u64,
    n: u64,
}

impl ClosedLoop {
    /// The experiment of `cfg` with its own (built-in) controller and
    /// plant; `chain` is its URDF arm's chain, `None` for the paper's arm.
    pub fn new(cfg: &Config, chain: Option<Chain>) -> Result<ClosedLoop, SimError> {
        let controller = controller_of(cfg, chain.clone())?;
        Ok(ClosedLoop::with(
            cfg,
            controller,
            ArmPlant::of_config(cfg, chain),
        ))
    }
}

impl<L: ControlLaw> ClosedLoop<L> {
    /// `law` against `plant` for the steps of `cfg.loop_`.
    pub fn with(cfg: &Config, law: L, plant: ArmPlant) -> ClosedLoop<L> {
        ClosedLoop {
            loop_: cfg.loop_,
            law,
            plant,
            k: 0,
            n: cfg.loop_.steps(),
        }
    }
}

impl<L: ControlLaw> Iterator for ClosedLoop<L> {
    type Item = Result<StepRecord, SimError>;

    fn next(&mut self) -> Option<Result<StepRecord, SimError>> {
        if self.k >= self.n {
            return None;
        }
        let k = self.k;
        let t = self.loop_.time_of_step(k);
        if !self.plant.state_is_finite() {
            self.k = self.n;
            return Some(Err(SimError::Diverged { step: k, t_s: t }));
        }
        self.k += 1;
        Some(Ok(closed_loop_step(&mut self.law, &mut self.plant, k, t)))
    }
}

/// What one experiment gives the tuner and the campaign: its metrics and
/// the ITAE objective.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// Step-response metrics per joint, as `Trajectory::metrics` computes them.
    pub joints: Vec<JointMetrics>,
    /// Σ_k Σ_j t_k |e_j(t_k)| · period (the tuner's ITAE).
    pub itae: f64,
}

/// The [`Outcome`] of the configured experiment, scored step by step
/// without holding the trajectory: the scalar path of any arm (`chain` as
/// for [`simulate_arm`]). Its figures are those of `npd sim`; the ITAE sums
/// in the order of [`crate::batch`], so both give the same bits.
pub fn outcome(cfg: &Config, chain: Option<Chain>) -> Result<Outcome, SimError> {
    let mut score = StepScore::new(
        cfg.target_q,
        cfg.robot.torque_limits_nm,
        cfg.loop_.period_s(),
    );
    let mut itae = -0.0;
    for step in ClosedLoop::new(cfg, chain)? {
        let step = step?;
        let mut s = -0.0;
        for j in 0..cfg.target_q.len() {
            s += step.t * (cfg.target_q[j] - step.q[j]).abs();
        }
        itae += s;
        score.step(&step);
    }
    Ok(Outcome {
        joints: score.finish(),
        itae: itae * cfg.loop_.period_s(),
    })
}

/// The controller's commanded torque for a given state, for callers that
/// only have recorded states (replay, verification).
pub fn torque_for_state(controller: &mut Controller, q: &[f64], dq: &[f64]) -> JointVec {
    controller.compute(q, dq).tau_cmd
}

/// `cfg`'s plant with masses, lengths, friction and disturbance amplitudes
/// scaled by independent uniform factors in [1 − p, 1 + p]; the controller
/// keeps its own (nominal) model of G(q). For a URDF arm, each joint's
/// body (mass and rotational inertia, through `[robot] mass_scale`), its
/// friction and its disturbance.
pub fn perturbed(cfg: &Config, p: f64, rng: &mut impl Rng) -> Config {
    let mut c = *cfg;
    let mut f = |x: &mut f64| *x *= 1.0 + rng.gen_range(-p..=p);
    let r = &mut c.robot;
    match &mut r.arm {
        ArmModel::Paper(arm) => {
            for j in 0..JOINTS {
                f(&mut arm.masses_kg[j]);
                f(&mut arm.lengths_m[j]);
                f(&mut r.viscous_friction[j]);
                f(&mut r.coulomb_friction_nm[j]);
                f(&mut r.disturbance_amplitude_nm[j]);
            }
        }
        ArmModel::Urdf { dof, .. } => {
            for j in 0..*dof {
                f(&mut r.mass_scale[j]);
                f(&mut r.viscous_friction[j]);
                f(&mut r.coulomb_friction_nm[j]);
                f(&mut r.disturbance_amplitude_nm[j]);
            }
        }
    }
    c
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use std::path::Path;

    /// The paper's config `name` from `configs/`.
    pub(crate) fn paper(name: &str) -> Config {
        Config::load(
            &Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../..")
                .join("configs")
                .join(name),
        )
        .unwrap()
    }

    #[test]
    fn paper_npd_approaches_the_target() {
        // With Table 1's gains joint 1 creeps in the last 8 % (k_d(e) grows to
        // a_d/ε near the target while T_d is uncompensated): it rises but does
        // not settle within 2 s. That is the measured behaviour, kept as is.
        let traj = simulate(&paper("paper-npd.toml")).unwrap();
        assert_eq!(traj.steps.len(), 2000);
        let m = traj.metrics();
        for (j, m) in m.iter().enumerate() {
            assert!(m.rise_time_s.is_some(), "joint {j} rises: {m:?}");
            assert!(m.final_error_rad.abs() < 0.1, "joint {j}: {m:?}");
        }
        assert!(m[1].settling_time_s.is_some(), "{m:?}");
    }

    #[test]
    fn simulation_is_deterministic() {
        let c = paper("paper-pd.toml");
        assert_eq!(simulate(&c).unwrap(), simulate(&c).unwrap());
    }

    #[test]
    fn absurd_gains_diverge_with_an_error_not_a_panic() {
        let mut c = paper("paper-pd.toml");
        c.controller.law = npd_model::config::ControlLawConfig::Pd {
            kp: [1e9, 1e9].into(),
            kd: [1e9, 1e9].into(),
        };
        c.robot.torque_limits_nm = [1e300, 1e300].into();
        let e = simulate(&c).unwrap_err();
        assert!(matches!(e, SimError::Diverged { .. }), "{e}");
    }
}
