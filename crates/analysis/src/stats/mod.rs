//! The statistics of every verdict: quantiles and medians, the bootstrap
//! intervals, and the Wilcoxon signed-rank test. `npd bench`, `npd tune` and
//! `npd campaign` all take their figures from here, so one rule means one
//! thing everywhere.
//!
//! Two quantile rules, each used where it fits:
//! - [`quantile`] (linear interpolation, type 7 of Hyndman and Fan, numpy's
//!   default) for continuous figures: the median of ratios, the ends of a
//!   bootstrap interval. [`median`] is its q = ½.
//! - [`nearest_rank`] (the smallest value with at least q of the sample at
//!   or below it: HdrHistogram's `value_at_quantile`) where the figure must
//!   be a value that occurred, and where values may be infinite (a plant that
//!   did not settle): the robustness figures, p90 of the campaign and every
//!   quantile of the bench histograms ([`RoundSet::quantile`]).
//!
//! Pure: no I/O, no clock; randomness only from explicit seeds, so every
//! figure and interval is reproducible.

mod bootstrap;
mod quantile;
mod rounds;
mod wilcoxon;

pub use bootstrap::{
    Interval, REPLICATES, bootstrap, bootstrap_median_ci, bootstrap_two, bootstrap_with,
    expanded_tail,
};
pub use quantile::{median, nearest_rank, quantile, sorted};
pub use rounds::{RoundSet, all_rounds, rate};
pub use wilcoxon::{Wilcoxon, wilcoxon_signed_rank};
