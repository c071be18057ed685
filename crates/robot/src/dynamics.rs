//! The rigid-body part of eq. (1), M(q) q̈ + C(q, q̇) q̇ + G(q) = τ, for an
//! n-joint chain, by Featherstone's recursive algorithms (Rigid Body
//! Dynamics Algorithms, 2008): RNEA (ch. 5.3) for τ, G and C q̇, CRBA
//! (ch. 6.2) for M, and ABA (ch. 7.3) for q̈.
//!
//! Each call works in a [`Workspace`] made once per chain, so a step of
//! the plant allocates nothing. Gravity enters as the base accelerating
//! upwards (a₀ = −g), as in Featherstone and Pinocchio.

use nalgebra::DMatrix;

use crate::chain::Chain;
use crate::spatial::{Articulated, Force, Inertia, Motion, Pose};

/// Scratch space and results for one chain's dynamics.
#[derive(Debug, Clone)]
pub struct Workspace {
    poses: Vec<Pose>,
    acc: Vec<Motion>,
    force: Vec<Force>,
    inertia: Vec<Articulated>,
    composite: Vec<Inertia>,
    u: Vec<Force>,
    d: Vec<f64>,
    out: Vec<f64>,
    mass: DMatrix<f64>,
}

impl Workspace {
    /// Space for `chain`.
    pub fn new(chain: &Chain) -> Workspace {
        let n = chain.dof();
        Workspace {
            poses: vec![Pose::identity(); n],
            acc: vec![Motion::zero(); n],
            force: vec![Force::zero(); n],
            inertia: vec![Articulated::of(&Inertia::zero()); n],
            composite: vec![Inertia::zero(); n],
            u: vec![Force::zero(); n],
            d: vec![0.0; n],
            out: vec![0.0; n],
            mass: DMatrix::zeros(n, n),
        }
    }
}

impl Chain {
    fn check(&self, w: &Workspace, what: &str, v: &[f64]) {
        assert_eq!(v.len(), self.dof(), "{what} has one value per joint");
        assert_eq!(w.out.len(), self.dof(), "the workspace is this chain's");
    }

    fn base_acceleration(&self) -> Motion {
        Motion {
            ang: nalgebra::Vector3::zeros(),
            lin: -self.gravity,
        }
    }

