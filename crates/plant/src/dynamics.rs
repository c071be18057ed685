//! M(q), C(q, q̇), G(q), F(q̇), T_d(q) and the RK4 integrator.
//!
//! Convention fixed by this project, since the paper leaves it open: the
//! disturbance enters on the same side as friction and gravity,
//!
//! ```text
//! M(q) q̈ + C(q, q̇) + G(q) + F(q̇) + T_d(q) = τ_applied,   τ_applied = clamp(τ_cmd, ±τ_max)
//! ```
//!
//! so a positive T_d opposes a positive actuator torque.

use nalgebra::Vector2;
use npd_model::config::Robot;

/// The rigid-body model lives in npd-common so the controller side can use
/// it without linking the simulator; re-exported here for existing code.
pub use npd_model::arm::Arm;

/// sign(x) with sign(0) = 0, as friction needs (`f64::signum(0.0)` is 1).
pub fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// The full plant: rigid body plus the effects the controllers do not model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantModel {
    /// Rigid-body part.
    pub arm: Arm,
    /// Viscous friction per joint.
    pub viscous: Vector2<f64>,
    /// Coulomb friction per joint.
    pub coulomb: Vector2<f64>,
    /// Disturbance amplitudes per joint.
    pub disturbance: Vector2<f64>,
    /// Actuator limits per joint.
    pub torque_limits: Vector2<f64>,
}

impl PlantModel {
    /// From a validated `[robot]` of the paper's arm.
    ///
    /// # Panics
    /// For a URDF arm (use [`crate::ArmPlant::of_config`]).
    pub fn new(r: &Robot) -> PlantModel {
        let arm = r
            .arm
            .paper()
            .expect("the paper's arm (a URDF arm is an ArmPlant::Serial)");
        PlantModel {
            arm: Arm::new(arm),
            viscous: r.viscous_friction.into(),
            coulomb: r.coulomb_friction_nm.into(),
            disturbance: r.disturbance_amplitude_nm.into(),
            torque_limits: r.torque_limits_nm.into(),
        }
    }

    /// F(q̇) = [b1 q̇1 + c1 sign(q̇1), b2 q̇2 + c2 sign(q̇2)] of section 4.
    pub fn friction(&self, dq: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(
            self.viscous[0] * dq[0] + self.coulomb[0] * sign(dq[0]),
            self.viscous[1] * dq[1] + self.coulomb[1] * sign(dq[1]),
        )
    }

    /// T_d = [A1 cos q1, A2 cos q2] of section 4.
    pub fn disturbance(&self, q: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(
            self.disturbance[0] * q[0].cos(),
            self.disturbance[1] * q[1].cos(),
        )
    }

    /// Clamps a command to the actuator limits; also says which joints saturated.
    pub fn saturate(&self, tau_cmd: &Vector2<f64>) -> (Vector2<f64>, [bool; 2]) {
        let mut tau = *tau_cmd;
        let mut saturated = [false; 2];
        for j in 0..2 {
            let lim = self.torque_limits[j];
            if tau[j] > lim {
                tau[j] = lim;
                saturated[j] = true;
            } else if tau[j] < -lim {
                tau[j] = -lim;
                saturated[j] = true;
            }
        }
        (tau, saturated)
    }

    /// q̈ from eq. (1): M q̈ = τ − C − G − F − T_d, solved in closed form.
    pub fn acceleration(
        &self,
        q: &Vector2<f64>,
        dq: &Vector2<f64>,
        tau_applied: &Vector2<f64>,
    ) -> Vector2<f64> {
        let m = self.arm.mass_matrix(q);
        let rhs = tau_applied
            - self.arm.coriolis(q, dq)
            - self.arm.gravity(q)
            - self.friction(dq)
            - self.disturbance(q);
        // M is symmetric positive definite, so det > 0; Cramer's rule is exact
        // enough and branch-free.
        let det = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)];
        Vector2::new(
            (m[(1, 1)] * rhs[0] - m[(0, 1)] * rhs[1]) / det,
            (m[(0, 0)] * rhs[1] - m[(1, 0)] * rhs[0]) / det,
        )
    }
}

/// What one control period did to the actuators.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutcome {
    /// Torque actually applied over the period, after saturation.
    pub tau_applied: Vector2<f64>,
    /// Which joints were clamped.
    pub saturated: [bool; 2],
}

/// The simulated arm with its state, advanced one control period at a time.
#[derive(Debug, Clone, PartialEq)]
pub struct Plant {
    model: PlantModel,
    q: Vector2<f64>,
    dq: Vector2<f64>,
    period_s: f64,
    substeps: u32,
}

impl Plant {
    /// A plant at state (q, q̇) stepping periods of `period_s` with
    /// `substeps` RK4 steps each.
    pub fn new(
        model: PlantModel,
        q: Vector2<f64>,
        dq: Vector2<f64>,
        period_s: f64,
        substeps: u32,
    ) -> Plant {
        Plant {
            model,
            q,
            dq,
            period_s,
            substeps: substeps.max(1),
        }
    }

    /// Puts the arm at (q, q̇), as a log recorded it.
    pub fn set_state(&mut self, q: Vector2<f64>, dq: Vector2<f64>) {
        self.q = q;
        self.dq = dq;
    }

    /// From a validated experiment config, at its initial state.
    pub fn from_config(c: &npd_model::Config) -> Plant {
        Plant::new(
            PlantModel::new(&c.robot),
            c.initial_q.into(),
            c.initial_dq.into(),
            c.loop_.period_s(),
            c.loop_.integrator_substeps,
        )
    }

