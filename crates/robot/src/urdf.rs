//! A URDF reduced to the [`Chain`] the dynamics run on.
//!
//! - The chain runs from `base_link` (default: the URDF's root) through
//!   every moving joint (`revolute`, `continuous`, `prismatic`) to
//!   `tip_link` (default: below the last moving joint).
//! - Fixed joints, and the joints a config fixes at a value (a gripper's
//!   fingers), are folded in: their links' inertias join the body of the
//!   nearest moving joint above them, and their placements join the next
//!   joint's origin. A branch that is fixed throughout (a hand) is folded
//!   in the same way.
//! - `<limit effort velocity>` and `<dynamics damping friction>` become the
//!   joint's limits and friction.
//!
//! What the chain cannot take is refused with one line naming the element:
//! a file that does not parse, branches that both move, a floating, planar
//! or spherical joint, a mimic joint, an inertia that is not positive
//! semi-definite, a link with geometry but no mass, a joint that moves no
//! mass.

use std::collections::HashMap;
use std::path::Path;

use nalgebra::{Matrix3, Vector3};
use urdf_rs::JointType;

use crate::chain::{Chain, Joint, JointKind, JointLimits};
use crate::spatial::{Inertia, Pose};

/// What of a URDF makes the chain.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainSpec {
    /// The link fixed to the world; the URDF's root if `None`.
    pub base_link: Option<String>,
    /// The last link of the chain; below the last moving joint if `None`.
    pub tip_link: Option<String>,
    /// Moving joints held at a position, folded into the bodies.
    pub fixed_joints: Vec<(String, f64)>,
    /// Hold every other moving joint off the base → `tip_link` path too
    /// (a mobile base's wheels, a head, a gripper's fingers), at 0 or at
    /// the end of its `<limit>` nearest 0 ([`rest_value`]). Needs `tip_link`.
    pub hold_off_chain: bool,
    /// |g|, m/s², along the base frame's −z.
    pub gravity_mps2: f64,
}

impl Default for ChainSpec {
    fn default() -> ChainSpec {
        ChainSpec {
            base_link: None,
            tip_link: None,
            fixed_joints: Vec::new(),
            hold_off_chain: false,
            gravity_mps2: 9.81,
        }
    }
}

