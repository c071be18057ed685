//! The one owner of npd-rt's contracts between processes and files: the
//! wire types ([`wire`]), the iceoryx2 service names and settings
//! ([`services`]), the files of a run directory ([`run_dir`]), and the
//! names of the environment, the histograms and the exit statuses
//! ([`names`]).
//!
//! Depends on `npd-model` (the number of joints) and iceoryx2 only: a
//! controller of your own in Rust needs no more to speak the protocol
//! (docs/protocol.md).
#![warn(missing_docs)]

pub mod services;
pub mod wire;

pub use services::{LoopServices, RunId};
pub mod names;
pub mod run_dir;

pub use run_dir::RunDir;