    /// Joint positions q, rad.
    pub fn q(&self) -> Vector2<f64> {
        self.q
    }

    /// Joint velocities q̇, rad/s.
    pub fn dq(&self) -> Vector2<f64> {
        self.dq
    }

    /// The model being integrated.
    pub fn model(&self) -> &PlantModel {
        &self.model
    }

    /// True while q and q̇ are finite.
    pub fn state_is_finite(&self) -> bool {
        self.q.iter().chain(self.dq.iter()).all(|x| x.is_finite())
    }

    /// Applies `tau_cmd` (saturated) over one control period under a
    /// zero-order hold, integrating with fixed-step RK4.
    pub fn step(&mut self, tau_cmd: &Vector2<f64>) -> StepOutcome {
        let (tau, saturated) = self.model.saturate(tau_cmd);
        let h = self.period_s / f64::from(self.substeps);
        for _ in 0..self.substeps {
            self.rk4(&tau, h);
        }
        StepOutcome {
            tau_applied: tau,
            saturated,
        }
    }

    fn rk4(&mut self, tau: &Vector2<f64>, h: f64) {
        let f = |q: &Vector2<f64>, dq: &Vector2<f64>| (*dq, self.model.acceleration(q, dq, tau));
        let (q, dq) = (self.q, self.dq);
        let (k1q, k1v) = f(&q, &dq);
        let (k2q, k2v) = f(&(q + k1q * (h / 2.0)), &(dq + k1v * (h / 2.0)));
        let (k3q, k3v) = f(&(q + k2q * (h / 2.0)), &(dq + k2v * (h / 2.0)));
        let (k4q, k4v) = f(&(q + k3q * h), &(dq + k3v * h));
        self.q = q + (k1q + k2q * 2.0 + k3q * 2.0 + k4q) * (h / 6.0);
        self.dq = dq + (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (h / 6.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn paper_arm() -> Arm {
        Arm::paper()
    }

    fn frictionless(arm: Arm) -> PlantModel {
        PlantModel {
            arm,
            viscous: Vector2::zeros(),
            coulomb: Vector2::zeros(),
            disturbance: Vector2::zeros(),
            torque_limits: Vector2::new(600.0, 200.0),
        }
    }

    #[test]
    fn sign_of_zero_is_zero() {
        assert_eq!(sign(0.0), 0.0);
        assert_eq!(sign(-0.0), 0.0);
        assert_eq!(sign(2.0), 1.0);
        assert_eq!(sign(-1e-300), -1.0);
    }

    #[test]
    fn friction_and_disturbance_hand_values() {
        let m = PlantModel {
            viscous: Vector2::new(3.0, 2.0),
            coulomb: Vector2::new(0.5, 0.5),
            disturbance: Vector2::new(5.0, 5.0),
            ..frictionless(paper_arm())
        };
        let f = m.friction(&Vector2::new(2.0, -1.0));
        assert_eq!(f, Vector2::new(6.5, -2.5));
        assert_eq!(m.friction(&Vector2::zeros()), Vector2::zeros());
        let d = m.disturbance(&Vector2::new(0.0, std::f64::consts::PI));
        assert_relative_eq!(d[0], 5.0);
        assert_relative_eq!(d[1], -5.0);
    }

    #[test]
    fn saturation_clamps_and_reports() {
        let m = frictionless(paper_arm());
        let (tau, sat) = m.saturate(&Vector2::new(700.0, -150.0));
        assert_eq!(tau, Vector2::new(600.0, -150.0));
        assert_eq!(sat, [true, false]);
        let (tau, sat) = m.saturate(&Vector2::new(-601.0, -250.0));
        assert_eq!(tau, Vector2::new(-600.0, -200.0));
        assert_eq!(sat, [true, true]);
    }

    #[test]
    fn energy_is_conserved_without_friction_disturbance_or_torque() {
        // RK4 with h = 0.1 ms conserves energy to ~1e-9 relative over 2 s on
        // this smooth system; 1e-7 leaves margin without hiding a wrong term.
        let arm = paper_arm();
        let mut p = Plant::new(
            frictionless(arm),
            Vector2::new(0.4, 1.1),
            Vector2::new(0.5, -1.0),
            0.001,
            10,
        );
        let energy = |p: &Plant| arm.kinetic_energy(&p.q(), &p.dq()) + arm.potential_energy(&p.q());
        let e0 = energy(&p);
        let mut worst = 0.0_f64;
        for _ in 0..2000 {
            p.step(&Vector2::zeros());
            worst = worst.max(((energy(&p) - e0) / e0.abs()).abs());
        }
        assert!(worst < 1e-7, "relative energy drift {worst:e}");
        // The arm really moved, so the test is not vacuous.
        assert!((p.q() - Vector2::new(0.4, 1.1)).norm() > 0.1);
    }

    #[test]
    fn friction_dissipates_energy() {
        let arm = paper_arm();
        let model = PlantModel {
            viscous: Vector2::new(3.0, 2.0),
            coulomb: Vector2::new(0.5, 0.5),
            ..frictionless(arm)
        };
        let mut p = Plant::new(model, Vector2::new(0.4, 1.1), Vector2::zeros(), 0.001, 10);
        let energy = |p: &Plant| arm.kinetic_energy(&p.q(), &p.dq()) + arm.potential_energy(&p.q());
        let e0 = energy(&p);
        for _ in 0..1000 {
            p.step(&Vector2::zeros());
        }
        assert!(energy(&p) < e0 - 1.0);
    }
}
