//! The real-time helpers the process shells share: clocks, absolute-deadline
//! sleep, scheduling and CPU placement ([`rt`]), wake-up mechanisms
//! ([`wake`]), latency histograms ([`latency`]) and the signal latch.
//!
//! May depend on `npd-model` (the config's closed sets) and iceoryx2 (the
//! wake-up ports); never on a control law, the physics or the log.
#![warn(missing_docs)]

pub mod latency;
pub mod rt;
mod signal;
pub mod wake;

pub use signal::StopSignal;
