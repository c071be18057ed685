//! Spatial vectors and inertias (Featherstone's notation), in 3×3 blocks.
//!
//! A motion vector is [ω; v] (angular, then linear at the frame's origin),
//! a force vector [n; f] (moment about the origin, then force). Frames are
//! placed by a [`Pose`]: the child's axes and origin in its parent.

use nalgebra::{Matrix3, Vector3};

/// The pose of a child frame in its parent: the child's axes `rot` and
/// its origin `pos`, both in parent coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Child axes in parent coordinates (columns).
    pub rot: Matrix3<f64>,
    /// Child origin in parent coordinates, m.
    pub pos: Vector3<f64>,
}

impl Pose {
    /// The identity placement.
    pub fn identity() -> Pose {
        Pose {
            rot: Matrix3::identity(),
            pos: Vector3::zeros(),
        }
    }

    /// URDF's `<origin xyz rpy>`: fixed-axis roll about x, pitch about y,
    /// yaw about z, so R = Rz(yaw) Ry(pitch) Rx(roll).
    pub fn from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Pose {
        let rot = nalgebra::Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]);
        Pose {
            rot: *rot.matrix(),
            pos: Vector3::from(xyz),
        }
    }

    /// `child` (placed in this pose's frame) placed in this pose's parent.
    pub fn then(&self, child: &Pose) -> Pose {
        Pose {
            rot: self.rot * child.rot,
            pos: self.pos + self.rot * child.pos,
        }
    }

    /// A motion vector from parent to child coordinates.
    pub fn motion_to_child(&self, m: &Motion) -> Motion {
        let rt = self.rot.transpose();
        Motion {
            ang: rt * m.ang,
            lin: rt * (m.lin + m.ang.cross(&self.pos)),
        }
    }

    /// A force vector from child to parent coordinates.
    pub fn force_to_parent(&self, f: &Force) -> Force {
        let lin = self.rot * f.lin;
        Force {
            ang: self.rot * f.ang + self.pos.cross(&lin),
            lin,
        }
    }
}

/// A spatial motion vector [ω; v].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Motion {
    /// Angular velocity (or acceleration).
    pub ang: Vector3<f64>,
    /// Linear velocity (or acceleration) of the point at the origin.
    pub lin: Vector3<f64>,
}

impl Motion {
    /// The zero motion.
    pub fn zero() -> Motion {
        Motion::default()
    }

    /// `self × m` for motions (Featherstone's ×).
    pub fn cross_motion(&self, m: &Motion) -> Motion {
        Motion {
            ang: self.ang.cross(&m.ang),
            lin: self.ang.cross(&m.lin) + self.lin.cross(&m.ang),
        }
    }

    /// `self ×* f` for forces (Featherstone's ×*).
    pub fn cross_force(&self, f: &Force) -> Force {
        Force {
            ang: self.ang.cross(&f.ang) + self.lin.cross(&f.lin),
            lin: self.ang.cross(&f.lin),
        }
    }

    /// `self + m * s`.
    pub fn add_scaled(&self, m: &Motion, s: f64) -> Motion {
        Motion {
            ang: self.ang + m.ang * s,
            lin: self.lin + m.lin * s,
        }
    }

    /// The power pairing mᵀ f.
    pub fn dot(&self, f: &Force) -> f64 {
        self.ang.dot(&f.ang) + self.lin.dot(&f.lin)
    }
}

/// A spatial force vector [n; f].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Force {
    /// Moment about the origin.
    pub ang: Vector3<f64>,
    /// Force.
    pub lin: Vector3<f64>,
}

impl Force {
    /// The zero force.
    pub fn zero() -> Force {
        Force::default()
    }

    /// `self + f * s`.
    pub fn add_scaled(&self, f: &Force, s: f64) -> Force {
        Force {
            ang: self.ang + f.ang * s,
            lin: self.lin + f.lin * s,
        }
    }
}

/// `[c]×`, the matrix with `[c]× x = c × x`.
pub fn skew(c: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -c.z, c.y, c.z, 0.0, -c.x, -c.y, c.x, 0.0)
}

/// A rigid body's inertia: mass, centre of mass and the rotational inertia
/// about the centre of mass, in the body's frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Inertia {
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass, m.
    pub com: Vector3<f64>,
    /// Rotational inertia about the centre of mass, kg m².
    pub rot: Matrix3<f64>,
}

