//! MCAP logging of every control step.
//!
//! [`log`] owns the log format (topics, JSON records and schemas, writer and
//! reader), with [`foxglove`] its 3D view and log lines; [`process`] is the recorder process that subscribes to the loop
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
