//! The MCAP log of every control step: its format, the writer the recorder
//! uses, the streaming reader every command uses, and recovery of a log
//! whose recorder died.
//!
//! The log follows ROS 2's conventions, as rosbag2 writes MCAP: CDR
//! messages with `ros2msg` schemas, so that `ros2 bag play`, the Python
//! readers `rosbags` and `mcap-ros2-support`, PlotJuggler, Foxglove and
//! Lichtblick open it as it is. The logs of format 1 (JSON) are still read.
//!
//! ```no_run
//! # fn main() -> Result<(), npd_log::error::LogError> {
//! use std::path::Path;
//! use npd_log::read::{LogReader, Message};
//! use npd_log::records::StateRecord;
//! use npd_log::write::{McapLog, Timeline};
//!
//! let mut log = McapLog::create(Path::new("run.mcap"), Timeline::Simulated)?;
//! let s = StateRecord { seq: 0, t: 0.0, q: [0.0; 2].into(), dq: [0.0; 2].into(), q_target: [1.0, 1.5].into() };
//! log.step(1_700_000_000_000_000_000, npd_log::npd_msgs::StepParts { state: Some(&s), report: None })?;
//! log.finish()?;
//!
//! let mut r = LogReader::open(Path::new("run.mcap"))?;
//! while let Some(m) = r.next_message()? {
//!     if let Message::State { record, .. } = m {
//!         println!("step {}: q = {:?}", record.seq, record.q);
//!     }
//! }
//! # Ok(()) }
//! ```
//!
//! The modules, and what each may depend on (dependencies point one way,
//! from the bottom of this list to the top; no two modules import each
//! other):
//!
//! - the format, which depends on no writer or reader code:
//!   - [`records`]: the records of the loop's topics (nothing else);
//!   - [`ros2`]: CDR and the standard ROS 2 messages (nothing else);
//!   - [`npd_msgs`]: npd-rt's own message types and their CDR forms (the
//!     records, `ros2`);
//!   - [`robot`]: the URDF of the arm (nothing else);
//!   - [`format`](mod@format): topic names, channel indices, types and
//!     definitions, metadata record names and keys (`ros2`, `npd_msgs`);
//!   - [`layout`]: the Foxglove and Lichtblick layout for n joints (`format`);
//! - [`error`]: the one error type (nothing else);
//! - [`write`](mod@write): the writer, [`write::McapLog`], with its [`write::Timeline`]
//!   and the [`write::MessageSink`] that feeds the live view (the format);
//! - the readers, which never depend on the writer:
//!   - `scan` (private): the walk over an MCAP file's records, finished or
//!     torn (nothing else);
//!   - [`read`]: [`read::LogReader`], one streaming pass in memory that does
//!     not grow with the log (the format, `scan`);
//!   - [`join`]: topics joined by seq as they stream by (`read`);
//!   - [`run_log`]: a whole short log in memory, for tests and tools
//!     (`read`, `join`);
//!   - [`tail`]: a log followed while it is written (the format, `scan`);
//! - [`recover`]: a finished log rebuilt from one whose recorder died (the
//!   format, `scan`, and the write options of [`write`](mod@write)).
//!
//! Depends on `npd-model` only: no IPC, no clock.
#![warn(missing_docs)]

pub mod error;
pub mod format;
pub mod join;
pub mod layout;
pub mod npd_msgs;
pub mod read;
pub mod records;
pub mod recover;
pub mod robot;
pub mod ros2;
pub mod run_log;
mod scan;
pub mod tail;
pub mod write;
