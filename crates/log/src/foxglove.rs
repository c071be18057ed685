//! The Foxglove view of a run, part of the log format: the arm as
//! `foxglove.FrameTransforms` on `/tf` and `foxglove.SceneUpdate` on `/arm`,
//! and the events as `foxglove.Log` on `/log`.
//!
//! The schemas are the JSON schemas Foxglove publishes (npm package
//! `@foxglove/schemas` 2.1.0, MIT licence), kept unchanged in
//! `recorder/schemas/`; timestamps are `{sec, nsec}` on the log's timeline.
//! This module only builds messages (pure: no I/O, no clock); the topics
//! and schemas are named in [`crate::format`], [`crate::write`] writes the
//! messages, and a live view must use the same builders. Depends on
//! [`crate::records`] only: never on the writer or the reader.
//!
//! Geometry: the arm moves in a vertical plane; q is measured from the
//! horizontal (the plant's G(q), eqs. (7) and (8)), so in the viewer's
//! z-up world the plane is x–z and joint i turns about −y. Frames:
//! `world` → `link1` (joint 1 at the origin) → `link2` (joint 2 at the end of
//! link 1) → `tip`; the same chain at the target is `target_link1` …
//! `target_tip`. Masses are spheres at the link ends, as in the model.

use npd_model::{Config, JOINTS};
use serde::Serialize;

use crate::records::EventRecord;

/// `foxglove.FrameTransforms`, as Foxglove publishes it.
pub const FRAME_TRANSFORMS_SCHEMA: &str = include_str!("../schemas/foxglove.FrameTransforms.json");
/// `foxglove.SceneUpdate`, as Foxglove publishes it.
pub const SCENE_UPDATE_SCHEMA: &str = include_str!("../schemas/foxglove.SceneUpdate.json");
/// `foxglove.Log`, as Foxglove publishes it.
pub const LOG_SCHEMA: &str = include_str!("../schemas/foxglove.Log.json");

/// A time or duration as Foxglove writes it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: u32,
    /// Nanoseconds, 0..1e9.
    pub nsec: u32,
}

impl Time {
    /// From ns since the epoch.
    pub fn from_ns(ns: u64) -> Time {
        Time {
            sec: (ns / 1_000_000_000) as u32,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// `foxglove.Vector3`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `foxglove.Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Quaternion {
    const IDENTITY: Quaternion = Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };

    /// A joint angle q (from the horizontal, in the x–z plane): a turn by q
    /// about −y, which takes +x towards +z.
    pub fn joint(q: f64) -> Quaternion {
        let h = 0.5 * q;
        Quaternion {
            x: 0.0,
            y: -h.sin(),
            z: 0.0,
            w: h.cos(),
        }
    }
}

/// `foxglove.FrameTransform`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FrameTransform {
    /// Time of the transform.
    pub timestamp: Time,
    /// Parent frame.
    pub parent_frame_id: &'static str,
    /// Child frame.
    pub child_frame_id: &'static str,
    /// Origin of the child in the parent.
    pub translation: Vector3,
    /// Orientation of the child in the parent.
    pub rotation: Quaternion,
}

/// `foxglove.FrameTransforms`: the arm's chain and the target's, six
/// transforms (a fixed array: building one allocates nothing).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FrameTransforms {
    /// world → link1 → link2 → tip, then the same at the target.
    pub transforms: [FrameTransform; 6],
}

/// What the viewer draws of the arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmGeometry {
    /// Link lengths, m.
    pub lengths_m: [f64; JOINTS],
    /// Point masses at the link ends, kg.
    pub masses_kg: [f64; JOINTS],
    /// The target q, rad (drawn as a faded second arm).
    pub target_q: [f64; JOINTS],
}

/// The arm as the log draws it, and how often its scene is written.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmView {
    /// Links, masses, target.
    pub geometry: ArmGeometry,
    /// `/arm` (the scene, which moves with `/tf`) every this many steps;
    /// `/tf` is written every step.
    pub scene_every: u64,
}