impl Inertia {
    /// No body at all.
    pub fn zero() -> Inertia {
        Inertia {
            mass: 0.0,
            com: Vector3::zeros(),
            rot: Matrix3::zeros(),
        }
    }

    /// The momentum I v of the body moving with `v`.
    pub fn apply(&self, v: &Motion) -> Force {
        let h = (v.lin - self.com.cross(&v.ang)) * self.mass;
        Force {
            ang: self.rot * v.ang + self.com.cross(&h),
            lin: h,
        }
    }

    /// The same body, described in the parent of `pose`.
    pub fn to_parent(&self, pose: &Pose) -> Inertia {
        Inertia {
            mass: self.mass,
            com: pose.rot * self.com + pose.pos,
            rot: pose.rot * self.rot * pose.rot.transpose(),
        }
    }

    /// Two bodies rigidly joined (both in the same frame): masses add, the
    /// centre of mass is their weighted mean, and each rotational inertia
    /// moves to it by the parallel-axis theorem.
    pub fn plus(&self, other: &Inertia) -> Inertia {
        // A massless side moves nothing (and keeps the other's centre of
        // mass exact).
        if self.mass == 0.0 || other.mass == 0.0 {
            let heavy = if self.mass == 0.0 { other } else { self };
            return Inertia {
                rot: self.rot + other.rot,
                ..*heavy
            };
        }
        let mass = self.mass + other.mass;
        let com = (self.com * self.mass + other.com * other.mass) / mass;
        let shifted = |b: &Inertia| {
            let d = b.com - com;
            b.rot + (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * b.mass
        };
        Inertia {
            mass,
            com,
            rot: shifted(self) + shifted(other),
        }
    }
}

/// An articulated-body inertia (ABA): a symmetric 6×6 [[A, B], [Bᵀ, C]]
/// kept as its three blocks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Articulated {
    /// Angular–angular block A.
    pub a: Matrix3<f64>,
    /// Angular–linear block B.
    pub b: Matrix3<f64>,
    /// Linear–linear block C.
    pub c: Matrix3<f64>,
}

impl Articulated {
    /// The 6×6 form of a rigid body's inertia about the frame's origin:
    /// A = Ic + m [c]×[c]×ᵀ, B = m [c]×, C = m 1.
    pub fn of(i: &Inertia) -> Articulated {
        let cx = skew(&i.com);
        Articulated {
            a: i.rot + cx * cx.transpose() * i.mass,
            b: cx * i.mass,
            c: Matrix3::identity() * i.mass,
        }
    }

    /// I m.
    pub fn apply(&self, m: &Motion) -> Force {
        Force {
            ang: self.a * m.ang + self.b * m.lin,
            lin: self.b.transpose() * m.ang + self.c * m.lin,
        }
    }

    /// `self − u uᵀ / d` for u a force-like 6-vector.
    pub fn minus_outer(&self, u: &Force, d: f64) -> Articulated {
        Articulated {
            a: self.a - u.ang * u.ang.transpose() / d,
            b: self.b - u.ang * u.lin.transpose() / d,
            c: self.c - u.lin * u.lin.transpose() / d,
        }
    }

    /// Sum of two inertias in the same frame.
    pub fn plus(&self, o: &Articulated) -> Articulated {
        Articulated {
            a: self.a + o.a,
            b: self.b + o.b,
            c: self.c + o.c,
        }
    }

    /// Xᵀ I X: the inertia in the parent of `pose`, where X maps parent
    /// motions to child ones. A rotation, then a shift by p (P = [p]×):
    /// A'' = A' − B'P + P B'ᵀ − P C' P, B'' = B' + P C', C'' = C'.
    pub fn to_parent(&self, pose: &Pose) -> Articulated {
        let (r, rt) = (pose.rot, pose.rot.transpose());
        let (a, b, c) = (r * self.a * rt, r * self.b * rt, r * self.c * rt);
        let p = skew(&pose.pos);
        let pc = p * c;
        Articulated {
            a: a - b * p + p * b.transpose() - pc * p,
            b: b + pc,
            c,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::{Matrix6, Vector6};

    fn pose() -> Pose {
        Pose::from_xyz_rpy([0.3, -0.2, 0.5], [0.4, -1.1, 2.0])
    }

    fn body() -> Inertia {
        Inertia {
            mass: 2.5,
            com: Vector3::new(0.1, 0.2, -0.3),
            rot: Matrix3::new(0.3, 0.01, -0.02, 0.01, 0.2, 0.03, -0.02, 0.03, 0.25),
        }
    }

    /// The 6×6 motion transform parent → child, written out as in
    /// Featherstone's book (eq. 2.24 form), independently of the blocks.
    fn x_matrix(p: &Pose) -> Matrix6<f64> {
        let rt = p.rot.transpose();
        let mut x = Matrix6::zeros();
        x.fixed_view_mut::<3, 3>(0, 0).copy_from(&rt);
        x.fixed_view_mut::<3, 3>(3, 3).copy_from(&rt);
        x.fixed_view_mut::<3, 3>(3, 0)
            .copy_from(&(-rt * skew(&p.pos)));
        x
    }

    fn six(a: &Articulated) -> Matrix6<f64> {
        let mut m = Matrix6::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&a.a);
        m.fixed_view_mut::<3, 3>(0, 3).copy_from(&a.b);
        m.fixed_view_mut::<3, 3>(3, 0).copy_from(&a.b.transpose());
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&a.c);
        m
    }

