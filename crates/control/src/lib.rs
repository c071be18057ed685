//! NPD and PD control laws with gravity compensation, and the
//! [`ControlLaw`] trait for a law of your own.
//!
//! Pure functions and a small [`Controller`] struct: no IPC, no clock, no
//! I/O, no allocation. The controller process (`npd-nodes`) feeds a law
//! each received state; `npd sim` feeds it the simulated one, so both
//! compute the same bits.
//!
//! [`SerialController`] runs the same laws on an arm of n joints, with
//! G(q) from the arm's URDF model.
//!
//! Depends on `npd-model` and `npd-robot` only.
#![warn(missing_docs)]

mod law;
pub mod laws;
pub mod serial;

pub use law::ControlLaw;
pub use laws::{BuiltinLaw, ControlOutput, Controller, NpdGains, PdGains, npd_torque, pd_torque};
pub use serial::{SerialController, SerialLaw, SerialOutput, npd_joint};
