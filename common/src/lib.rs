//! What every npd-rt process shares: the typed, validated experiment
//! configuration, the arm's rigid-body model, the per-step record and the
//! step-response metrics.
//!
//! This crate is pure: no IPC, no clock, no I/O beyond reading a config file.
#![warn(missing_docs)]

pub mod arm;
pub mod causes;
pub mod config;
pub mod metrics;
pub mod trajectory;

pub use arm::Arm;
pub use config::{Config, ConfigError, JOINTS};
pub use trajectory::{StepRecord, StepScore, Trajectory};
