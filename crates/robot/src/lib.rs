//! Any fixed-base serial arm, from its URDF, and its rigid-body dynamics.
//!
//! The paper (section 3) states the NPD law for a manipulator with n
//! joints, with M, C and G of eq. (1) n-dimensional. This crate gives them
//! for the arm a URDF describes:
//! - [`urdf`] reduces a URDF to a [`Chain`]: the moving joints in order,
//!   fixed joints and fixed-off branches folded into the bodies;
//! - [`dynamics`] computes G(q) and C(q, q̇) q̇ (RNEA), M(q) (CRBA) and
//!   q̈ (ABA) on it, checked against Pinocchio in `tests/pinocchio.rs`.
//!
//! Pure: no IPC, no clock, no allocation per call; the only I/O is
//! [`urdf::read_file`].
#![warn(missing_docs)]

pub mod chain;
pub mod dynamics;
pub mod frames;
pub mod spatial;
pub mod urdf;
pub mod viewer;

pub use chain::{Chain, Joint, JointKind, JointLimits};
pub use dynamics::Workspace;
pub use frames::UrdfFrames;
pub use urdf::{ChainSpec, UrdfError, UrdfFileError};