/// Why a URDF gives no chain. Each names the element at fault.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum UrdfError {
    /// The file could not be read.
    #[error("cannot read it: {0}")]
    Io(String),
    /// Not URDF (XML or schema error).
    #[error("does not parse as URDF: {0}")]
    Parse(String),
    /// No link, or several, without a parent joint.
    #[error("has {0} root links ({1}); a URDF is one tree")]
    Roots(usize, String),
    /// Two joints or two links of one name.
    #[error("two {what}s are named `{name}`")]
    Duplicate {
        /// `joint` or `link`.
        what: &'static str,
        /// The name.
        name: String,
    },
    /// A `fixed_joints` value that the joint cannot take.
    #[error("fixed_joints `{joint}` = {value:?} {why}")]
    BadFixedValue {
        /// The joint.
        joint: String,
        /// The value given.
        value: f64,
        /// What is wrong.
        why: String,
    },
    /// A joint whose inertia is nothing beside another joint's (a mass
    /// millions of millions of times another).
    #[error(
        "joint `{joint}` moves no mass against the others: its M(q = 0) diagonal is {diagonal:.3e} of the largest {largest:.3e} (the mass matrix is singular)"
    )]
    LightAgainst {
        /// The joint.
        joint: String,
        /// Its diagonal entry of M(0).
        diagonal: f64,
        /// The largest diagonal entry.
        largest: f64,
    },
    /// M(q = 0) overflows: masses or inertias too large to compute with.
    #[error(
        "the mass matrix at q = 0 is not finite (a <mass> or <inertia> too large to compute with)"
    )]
    Overflow,
    /// A link is the child of two joints.
    #[error("link `{0}` is the child of more than one joint")]
    TwoParents(String),
    /// A joint names a link the file does not have.
    #[error("joint `{joint}` names link `{link}`, which has no <link>")]
    MissingLink {
        /// The joint.
        joint: String,
        /// The link it names.
        link: String,
    },
    /// `base_link` or `tip_link` is not in the file.
    #[error("{what} `{name}` is not a link of this URDF")]
    UnknownLink {
        /// `base_link` or `tip_link`.
        what: &'static str,
        /// The name given.
        name: String,
    },
    /// `tip_link` is not below `base_link`.
    #[error("tip_link `{tip}` is not below base_link `{base}`")]
    TipNotBelowBase {
        /// The tip.
        tip: String,
        /// The base.
        base: String,
    },
    /// `fixed_joints` names a joint that is not there, or not a moving one.
    #[error(
        "fixed_joints names `{0}`, which is not a revolute, continuous or prismatic joint of this URDF"
    )]
    UnknownFixedJoint(String),
    /// A joint type a fixed-base serial chain cannot have.
    #[error(
        "joint `{joint}` is {kind}: npd-rt takes fixed-base serial arms (revolute, continuous, prismatic and fixed joints)"
    )]
    Unsupported {
        /// The joint.
        joint: String,
        /// Its type.
        kind: &'static str,
    },
    /// A moving joint that mimics another.
    #[error(
        "joint `{0}` mimics another joint, which npd-rt does not model; hold it with [robot] fixed_joints (npd robot --fix), or with every joint off the chain by [robot] hold_off_chain (--hold-off-chain)"
    )]
    Mimic(String),
    /// Two moving joints on different branches.
    #[error(
        "the tree branches: joints `{0}` and `{1}` both move and neither is above the other; set [robot] tip_link (--tip-link) and hold the other branches with [robot] hold_off_chain (--hold-off-chain), or hold one with [robot] fixed_joints (--fix)"
    )]
    Branches(String, String),
    /// A moving joint off the base → tip path.
    #[error(
        "joint `{0}` moves but is not between base_link and tip_link; hold it with [robot] fixed_joints (npd robot --fix), or every such joint with [robot] hold_off_chain (--hold-off-chain)"
    )]
    OffChain(String),
    /// `hold_off_chain` without a `tip_link` to say which chain.
    #[error(
        "hold_off_chain holds the moving joints off the base → tip path, and needs tip_link to name the tip"
    )]
    HoldNeedsTip,
    /// No moving joint at all.
    #[error("has no revolute, continuous or prismatic joint below the base")]
    NoJoints,
    /// Every moving joint below the base is held.
    #[error(
        "all {0} of its moving joints below the base are held (fixed_joints, hold_off_chain): none is left to move; is tip_link before the first of them?"
    )]
    AllHeld(usize),
    /// A `<inertial>` that is not a body's.
    #[error("link `{link}`: {why}")]
    BadInertia {
        /// The link.
        link: String,
        /// What is wrong.
        why: String,
    },
    /// Geometry with no `<inertial>`, on a moving part.
    #[error("link `{0}` has geometry but no <inertial> mass, and it moves; give it one")]
    Massless(String),
    /// A limit that cannot be used.
    #[error("joint `{joint}`: {why}")]
    BadJoint {
        /// The joint.
        joint: String,
        /// What is wrong.
        why: String,
    },
    /// A joint whose subtree has no inertia about its axis.
    #[error("joint `{0}` moves no mass (the mass matrix is singular at q = 0)")]
    Singular(String),
}

/// A [`UrdfError`] with the file it is in: "FILE: what, naming the element".
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("{}: {error}", path.display())]
pub struct UrdfFileError {
    /// The URDF file.
    pub path: std::path::PathBuf,
    /// What is wrong in it.
    pub error: UrdfError,
}

