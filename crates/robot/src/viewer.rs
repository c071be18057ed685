//! A URDF a viewer can draw without the robot's mesh files: the file's
//! links and joints as they are, each mesh visual replaced by primitives
//! built from the kinematics and the inertias (a cylinder from the link's
//! frame to each child joint, a sphere at the centre of mass). Foxglove's
//! and Lichtblick's 3D panels cannot fetch `package://` meshes from a log,
//! and the URDFs of example-robot-data draw with meshes only. Pure: text in,
//! text out, through urdf-rs's reader and writer.

use nalgebra::{Rotation3, Vector3};
use urdf_rs::{Color, Geometry, Material, Pose, Vec3, Vec4, Visual};

use crate::urdf::UrdfError;

/// Radius of a link's cylinder, m.
const LINK_RADIUS_M: f64 = 0.03;
/// Radius of the centre-of-mass sphere, m.
const COM_RADIUS_M: f64 = 0.04;
/// Segments shorter than this get no cylinder, m.
const SHORTEST_M: f64 = 1e-3;

/// `text` with every link's mesh visuals replaced by primitives (links
/// drawn with primitives already keep theirs) and collisions dropped.
pub fn viewer_urdf(text: &str) -> Result<String, UrdfError> {
    let mut robot = urdf_rs::read_from_string(text)
        .map_err(|e| UrdfError::Parse(e.to_string().lines().next().unwrap_or("").to_owned()))?;
    let joints = robot.joints.clone();
    for link in &mut robot.links {
        link.collision.clear();
        if !link
            .visual
            .iter()
            .any(|v| matches!(v.geometry, Geometry::Mesh { .. }))
        {
            continue;
        }
        let mut visuals: Vec<Visual> = joints
            .iter()
            .filter(|j| j.parent.link == link.name)
            .filter_map(|j| segment(Vector3::from(j.origin.xyz.0)))
            .collect();
        if link.inertial.mass.value > 0.0 {
            visuals.push(visual(
                link.inertial.origin.xyz.0,
                [0.0; 3],
                Geometry::Sphere {
                    radius: COM_RADIUS_M,
                },
            ));
        }
        link.visual = visuals;
    }
    urdf_rs::write_to_string(&robot)
        .map_err(|e| UrdfError::Parse(e.to_string().lines().next().unwrap_or("").to_owned()))
}

/// A cylinder from the origin to `end` (in the link's frame), or `None`
/// for a point.
fn segment(end: Vector3<f64>) -> Option<Visual> {
    let length = end.norm();
    if length < SHORTEST_M {
        return None;
    }
    // A URDF cylinder lies along its own z, centred at its origin.
    let turn = Rotation3::rotation_between(&Vector3::z(), &end)
        .unwrap_or_else(|| Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI));
    let (roll, pitch, yaw) = turn.euler_angles();
    let mid = end / 2.0;
    Some(visual(
        [mid.x, mid.y, mid.z],
        [roll, pitch, yaw],
        Geometry::Cylinder {
            radius: LINK_RADIUS_M,
            length,
        },
    ))
}

fn visual(xyz: [f64; 3], rpy: [f64; 3], geometry: Geometry) -> Visual {
    Visual {
        name: None,
        origin: Pose {
            xyz: Vec3(xyz),
            rpy: Vec3(rpy),
        },
        geometry,
        material: Some(Material {
            name: "npd_link".into(),
            color: Some(Color {
                rgba: Vec4([0.55, 0.6, 0.7, 1.0]),
            }),
            texture: None,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_panda_draws_with_primitives_and_keeps_its_kinematics() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../configs/robots/panda.urdf"
        );
        let text = std::fs::read_to_string(path).unwrap();
        let out = viewer_urdf(&text).unwrap();
        assert!(!out.contains("package://"), "no mesh left");
        let a = urdf_rs::read_from_string(&text).unwrap();
        let b = urdf_rs::read_from_string(&out).unwrap();
        assert_eq!(a.joints.len(), b.joints.len());
        for (x, y) in a.joints.iter().zip(&b.joints) {
            assert_eq!(
                (&x.name, &x.parent.link, &x.child.link),
                (&y.name, &y.parent.link, &y.child.link)
            );
            assert_eq!(x.origin.xyz.0, y.origin.xyz.0);
            assert_eq!(x.origin.rpy.0, y.origin.rpy.0);
            assert_eq!(x.axis.xyz.0, y.axis.xyz.0);
        }
        // link3's cylinder reaches joint 4's origin: centre half-way, length the distance.
        let link3 = b.links.iter().find(|l| l.name == "panda_link3").unwrap();
        let j4 = a.joints.iter().find(|j| j.name == "panda_joint4").unwrap();
        let end = Vector3::from(j4.origin.xyz.0);
        let cyl = link3
            .visual
            .iter()
            .find(|v| matches!(v.geometry, Geometry::Cylinder { .. }))
            .unwrap();
        let Geometry::Cylinder { length, .. } = cyl.geometry else {
            unreachable!()
        };
        assert!((length - end.norm()).abs() < 1e-12);
        assert!((Vector3::from(cyl.origin.xyz.0) - end / 2.0).norm() < 1e-12);
        // Its z axis, turned by its rpy, points along the segment.
        let r =
            Rotation3::from_euler_angles(cyl.origin.rpy[0], cyl.origin.rpy[1], cyl.origin.rpy[2]);
        assert!((r * Vector3::z() - end.normalize()).norm() < 1e-12);
    }
}
