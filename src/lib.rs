//! npd-rt: the `npd` command line. Each subcommand in [`commands`] is a thin
//! shell over the crates in `crates/`: it turns validated arguments into
//! work and output.
#![warn(missing_docs)]
// Joints are indexed by j as in the paper's equations.
#![allow(clippy::needless_range_loop)]

pub mod commands;
