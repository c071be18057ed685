//! The thin process shells of the loop: the plant ([`plant`]), the
//! controller ([`controller`], and [`control::main_with`] for a law of your
//! own), the recorder ([`recorder`], with the live view [`live`]), and the
//! frame each runs in ([`shell`], [`args`]).
//!
//! The physics, the laws and the log format live in the pure crates below
//! (`npd-plant`, `npd-control`, `npd-log`); here are the clocks, the IPC and
//! the files. Nothing here may depend on `npd-analysis`, `npd-report` or the
//! command line.
#![warn(missing_docs)]

pub mod args;
pub mod control;
pub mod controller;
pub mod live;
pub mod plant;
pub mod recorder;
pub mod shell;
