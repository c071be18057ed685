//! Reading a log in one streaming pass, in memory that does not grow with
//! its length: [`LogReader`] hands out its messages one at a time and keeps
//! only what is small whatever the run's length ([`LogOverview`]: metadata,
//! attachments, per-topic counts and times, event counts, gaps). Every
//! command that reads a log reads it through here; [`read_log`] collects a
//! whole (short) log into a [`RunLog`] on top of it, for tests and tools.
//!
//! [`SeqJoin`] joins two topics on a sequence number as they stream by
//! (states with the torque of their step, [`StepJoin`]; torques with the
//! state they answered), keeping only the steps between the two.
//!
//! ```no_run
//! # fn main() -> Result<(), npd_log::log::LogError> {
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

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

use mcap::records::Record;
use npd_model::{Config, JOINTS, StepRecord, Trajectory};
use serde::Serialize;

use crate::log::{
    EventRecord, LogError, METADATA_NAME, RECOVERY_METADATA_NAME, StateRecord, TOPIC_EVENTS,
    TOPIC_STATE, TOPIC_TIMING, TOPIC_TORQUE, TimingRecord, TorqueRecord,
};
use crate::scan::{Item, Walk};

/// One message of the loop's topics, in file order.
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
    /// True when the recorder closed the log itself (see [`RunLog::finished`]).
    pub finished: bool,
    /// The `npd-recovery` metadata of a log rebuilt by `npd recover`.
    pub recovery: Option<BTreeMap<String, String>>,
    /// Per topic: message count and first and last log time (ns).
    pub topics: BTreeMap<String, TopicStats>,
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
        config_of(&self.metadata, path)
    }

    fn see(&mut self, m: &Message) {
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
    for topic in [TOPIC_STATE, TOPIC_TORQUE] {
        if !topics.contains_key(topic) {
            return Err(LogError::Incomplete {
                path: path.to_owned(),
                message: format!("has no {topic} messages: not a log of npd run"),
            });
        }
    }
    Ok(())
}

