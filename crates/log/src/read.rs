//! Reading a log in one streaming pass, in memory that does not grow with
//! its length: [`LogReader`] hands out its messages one at a time and keeps
//! only what is small whatever the run's length ([`LogOverview`]: metadata,
//! attachments, per-topic counts and times, event counts, gaps). Every
//! command that reads a log reads it through here;
//! [`crate::run_log::read_log`] collects a whole (short) log on top of it,
//! for tests and tools, and [`crate::join`] joins its topics by seq as they
//! stream by.
//!
//! ```no_run
//! # fn main() -> Result<(), npd_log::error::LogError> {
//! use npd_log::read::{LogReader, Message};
//! let mut r = LogReader::open(std::path::Path::new("out/run/run.mcap"))?;
//! let mut misses = 0;
//! while let Some(m) = r.next_message()? {
//!     if let Message::Timing(t) = m {
//!         misses += u64::from(t.deadline_miss);
//!     }
//! }
//! let overview = r.finish()?;
//! println!("{} states, {misses} deadline misses", overview.states);
//! # Ok(()) }
//! ```
//!
//! Depends on the format, the records, the error type and the record walk
//! of `scan`; never on the writer or recovery.

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

use mcap::records::Record;
use npd_model::Config;
use serde::Serialize;

use crate::error::LogError;
use crate::format::{
    METADATA_NAME, RECOVERY_METADATA_NAME, TOPIC_EVENTS, TOPIC_STEP, meta, v1, v2,
};
use crate::npd_msgs::{EventIn, StateIn, StepIn, StepRecords, TimingMsg, TorqueIn};
use crate::records::{EventRecord, StateRecord, TimingRecord, TorqueRecord};
use crate::ros2;
use crate::scan::{self, Item, Walk};

/// One message of the loop's topics, in file order.
// The per-joint records hold 16 joints inline (`JointVec`), so a torque is
// about 800 bytes and a timing 80: boxed variants would cost an allocation
// per message read, for a value that lives on the stack until the next.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Message {
    /// `/joint_state`, with its log time (ns since the epoch).
    State {
        /// The message's log time, ns.
        log_time_ns: u64,
        /// The record.
        record: StateRecord,
    },
    /// `/torque`.
    Torque(TorqueRecord),
    /// `/timing`.
    Timing(TimingRecord),
    /// `/events`.
    Event(EventRecord),
}

/// A loop topic of either format, from its channel record: `None` for the
/// other topics (the viewers'), which the reader skips.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum LoopTopic {
    /// `/npd/step` (format 3): a step's state, torque and timing.
    Step,
    /// `/npd/state` (format 2) or `/joint_state` (format 1).
    State,
    /// `/npd/torque` or `/torque`.
    Torque,
    /// `/npd/timing` or `/timing`.
    Timing,
    /// `/npd/events` or `/events`.
    Events,
}

/// How a channel's messages are read: which loop topic, in which format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Decoding {
    topic: LoopTopic,
    /// The format: 3 or 2 (CDR), 1 (JSON).
    format: u8,
}

impl Decoding {
    /// The decoding of a channel, `None` when it is not a loop topic.
    pub(crate) fn of(topic: &str, message_encoding: &str) -> Option<Decoding> {
        let cdr = message_encoding == ros2::MESSAGE_ENCODING;
        if cdr && topic == TOPIC_STEP {
            return Some(Decoding {
                topic: LoopTopic::Step,
                format: 3,
            });
        }
        let (names, format) = if cdr {
            let names = [v2::TOPIC_STATE, v2::TOPIC_TORQUE, v2::TOPIC_TIMING];
            ([names[0], names[1], names[2], TOPIC_EVENTS], 2)
        } else if message_encoding == "json" {
            let names = [v1::TOPIC_STATE, v1::TOPIC_TORQUE, v1::TOPIC_TIMING];
            ([names[0], names[1], names[2], v1::TOPIC_EVENTS], 1)
        } else {
            return None;
        };
        let topics = [
            LoopTopic::State,
            LoopTopic::Torque,
            LoopTopic::Timing,
            LoopTopic::Events,
        ];
        let i = names.iter().position(|n| *n == topic)?;
        Some(Decoding {
            topic: topics[i],
            format,
        })
    }

    /// Which loop topic.
    pub(crate) fn topic(self) -> LoopTopic {
        self.topic
    }

    /// The format's version.
    pub(crate) fn format(self) -> u8 {
        self.format
    }

