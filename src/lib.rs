//! npd-rt: the `npd` command line and the pieces it composes.
//!
//! The pure core lives in the member crates (`npd-common`, `npd-plant`,
//! `npd-controller`); this crate runs experiments, writes plots and reports.
#![warn(missing_docs)]
// Joints are indexed by j as in the paper's equations.
#![allow(clippy::needless_range_loop)]

pub mod batch;
pub mod campaign;
pub mod commands;
pub mod machine;
pub mod plot;
pub mod report;
pub mod sim;
pub mod tune;
