//! The robot description a log carries on `/robot_description`: a URDF
//! of the paper's arm (section 4), from which the 3D panels of Foxglove
//! and Lichtblick draw the arm and move it with `/joint_states`.
//!
//! Geometry: the arm moves in a vertical plane; q is measured from the
//! horizontal (the plant's G(q), eqs. (7) and (8)), so in the viewer's
//! z-up world the plane is x–z and joint i turns about −y. Links:
//! `world` → `link1` (joint `joint1` at the origin) → `link2` (`joint2` at
//! the end of link 1) → `tip`. Each link is a cylinder along its x with its
//! mass a sphere at its end, as in the model. The target arm is the same
//! chain, faded, with fixed joints at the target q. Pure: builds text.

use std::fmt::Write;

use npd_model::{Config, JOINTS};

use crate::ros2::{Quaternion, Transform, Vector3};

/// The joint names of the paper's arm, in the chain's order (the names of
/// `/joint_states`).
pub const JOINT_NAMES: [&str; JOINTS] = ["joint1", "joint2"];

/// The URDF's root link.
pub const ROOT_LINK: &str = "world";

/// The moving links, in the chain's order: joint j moves `LINK_NAMES[j]`
/// (the frames of `/tf`; the target arm's are these with `target_`).
pub const LINK_NAMES: [&str; JOINTS] = ["link1", "link2"];

/// What the URDF draws of the arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmGeometry {
    /// Link lengths, m.
    pub lengths_m: [f64; JOINTS],
    /// Point masses at the link ends, kg.
    pub masses_kg: [f64; JOINTS],
    /// The target q, rad (drawn as a faded second arm).
    pub target_q: [f64; JOINTS],
}

impl ArmGeometry {
    /// The arm of a config, if it is the paper's (a URDF arm's log
    /// carries its own URDF).
    pub fn of(cfg: &Config) -> Option<ArmGeometry> {
        let arm = cfg.robot.arm.paper()?;
        Some(ArmGeometry {
            lengths_m: arm.lengths_m,
            masses_kg: arm.masses_kg,
            target_q: cfg.target_q.pair(),
        })
    }

    /// The frames of the moving joints at `q`, as the URDF places them:
    /// (parent link, child link, parent → child), for `/tf` (a viewer's
    /// URDF layer that does not move joints from `/joint_states` moves the
    /// links by these).
    pub fn transforms(
        &self,
        q: [f64; JOINTS],
    ) -> [(&'static str, &'static str, Transform); JOINTS] {
        std::array::from_fn(|j| {
            let parent = if j == 0 { ROOT_LINK } else { LINK_NAMES[j - 1] };
            let offset = if j == 0 { 0.0 } else { self.lengths_m[j - 1] };
            // A turn by q about −y: (x, y, z, w) = (0, −sin(q/2), 0, cos(q/2)).
            let (s, c) = (0.5 * q[j]).sin_cos();
            let transform = Transform {
                translation: Vector3 {
                    x: offset,
                    y: 0.0,
                    z: 0.0,
                },
                rotation: Quaternion {
                    x: 0.0,
                    y: -s,
                    z: 0.0,
                    w: c,
                },
            };
            (parent, LINK_NAMES[j], transform)
        })
    }

    /// The URDF: the moving arm (continuous joints named [`JOINT_NAMES`])
    /// and the target arm (fixed joints at the target q).
    pub fn urdf(&self) -> String {
        let mut u = String::from("<?xml version=\"1.0\"?>\n<robot name=\"npd_paper_arm\">\n");
        for (link, rgb) in LINK_NAMES.iter().zip(["0.12 0.47 0.71", "0.84 0.15 0.16"]) {
            let _ = writeln!(
                u,
                "  <material name=\"{link}\"><color rgba=\"{rgb} 1\"/></material>\n  <material name=\"target_{link}\"><color rgba=\"{rgb} 0.25\"/></material>",
            );
        }
        let _ = writeln!(u, "  <link name=\"{ROOT_LINK}\"/>");
        self.chain(&mut u, "", None);
        self.chain(&mut u, "target_", Some(self.target_q));
        u.push_str("</robot>\n");
        u
    }