    /// RNEA: τ = M(q) q̈ + C(q, q̇) q̇ + G(q).
    pub fn inverse_dynamics<'w>(
        &self,
        w: &'w mut Workspace,
        q: &[f64],
        dq: &[f64],
        ddq: &[f64],
    ) -> &'w [f64] {
        self.check(w, "q̇", dq);
        self.check(w, "q̈", ddq);
        self.rnea(w, q, Some(dq), Some(ddq), self.base_acceleration())
    }

    /// G(q) of eq. (1): RNEA at rest.
    pub fn gravity_torques<'w>(&self, w: &'w mut Workspace, q: &[f64]) -> &'w [f64] {
        self.rnea(w, q, None, None, self.base_acceleration())
    }

    /// C(q, q̇) q̇ of eq. (1): RNEA without gravity or acceleration.
    pub fn coriolis_torques<'w>(&self, w: &'w mut Workspace, q: &[f64], dq: &[f64]) -> &'w [f64] {
        self.check(w, "q̇", dq);
        self.rnea(w, q, Some(dq), None, Motion::zero())
    }

    /// RNEA with q̇ and q̈ zero where `None`, and base acceleration `a0`.
    fn rnea<'w>(
        &self,
        w: &'w mut Workspace,
        q: &[f64],
        dq: Option<&[f64]>,
        ddq: Option<&[f64]>,
        a0: Motion,
    ) -> &'w [f64] {
        self.check(w, "q", q);
        let (mut v, mut a) = (Motion::zero(), a0);
        for (i, j) in self.joints.iter().enumerate() {
            let x = j.pose(q[i]);
            let s = j.subspace();
            let (dqi, ddqi) = (dq.map_or(0.0, |d| d[i]), ddq.map_or(0.0, |d| d[i]));
            v = x.motion_to_child(&v).add_scaled(&s, dqi);
            a = x
                .motion_to_child(&a)
                .add_scaled(&s, ddqi)
                .add_scaled(&bias_acceleration(&v, &s, dqi), 1.0);
            let iv = j.body.apply(&v);
            w.force[i] = j.body.apply(&a).add_scaled(&v.cross_force(&iv), 1.0);
            w.poses[i] = x;
        }
        for i in (0..self.dof()).rev() {
            w.out[i] = self.joints[i].subspace().dot(&w.force[i]);
            if i > 0 {
                let up = w.poses[i].force_to_parent(&w.force[i]);
                w.force[i - 1] = w.force[i - 1].add_scaled(&up, 1.0);
            }
        }
        &w.out
    }

    /// CRBA: the joint-space inertia M(q) of eq. (1), symmetric positive
    /// definite.
    pub fn mass_matrix<'w>(&self, w: &'w mut Workspace, q: &[f64]) -> &'w DMatrix<f64> {
        self.check(w, "q", q);
        let n = self.dof();
        for (i, j) in self.joints.iter().enumerate() {
            w.poses[i] = j.pose(q[i]);
            w.composite[i] = j.body;
        }
        for i in (1..n).rev() {
            let up = w.composite[i].to_parent(&w.poses[i]);
            w.composite[i - 1] = w.composite[i - 1].plus(&up);
        }
        for i in (0..n).rev() {
            let mut f = w.composite[i].apply(&self.joints[i].subspace());
            w.mass[(i, i)] = self.joints[i].subspace().dot(&f);
            for k in (0..i).rev() {
                f = w.poses[k + 1].force_to_parent(&f);
                let mki = self.joints[k].subspace().dot(&f);
                w.mass[(k, i)] = mki;
                w.mass[(i, k)] = mki;
            }
        }
        &w.mass
    }

    /// ABA: q̈ from eq. (1), M(q) q̈ = τ − C(q, q̇) q̇ − G(q), in O(n).
    pub fn forward_dynamics<'w>(
        &self,
        w: &'w mut Workspace,
        q: &[f64],
        dq: &[f64],
        tau: &[f64],
    ) -> &'w [f64] {
        self.check(w, "q", q);
        self.check(w, "q̇", dq);
        self.check(w, "τ", tau);
        self.aba_velocities(w, q, dq);
        self.aba_inertias(w, tau);
        self.aba_accelerations(w)
    }

    /// Pass 1: velocities, the velocity-product accelerations c = v × S q̇
    /// (kept in `acc`), the bias forces pA = v ×* I v and I^A = I.
    fn aba_velocities(&self, w: &mut Workspace, q: &[f64], dq: &[f64]) {
        let mut v = Motion::zero();
        for (i, j) in self.joints.iter().enumerate() {
            let x = j.pose(q[i]);
            let s = j.subspace();
            v = x.motion_to_child(&v).add_scaled(&s, dq[i]);
            w.poses[i] = x;
            w.acc[i] = bias_acceleration(&v, &s, dq[i]);
            w.inertia[i] = Articulated::of(&j.body);
            w.force[i] = v.cross_force(&j.body.apply(&v));
        }
    }

    /// Pass 2, tip to base: U = I^A S, D = Sᵀ U, u = τ − Sᵀ pA, and each
    /// articulated body handed to its parent. w.out holds u meanwhile.
    fn aba_inertias(&self, w: &mut Workspace, tau: &[f64]) {
        for i in (0..self.dof()).rev() {
            let s = self.joints[i].subspace();
            let u = w.inertia[i].apply(&s);
            let d = s.dot(&u);
            let ui = tau[i] - s.dot(&w.force[i]);
            w.u[i] = u;
            w.d[i] = d;
            w.out[i] = ui;
            if i > 0 {
                let ia = w.inertia[i].minus_outer(&u, d);
                let pa = w.force[i]
                    .add_scaled(&ia.apply(&w.acc[i]), 1.0)
                    .add_scaled(&u, ui / d);
                let x = w.poses[i];
                w.inertia[i - 1] = w.inertia[i - 1].plus(&ia.to_parent(&x));
                w.force[i - 1] = w.force[i - 1].add_scaled(&x.force_to_parent(&pa), 1.0);
            }
        }
    }

    /// Pass 3, base to tip: a = X a_parent + c, q̈ = (u − Uᵀ a) / D.
    fn aba_accelerations<'w>(&self, w: &'w mut Workspace) -> &'w [f64] {
        let mut a = self.base_acceleration();
        for i in 0..self.dof() {
            let s = self.joints[i].subspace();
            let ap = w.poses[i].motion_to_child(&a).add_scaled(&w.acc[i], 1.0);
            let ddq = (w.out[i] - ap.dot(&w.u[i])) / w.d[i];
            w.out[i] = ddq;
            a = ap.add_scaled(&s, ddq);
        }
        &w.out
    }
}

/// c = v × S q̇, the velocity-product acceleration of a joint with a
/// constant subspace.
fn bias_acceleration(v: &Motion, s: &Motion, dq: f64) -> Motion {
    let vj = Motion::zero().add_scaled(s, dq);
    v.cross_motion(&vj)
}