pub(crate) fn config_of(
    metadata: &BTreeMap<String, String>,
    path: &Path,
) -> Result<Config, LogError> {
    let text = metadata.get("config").ok_or_else(|| LogError::Incomplete {
        path: path.to_owned(),
        message: "no config in the metadata".into(),
    })?;
    Config::from_toml_str(text, path).map_err(|e| LogError::Incomplete {
        path: path.to_owned(),
        message: format!("config in the metadata does not load: {e}"),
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
    channels: HashMap<u16, String>,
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
        let Some(o) = crate::scan::open(file).map_err(io)? else {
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
        Ok(LogReader::new(
            walk,
            crate::recover::is_finished(bytes),
            path,
        ))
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
            LogError::Mcap {
                path: self.path.clone(),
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
                message: format!("no {TOPIC_STATE} messages and no metadata: not a log of npd run"),
            });
        }
        Ok(self.overview)
    }

    fn record(&mut self, r: Record<'_>) -> Result<Option<Message>, LogError> {
        let o = &mut self.overview;
        match r {
            Record::Channel(c) => {
                self.channels.insert(c.id, c.topic);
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
                let Some(topic) = self.channels.get(&header.channel_id) else {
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
                let schema_err = |e: serde_json::Error| LogError::Schema {
                    path: self.path.clone(),
                    topic: topic.clone(),
                    index,
                    message: e.to_string(),
                };
                let m = match topic.as_str() {
                    TOPIC_STATE => Message::State {
                        log_time_ns: header.log_time,
                        record: serde_json::from_slice(&data).map_err(schema_err)?,
                    },
                    TOPIC_TORQUE => {
                        Message::Torque(serde_json::from_slice(&data).map_err(schema_err)?)
                    }
                    TOPIC_TIMING => {
                        Message::Timing(serde_json::from_slice(&data).map_err(schema_err)?)
                    }
                    TOPIC_EVENTS => {
                        Message::Event(serde_json::from_slice(&data).map_err(schema_err)?)
                    }
                    _ => return Ok(None),
                };
                o.see(&m);
                return Ok(Some(m));
            }
            _ => {}
        }
        Ok(None)
    }
}

/// How far (in seq) the looked-up side of a [`SeqJoin`] may run ahead of
/// a waiting entry before that entry is taken to have no partner. The
/// recorder writes each topic in seq order, so a partner that did not come
/// before a later seq of its stream never comes; this is the disorder
/// within one stream that is tolerated.
pub const JOIN_AHEAD: u64 = 256;
/// Looked-up entries a [`SeqJoin`] keeps behind its oldest waiting entry
/// (a torque held through misses answers an older state).
pub const JOIN_BEHIND: u64 = 4096;
/// The most entries a [`SeqJoin`] keeps waiting, or looked-up entries
/// kept, whatever the log (a log whose one topic stops): the bound of its
/// memory.
pub const JOIN_MAX_KEPT: usize = 1 << 16;

/// Joins two streams on a sequence number in memory bounded by
/// [`JOIN_MAX_KEPT`]: each entry of the driving stream (in its order) with
/// the entry of the looked-up stream that has its key, wherever the
/// latter comes in the file, as if the whole looked-up stream were in a map
/// (the last of equal keys wins). Exact for any log whose two streams are
/// each in seq order (within [`JOIN_AHEAD`]), as the recorder writes them,
/// and stay within [`JOIN_MAX_KEPT`] entries of each other.
#[derive(Debug)]
pub struct SeqJoin<A, B> {
    waiting: VecDeque<(Option<u64>, A)>,
    found: BTreeMap<u64, B>,
    max_found: Option<u64>,
    /// The key of the last entry handed out.
    last_key: Option<u64>,
}

impl<A, B> Default for SeqJoin<A, B> {
    fn default() -> Self {
        SeqJoin {
            waiting: VecDeque::new(),
            found: BTreeMap::new(),
            max_found: None,
            last_key: None,
        }
    }
}

impl<A, B: Clone> SeqJoin<A, B> {
    /// An entry of the driving stream and the key it looks up (`None`: it
    /// looks up nothing and is handed out as it comes, in order).
    pub fn drive(&mut self, key: Option<u64>, a: A, out: &mut impl FnMut(A, Option<B>)) {
        self.waiting.push_back((key, a));
        self.release(out, false);
    }

    /// An entry of the looked-up stream.
    pub fn look_up(&mut self, key: u64, b: B, out: &mut impl FnMut(A, Option<B>)) {
        self.found.insert(key, b);
        self.max_found = Some(self.max_found.map_or(key, |m| m.max(key)));
        while self.found.len() > JOIN_MAX_KEPT {
            self.found.pop_first();
        }
        self.release(out, false);
    }

    /// At the end of both streams: hands out what still waits.
    pub fn finish(&mut self, out: &mut impl FnMut(A, Option<B>)) {
        self.release(out, true);
    }

    fn release(&mut self, out: &mut impl FnMut(A, Option<B>), end: bool) {
        while let Some(&(key, _)) = self.waiting.front() {
            let partner = match key {
                None => Some(None),
                Some(k) => match self.found.get(&k) {
                    Some(b) => Some(Some(b.clone())),
                    None if end
                        || self.waiting.len() > JOIN_MAX_KEPT
                        || self
                            .max_found
                            .is_some_and(|m| m >= k.saturating_add(JOIN_AHEAD)) =>
                    {
                        Some(None)
                    }
                    None => None,
                },
            };
            let Some(partner) = partner else { break };
            let (_, a) = self.waiting.pop_front().expect("a front");
            self.last_key = key.or(self.last_key);
            out(a, partner);
        }
        // What no waiting entry (nor, in order, a later one) looks up.
        let floor = self.waiting.iter().find_map(|(k, _)| *k).or(self.last_key);
        if let Some(floor) = floor {
            let floor = floor.saturating_sub(JOIN_BEHIND);
            while self
                .found
                .first_key_value()
                .is_some_and(|(&k, _)| k < floor)
            {
                self.found.pop_first();
            }
        }
    }
}

/// The step records of a log, rebuilt as it streams by: each
/// `/joint_state` (in file order) with the `/torque` of its seq; a state
/// without one is left out.
#[derive(Debug, Default)]
pub struct StepJoin {
    join: SeqJoin<StateRecord, TorqueRecord>,
}

fn step_record(s: StateRecord, t: TorqueRecord) -> StepRecord {
    let nan = [f64::NAN; JOINTS];
    StepRecord {
        k: s.seq,
        t: s.t,
        q: s.q,
        dq: s.dq,
        tau_cmd: t.tau_cmd,
        tau: t.tau,
        kp: t.kp.unwrap_or(nan),
        kd: t.kd.unwrap_or(nan),
        e: t.e.unwrap_or(nan),
    }
}

impl StepJoin {
    /// Takes one message; hands each step completed to `out`, in order.
    pub fn push(&mut self, m: &Message, out: &mut impl FnMut(StepRecord)) {
        let mut emit = |s: StateRecord, t: Option<TorqueRecord>| {
            if let Some(t) = t {
                out(step_record(s, t));
            }
        };
        match m {
            Message::State { record, .. } => self.join.drive(Some(record.seq), *record, &mut emit),
            Message::Torque(t) => self.join.look_up(t.seq, *t, &mut emit),
            _ => {}
        }
    }

    /// At the end of the log: hands out the steps still waiting.
    pub fn finish(&mut self, out: &mut impl FnMut(StepRecord)) {
        self.join.finish(&mut |s, t: Option<TorqueRecord>| {
            if let Some(t) = t {
                out(step_record(s, t));
            }
        });
    }
}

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
        config_of(&self.metadata, path)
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

#[cfg(test)]
mod tests {
    use super::*;

    fn state(seq: u64) -> StateRecord {
        StateRecord {
            seq,
            t: seq as f64 * 1e-3,
            q: [seq as f64, 1.0],
            dq: [0.5, -(seq as f64)],
            q_target: [1.0, 1.5],
        }
    }

    fn torque(seq: u64) -> TorqueRecord {
        TorqueRecord {
            seq,
            t: seq as f64 * 1e-3,
            tau_cmd: [seq as f64 * 2.0, 3.0],
            tau: [1.0, 2.0],
            tau_max: [600.0, 200.0],
            kp: (!seq.is_multiple_of(3)).then_some([1.0, 2.0]),
            kd: None,
            e: Some([0.1, 0.2]),
            command_seq: Some(seq),
        }
    }

    /// A small deterministic generator (no dependency for a test).
    struct Lcg(u64);
    impl Lcg {
        fn below(&mut self, n: u64) -> u64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 33) % n
        }
    }

    /// The messages of `n` steps as a recorder may write them: each torque
    /// some steps after its state (up to `lag`), some states and torques
    /// missing.
    fn messages(n: u64, lag: u64, seed: u64) -> Vec<Message> {
        let mut rng = Lcg(seed);
        let mut out = Vec::new();
        let mut torques = std::collections::VecDeque::new();
        for k in 0..n {
            if rng.below(50) != 0 {
                out.push(Message::State {
                    log_time_ns: k,
                    record: state(k),
                });
            }
            if rng.below(40) != 0 {
                torques.push_back(k);
            }
            while torques
                .front()
                .is_some_and(|&t| t + rng.below(lag + 1) <= k)
            {
                out.push(Message::Torque(torque(torques.pop_front().unwrap())));
            }
        }
        out.extend(torques.into_iter().map(|t| Message::Torque(torque(t))));
        out
    }

    /// The reference: every state in order with the torque of its seq,
    /// looked up in a map of all of them.
    fn map_join(ms: &[Message]) -> Vec<StepRecord> {
        let torques: HashMap<u64, TorqueRecord> = ms
            .iter()
            .filter_map(|m| match m {
                Message::Torque(t) => Some((t.seq, *t)),
                _ => None,
            })
            .collect();
        ms.iter()
            .filter_map(|m| match m {
                Message::State { record, .. } => {
                    Some(step_record(*record, *torques.get(&record.seq)?))
                }
                _ => None,
            })
            .collect()
    }

    fn bits(s: &[StepRecord]) -> Vec<String> {
        s.iter().map(|s| format!("{s:?}")).collect()
    }

    #[test]
    fn the_step_join_gives_what_a_map_of_every_torque_gives() {
        for (seed, lag) in [(1, 0), (2, 3), (3, 300), (4, 5000)] {
            let ms = messages(20_000, lag, seed);
            let mut join = StepJoin::default();
            let mut got = Vec::new();
            for m in &ms {
                join.push(m, &mut |s| got.push(s));
            }
            join.finish(&mut |s| got.push(s));
            let want = map_join(&ms);
            assert!(want.len() > 18_000, "{}", want.len());
            assert_eq!(bits(&got), bits(&want), "seed {seed}, lag {lag}");
        }
    }

    #[test]
    fn a_join_keeps_only_the_steps_between_its_two_streams() {
        let mut join: SeqJoin<StateRecord, TorqueRecord> = SeqJoin::default();
        let (mut most_waiting, mut most_found, mut out) = (0, 0, 0u64);
        for m in messages(200_000, 20, 7) {
            let mut count = |_, t: Option<TorqueRecord>| out += u64::from(t.is_some());
            match m {
                Message::State { record, .. } => join.drive(Some(record.seq), record, &mut count),
                Message::Torque(t) => join.look_up(t.seq, t, &mut count),
                _ => {}
            }
            most_waiting = most_waiting.max(join.waiting.len());
            most_found = most_found.max(join.found.len());
        }
        join.finish(&mut |_, t: Option<TorqueRecord>| out += u64::from(t.is_some()));
        let ms = messages(200_000, 20, 7);
        assert_eq!(out, map_join(&ms).len() as u64);
        assert!(out > 180_000, "{out}");
        // The lag (20 steps; a torque that never comes holds the states
        // after it for JOIN_AHEAD) and what is kept behind the oldest
        // waiting state.
        assert!(most_waiting <= JOIN_AHEAD as usize + 64, "{most_waiting}");
        assert!(
            most_found <= (JOIN_BEHIND + JOIN_AHEAD) as usize + 64,
            "{most_found}"
        );
    }

    #[test]
    fn a_stream_that_stops_does_not_make_the_join_grow_without_bound() {
        let mut join: SeqJoin<StateRecord, TorqueRecord> = SeqJoin::default();
        let mut alone = 0u64;
        for k in 0..200_000 {
            join.drive(Some(k), state(k), &mut |_, t: Option<TorqueRecord>| {
                alone += u64::from(t.is_none())
            });
            assert!(join.waiting.len() <= JOIN_MAX_KEPT + 1);
        }
        join.finish(&mut |_, _| alone += 1);
        assert_eq!(alone, 200_000);
    }
}