impl ArmView {
    /// The arm of a config, its scene written ten times a second.
    pub fn of(cfg: &Config) -> ArmView {
        ArmView {
            geometry: ArmGeometry {
                lengths_m: cfg.robot.arm.lengths_m,
                masses_kg: cfg.robot.arm.masses_kg,
                target_q: cfg.target_q,
            },
            scene_every: ((0.1 * cfg.loop_.rate_hz).round() as u64).max(1),
        }
    }
}

const ZERO: Vector3 = Vector3 {
    x: 0.0,
    y: 0.0,
    z: 0.0,
};

fn chain(
    stamp: Time,
    names: [&'static str; 4],
    lengths: [f64; JOINTS],
    q: [f64; JOINTS],
) -> [FrameTransform; 3] {
    let along = |l: f64| Vector3 { x: l, ..ZERO };
    [
        FrameTransform {
            timestamp: stamp,
            parent_frame_id: names[0],
            child_frame_id: names[1],
            translation: ZERO,
            rotation: Quaternion::joint(q[0]),
        },
        FrameTransform {
            timestamp: stamp,
            parent_frame_id: names[1],
            child_frame_id: names[2],
            translation: along(lengths[0]),
            rotation: Quaternion::joint(q[1]),
        },
        FrameTransform {
            timestamp: stamp,
            parent_frame_id: names[2],
            child_frame_id: names[3],
            translation: along(lengths[1]),
            rotation: Quaternion::IDENTITY,
        },
    ]
}

impl ArmGeometry {
    /// The transforms of the arm at `q` and of the target, at `stamp_ns`.
    pub fn transforms(&self, stamp_ns: u64, q: [f64; JOINTS]) -> FrameTransforms {
        let stamp = Time::from_ns(stamp_ns);
        let [a, b, c] = chain(stamp, ["world", "link1", "link2", "tip"], self.lengths_m, q);
        let [d, e, f] = chain(
            stamp,
            ["world", "target_link1", "target_link2", "target_tip"],
            self.lengths_m,
            self.target_q,
        );
        FrameTransforms {
            transforms: [a, b, c, d, e, f],
        }
    }

    /// The scene: each link a cylinder along its frame's x with its mass a
    /// sphere at its end, locked to the link frames (so `/tf` moves them);
    /// the target arm the same, faded.
    pub fn scene(&self, stamp_ns: u64) -> SceneUpdate {
        let stamp = Time::from_ns(stamp_ns);
        let heaviest = self.masses_kg.iter().copied().fold(f64::MIN, f64::max);
        let mut entities = Vec::with_capacity(4);
        for (prefix, alpha, what) in [("", 1.0, "arm"), ("target_", 0.25, "target")] {
            for j in 0..JOINTS {
                let l = self.lengths_m[j];
                let d = 0.08 + 0.12 * (self.masses_kg[j] / heaviest).cbrt();
                let frame = LINK_FRAMES[usize::from(!prefix.is_empty())][j];
                let color = Color {
                    r: [0.12, 0.84][j],
                    g: [0.47, 0.15][j],
                    b: [0.71, 0.16][j],
                    a: alpha,
                };
                entities.push(SceneEntity {
                    timestamp: stamp,
                    frame_id: frame,
                    id: format!("{what}/link{}", j + 1),
                    lifetime: Time { sec: 0, nsec: 0 },
                    frame_locked: true,
                    metadata: vec![KeyValuePair {
                        key: "mass_kg".into(),
                        value: format!("{}", self.masses_kg[j]),
                    }],
                    arrows: [],
                    cubes: [],
                    spheres: vec![SpherePrimitive {
                        pose: Pose {
                            position: Vector3 { x: l, ..ZERO },
                            orientation: Quaternion::IDENTITY,
                        },
                        size: Vector3 { x: d, y: d, z: d },
                        color,
                    }],
                    cylinders: vec![CylinderPrimitive {
                        // A cylinder's axis is its z: turned onto the link's x.
                        pose: Pose {
                            position: Vector3 { x: 0.5 * l, ..ZERO },
                            orientation: Quaternion {
                                x: 0.0,
                                y: std::f64::consts::FRAC_1_SQRT_2,
                                z: 0.0,
                                w: std::f64::consts::FRAC_1_SQRT_2,
                            },
                        },
                        size: Vector3 {
                            x: 0.05,
                            y: 0.05,
                            z: l,
                        },
                        bottom_scale: 1.0,
                        top_scale: 1.0,
                        color,
                    }],
                    lines: [],
                    triangles: [],
                    texts: [],
                    models: [],
                });
            }
        }
        SceneUpdate {
            deletions: [],
            entities,
        }
    }
}

const LINK_FRAMES: [[&str; JOINTS]; 2] = [["link1", "link2"], ["target_link1", "target_link2"]];

/// `foxglove.Color`, components 0..1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Color {
    /// Red.
    pub r: f64,
    /// Green.
    pub g: f64,
    /// Blue.
    pub b: f64,
    /// Opacity.
    pub a: f64,
}