/// The chain of the URDF file at `path`; errors say the file and the element.
pub fn read_file(path: &Path, spec: &ChainSpec) -> Result<Chain, UrdfFileError> {
    std::fs::read_to_string(path)
        .map_err(|e| UrdfError::Io(e.to_string()))
        .and_then(|t| chain_from_str(&t, spec))
        .map_err(|error| UrdfFileError {
            path: path.to_owned(),
            error,
        })
}

/// The chain of a URDF document.
pub fn chain_from_str(text: &str, spec: &ChainSpec) -> Result<Chain, UrdfError> {
    let robot = urdf_rs::read_from_string(text)
        .map_err(|e| UrdfError::Parse(first_line(&e.to_string())))?;
    let tree = Tree::new(&robot, spec)?;
    let path = tree.path(spec)?;
    let chain = tree.fold(&path, spec)?;
    check_mass(&chain)?;
    Ok(chain)
}

fn first_line(s: &str) -> String {
    s.lines().next().unwrap_or("").trim().to_owned()
}

/// The URDF as a tree of links, with each joint's role.
struct Tree<'r> {
    robot: &'r urdf_rs::Robot,
    links: HashMap<&'r str, &'r urdf_rs::Link>,
    /// The joint whose child each link is.
    parent: HashMap<&'r str, &'r urdf_rs::Joint>,
    /// The joints under each link.
    children: HashMap<&'r str, Vec<&'r urdf_rs::Joint>>,
    base: &'r str,
    /// Joints held at a value by the config.
    held: HashMap<&'r str, f64>,
}

impl<'r> Tree<'r> {
    fn new(robot: &'r urdf_rs::Robot, spec: &ChainSpec) -> Result<Tree<'r>, UrdfError> {
        unique("link", robot.links.iter().map(|l| l.name.as_str()))?;
        unique("joint", robot.joints.iter().map(|j| j.name.as_str()))?;
        let links: HashMap<_, _> = robot.links.iter().map(|l| (l.name.as_str(), l)).collect();
        let mut parent = HashMap::new();
        let mut children: HashMap<&str, Vec<_>> = HashMap::new();
        for j in &robot.joints {
            for link in [&j.parent.link, &j.child.link] {
                if !links.contains_key(link.as_str()) {
                    return Err(UrdfError::MissingLink {
                        joint: j.name.clone(),
                        link: link.clone(),
                    });
                }
            }
            if parent.insert(j.child.link.as_str(), j).is_some() {
                return Err(UrdfError::TwoParents(j.child.link.clone()));
            }
            children.entry(j.parent.link.as_str()).or_default().push(j);
        }
        let roots: Vec<&str> = robot
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|l| !parent.contains_key(l))
            .collect();
        if roots.len() != 1 {
            return Err(UrdfError::Roots(roots.len(), roots.join(", ")));
        }
        let base = match &spec.base_link {
            None => roots[0],
            Some(b) => links
                .get_key_value(b.as_str())
                .map(|(k, _)| *k)
                .ok_or_else(|| UrdfError::UnknownLink {
                    what: "base_link",
                    name: b.clone(),
                })?,
        };
        let mut held = HashMap::new();
        for (name, value) in &spec.fixed_joints {
            let j = robot
                .joints
                .iter()
                .find(|j| &j.name == name && moves(&j.joint_type))
                .ok_or_else(|| UrdfError::UnknownFixedJoint(name.clone()))?;
            check_held(j, *value)?;
            held.insert(j.name.as_str(), *value);
        }
        let mut tree = Tree {
            robot,
            links,
            parent,
            children,
            base,
            held,
        };
        if spec.hold_off_chain {
            tree.hold_off_path(spec)?;
        }
        Ok(tree)
    }

