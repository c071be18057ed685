//! NPD and PD control laws with gravity compensation, for arms of n joints,
//! and the [`ControlLaw`] trait for a law of your own.
//!
//! Pure functions and a small [`Controller`] struct: no IPC, no clock, no
//! I/O, no allocation per step. The controller process (`npd-nodes`) feeds
//! a law each received state; `npd sim` feeds it the simulated one, so both
//! compute the same bits. G(q) comes from the closed form of section 4 for
//! the paper's arm, or from RNEA on a URDF chain ([`GravityModel`]).
//!
//! Depends on `npd-model` and `npd-robot` only.
#![warn(missing_docs)]

mod law;
pub mod laws;

pub use law::{ControlLaw, ControlOutput};
pub use laws::{
    BuiltinLaw, Controller, GravityModel, NpdGains, PdGains, npd_joint, npd_torque, pd_torque,
};
