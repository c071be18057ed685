//! A fixed-base serial chain: its joints in order from the base, the body
//! each one moves, and gravity. What a URDF reduces to (see
//! [`crate::urdf`]), and what the dynamics of [`crate::dynamics`] run on.

use nalgebra::{Matrix3, Vector3};

use crate::spatial::{Inertia, Motion, Pose};

/// How a joint moves its child.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// A turn about the axis (URDF `revolute` and `continuous`), q in rad.
    Revolute,
    /// A slide along the axis (URDF `prismatic`), q in m.
    Prismatic,
}

/// A joint's limits and friction, from its URDF `<limit>` and `<dynamics>`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lowest position (−∞ for a continuous joint).
    pub lower: f64,
    /// Highest position (+∞ for a continuous joint).
    pub upper: f64,
    /// Actuator limit, N m or N (`effort`).
    pub effort: f64,
    /// Speed limit, rad/s or m/s (`velocity`).
    pub velocity: f64,
    /// Viscous friction coefficient (`damping`), N m s/rad.
    pub damping: f64,
    /// Coulomb friction (`friction`), N m.
    pub friction: f64,
}

impl JointLimits {
    /// The joint's rest position: 0, or the limit nearest 0 when 0 is
    /// outside [lower, upper].
    pub fn rest(&self) -> f64 {
        rest_position(self.lower, self.upper)
    }

    /// [lower, upper] where it is a range; `None` for a continuous joint or
    /// a `<limit>` with lower ≥ upper (one without them reads as 0, 0).
    pub fn range(&self) -> Option<(f64, f64)> {
        (self.lower < self.upper && (self.lower, self.upper) != (f64::NEG_INFINITY, f64::INFINITY))
            .then_some((self.lower, self.upper))
    }

    /// No position, effort or speed limit, and no friction.
    pub fn unlimited() -> JointLimits {
        JointLimits {
            lower: f64::NEG_INFINITY,
            upper: f64::INFINITY,
            effort: f64::INFINITY,
            velocity: f64::INFINITY,
            damping: 0.0,
            friction: 0.0,
        }
    }
}

/// One joint of the chain and the body it moves.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// The joint's name in the URDF.
    pub name: String,
    /// The link it moves (its frame is the joint's frame).
    pub link: String,
    /// Revolute or prismatic.
    pub kind: JointKind,
    /// Limits and friction.
    pub limits: JointLimits,
    /// Everything rigidly attached to the joint's link, in its frame.
    pub body: Inertia,
    origin: Pose,
    axis: Vector3<f64>,
    /// R₀[a]× and R₀[a]×², so that R₀ Rot(a, q) = R₀ + sin q R₀[a]× +
    /// (1 − cos q) R₀[a]×² costs no matrix product per step.
    turn: [Matrix3<f64>; 2],
}

impl Joint {
    /// A joint placed at `origin` (its frame at q = 0, in the previous
    /// joint's frame) moving about or along `axis` (normalised here), with
    /// no body yet.
    pub fn new(
        name: &str,
        link: &str,
        kind: JointKind,
        origin: Pose,
        axis: Vector3<f64>,
        limits: JointLimits,
    ) -> Joint {
        let axis = axis.normalize();
        let k = crate::spatial::skew(&axis);
        let rk = origin.rot * k;
        Joint {
            name: name.to_owned(),
            link: link.to_owned(),
            kind,
            limits,
            body: Inertia::zero(),
            origin,
            axis,
            turn: [rk, rk * k],
        }
    }

    /// The joint frame at q = 0 in the previous joint's frame (the base's,
    /// for the first), fixed joints in between folded in.
    pub fn origin(&self) -> &Pose {
        &self.origin
    }

    /// Unit axis in the joint frame.
    pub fn axis(&self) -> &Vector3<f64> {
        &self.axis
    }

    /// The joint's motion subspace S (Featherstone): [axis; 0] or [0; axis].
    pub fn subspace(&self) -> Motion {
        match self.kind {
            JointKind::Revolute => Motion {
                ang: self.axis,
                lin: Vector3::zeros(),
            },
            JointKind::Prismatic => Motion {
                ang: Vector3::zeros(),
                lin: self.axis,
            },
        }
    }

    /// The joint frame at `q` in the previous joint's frame.
    pub fn pose(&self, q: f64) -> Pose {
        match self.kind {
            JointKind::Revolute => {
                let (s, c) = q.sin_cos();
                Pose {
                    rot: self.origin.rot + self.turn[0] * s + self.turn[1] * (1.0 - c),
                    pos: self.origin.pos,
                }
            }
            JointKind::Prismatic => Pose {
                rot: self.origin.rot,
                pos: self.origin.pos + self.origin.rot * self.axis * q,
            },
        }
    }
}

/// 0, or the end of [lower, upper] nearest 0 when 0 is outside it (0 when
/// lower ≥ upper gives no range).
pub fn rest_position(lower: f64, upper: f64) -> f64 {
    match lower < upper {
        true => 0.0_f64.clamp(lower, upper),
        false => 0.0,
    }
}

