//! A whole (short) log read into memory, [`RunLog`], for tests and tools:
//! the commands stream with [`crate::read::LogReader`] instead.
//!
//! ```no_run
//! # fn main() -> Result<(), npd_log::error::LogError> {
//! let log = npd_log::run_log::read_log(std::path::Path::new("out/run/run.mcap"))?;
//! println!("{} states, {} torques", log.states.len(), log.torques.len());
//! # Ok(()) }
//! ```
//!
//! A reader: depends on [`crate::read`], [`crate::join`], the records and
//! the error type; never on the writer.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

use npd_model::{Config, Trajectory};

use crate::error::LogError;
use crate::join::StepJoin;
use crate::read::{LogOverview, LogReader, Message, TopicStats, recorded_run, require_loop_topics};
use crate::records::{EventRecord, StateRecord, TimingRecord, TorqueRecord};

/// Everything read back from a log, held whole: for tests and tools on
/// short logs (the commands stream with [`LogReader`]).
#[derive(Debug, Clone, Default)]
pub struct RunLog {
    /// The metadata record's entries.
    pub metadata: BTreeMap<String, String>,
    /// `/joint_state`, in file order.
    pub states: Vec<StateRecord>,
    /// `/torque`.
    pub torques: Vec<TorqueRecord>,
    /// `/timing`.
    pub timings: Vec<TimingRecord>,
    /// `/events`.
    pub events: Vec<EventRecord>,
    /// Attachments, name → bytes.
    pub attachments: BTreeMap<String, Vec<u8>>,
    /// Log time of each `/joint_state` message, ns since the epoch.
    pub state_log_times: Vec<u64>,
    /// True when the recorder closed the log itself. False for a file
    /// without its end (a recorder that crashed: what was read is everything
    /// up to the last complete chunk), and for a log that `npd recover`
    /// rebuilt from such a file (see [`RunLog::recovery`]).
    pub finished: bool,
    /// The `npd-recovery` metadata of a log rebuilt by `npd recover`.
    pub recovery: Option<BTreeMap<String, String>>,
    /// Per topic: message count and first and last log time (ns).
    pub topics: BTreeMap<String, TopicStats>,
}

impl RunLog {
    /// Fails unless the log has the topics every run writes.
    pub fn require_loop_topics(&self, path: &Path) -> Result<(), LogError> {
        require_loop_topics(&self.topics, path)
    }

    /// Seqs missing from `/joint_state` (first, count), given the planned steps.
    pub fn state_gaps(&self) -> Vec<(u64, u64)> {
        let mut o = LogOverview::default();
        for s in &self.states {
            o.see(&Message::State {
                log_time_ns: 0,
                record: *s,
            });
        }
        o.state_gaps
    }

    /// The config the run used (from the metadata).
    pub fn config(&self, path: &Path) -> Result<Config, LogError> {
        Ok(recorded_run(&self.metadata, &self.attachments, path)?.0)
    }

    /// Rebuilds the step records from `/joint_state` and `/torque`, joined
    /// on seq (by [`StepJoin`], as the commands do).
    pub fn trajectory(&self, cfg: &Config) -> Trajectory {
        let mut steps = Vec::with_capacity(self.states.len());
        let mut join = StepJoin::default();
        let mut out = |s| steps.push(s);
        // The states and torques in an order the recorder may write them:
        // each torque after its state.
        let mut torques = self.torques.iter().peekable();
        for s in &self.states {
            while let Some(t) = torques.next_if(|t| t.seq < s.seq) {
                join.push(&Message::Torque(*t), &mut out);
            }
            join.push(
                &Message::State {
                    log_time_ns: 0,
                    record: *s,
                },
                &mut out,
            );
        }
        for t in torques {
            join.push(&Message::Torque(*t), &mut out);
        }
        join.finish(&mut out);
        Trajectory {
            steps,
            target: cfg.target_q,
            torque_limits: cfg.robot.torque_limits_nm,
            period_s: cfg.loop_.period_s(),
        }
    }
}

/// Reads a whole log into memory. A file without its end (crashed recorder)
/// is read up to its last complete chunk and marked `finished = false`.
pub fn read_log(path: &Path) -> Result<RunLog, LogError> {
    collect(LogReader::open(path)?)
}

/// [`read_log`] on bytes in memory; `path` is for messages.
pub fn read_log_bytes(bytes: &[u8], path: &Path) -> Result<RunLog, LogError> {
    collect(LogReader::from_bytes(bytes, path)?)
}

fn collect<R: Read>(mut r: LogReader<R>) -> Result<RunLog, LogError> {
    let mut log = RunLog::default();
    while let Some(m) = r.next_message()? {
        match m {
            Message::State {
                log_time_ns,
                record,
            } => {
                log.states.push(record);
                log.state_log_times.push(log_time_ns);
            }
            Message::Torque(t) => log.torques.push(t),
            Message::Timing(t) => log.timings.push(t),
            Message::Event(e) => log.events.push(e),
        }
    }
    let o = r.finish()?;
    log.metadata = o.metadata;
    log.attachments = o.attachments;
    log.finished = o.finished;
    log.recovery = o.recovery;
    log.topics = o.topics;
    Ok(log)
}
