//! Every joint of a URDF as a frame: what a viewer's `/tf` needs to place
//! each link of the file, fixed ones included, at the chain's q. The chain
//! ([`crate::Chain`]) folds fixed joints into bodies; a viewer's URDF layer
//! draws the file's links, each in its own frame, moved by parent → child
//! transforms. Pure: builds poses.

use nalgebra::Vector3;
use urdf_rs::JointType;

use crate::chain::{Chain, Joint, JointKind, JointLimits};
use crate::spatial::Pose;
use crate::urdf::UrdfError;

/// One joint of the URDF: its parent and child links and how its pose
/// follows q.
#[derive(Debug, Clone)]
struct Frame {
    parent: String,
    child: String,
    joint: Joint,
    /// Index in the chain's q, or the held value (0 for fixed joints and
    /// moving joints off the chain).
    at: At,
}

#[derive(Debug, Clone, Copy)]
enum At {
    Chain(usize),
    Held(f64),
}

/// The frames of every joint of a URDF, in the file's order.
#[derive(Debug, Clone)]
pub struct UrdfFrames {
    frames: Vec<Frame>,
    base: String,
}

impl UrdfFrames {
    /// The frames of the URDF `text`, whose chain is `chain`: a joint of
    /// the chain follows its q, a held joint its held value
    /// ([`Chain::held`]), any other joint stays at zero.
    pub fn from_str(text: &str, chain: &Chain) -> Result<UrdfFrames, UrdfError> {
        let robot = urdf_rs::read_from_string(text)
            .map_err(|e| UrdfError::Parse(e.to_string().lines().next().unwrap_or("").to_owned()))?;
        let frames = robot
            .joints
            .iter()
            .map(|j| {
                let held = chain.held.iter().find(|(n, _)| *n == j.name);
                let at = match chain.joints.iter().position(|c| c.name == j.name) {
                    Some(i) => At::Chain(i),
                    None => At::Held(held.map_or(0.0, |(_, q)| *q)),
                };
                let kind = if j.joint_type == JointType::Prismatic {
                    JointKind::Prismatic
                } else {
                    JointKind::Revolute
                };
                let moves = !matches!(j.joint_type, JointType::Fixed);
                let axis = Vector3::from(j.axis.xyz.0);
                let axis = if moves && axis.norm() > 0.0 {
                    axis
                } else {
                    Vector3::z()
                };
                let origin = Pose::from_xyz_rpy(j.origin.xyz.0, j.origin.rpy.0);
                let joint = Joint::new(
                    &j.name,
                    &j.child.link,
                    kind,
                    origin,
                    axis,
                    JointLimits::unlimited(),
                );
                Frame {
                    parent: j.parent.link.clone(),
                    child: j.child.link.clone(),
                    joint,
                    at: if moves { at } else { At::Held(0.0) },
                }
            })
            .collect();
        Ok(UrdfFrames {
            frames,
            base: chain.base_link.clone(),
        })
    }

    /// The chain's base link (the root of the frames).
    pub fn base(&self) -> &str {
        &self.base
    }

    /// Number of joints (of transforms per call of [`UrdfFrames::at`]).
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// True for a URDF without joints.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// (parent link, child link, the child's pose in its parent) of every
    /// joint at the chain's `q`.
    pub fn at<'a>(&'a self, q: &'a [f64]) -> impl Iterator<Item = (&'a str, &'a str, Pose)> + 'a {
        self.frames.iter().map(move |f| {
            let v = match f.at {
                At::Chain(i) => q[i],
                At::Held(v) => v,
            };
            (f.parent.as_str(), f.child.as_str(), f.joint.pose(v))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWO: &str = r#"<robot name="two">
      <link name="base"/>
      <link name="a"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
      <link name="b"><inertial><mass value="1"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
      <link name="tool"/>
      <joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
        <origin xyz="0 0 0.5" rpy="0 0 0"/><axis xyz="0 0 1"/><limit effort="10" velocity="1" lower="-3" upper="3"/></joint>
      <joint name="j2" type="revolute"><parent link="a"/><child link="b"/>
        <origin xyz="1 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit effort="10" velocity="1" lower="-3" upper="3"/></joint>
      <joint name="fix" type="fixed"><parent link="b"/><child link="tool"/>
        <origin xyz="0.2 0 0" rpy="0 0 0"/></joint>
    </robot>"#;

    #[test]
    fn each_joint_is_its_origin_then_its_turn_by_q_and_fixed_ones_stay() {
        let chain = crate::urdf::chain_from_str(TWO, &crate::ChainSpec::default()).unwrap();
        let frames = UrdfFrames::from_str(TWO, &chain).unwrap();
        assert_eq!(frames.len(), 3);
        let q = [std::f64::consts::FRAC_PI_2, 0.3];
        let got: Vec<_> = frames.at(&q).collect();
        // j1: 0.5 m up, a quarter turn about z (x → y), computed by hand.
        assert_eq!((got[0].0, got[0].1), ("base", "a"));
        assert!((got[0].2.pos - Vector3::new(0.0, 0.0, 0.5)).norm() < 1e-15);
        assert!((got[0].2.rot * Vector3::x() - Vector3::y()).norm() < 1e-15);
        // j2: 1 m along a's x, turned by 0.3 about y: x → (cos 0.3, 0, −sin 0.3).
        let x = got[1].2.rot * Vector3::x();
        assert!((x - Vector3::new(0.3f64.cos(), 0.0, -(0.3f64.sin()))).norm() < 1e-15);
        assert!((got[1].2.pos - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-15);
        // The fixed joint: its origin only, whatever q.
        assert_eq!((got[2].0, got[2].1), ("b", "tool"));
        assert!((got[2].2.rot - nalgebra::Matrix3::identity()).norm() < 1e-15);
        assert!((got[2].2.pos - Vector3::new(0.2, 0.0, 0.0)).norm() < 1e-15);
    }
}