    #[test]
    fn transforms_agree_with_the_6x6_matrices() {
        let p = pose();
        let m = Motion {
            ang: Vector3::new(0.5, -1.0, 2.0),
            lin: Vector3::new(-0.3, 0.7, 0.1),
        };
        let mv = Vector6::new(m.ang.x, m.ang.y, m.ang.z, m.lin.x, m.lin.y, m.lin.z);
        let child = x_matrix(&p) * mv;
        let got = p.motion_to_child(&m);
        assert_relative_eq!(
            got.ang,
            child.fixed_rows::<3>(0).into_owned(),
            epsilon = 1e-14
        );
        assert_relative_eq!(
            got.lin,
            child.fixed_rows::<3>(3).into_owned(),
            epsilon = 1e-14
        );
        // Forces go by Xᵀ, and power is frame-independent.
        let f = Force {
            ang: Vector3::new(1.0, 2.0, -0.5),
            lin: Vector3::new(0.2, -0.4, 0.9),
        };
        let fp = p.force_to_parent(&f);
        let parent_power = m.dot(&fp);
        assert_relative_eq!(parent_power, got.dot(&f), epsilon = 1e-13);
        // Articulated inertia: blocks against Xᵀ I X in 6×6.
        let ia = Articulated::of(&body());
        let want = x_matrix(&p).transpose() * six(&ia) * x_matrix(&p);
        assert_relative_eq!(six(&ia.to_parent(&p)), want, epsilon = 1e-13);
        // A rigid body moved to the parent is the same inertia either way.
        let rigid = Articulated::of(&body().to_parent(&p));
        assert_relative_eq!(six(&rigid), want, epsilon = 1e-13);
    }

    #[test]
    fn momentum_matches_the_6x6_inertia() {
        let b = body();
        let m = Motion {
            ang: Vector3::new(0.5, -1.0, 2.0),
            lin: Vector3::new(-0.3, 0.7, 0.1),
        };
        assert_relative_eq!(
            b.apply(&m).ang,
            Articulated::of(&b).apply(&m).ang,
            epsilon = 1e-14
        );
        assert_relative_eq!(
            b.apply(&m).lin,
            Articulated::of(&b).apply(&m).lin,
            epsilon = 1e-14
        );
    }

    #[test]
    fn joining_bodies_adds_their_6x6_inertias() {
        let a = body();
        let b = Inertia {
            mass: 0.7,
            com: Vector3::new(-0.4, 0.0, 0.2),
            rot: Matrix3::from_diagonal(&Vector3::new(0.01, 0.02, 0.03)),
        };
        let joined = Articulated::of(&a.plus(&b));
        let sum = Articulated::of(&a).plus(&Articulated::of(&b));
        assert_relative_eq!(six(&joined), six(&sum), epsilon = 1e-13);
    }

    #[test]
    fn rpy_is_fixed_axis_roll_pitch_yaw() {
        // Yaw 90° alone turns x into y.
        let p = Pose::from_xyz_rpy([0.0; 3], [0.0, 0.0, std::f64::consts::FRAC_PI_2]);
        assert_relative_eq!(p.rot * Vector3::x(), Vector3::y(), epsilon = 1e-15);
        // Roll then pitch: R = Ry(p) Rx(r), so z under roll 90° (→ −y) is
        // unchanged by a pitch about y.
        let p = Pose::from_xyz_rpy([0.0; 3], [std::f64::consts::FRAC_PI_2, 0.3, 0.0]);
        assert_relative_eq!(p.rot * Vector3::z(), -Vector3::y(), epsilon = 1e-15);
    }
}
