//! Plots ([`plot`]) and reports ([`report`]) of runs: step responses with the
//! settling bands, metrics tables, latency percentiles; the scatter of a
//! paired comparison ([`scatter`]).
//!
//! Depends on `npd-model` and `npd-realtime` (histograms) only.
#![warn(missing_docs)]
// Joints are indexed by j as in the paper's equations.
#![allow(clippy::needless_range_loop)]

pub mod plot;
mod png;
pub mod report;
pub mod scatter;
