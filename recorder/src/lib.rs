//! MCAP logging of every control step.
//!
//! [`log`] owns the log format (topics, JSON records and schemas, writer),
//! with [`foxglove`] its 3D view and log lines; [`read`] reads a log in one
//! streaming pass, in memory that does not grow with its length; [`process`] is the recorder process that subscribes to the loop
//! and writes the log (and, with [`live`], serves it to viewers as it goes); [`recover`] rebuilds a finished log from one whose
//! recorder died.
#![warn(missing_docs)]

pub mod foxglove;
pub mod live;
pub mod log;
pub mod process;
pub mod read;
pub mod recover;
mod scan;