/// A fixed-base serial arm with n joints.
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    /// The URDF's `<robot name>`.
    pub name: String,
    /// The link fixed to the world.
    pub base_link: String,
    /// The joints, base first.
    pub joints: Vec<Joint>,
    /// The moving joints of the URDF held still and folded into the bodies
    /// (`fixed_joints`, and those `hold_off_chain` holds), with their
    /// positions, in the file's order.
    pub held: Vec<(String, f64)>,
    /// Gravity in the base frame, m/s².
    pub gravity: Vector3<f64>,
}

impl Chain {
    /// The number of joints n.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// The joint names, base first.
    pub fn joint_names(&self) -> Vec<&str> {
        self.joints.iter().map(|j| j.name.as_str()).collect()
    }

    /// The chain with the body each joint moves (its link and the links
    /// fixed to it) made `scale[j]` times heavier: its mass and its
    /// rotational inertia about the centre of mass scaled alike, the centre
    /// of mass kept, as a body of the same shape with a denser material
    /// would be. M, C q̇ and G are linear in the bodies, so each body's share
    /// of them scales by its factor.
    ///
    /// # Panics
    /// If `scale` does not have one factor per joint.
    pub fn with_mass_scale(mut self, scale: &[f64]) -> Chain {
        assert_eq!(scale.len(), self.dof(), "one factor per joint");
        for (j, &s) in self.joints.iter_mut().zip(scale) {
            j.body.mass *= s;
            j.body.rot *= s;
        }
        self
    }

    /// Each joint's frame in the base frame at `q` (forward kinematics).
    pub fn link_poses(&self, q: &[f64]) -> Vec<Pose> {
        assert_eq!(q.len(), self.dof(), "q has one value per joint");
        let mut at = Pose::identity();
        self.joints
            .iter()
            .zip(q)
            .map(|(j, &qj)| {
                at = at.then(&j.pose(qj));
                at
            })
            .collect()
    }

    /// The paper's arm of section 4 as a chain: two revolute joints turning
    /// about −y in the x–z plane (q from the horizontal, gravity along −z),
    /// point masses `masses_kg` at the link ends `lengths_m`. Its M, C q̇
    /// and G equal the closed forms of section 4 (and of `npd_model::Arm`).
    pub fn planar_two_link(masses_kg: [f64; 2], lengths_m: [f64; 2], gravity_mps2: f64) -> Chain {
        let joint = |i: usize, offset: f64| {
            let limits = JointLimits::unlimited();
            let origin = Pose::from_xyz_rpy([offset, 0.0, 0.0], [0.0; 3]);
            let (name, link) = (format!("joint{}", i + 1), format!("link{}", i + 1));
            let mut j = Joint::new(
                &name,
                &link,
                JointKind::Revolute,
                origin,
                -Vector3::y(),
                limits,
            );
            j.body = Inertia {
                mass: masses_kg[i],
                com: Vector3::new(lengths_m[i], 0.0, 0.0),
                rot: Matrix3::zeros(),
            };
            j
        };
        Chain {
            name: "npd_paper_arm".into(),
            base_link: "world".into(),
            joints: vec![joint(0, 0.0), joint(1, lengths_m[0])],
            held: Vec::new(),
            gravity: Vector3::new(0.0, 0.0, -gravity_mps2),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn a_revolute_pose_is_its_origin_then_the_turn_about_its_axis() {
        let axis = Vector3::new(0.3, -0.5, 0.8);
        let origin = Pose::from_xyz_rpy([0.1, 0.2, 0.3], [0.7, -0.2, 1.9]);
        let limits = JointLimits::unlimited();
        let j = Joint::new("j", "l", JointKind::Revolute, origin, axis * 2.0, limits);
        let turn = nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), 0.9);
        assert_relative_eq!(j.pose(0.9).rot, origin.rot * turn.matrix(), epsilon = 1e-15);
        assert_eq!(j.pose(0.9).pos, origin.pos);
        let p = Joint::new("p", "l", JointKind::Prismatic, origin, axis, limits);
        assert_relative_eq!(
            p.pose(0.5).pos,
            origin.pos + origin.rot * axis.normalize() * 0.5,
            epsilon = 1e-15
        );
    }

    #[test]
    fn forward_kinematics_of_the_paper_arm() {
        let c = Chain::planar_two_link([10.0, 3.0], [1.1, 0.8], 9.8);
        let (q1, q2) = (0.4, -1.2);
        let poses = c.link_poses(&[q1, q2]);
        // Link 2's frame sits at the end of link 1: (l1 cos q1, 0, l1 sin q1).
        assert_relative_eq!(
            poses[1].pos,
            Vector3::new(1.1 * q1.cos(), 0.0, 1.1 * q1.sin()),
            epsilon = 1e-15
        );
        // Its x axis points along q1 + q2 from the horizontal.
        let tip_dir = poses[1].rot * Vector3::x();
        assert_relative_eq!(
            tip_dir,
            Vector3::new((q1 + q2).cos(), 0.0, (q1 + q2).sin()),
            epsilon = 1e-15
        );
    }
}
