//! The MCAP log of every control step.
//!
//! [`log`] owns the log format (topics, JSON records and schemas, writer),
//! with [`foxglove`] its 3D view and log lines; [`read`] reads a log in one
//! streaming pass, in memory that does not grow with its length;
//! [`recover`] rebuilds a finished log from one whose recorder died.
//!
//! Depends on `npd-model` only: no IPC, no clock.
#![warn(missing_docs)]

pub mod foxglove;
pub mod log;
pub mod read;
pub mod recover;
mod scan;
