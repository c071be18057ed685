//! MCAP logging of every control step.
//!
//! [`log`] owns the log format (topics, JSON records and schemas, writer and
//! reader); [`process`] is the recorder process that subscribes to the loop
//! and writes the log.
#![warn(missing_docs)]

pub mod log;
pub mod process;