    /// Holds, at its [`rest_value`], every moving joint below the base that
    /// is neither on the path to `tip_link` nor held already.
    fn hold_off_path(&mut self, spec: &ChainSpec) -> Result<(), UrdfError> {
        let tip = spec.tip_link.as_deref().ok_or(UrdfError::HoldNeedsTip)?;
        // A tip that is not a link, or not below the base, said before any
        // joint it would have held (a mimic one) is refused for itself.
        let path = self.tip_path(tip)?;
        for j in self.under_base() {
            let on_path = path.iter().any(|p| p.name == j.name);
            if moves(&j.joint_type) && !on_path && !self.held.contains_key(j.name.as_str()) {
                self.held.insert(j.name.as_str(), rest_value(j));
            }
        }
        Ok(())
    }

    /// True for a joint the chain turns or slides.
    fn is_moving(&self, j: &urdf_rs::Joint) -> bool {
        moves(&j.joint_type) && !self.held.contains_key(j.name.as_str())
    }

    /// The joints from the base down to `link`, base first; `None` if
    /// `link` is not below the base.
    fn joints_to(&self, link: &str) -> Option<Vec<&'r urdf_rs::Joint>> {
        let mut out = Vec::new();
        let mut at = link;
        while at != self.base {
            let j = self.parent.get(at)?;
            out.push(*j);
            at = j.parent.link.as_str();
        }
        out.reverse();
        Some(out)
    }

    /// Every joint below the base, depth first.
    fn under_base(&self) -> Vec<&'r urdf_rs::Joint> {
        let mut out = Vec::new();
        let mut stack = vec![self.base];
        while let Some(link) = stack.pop() {
            for j in self.children.get(link).into_iter().flatten() {
                out.push(*j);
                stack.push(j.child.link.as_str());
            }
        }
        out
    }

    /// Every joint below the base, checked for what a chain can hold.
    fn below_base(&self) -> Result<Vec<&'r urdf_rs::Joint>, UrdfError> {
        let all = self.under_base();
        for j in &all {
            check_joint(j, self.is_moving(j))?;
        }
        Ok(all)
    }

    /// The joints from the base to `tip`, which must be a link below it.
    fn tip_path(&self, tip: &str) -> Result<Vec<&'r urdf_rs::Joint>, UrdfError> {
        if !self.links.contains_key(tip) {
            return Err(UrdfError::UnknownLink {
                what: "tip_link",
                name: tip.to_owned(),
            });
        }
        self.joints_to(tip)
            .ok_or_else(|| UrdfError::TipNotBelowBase {
                tip: tip.to_owned(),
                base: self.base.to_owned(),
            })
    }

    /// The joints from the base to the tip (given, or found).
    fn path(&self, spec: &ChainSpec) -> Result<Vec<&'r urdf_rs::Joint>, UrdfError> {
        // A wrong tip first: the joints' own errors may ask to hold one.
        let to_tip = (spec.tip_link.as_deref())
            .map(|tip| self.tip_path(tip))
            .transpose()?;
        let all = self.below_base()?;
        let moving: Vec<_> = all.iter().filter(|j| self.is_moving(j)).collect();
        if moving.is_empty() {
            // Joints that would move, all held, are not "no joints".
            let held = all.iter().filter(|j| moves(&j.joint_type)).count();
            return Err(match held {
                0 => UrdfError::NoJoints,
                n => UrdfError::AllHeld(n),
            });
        }
        let path = match to_tip {
            Some(path) => path,
            None => {
                let deepest = moving
                    .iter()
                    .max_by_key(|j| self.joints_to(&j.child.link).map_or(0, |p| p.len()))
                    .expect("a moving joint, checked above");
                self.joints_to(&deepest.child.link).unwrap_or_default()
            }
        };
        for j in &moving {
            if !path.iter().any(|p| p.name == j.name) {
                return Err(match &spec.tip_link {
                    Some(_) => UrdfError::OffChain(j.name.clone()),
                    None => UrdfError::Branches(
                        path.iter()
                            .rev()
                            .find(|p| self.is_moving(p))
                            .map_or_else(String::new, |p| p.name.clone()),
                        j.name.clone(),
                    ),
                });
            }
        }
        Ok(path)
    }

    /// The chain along `path`: moving joints kept, everything else folded.
    fn fold(&self, path: &[&'r urdf_rs::Joint], spec: &ChainSpec) -> Result<Chain, UrdfError> {
        let mut joints: Vec<Joint> = Vec::new();
        // What each joint moves; `at` is the pose of the current link in the
        // frame of the last moving joint (or of the base). What is fixed to
        // the world is not gathered, nor checked: it does not enter the
        // dynamics (a mobile base's sloppy <inertia> does not refuse its arm).
        let mut bodies: Vec<Gathered> = Vec::new();
        let mut at = Pose::identity();
        let next = |k: usize| path.get(k).map(|j| j.name.as_str());
        for (k, j) in path.iter().enumerate() {
            let placed = at.then(&origin(j));
            if self.is_moving(j) {
                joints.push(new_joint(j, placed)?);
                bodies.push(Gathered::default());
                at = Pose::identity();
            } else {
                at = placed.then(&self.held_motion(j));
            }
            if let Some(body) = bodies.last_mut() {
                self.absorb(&j.child.link, &at, body, next(k + 1))?;
            }
        }
        for (joint, body) in joints.iter_mut().zip(&bodies) {
            check_massless(body)?;
            joint.body = body.inertia;
        }
        let held = (self.robot.joints.iter())
            .filter_map(|j| Some((j.name.clone(), *self.held.get(j.name.as_str())?)))
            .collect();
        Ok(Chain {
            name: self.robot.name.clone(),
            base_link: self.base.to_owned(),
            joints,
            held,
            gravity: Vector3::new(0.0, 0.0, -spec.gravity_mps2),
        })
    }

    /// The turn or slide of a joint held by the config (identity otherwise).
    fn held_motion(&self, j: &urdf_rs::Joint) -> Pose {
        match self.held.get(j.name.as_str()) {
            None => Pose::identity(),
            Some(&q) => {
                let axis = Vector3::from(j.axis.xyz.0).normalize();
                let kind = if j.joint_type == JointType::Prismatic {
                    JointKind::Prismatic
                } else {
                    JointKind::Revolute
                };
                let joint = Joint::new(
                    "",
                    "",
                    kind,
                    Pose::identity(),
                    axis,
                    JointLimits::unlimited(),
                );
                joint.pose(q)
            }
        }
    }

    /// Adds `link` (at `pose` in the body's frame) and everything fixed
    /// below it, except the path's next joint, to `body`.
    fn absorb(
        &self,
        link: &str,
        pose: &Pose,
        body: &mut Gathered,
        except: Option<&str>,
    ) -> Result<(), UrdfError> {
        let l = self.links[link];
        body.inertia = body.inertia.plus(&link_inertia(l)?.to_parent(pose));
        if body.drawn.is_none() && !(l.visual.is_empty() && l.collision.is_empty()) {
            body.drawn = Some(l.name.clone());
        }
        for j in self.children.get(link).into_iter().flatten() {
            if Some(j.name.as_str()) == except {
                continue;
            }
            let below = pose.then(&origin(j)).then(&self.held_motion(j));
            self.absorb(&j.child.link, &below, body, None)?;
        }
        Ok(())
    }
}