    /// Decodes a message of this channel logged at `log_time_ns` into the
    /// records it holds (a step of format 3 holds up to three), in order:
    /// state, torque, timing.
    pub(crate) fn decode(
        self,
        log_time_ns: u64,
        data: &[u8],
        out: &mut VecDeque<Message>,
    ) -> Result<(), String> {
        fn json<T: for<'de> serde::Deserialize<'de>>(data: &[u8]) -> Result<T, String> {
            serde_json::from_slice(data).map_err(|e| e.to_string())
        }
        let cdr = self.format >= 2;
        let m = match (self.topic, cdr) {
            (LoopTopic::Step, _) => {
                let (state, report) = StepRecords::try_from(ros2::decode::<StepIn>(data)?)?;
                if let Some(record) = state {
                    out.push_back(Message::State {
                        log_time_ns,
                        record,
                    });
                }
                if let Some((torque, timing)) = report {
                    out.push_back(Message::Torque(torque));
                    out.push_back(Message::Timing(timing));
                }
                return Ok(());
            }
            (LoopTopic::State, true) => Message::State {
                log_time_ns,
                record: ros2::decode::<StateIn>(data)?.try_into()?,
            },
            (LoopTopic::State, false) => Message::State {
                log_time_ns,
                record: json(data)?,
            },
            (LoopTopic::Torque, true) => {
                Message::Torque(ros2::decode::<TorqueIn>(data)?.try_into()?)
            }
            (LoopTopic::Torque, false) => Message::Torque(json(data)?),
            (LoopTopic::Timing, true) => Message::Timing(ros2::decode::<TimingMsg>(data)?.into()),
            (LoopTopic::Timing, false) => Message::Timing(json(data)?),
            (LoopTopic::Events, true) => Message::Event(ros2::decode::<EventIn>(data)?.into()),
            (LoopTopic::Events, false) => Message::Event(json(data)?),
        };
        out.push_back(m);
        Ok(())
    }
}

/// Messages of one topic.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct TopicStats {
    /// Number of messages.
    pub count: u64,
    /// First log time, ns since the epoch.
    pub first_ns: u64,
    /// Last log time, ns since the epoch.
    pub last_ns: u64,
}

/// What a reader keeps of a log, whatever its length: everything but the
/// per-step messages, and counts of those.
#[derive(Debug, Clone, Default)]
pub struct LogOverview {
    /// The metadata record's entries.
    pub metadata: BTreeMap<String, String>,
    /// Attachments (the latency histograms), name → bytes.
    pub attachments: BTreeMap<String, Vec<u8>>,
    /// True when the recorder closed the log itself (see [`crate::run_log::RunLog::finished`]).
    pub finished: bool,
    /// The `npd-recovery` metadata of a log rebuilt by `npd recover`.
    pub recovery: Option<BTreeMap<String, String>>,
    /// Per topic: message count and first and last log time (ns).
    pub topics: BTreeMap<String, TopicStats>,
    /// The format's version: 3 (ROS 2's CDR, a step one message), 2 (CDR, a
    /// step on three topics) or 1 (JSON, before 0.2), from the channels; 0
    /// before the first loop channel.
    pub format: u8,
    /// `/joint_state` messages.
    pub states: u64,
    /// `/torque` messages.
    pub torques: u64,
    /// `/timing` messages.
    pub timings: u64,
    /// `/timing` messages of steps whose torque missed its deadline.
    pub deadline_misses: u64,
    /// `/timing` messages of steps whose torque the plant rejected.
    pub torques_rejected: u64,
    /// `/events` messages, counted by kind.
    pub events: BTreeMap<String, u64>,
    /// Seqs missing from `/joint_state` (first, count), in file order.
    pub state_gaps: Vec<(u64, u64)>,
    /// The seq after the highest `/joint_state` seq so far.
    next_state: u64,
}

impl LogOverview {
    /// Fails unless the log has the topics every run writes.
    pub fn require_loop_topics(&self, path: &Path) -> Result<(), LogError> {
        require_loop_topics(&self.topics, path)
    }

    /// The config the run used (from the metadata).
    pub fn config(&self, path: &Path) -> Result<Config, LogError> {
        Ok(recorded_run(&self.metadata, &self.attachments, path)?.0)
    }

    /// The chain of the run's URDF arm, `None` for the paper's arm: read
    /// from the log's copy of the URDF (attachment `robot.urdf`), or from
    /// the file the config names in a log without one.
    pub fn chain(&self, path: &Path) -> Result<Option<npd_robot::Chain>, LogError> {
        Ok(recorded_run(&self.metadata, &self.attachments, path)?.1)
    }

