//! What every part of npd-rt shares: the typed, validated experiment
//! configuration, the arm's rigid-body model of section 4 (M, C, G of
//! eq. (1)), the per-step record, the records of deadline misses, and the
//! step-response metrics.
//!
//! Pure: no IPC, no clock, no I/O beyond reading a config file. Depends on
//! no other npd-rt crate.
#![warn(missing_docs)]

pub mod arm;
pub mod config;
pub mod joints;
pub mod metrics;
pub mod records;
pub mod trajectory;

pub use arm::Arm;
pub use config::{Config, ConfigError, JOINTS};
pub use joints::{JointVec, MAX_JOINTS};
pub use trajectory::{StepRecord, StepScore, Trajectory};