/// What a joint moves, while it is being gathered.
#[derive(Default)]
struct Gathered {
    inertia: Inertia,
    /// The first link with geometry among them.
    drawn: Option<String>,
}

/// A joint that moves geometry must move mass: a mesh-only link whose
/// `<inertial>` was forgotten would otherwise weigh nothing.
/// No two of `names` alike.
fn unique<'a>(what: &'static str, names: impl Iterator<Item = &'a str>) -> Result<(), UrdfError> {
    let mut seen = std::collections::HashSet::new();
    for name in names {
        if !seen.insert(name) {
            let name = name.to_owned();
            return Err(UrdfError::Duplicate { what, name });
        }
    }
    Ok(())
}

/// Where [`ChainSpec::hold_off_chain`] holds a joint: 0, or the end of its
/// `<limit>` nearest 0 when 0 is outside it (a continuous joint, or a
/// `<limit>` with lower ≥ upper, has none).
pub fn rest_value(j: &urdf_rs::Joint) -> f64 {
    match j.joint_type {
        JointType::Continuous => 0.0,
        _ => crate::chain::rest_position(j.limit.lower, j.limit.upper),
    }
}

/// A held joint's value: finite, and within the limits of a revolute or
/// prismatic joint.
fn check_held(j: &urdf_rs::Joint, value: f64) -> Result<(), UrdfError> {
    let bad = |why: String| UrdfError::BadFixedValue {
        joint: j.name.clone(),
        value,
        why,
    };
    if !value.is_finite() {
        return Err(bad("is not a position".into()));
    }
    // lower ≥ upper gives no range (a <limit> without them reads as 0, 0).
    let (lo, hi) = (j.limit.lower, j.limit.upper);
    if j.joint_type != JointType::Continuous && lo < hi && !(lo..=hi).contains(&value) {
        return Err(bad(format!("is outside its <limit> [{lo}, {hi}]")));
    }
    Ok(())
}

