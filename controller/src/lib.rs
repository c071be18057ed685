//! NPD and PD control laws with gravity compensation, the [`control::ControlLaw`]
//! trait for a law of your own, and the controller process around either.
//!
//! Pure functions and a small [`Controller`] struct: no IPC, no clock, no
//! I/O, no allocation. The controller process feeds it each received state;
//! `npd sim` feeds it the simulated one, so both compute the same bits.
//! [`laws`] is the pure core; [`process`] is the thin shell that runs it as
//! the controller process over iceoryx2.
#![warn(missing_docs)]

pub mod control;
pub mod laws;
pub mod process;

pub use laws::{BuiltinLaw, ControlOutput, Controller, NpdGains, PdGains, npd_torque, pd_torque};
