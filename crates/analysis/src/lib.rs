//! What the runs mean: the cause of every deadline miss ([`causes`]) and the
//! machine sampler that gathers its evidence ([`machine`]), gain tuning
//! ([`tune`]) and the gains to start it from ([`starter`]), the campaign of
//! many moves ([`campaign`]), and the statistics all their verdicts use
//! ([`stats`]).
//!
//! Depends on `npd-model`, `npd-realtime` (the clock) and `npd-sim`; never on
//! a process shell, the log or the command line.
#![warn(missing_docs)]
// Joints are indexed by j as in the paper's equations.
#![allow(clippy::needless_range_loop)]

pub mod campaign;
pub mod causes;
pub mod machine;
pub mod starter;
pub mod stats;
pub mod tune;