fn check_massless(g: &Gathered) -> Result<(), UrdfError> {
    match &g.drawn {
        Some(link) if g.inertia.mass == 0.0 => Err(UrdfError::Massless(link.clone())),
        _ => Ok(()),
    }
}

fn moves(t: &JointType) -> bool {
    matches!(
        t,
        JointType::Revolute | JointType::Continuous | JointType::Prismatic
    )
}

fn check_joint(j: &urdf_rs::Joint, moving: bool) -> Result<(), UrdfError> {
    let kind = match j.joint_type {
        JointType::Floating => "floating",
        JointType::Planar => "planar",
        JointType::Spherical => "spherical",
        _ => "",
    };
    if !kind.is_empty() {
        return Err(UrdfError::Unsupported {
            joint: j.name.clone(),
            kind,
        });
    }
    if moving && j.mimic.is_some() {
        return Err(UrdfError::Mimic(j.name.clone()));
    }
    if !finite_pose(&j.origin) {
        return Err(UrdfError::BadJoint {
            joint: j.name.clone(),
            why: format!(
                "<origin> is not finite (xyz {:?}, rpy {:?})",
                j.origin.xyz.0, j.origin.rpy.0
            ),
        });
    }
    Ok(())
}

fn finite_pose(p: &urdf_rs::Pose) -> bool {
    p.xyz.0.iter().chain(p.rpy.0.iter()).all(|x| x.is_finite())
}

fn origin(j: &urdf_rs::Joint) -> Pose {
    Pose::from_xyz_rpy(j.origin.xyz.0, j.origin.rpy.0)
}

/// A moving joint, placed at `origin` in the previous joint's frame.
fn new_joint(j: &urdf_rs::Joint, origin: Pose) -> Result<Joint, UrdfError> {
    let bad = |why: String| UrdfError::BadJoint {
        joint: j.name.clone(),
        why,
    };
    let axis = Vector3::from(j.axis.xyz.0);
    if !axis.iter().all(|x| x.is_finite()) || axis.norm() <= 1e-12 {
        return Err(bad(format!(
            "<axis xyz> is {:?}, not a direction",
            j.axis.xyz.0
        )));
    }
    let l = &j.limit;
    let (lower, upper) = match j.joint_type {
        JointType::Continuous => (f64::NEG_INFINITY, f64::INFINITY),
        _ => (l.lower, l.upper),
    };
    for (what, v) in [("lower", lower), ("upper", upper)] {
        if v.is_nan() {
            return Err(bad(format!("<limit {what}> is NaN")));
        }
    }
    if lower > upper {
        return Err(bad(format!("<limit> lower {lower} is above upper {upper}")));
    }
    for (what, v) in [("effort", l.effort), ("velocity", l.velocity)] {
        if v.is_nan() || v <= 0.0 {
            return Err(bad(format!("<limit {what}> is {v}; it must be positive")));
        }
    }
    let (damping, friction) = j
        .dynamics
        .as_ref()
        .map_or((0.0, 0.0), |d| (d.damping, d.friction));
    if !(damping >= 0.0 && friction >= 0.0) {
        return Err(bad(format!(
            "<dynamics> damping {damping} and friction {friction} must not be negative"
        )));
    }
    let kind = if j.joint_type == JointType::Prismatic {
        JointKind::Prismatic
    } else {
        JointKind::Revolute
    };
    let limits = JointLimits {
        lower,
        upper,
        effort: l.effort,
        velocity: l.velocity,
        damping,
        friction,
    };
    Ok(Joint::new(
        &j.name,
        &j.child.link,
        kind,
        origin,
        axis,
        limits,
    ))
}