    pub(crate) fn see(&mut self, m: &Message) {
        match m {
            Message::State { record, .. } => {
                self.states += 1;
                if record.seq > self.next_state {
                    self.state_gaps
                        .push((self.next_state, record.seq - self.next_state));
                }
                self.next_state = self.next_state.max(record.seq + 1);
            }
            Message::Torque(_) => self.torques += 1,
            Message::Timing(t) => {
                self.timings += 1;
                self.deadline_misses += u64::from(t.deadline_miss);
                self.torques_rejected += u64::from(t.torque_rejected);
            }
            Message::Event(e) => *self.events.entry(e.kind.clone()).or_insert(0) += 1,
        }
    }
}

pub(crate) fn require_loop_topics(
    topics: &BTreeMap<String, TopicStats>,
    path: &Path,
) -> Result<(), LogError> {
    if topics.contains_key(TOPIC_STEP) {
        return Ok(());
    }
    for (topic, old) in [
        (v2::TOPIC_STATE, v1::TOPIC_STATE),
        (v2::TOPIC_TORQUE, v1::TOPIC_TORQUE),
    ] {
        if !topics.contains_key(topic) && !topics.contains_key(old) {
            return Err(LogError::Incomplete {
                path: path.to_owned(),
                message: format!("has no {TOPIC_STEP} messages: not a log of npd run"),
            });
        }
    }
    Ok(())
}

pub(crate) fn recorded_run(
    metadata: &BTreeMap<String, String>,
    attachments: &BTreeMap<String, Vec<u8>>,
    path: &Path,
) -> Result<(Config, Option<npd_robot::Chain>), LogError> {
    let text = metadata
        .get(meta::CONFIG)
        .ok_or_else(|| LogError::Incomplete {
            path: path.to_owned(),
            message: "no config in the metadata".into(),
        })?;
    // The config's own path, where recorded: a URDF arm's file is named
    // relative to it.
    let config_path = metadata
        .get(meta::CONFIG_PATH)
        .map_or_else(|| path.to_owned(), std::path::PathBuf::from);
    // The URDF as the run read it, where the log holds it.
    let urdf = attachments
        .get(crate::format::ROBOT_URDF_ATTACHMENT)
        .map(|b| String::from_utf8_lossy(b));
    npd_model::config::from_recorded(text, urdf.as_deref(), &config_path).map_err(|e| {
        LogError::Incomplete {
            path: path.to_owned(),
            message: format!("config in the metadata does not load: {e}"),
        }
    })
}

/// Reads a log's messages one at a time. A file without its end (crashed
/// recorder) is read up to its last complete chunk and marked unfinished.
///
/// Each chunk is decompressed and checked against its CRC whole before
/// any of its messages is handed out, so a damaged chunk or attachment is
/// an error (also in an unfinished file), never a silent end: only a torn
/// last record ends an unfinished file quietly. Holds one chunk at a time.
pub struct LogReader<R> {
    path: PathBuf,
    walk: Walk<R>,
    /// The file ends with the magic.
    complete: bool,
    /// Number of the chunk being read.
    chunk: u64,
    pending: std::vec::IntoIter<Record<'static>>,
    /// Decoded messages not yet handed out (the rest of a step).
    queued: VecDeque<Message>,
    /// Topic and decoding of each channel.
    channels: HashMap<u16, (String, Option<Decoding>)>,
    /// Index of the next message in the file.
    index: usize,
    overview: LogOverview,
    ended: bool,
}

impl LogReader<BufReader<File>> {
    /// Opens the log at `path`.
    pub fn open(path: &Path) -> Result<LogReader<BufReader<File>>, LogError> {
        let io = |source| LogError::Io {
            path: path.to_owned(),
            source,
        };
        let file = File::open(path).map_err(io)?;
        let Some(o) = scan::open(file).map_err(io)? else {
            return Err(LogError::Mcap {
                path: path.to_owned(),
                source: mcap::McapError::BadMagic,
            });
        };
        Ok(LogReader::new(o.walk, o.finished, path))
    }
}

impl<'a> LogReader<&'a [u8]> {
    /// Reads a log held in memory; `path` is for messages.
    pub fn from_bytes(bytes: &'a [u8], path: &Path) -> Result<LogReader<&'a [u8]>, LogError> {
        if bytes.len() < 8 || &bytes[..8] != mcap::MAGIC {
            return Err(LogError::Mcap {
                path: path.to_owned(),
                source: mcap::McapError::BadMagic,
            });
        }
        let rest = &bytes[8..];
        let walk = Walk::new(rest, rest.len() as u64);
        Ok(LogReader::new(walk, scan::is_finished(bytes), path))
    }
}

impl<R: Read> LogReader<R> {
    fn new(walk: Walk<R>, complete: bool, path: &Path) -> LogReader<R> {
        LogReader {
            path: path.to_owned(),
            walk,
            complete,
            chunk: 0,
            pending: Vec::new().into_iter(),
            queued: VecDeque::new(),
            channels: HashMap::new(),
            index: 0,
            overview: LogOverview {
                finished: complete,
                ..LogOverview::default()
            },
            ended: false,
        }
    }

