//! Any serial arm as a simulator: eq. (1) for n joints, with the same
//! friction, disturbance, saturation and RK4 under a zero-order hold as the
//! paper's arm ([`crate::Plant`]), and q̈ by the ABA of `npd-robot`:
//!
//! ```text
//! M(q) q̈ + C(q, q̇) q̇ + G(q) + F(q̇) + T_d(q) = τ_applied,   τ_applied = clamp(τ_cmd, ±τ_max)
//! F_j = b_j q̇_j + c_j sign(q̇_j),   T_d,j = A_j cos q_j
//! ```
//!
//! No allocation per step: the scratch is made with the plant.

use npd_robot::{Chain, Workspace};

use crate::dynamics::sign;

/// The plant's model: the rigid body and what the controller does not model.
#[derive(Debug, Clone, PartialEq)]
pub struct SerialModel {
    /// Rigid-body part.
    pub chain: Chain,
    /// Viscous friction b_j per joint.
    pub viscous: Vec<f64>,
    /// Coulomb friction c_j per joint.
    pub coulomb: Vec<f64>,
    /// Disturbance amplitudes A_j per joint.
    pub disturbance: Vec<f64>,
    /// Actuator limits per joint.
    pub torque_limits: Vec<f64>,
}

impl SerialModel {
    /// The chain with the friction and actuator limits of its URDF
    /// (`<dynamics damping friction>`, `<limit effort>`) and no disturbance.
    pub fn of_chain(chain: Chain) -> SerialModel {
        let per_joint = |f: fn(&npd_robot::JointLimits) -> f64| {
            chain.joints.iter().map(|j| f(&j.limits)).collect()
        };
        SerialModel {
            viscous: per_joint(|l| l.damping),
            coulomb: per_joint(|l| l.friction),
            disturbance: vec![0.0; chain.dof()],
            torque_limits: per_joint(|l| l.effort),
            chain,
        }
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.chain.dof()
    }

    /// Clamps `tau_cmd` to the limits into `tau`; bit j of the result is set
    /// when joint j saturated.
    pub fn saturate(&self, tau_cmd: &[f64], tau: &mut [f64]) -> u32 {
        let mut saturated = 0;
        for (j, (&cmd, &lim)) in tau_cmd.iter().zip(&self.torque_limits).enumerate() {
            tau[j] = cmd.clamp(-lim, lim);
            if cmd.abs() > lim {
                saturated |= 1 << j;
            }
        }
        saturated
    }

    /// q̈ into `ddq`: ABA with τ − F(q̇) − T_d(q).
    fn acceleration(
        &self,
        w: &mut Workspace,
        s: &mut [f64],
        q: &[f64],
        dq: &[f64],
        tau: &[f64],
        ddq: &mut [f64],
    ) {
        for j in 0..self.dof() {
            let friction = self.viscous[j] * dq[j] + self.coulomb[j] * sign(dq[j]);
            s[j] = tau[j] - friction - self.disturbance[j] * q[j].cos();
        }
        ddq.copy_from_slice(self.chain.forward_dynamics(w, q, dq, s));
    }
}

/// The simulated serial arm with its state, one control period at a time.
#[derive(Debug, Clone)]
pub struct SerialPlant {
    model: SerialModel,
    q: Vec<f64>,
    dq: Vec<f64>,
    tau: Vec<f64>,
    period_s: f64,
    substeps: u32,
    w: Workspace,
    /// RK4's stages: the q each is evaluated at, its q̇ (k_q) and q̈ (k_v).
    at_q: Vec<f64>,
    kq: [Vec<f64>; 4],
    kv: [Vec<f64>; 4],
    scratch: Vec<f64>,
}

impl SerialPlant {
    /// A plant at (q, q̇) stepping periods of `period_s` with `substeps`
    /// RK4 steps each.
    pub fn new(
        model: SerialModel,
        q: &[f64],
        dq: &[f64],
        period_s: f64,
        substeps: u32,
    ) -> SerialPlant {
        let n = model.dof();
        assert!(q.len() == n && dq.len() == n, "one q and one q̇ per joint");
        SerialPlant {
            w: Workspace::new(&model.chain),
            model,
            q: q.to_vec(),
            dq: dq.to_vec(),
            tau: vec![0.0; n],
            period_s,
            substeps: substeps.max(1),
            at_q: vec![0.0; n],
            kq: std::array::from_fn(|_| vec![0.0; n]),
            kv: std::array::from_fn(|_| vec![0.0; n]),
            scratch: vec![0.0; n],
        }
    }

    /// Puts the arm at (q, q̇), as a log recorded it.
    ///
    /// # Panics
    /// Unless there is one q and one q̇ per joint.
    pub fn set_state(&mut self, q: &[f64], dq: &[f64]) {
        self.q.copy_from_slice(q);
        self.dq.copy_from_slice(dq);
    }

    /// Joint positions q.
    pub fn q(&self) -> &[f64] {
        &self.q
    }

    /// Joint velocities q̇.
    pub fn dq(&self) -> &[f64] {
        &self.dq
    }

    /// The torque applied in the last step, after saturation.
    pub fn tau_applied(&self) -> &[f64] {
        &self.tau
    }

    /// The model being integrated.
    pub fn model(&self) -> &SerialModel {
        &self.model
    }

    /// True while q and q̇ are finite.
    pub fn state_is_finite(&self) -> bool {
        self.q.iter().chain(&self.dq).all(|x| x.is_finite())
    }

    /// Applies `tau_cmd` (saturated) over one control period under a
    /// zero-order hold; returns the saturated joints as bits.
    pub fn step(&mut self, tau_cmd: &[f64]) -> u32 {
        assert_eq!(tau_cmd.len(), self.model.dof(), "one torque per joint");
        let mut tau = std::mem::take(&mut self.tau);
        let saturated = self.model.saturate(tau_cmd, &mut tau);
        let h = self.period_s / f64::from(self.substeps);
        for _ in 0..self.substeps {
            self.rk4(&tau, h);
        }
        self.tau = tau;
        saturated
    }

    /// One classical RK4 step of (q, q̇)' = (q̇, q̈(q, q̇, τ)): stage k is
    /// evaluated at x₀ + c_k h k_{k−1}, c = (0, ½, ½, 1), and its k_q is
    /// the velocity there.
    fn rk4(&mut self, tau: &[f64], h: f64) {
        let n = self.model.dof();
        for (k, c) in [0.0, 0.5, 0.5, 1.0].into_iter().enumerate() {
            for j in 0..n {
                let (pq, pv) = if k == 0 {
                    (0.0, 0.0)
                } else {
                    (self.kq[k - 1][j], self.kv[k - 1][j])
                };
                self.at_q[j] = self.q[j] + c * h * pq;
                self.kq[k][j] = self.dq[j] + c * h * pv;
            }
            let (q, dq) = (&self.at_q, &self.kq[k]);
            self.model
                .acceleration(&mut self.w, &mut self.scratch, q, dq, tau, &mut self.kv[k]);
        }
        let (kq, kv) = (&self.kq, &self.kv);
        for j in 0..n {
            self.q[j] += (kq[0][j] + kq[1][j] * 2.0 + kq[2][j] * 2.0 + kq[3][j]) * (h / 6.0);
            self.dq[j] += (kv[0][j] + kv[1][j] * 2.0 + kv[2][j] * 2.0 + kv[3][j]) * (h / 6.0);
        }
    }
}