/// A link's `<inertial>` in the link's frame, checked: mass ≥ 0, and the
/// rotational inertia symmetric positive semi-definite with the triangle
/// inequalities of a real body (a point mass, zero inertia, is allowed: the
/// paper's arm is made of them).
fn link_inertia(l: &urdf_rs::Link) -> Result<Inertia, UrdfError> {
    let i = &l.inertial;
    let bad = |why: String| UrdfError::BadInertia {
        link: l.name.clone(),
        why,
    };
    let m = i.mass.value;
    if !m.is_finite() || m < 0.0 {
        return Err(bad(format!(
            "<mass value> is {m}; it must be finite and not negative"
        )));
    }
    let t = &i.inertia;
    let local = Matrix3::new(
        t.ixx, t.ixy, t.ixz, t.ixy, t.iyy, t.iyz, t.ixz, t.iyz, t.izz,
    );
    if !local.iter().all(|x| x.is_finite()) {
        return Err(bad("<inertia> is not finite".into()));
    }
    let mut moments: Vec<f64> = local
        .symmetric_eigen()
        .eigenvalues
        .iter()
        .copied()
        .collect();
    moments.sort_by(f64::total_cmp);
    let tol = 1e-9 * moments[2].abs().max(1e-12);
    if moments[0] < -tol || moments[0] + moments[1] < moments[2] - tol {
        return Err(bad(format!(
            "<inertia> is not a body's: its principal moments {:.6e}, {:.6e}, {:.6e} must be ≥ 0, and no one larger than the other two together",
            moments[0], moments[1], moments[2]
        )));
    }
    if !finite_pose(&i.origin) {
        return Err(bad("<inertial> <origin> is not finite".into()));
    }
    let frame = Pose::from_xyz_rpy(i.origin.xyz.0, i.origin.rpy.0);
    Ok(Inertia {
        mass: m,
        com: frame.pos,
        rot: frame.rot * local * frame.rot.transpose(),
    })
}

/// Every joint must move some inertia: M(q = 0)'s diagonal is positive.
fn check_mass(chain: &Chain) -> Result<(), UrdfError> {
    let mut w = crate::dynamics::Workspace::new(chain);
    let m = chain.mass_matrix(&mut w, &vec![0.0; chain.dof()]);
    if !m.iter().all(|x| x.is_finite()) {
        return Err(UrdfError::Overflow);
    }
    let scale = m.diagonal().amax().max(f64::MIN_POSITIVE);
    for (i, j) in chain.joints.iter().enumerate() {
        if m[(i, i)].is_nan() || m[(i, i)] <= 0.0 {
            return Err(UrdfError::Singular(j.name.clone()));
        }
        if m[(i, i)] <= 1e-12 * scale {
            return Err(UrdfError::LightAgainst {
                joint: j.name.clone(),
                diagonal: m[(i, i)],
                largest: scale,
            });
        }
    }
    if m.clone().cholesky().is_none() {
        return Err(UrdfError::Singular(
            chain.joints[chain.dof() - 1].name.clone(),
        ));
    }
    Ok(())
}