/// `foxglove.Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pose {
    /// Position.
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `foxglove.SpherePrimitive`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SpherePrimitive {
    /// Centre and orientation.
    pub pose: Pose,
    /// Diameters.
    pub size: Vector3,
    /// Colour.
    pub color: Color,
}

/// `foxglove.CylinderPrimitive`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CylinderPrimitive {
    /// Centre and orientation (axis along z).
    pub pose: Pose,
    /// Diameters and height.
    pub size: Vector3,
    /// Scale of the bottom face.
    pub bottom_scale: f64,
    /// Scale of the top face.
    pub top_scale: f64,
    /// Colour.
    pub color: Color,
}

/// `foxglove.KeyValuePair`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KeyValuePair {
    /// Key.
    pub key: String,
    /// Value.
    pub value: String,
}

/// `foxglove.SceneEntity`, with the primitives this project draws; the
/// others are written as empty lists (the schema requires every field).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneEntity {
    /// Time.
    pub timestamp: Time,
    /// Frame the entity is drawn in.
    pub frame_id: &'static str,
    /// Id, unique in the scene.
    pub id: String,
    /// 0: until replaced.
    pub lifetime: Time,
    /// Moves with its frame.
    pub frame_locked: bool,
    /// Key-value pairs.
    pub metadata: Vec<KeyValuePair>,
    /// None.
    pub arrows: [(); 0],
    /// None.
    pub cubes: [(); 0],
    /// Spheres.
    pub spheres: Vec<SpherePrimitive>,
    /// Cylinders.
    pub cylinders: Vec<CylinderPrimitive>,
    /// None.
    pub lines: [(); 0],
    /// None.
    pub triangles: [(); 0],
    /// None.
    pub texts: [(); 0],
    /// None.
    pub models: [(); 0],
}

/// `foxglove.SceneUpdate`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneUpdate {
    /// None.
    pub deletions: [(); 0],
    /// The entities.
    pub entities: Vec<SceneEntity>,
}

/// `foxglove.Log`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Log {
    /// Time of the event.
    pub timestamp: Time,
    /// 1 debug, 2 info, 3 warning, 4 error, 5 fatal.
    pub level: u8,
    /// The line.
    pub message: String,
    /// Process that reported it.
    pub name: String,
    /// Unused.
    pub file: String,
    /// Unused.
    pub line: u32,
}

/// The `foxglove.Log` level of an `/events` kind: a miss or a rejected
/// torque a warning, a lost controller or missing log messages an error, a
/// non-finite state fatal, the rest information.
pub fn log_level(kind: &str) -> u8 {
    match kind {
        "deadline_miss" | "torque_rejected" | "realtime_refused" | "interrupted" => 3,
        "controller_lost" | "recorder_gap" => 4,
        "state_non_finite" => 5,
        _ => 2,
    }
}

/// The log line of an event.
pub fn log_line(stamp_ns: u64, e: &EventRecord) -> Log {
    Log {
        timestamp: Time::from_ns(stamp_ns),
        level: log_level(&e.kind),
        message: format!(
            "{} at step {} (t = {:.3} s): {}",
            e.kind, e.seq, e.t, e.message
        ),
        name: e.source.clone(),
        file: String::new(),
        line: 0,
    }
}
