//! The rigid-body model of the paper's two-link arm (section 4): M(q),
//! C(q, q̇), G(q) and the energies.
//!
//! It lives here, not in the simulator, because both sides of the loop need
//! it: the plant integrates it, controllers compensate gravity with it. A
//! controller crate must never link the simulator (the plant may be a real
//! robot). Pure: no IPC, no clock, no I/O, no allocation.
//!
//! M, C and G are `#[inline]`: the plant calls them from another crate at
//! each of a period's 40 RK4 stages, and as calls they cost half the period
//! (`cargo bench --bench micro -- physics/`: 3.4 µs a period, 1.8 inlined).

use nalgebra::{Matrix2, Vector2};

use crate::config::ArmParams;

/// Rigid-body model of the point-mass two-link arm of section 4: link masses
/// concentrated at the link ends, angles measured from the horizontal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arm {
    m1: f64,
    m2: f64,
    l1: f64,
    l2: f64,
    g: f64,
}

impl Arm {
    /// From validated parameters.
    pub fn new(p: &ArmParams) -> Arm {
        Arm {
            m1: p.masses_kg[0],
            m2: p.masses_kg[1],
            l1: p.lengths_m[0],
            l2: p.lengths_m[1],
            g: p.gravity_mps2,
        }
    }

    /// The arm of the paper's section 4: m = [10, 3] kg, l = [1.1, 0.8] m,
    /// g = 9.8 m/s² (what `configs/paper-*.toml` hold; tests use it).
    pub fn paper() -> Arm {
        Arm::new(&ArmParams {
            masses_kg: [10.0, 3.0],
            lengths_m: [1.1, 0.8],
            gravity_mps2: 9.8,
        })
    }

    /// Inertia matrix M(q) of section 4.
    #[inline]
    pub fn mass_matrix(&self, q: &Vector2<f64>) -> Matrix2<f64> {
        let Arm { m1, m2, l1, l2, .. } = *self;
        let c2 = q[1].cos();
        let m11 = m1 * l1 * l1 + m2 * (l1 * l1 + l2 * l2 + 2.0 * l1 * l2 * c2);
        let m12 = m2 * l2 * l2 + m2 * l1 * l2 * c2;
        let m22 = m2 * l2 * l2;
        Matrix2::new(m11, m12, m12, m22)
    }

    /// Coriolis and centrifugal torques C(q, q̇) as printed in section 4 (a
    /// vector; eq. (1) writes it as C(q, q̇) without the q̇ factor).
    #[inline]
    pub fn coriolis(&self, q: &Vector2<f64>, dq: &Vector2<f64>) -> Vector2<f64> {
        let h = self.m2 * self.l1 * self.l2 * q[1].sin();
        Vector2::new(
            -h * dq[1] * dq[1] - 2.0 * h * dq[0] * dq[1],
            h * dq[0] * dq[0],
        )
    }

    /// The Christoffel-symbol matrix C(q, q̇) with C(q, q̇) q̇ = [`Arm::coriolis`],
    /// for which eq. (2) (skew symmetry of ½Ṁ − C) holds.
    #[inline]
    pub fn coriolis_matrix(&self, q: &Vector2<f64>, dq: &Vector2<f64>) -> Matrix2<f64> {
        let h = self.m2 * self.l1 * self.l2 * q[1].sin();
        Matrix2::new(-h * dq[1], -h * (dq[0] + dq[1]), h * dq[0], 0.0)
    }

    /// Gravity torques G(q) of section 4; with the paper's parameters
    /// 23.52 cos(q1+q2) + 140.14 cos q1 and 23.52 cos(q1+q2), eqs. (7)-(8).
    #[inline]
    pub fn gravity(&self, q: &Vector2<f64>) -> Vector2<f64> {
        let Arm { m1, m2, l1, l2, g } = *self;
        let c1 = q[0].cos();
        let c12 = (q[0] + q[1]).cos();
        Vector2::new(
            m2 * l2 * g * c12 + (m1 + m2) * l1 * g * c1,
            m2 * l2 * g * c12,
        )
    }

    /// Potential energy U(q), whose gradient is G(q).
    pub fn potential_energy(&self, q: &Vector2<f64>) -> f64 {
        let Arm { m1, m2, l1, l2, g } = *self;
        let y1 = l1 * q[0].sin();
        let y2 = y1 + l2 * (q[0] + q[1]).sin();
        m1 * g * y1 + m2 * g * y2
    }

    /// Kinetic energy ½ q̇ᵀ M(q) q̇.
    pub fn kinetic_energy(&self, q: &Vector2<f64>, dq: &Vector2<f64>) -> f64 {
        0.5 * dq.dot(&(self.mass_matrix(q) * dq))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    fn paper_arm() -> Arm {
        Arm::paper()
    }

    #[test]
    fn gravity_matches_eqs_7_and_8() {
        // 23.52 = m2 l2 g, 140.14 = (m1 + m2) l1 g with the paper's parameters.
        let arm = paper_arm();
        let q = Vector2::new(0.3, -0.7);
        let g = arm.gravity(&q);
        let c12 = (q[0] + q[1]).cos();
        assert_relative_eq!(g[0], 23.52 * c12 + 140.14 * q[0].cos(), epsilon = 1e-9);
        assert_relative_eq!(g[1], 23.52 * c12, epsilon = 1e-9);
    }

    proptest! {
        #[test]
        fn mass_matrix_is_symmetric_positive_definite(q1 in -3.2f64..3.2, q2 in -3.2f64..3.2) {
            let m = paper_arm().mass_matrix(&Vector2::new(q1, q2));
            prop_assert_eq!(m[(0, 1)], m[(1, 0)]);
            prop_assert!(m[(0, 0)] > 0.0);
            prop_assert!(m.determinant() > 0.0);
            prop_assert!(m.cholesky().is_some());
        }

        #[test]
        fn gravity_is_gradient_of_potential(q1 in -3.2f64..3.2, q2 in -3.2f64..3.2) {
            let arm = paper_arm();
            let q = Vector2::new(q1, q2);
            let h = 1e-6;
            for j in 0..2 {
                let mut qp = q; qp[j] += h;
                let mut qm = q; qm[j] -= h;
                let fd = (arm.potential_energy(&qp) - arm.potential_energy(&qm)) / (2.0 * h);
                prop_assert!((fd - arm.gravity(&q)[j]).abs() < 1e-5, "joint {} fd {} G {}", j, fd, arm.gravity(&q)[j]);
            }
        }

        #[test]
        fn half_mdot_minus_c_is_skew_symmetric(
            q1 in -3.2f64..3.2, q2 in -3.2f64..3.2, v1 in -5.0f64..5.0, v2 in -5.0f64..5.0
        ) {
            let arm = paper_arm();
            let q = Vector2::new(q1, q2);
            let dq = Vector2::new(v1, v2);
            // Ṁ by central differences along q̇.
            let h = 1e-6;
            let mdot = (arm.mass_matrix(&(q + dq * h)) - arm.mass_matrix(&(q - dq * h))) / (2.0 * h);
            let c = arm.coriolis_matrix(&q, &dq);
            let n = mdot * 0.5 - c;
            prop_assert!((n + n.transpose()).abs().max() < 1e-5);
            // eq. (2): q̇ᵀ(½Ṁ − C)q̇ = 0.
            prop_assert!(dq.dot(&(n * dq)).abs() < 1e-4);
            // And the matrix form reproduces the printed vector C(q, q̇).
            prop_assert!((c * dq - arm.coriolis(&q, &dq)).abs().max() < 1e-9);
        }
    }
}