    /// One chain: continuous joints (`at` = None) or fixed at `at`.
    fn chain(&self, u: &mut String, prefix: &str, at: Option<[f64; JOINTS]>) {
        let heaviest = self.masses_kg.iter().copied().fold(f64::MIN, f64::max);
        let mut parent = ROOT_LINK.to_owned();
        let mut offset = 0.0;
        for j in 0..JOINTS {
            let (l, m) = (self.lengths_m[j], self.masses_kg[j]);
            let link = format!("{prefix}{}", LINK_NAMES[j]);
            let (kind, pitch, axis) = match at {
                None => ("continuous", 0.0, "  <axis xyz=\"0 -1 0\"/>"),
                Some(q) => ("fixed", -q[j], ""),
            };
            let _ = writeln!(
                u,
                "  <joint name=\"{prefix}{joint}\" type=\"{kind}\"><parent link=\"{parent}\"/><child link=\"{link}\"/><origin xyz=\"{offset} 0 0\" rpy=\"0 {pitch} 0\"/>{axis}</joint>",
                joint = JOINT_NAMES[j]
            );
            let radius = 0.5 * (0.08 + 0.12 * (m / heaviest).cbrt());
            let _ = writeln!(
                u,
                "  <link name=\"{link}\">\n    <inertial><origin xyz=\"{l} 0 0\"/><mass value=\"{m}\"/><inertia ixx=\"1e-9\" ixy=\"0\" ixz=\"0\" iyy=\"1e-9\" iyz=\"0\" izz=\"1e-9\"/></inertial>\n    <visual><origin xyz=\"{h} 0 0\" rpy=\"0 {quarter} 0\"/><geometry><cylinder radius=\"0.025\" length=\"{l}\"/></geometry><material name=\"{link}\"/></visual>\n    <visual><origin xyz=\"{l} 0 0\"/><geometry><sphere radius=\"{radius}\"/></geometry><material name=\"{link}\"/></visual>\n  </link>",
                h = 0.5 * l,
                quarter = std::f64::consts::FRAC_PI_2,
            );
            parent = link;
            offset = l;
        }
        let _ = writeln!(
            u,
            "  <joint name=\"{prefix}tip_joint\" type=\"fixed\"><parent link=\"{parent}\"/><child link=\"{prefix}tip\"/><origin xyz=\"{offset} 0 0\"/></joint>\n  <link name=\"{prefix}tip\"/>"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arm() -> ArmGeometry {
        ArmGeometry {
            lengths_m: [0.45, 0.45],
            masses_kg: [23.902, 1.285],
            target_q: [0.785, 1.57],
        }
    }

    #[test]
    fn the_urdf_names_the_moving_joints_and_fixes_the_target() {
        let u = arm().urdf();
        for name in JOINT_NAMES {
            let want = format!("<joint name=\"{name}\" type=\"continuous\">");
            assert_eq!(u.matches(&want).count(), 1, "{name} in\n{u}");
        }
        assert!(u.contains("<joint name=\"target_joint2\" type=\"fixed\"><parent link=\"target_link1\"/><child link=\"target_link2\"/><origin xyz=\"0.45 0 0\" rpy=\"0 -1.57 0\"/></joint>"));
        assert!(u.contains("<mass value=\"23.902\"/>"));
        // Every element opened is closed (a cheap well-formedness count).
        assert_eq!(u.matches("<link ").count(), 7);
        assert_eq!(u.matches("<joint ").count(), u.matches("</joint>").count());
        assert_eq!(
            u.matches("<visual>").count(),
            u.matches("</visual>").count()
        );
    }
}
