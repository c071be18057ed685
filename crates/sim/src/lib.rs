//! The closed loop of the paper in one process, with no clock and no IPC:
//! the scalar simulator behind `npd sim` and `npd reproduce` ([`simulate`]),
//! and the batched one that tuning and campaigns run many plants with
//! ([`batch`]).
//!
//! Depends on `npd-model`, `npd-plant` and `npd-control`; never on a process
//! shell or the log.
#![warn(missing_docs)]
// Joints are indexed by j as in the paper's equations.
#![allow(clippy::needless_range_loop)]

pub mod batch;
mod scalar;

pub use scalar::*;