    /// What was read so far (the metadata comes before the first message
    /// in every log `npd run` writes).
    pub fn overview(&self) -> &LogOverview {
        &self.overview
    }

    fn damaged(&self, e: mcap::McapError) -> LogError {
        if self.complete {
            LogError::CorruptFinished {
                path: self.path.clone(),
                chunk: self.chunk,
                source: e,
            }
        } else {
            LogError::CorruptUnfinished {
                path: self.path.clone(),
                chunk: self.chunk,
                steps: self.overview.states as usize,
                source: e,
            }
        }
    }

    /// The next message of the loop's topics, `None` at the end of the log.
    pub fn next_message(&mut self) -> Result<Option<Message>, LogError> {
        loop {
            if let Some(m) = self.queued.pop_front() {
                return Ok(Some(m));
            }
            if let Some(r) = self.pending.next() {
                if let Some(m) = self.record(r)? {
                    return Ok(Some(m));
                }
                continue;
            }
            if self.ended {
                return Ok(None);
            }
            let item = match self.walk.next() {
                None => {
                    self.ended = true;
                    continue;
                }
                Some(item) => item.map_err(|source| LogError::Io {
                    path: self.path.clone(),
                    source,
                })?,
            };
            match item {
                Item::Chunk {
                    number, records, ..
                } => {
                    self.chunk = number;
                    self.pending = records.map_err(|e| self.damaged(e))?.into_iter();
                }
                Item::Record(r) => {
                    if let Some(m) = self.record(r)? {
                        return Ok(Some(m));
                    }
                }
                Item::Bad(e) => return Err(self.damaged(e)),
                // Only an unfinished file may end inside a record.
                Item::TornEnd if !self.complete => self.ended = true,
                Item::TornEnd => {
                    return Err(LogError::Mcap {
                        path: self.path.clone(),
                        source: mcap::McapError::UnexpectedEof,
                    });
                }
            }
        }
    }

    /// Reads the rest of the log and returns its overview; fails when the
    /// file holds neither states nor metadata (not a log of `npd run`).
    pub fn finish(mut self) -> Result<LogOverview, LogError> {
        while self.next_message()?.is_some() {}
        if self.overview.states == 0 && self.overview.metadata.is_empty() {
            return Err(LogError::Incomplete {
                path: self.path,
                message: format!("no {TOPIC_STEP} messages and no metadata: not a log of npd run"),
            });
        }
        Ok(self.overview)
    }

    fn record(&mut self, r: Record<'_>) -> Result<Option<Message>, LogError> {
        let o = &mut self.overview;
        match r {
            Record::Channel(c) => {
                let decoding = Decoding::of(&c.topic, &c.message_encoding);
                if let Some(d) = decoding {
                    // `/npd/events` is the same in formats 2 and 3.
                    o.format = o.format.max(d.format());
                }
                self.channels.insert(c.id, (c.topic, decoding));
            }
            Record::Metadata(m) if m.name == METADATA_NAME => o.metadata = m.metadata,
            Record::Metadata(m) if m.name == RECOVERY_METADATA_NAME => {
                o.recovery = Some(m.metadata);
                o.finished = false;
            }
            Record::Attachment { header, data, .. } => {
                o.attachments.insert(header.name, data.into_owned());
            }
            Record::Message { header, data } => {
                let index = self.index;
                self.index += 1;
                let Some((topic, decoding)) = self.channels.get(&header.channel_id) else {
                    return Err(LogError::Mcap {
                        path: self.path.clone(),
                        source: mcap::McapError::UnknownChannel(index as u32, header.channel_id),
                    });
                };
                let st = o.topics.entry(topic.clone()).or_default();
                if st.count == 0 {
                    st.first_ns = header.log_time;
                }
                st.count += 1;
                st.last_ns = st.last_ns.max(header.log_time);
                let Some(decoding) = decoding else {
                    return Ok(None);
                };
                let queued = &mut self.queued;
                decoding
                    .decode(header.log_time, &data, queued)
                    .map_err(|message| LogError::Schema {
                        path: self.path.clone(),
                        topic: topic.clone(),
                        index,
                        message,
                    })?;
                queued.iter().for_each(|m| o.see(m));
                return Ok(queued.pop_front());
            }
            _ => {}
        }
        Ok(None)
    }
}
