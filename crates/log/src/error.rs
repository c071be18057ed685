//! The one error type of the crate, shared by the writer, the reader and
//! recovery: each variant names the file and says what went wrong.
//!
//! Depends on nothing else in the crate.

use std::path::PathBuf;

/// Errors of writing or reading a log, with the file and what went wrong.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        /// The log.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The MCAP layer refused (bad magic, CRC, truncated chunk, …).
    #[error("{path}: not a readable MCAP log: {source}")]
    Mcap {
        /// The log.
        path: PathBuf,
        /// mcap's error.
        source: mcap::McapError,
    },
    /// An unfinished log (no end) is damaged before its torn end: reading
    /// it as "recovered up to here" would hide the damage.
    #[error(
        "{path}: not a readable MCAP log: chunk {chunk}: {source} (an unfinished log, damaged after {steps} steps; `npd recover` keeps its readable chunks)"
    )]
    CorruptUnfinished {
        /// The log.
        path: PathBuf,
        /// Number of the damaged chunk, from 1 (0: before the first).
        chunk: u64,
        /// `/joint_state` messages read before the damage.
        steps: usize,
        /// mcap's error.
        source: mcap::McapError,
    },
    /// A finished log damaged inside (a chunk whose CRC fails, say).
    #[error(
        "{path}: not a readable MCAP log: chunk {chunk}: {source} (a damaged log; `npd recover` rebuilds it from its readable chunks)"
    )]
    CorruptFinished {
        /// The log.
        path: PathBuf,
        /// Number of the damaged chunk, from 1 (0: before the first).
        chunk: u64,
        /// mcap's error.
        source: mcap::McapError,
    },
    /// A message does not match the schema of its topic.
    #[error("{path}: message {index} on {topic} does not match its schema: {message}")]
    Schema {
        /// The log.
        path: PathBuf,
        /// Topic.
        topic: String,
        /// Index of the message in the file.
        index: usize,
        /// serde's message.
        message: String,
    },
    /// The log lacks what a run always writes.
    #[error("{path}: {message}")]
    Incomplete {
        /// The log.
        path: PathBuf,
        /// What is missing.
        message: String,
    },
}
