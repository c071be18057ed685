//! The MCAP log of a run: its topics, JSON records and JSON schemas, the
//! writer the recorder uses and the reader every other command uses.
//!
//! Messages are `json` with `jsonschema` schemas, so Foxglove opens and plots
//! the file with no plugin. The same serde structs write and read, so a log
//! round-trips exactly (f64 printed shortest-round-trip and parsed exactly).
//!
//! Reading goes through [`crate::read`], one streaming pass:
//!
//! ```no_run
//! # fn main() -> Result<(), npd_log::log::LogError> {
//! let log = npd_log::log::read_log(std::path::Path::new("out/run/run.mcap"))?;
//! println!("{} states, {} torques", log.states.len(), log.torques.len());
//! # Ok(()) }
//! ```

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, Compression, WriteOptions, Writer};
use npd_model::{Config, JOINTS};
use serde::{Deserialize, Serialize};

use crate::foxglove;

/// Topic of the joint states.
pub const TOPIC_STATE: &str = "/joint_state";
/// Topic of the torques.
pub const TOPIC_TORQUE: &str = "/torque";
/// Topic of the loop timing.
pub const TOPIC_TIMING: &str = "/timing";
/// Topic of the events.
pub const TOPIC_EVENTS: &str = "/events";
/// Name of the metadata record.
pub const METADATA_NAME: &str = "npd-run";
/// Name of the metadata record that `npd recover` adds to a log it rebuilt.
pub const RECOVERY_METADATA_NAME: &str = "npd-recovery";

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

/// `/joint_state`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StateRecord {
    /// Step k.
    pub seq: u64,
    /// Simulated time, s.
    pub t: f64,
    /// q, rad.
    pub q: [f64; JOINTS],
    /// q̇, rad/s.
    pub dq: [f64; JOINTS],
    /// The target q_d, rad (constant; here so that a viewer plots q against it).
    #[serde(default)]
    pub q_target: [f64; JOINTS],
}

/// `/torque`. The fields that only a controller message gives are left out
/// (not `null`) in steps that applied none: viewers take one JSON type per field.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TorqueRecord {
    /// Step k.
    pub seq: u64,
    /// Simulated time of step k, s.
    #[serde(default)]
    pub t: f64,
    /// Command applied in step k, before saturation, N·m.
    pub tau_cmd: [f64; JOINTS],
    /// Torque applied after saturation, N·m.
    pub tau: [f64; JOINTS],
    /// The saturation limit τ_max (applied torques lie in ±τ_max), N·m.
    #[serde(default)]
    pub tau_max: [f64; JOINTS],
    /// Proportional gain in force, k_p(e) of eq. (3) (absent when no
    /// controller message was applied).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kp: Option<[f64; JOINTS]>,
    /// Derivative gain in force, k_d(e) of eq. (4).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kd: Option<[f64; JOINTS]>,
    /// Position error, rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub e: Option<[f64; JOINTS]>,
    /// Seq of the controller message applied (absent: none yet, or the safe action).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub command_seq: Option<u64>,
}

/// `/timing`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TimingRecord {
    /// Step k.
    pub seq: u64,
    /// Simulated time of step k, s.
    #[serde(default)]
    pub t: f64,
    /// Plant wake-up lateness, ns.
    pub wake_late_ns: i64,
    /// State → torque round trip seen by the plant, ns.
    pub round_trip_ns: u64,
    /// Controller compute time, ns.
    pub compute_ns: u64,
    /// Plant physics step, ns.
    pub physics_ns: u64,
    /// One-way state latency seen by the controller, ns.
    pub state_latency_ns: u64,
    /// The torque missed its deadline.
    pub deadline_miss: bool,
    /// The torque was rejected by the plant.
    pub torque_rejected: bool,
    /// The plant applied its safe action (controller lost or torque rejected).
    #[serde(default)]
    pub safe_action: bool,
}

/// `/events`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EventRecord {
    /// Step the event belongs to.
    pub seq: u64,
    /// Simulated time of that step, s.
    #[serde(default)]
    pub t: f64,
    /// Machine-readable kind (`start`, `stop`, `deadline_miss`, …).
    pub kind: String,
    /// `plant`, `controller` or `recorder`.
    pub source: String,
    /// Human-readable.
    pub message: String,
}

// One JSON type per field, no `null`, no `oneOf`, no `$ref`: the JSON-schema
// parser of Foxglove and Lichtblick accepts nothing else. A field that can be
// absent is left out of `required`.
const STATE_SCHEMA: &str = r#"{"title":"npd.JointState","type":"object","properties":{"seq":{"type":"integer","minimum":0,"description":"step k"},"t":{"type":"number","description":"simulated time [s]"},"q":{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2,"description":"joint positions [rad]"},"dq":{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2,"description":"joint velocities [rad/s]"},"q_target":{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2,"description":"target joint positions q_d [rad]"}},"required":["seq","t","q","dq","q_target"],"additionalProperties":false}"#;
const TORQUE_SCHEMA: &str = r#"{"title":"npd.Torque","type":"object","properties":{"seq":{"type":"integer","minimum":0,"description":"step k"},"t":{"type":"number","description":"simulated time [s]"},"tau_cmd":{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2,"description":"commanded torque before saturation [N m]"},"tau":{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2,"description":"applied torque [N m]"},"tau_max":{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2,"description":"saturation limit: applied torques lie in [-tau_max, tau_max] [N m]"},"kp":{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2,"description":"proportional gain in force, eq. (3); absent without a controller message"},"kd":{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2,"description":"derivative gain in force, eq. (4)"},"e":{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2,"description":"position error [rad]"},"command_seq":{"type":"integer","minimum":0,"description":"seq of the controller message applied"}},"required":["seq","t","tau_cmd","tau","tau_max"],"additionalProperties":false}"#;
const TIMING_SCHEMA: &str = r#"{"title":"npd.Timing","type":"object","properties":{"seq":{"type":"integer","minimum":0,"description":"step k"},"t":{"type":"number","description":"simulated time [s]"},"wake_late_ns":{"type":"integer"},"round_trip_ns":{"type":"integer","minimum":0},"compute_ns":{"type":"integer","minimum":0},"physics_ns":{"type":"integer","minimum":0},"state_latency_ns":{"type":"integer","minimum":0},"deadline_miss":{"type":"boolean"},"torque_rejected":{"type":"boolean"},"safe_action":{"type":"boolean"}},"required":["seq","t","wake_late_ns","round_trip_ns","compute_ns","physics_ns","state_latency_ns","deadline_miss","torque_rejected","safe_action"],"additionalProperties":false}"#;
const EVENT_SCHEMA: &str = r#"{"title":"npd.Event","type":"object","properties":{"seq":{"type":"integer","minimum":0,"description":"step the event belongs to"},"t":{"type":"number","description":"simulated time [s]"},"kind":{"type":"string"},"source":{"type":"string"},"message":{"type":"string"}},"required":["seq","t","kind","source","message"],"additionalProperties":false}"#;

/// The JSON schema of each topic, as written into the log: the loop's
/// records, then the Foxglove view of them ([`crate::foxglove`]).
pub const SCHEMAS: [(&str, &str, &str); 7] = [
    (TOPIC_STATE, "npd.JointState", STATE_SCHEMA),
    (TOPIC_TORQUE, "npd.Torque", TORQUE_SCHEMA),
    (TOPIC_TIMING, "npd.Timing", TIMING_SCHEMA),
    (TOPIC_EVENTS, "npd.Event", EVENT_SCHEMA),
    (
        foxglove::TOPIC_TF,
        "foxglove.FrameTransforms",
        foxglove::FRAME_TRANSFORMS_SCHEMA,
    ),
    (
        foxglove::TOPIC_ARM,
        "foxglove.SceneUpdate",
        foxglove::SCENE_UPDATE_SCHEMA,
    ),
    (foxglove::TOPIC_LOG, "foxglove.Log", foxglove::LOG_SCHEMA),
];
const CH_STATE: usize = 0;
const CH_TORQUE: usize = 1;
const CH_TIMING: usize = 2;
const CH_EVENTS: usize = 3;
const CH_TF: usize = 4;
const CH_ARM: usize = 5;
const CH_LOG: usize = 6;
/// The topics of which the live view sends every record, whatever its rate:
/// `/events` and `/log`.
pub const EVERY_RECORD_LIVE: [usize; 2] = [CH_EVENTS, CH_LOG];

/// The arm as the log draws it, and how often its scene is written.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmView {
    /// Links, masses, target.
    pub geometry: foxglove::ArmGeometry,
    /// `/arm` (the scene, which moves with `/tf`) every this many steps;
    /// `/tf` is written every step.
    pub scene_every: u64,
}

impl ArmView {
    /// The arm of a config, its scene written ten times a second.
    pub fn of(cfg: &Config) -> ArmView {
        ArmView {
            geometry: foxglove::ArmGeometry {
                lengths_m: cfg.robot.arm.lengths_m,
                masses_kg: cfg.robot.arm.masses_kg,
                target_q: cfg.target_q,
            },
            scene_every: ((0.1 * cfg.loop_.rate_hz).round() as u64).max(1),
        }
    }
}

/// Where a log places its messages in time (the MCAP log time).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Timeline {
    /// Log time = the wall-clock time of the step (realtime runs: simulated
    /// and real time advance together).
    WallClock,
    /// Log time = the run's start plus the step's simulated time (lockstep
    /// runs, which step far faster than real time): a viewer plays 2 s of
    /// motion in 2 s. The wall-clock time stays in the publish time.
    Simulated,
}

impl Timeline {
    /// The timeline of a run mode: simulated time in lockstep.
    pub fn for_mode(mode: npd_model::config::Mode) -> Timeline {
        match mode {
            npd_model::config::Mode::Lockstep => Timeline::Simulated,
            npd_model::config::Mode::Realtime => Timeline::WallClock,
        }
    }

    /// Its name in the metadata (`log_time`).
    pub fn name(self) -> &'static str {
        match self {
            Timeline::WallClock => "wall-clock",
            Timeline::Simulated => "simulated",
        }
    }
}

/// What takes every message as written, besides the file: the live view.
/// Each message is serialised once, for both.
pub trait MessageSink: Send {
    /// The message of the topic at `channel` (an index into [`SCHEMAS`]),
    /// logged at `log_time_ns`, serialised as in the file.
    fn log(&mut self, channel: usize, log_time_ns: u64, bytes: &[u8]);
}

/// Writes a run's log. Call [`McapLog::finish`]: dropping the writer would
/// swallow errors.
///
/// Schemas and channels are registered with the first message, so that
/// every chunk holds messages (a chunk of schemas alone would be indexed
/// at time 0, and viewers would start the timeline in 1970).
pub struct McapLog {
    path: PathBuf,
    writer: Writer<BufWriter<File>>,
    channels: Option<[u16; SCHEMAS.len()]>,
    timeline: Timeline,
    arm: Option<ArmView>,
    live: Option<Box<dyn MessageSink>>,
    /// Wall-clock ns of simulated time 0 (set by the first message).
    origin_ns: Option<u64>,
    sequence: u32,
    unflushed: bool,
    buf: Vec<u8>,
}

/// Bytes of uncompressed records after which a chunk is ended (besides the
/// timed flush of the recorder).
pub const CHUNK_BYTES: u64 = 256 * 1024;

/// The write options of every log this crate writes (also of recovered ones).
pub(crate) fn write_options(chunk_bytes: u64) -> WriteOptions {
    WriteOptions::new()
        .compression(Some(Compression::Zstd))
        .chunk_size(Some(chunk_bytes))
        // Compress in the recorder's thread; no zstd worker threads.
        .compression_threads(0)
        .profile("npd-rt")
}

impl McapLog {
    /// Creates `path` (chunked, zstd, [`CHUNK_BYTES`] chunks).
    pub fn create(path: &Path, timeline: Timeline) -> Result<McapLog, LogError> {
        McapLog::create_with_chunk_size(path, timeline, CHUNK_BYTES)
    }

    /// [`McapLog::create`] with chunks of `chunk_bytes` (uncompressed).
    pub fn create_with_chunk_size(
        path: &Path,
        timeline: Timeline,
        chunk_bytes: u64,
    ) -> Result<McapLog, LogError> {
        let file = File::create(path).map_err(|source| LogError::Io {
            path: path.to_owned(),
            source,
        })?;
        let writer = write_options(chunk_bytes)
            .create(BufWriter::new(file))
            .map_err(|source| LogError::Mcap {
                path: path.to_owned(),
                source,
            })?;
        Ok(McapLog {
            path: path.to_owned(),
            writer,
            channels: None,
            timeline,
            arm: None,
            live: None,
            origin_ns: None,
            sequence: 0,
            unflushed: false,
            buf: Vec::with_capacity(512),
        })
    }

    fn mc(&self) -> impl FnOnce(mcap::McapError) -> LogError + use<> {
        let path = self.path.clone();
        move |source| LogError::Mcap { path, source }
    }

    /// Also writes the arm in 3D: `/tf` with every state, `/arm` every
    /// [`ArmView::scene_every`] steps, and every event as a `/log` line.
    pub fn with_arm(mut self, arm: ArmView) -> McapLog {
        self.arm = Some(arm);
        self
    }

    /// Also sends the messages, as written, to the viewers of `live` (at
    /// its rate; every `/events` and `/log` record).
    pub fn with_live(mut self, live: impl MessageSink + 'static) -> McapLog {
        self.live = Some(Box::new(live));
        self
    }

    fn channels(&mut self) -> Result<[u16; SCHEMAS.len()], LogError> {
        if let Some(c) = self.channels {
            return Ok(c);
        }
        let mut channels = [0u16; SCHEMAS.len()];
        for (i, (topic, name, schema)) in SCHEMAS.iter().enumerate() {
            let e = self.mc();
            let sid = self
                .writer
                .add_schema(name, "jsonschema", schema.as_bytes())
                .map_err(e)?;
            let e = self.mc();
            channels[i] = self
                .writer
                .add_channel(sid, topic, "json", &BTreeMap::new())
                .map_err(e)?;
        }
        self.channels = Some(channels);
        Ok(channels)
    }

    /// The log time of a message of simulated time `t` made at `wall_ns`.
    fn log_time(&mut self, wall_ns: u64, t: f64) -> u64 {
        match self.timeline {
            Timeline::WallClock => wall_ns,
            Timeline::Simulated => {
                let sim_ns = if t.is_finite() && t > 0.0 {
                    (t * 1e9).round() as u64
                } else {
                    0
                };
                let origin = *self
                    .origin_ns
                    .get_or_insert_with(|| wall_ns.saturating_sub(sim_ns));
                origin + sim_ns
            }
        }
    }

    /// Writes `msg` on `channel`; returns its log time.
    fn write<T: Serialize>(
        &mut self,
        channel: usize,
        wall_ns: u64,
        t: f64,
        msg: &T,
    ) -> Result<u64, LogError> {
        let log_time = self.log_time(wall_ns, t);
        self.write_at(channel, log_time, wall_ns, msg)?;
        Ok(log_time)
    }

    fn write_at<T: Serialize>(
        &mut self,
        channel: usize,
        log_time: u64,
        wall_ns: u64,
        msg: &T,
    ) -> Result<(), LogError> {
        let channels = self.channels()?;
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, msg).expect("records serialise");
        self.sequence = self.sequence.wrapping_add(1);
        let header = MessageHeader {
            channel_id: channels[channel],
            sequence: self.sequence,
            log_time,
            publish_time: wall_ns,
        };
        self.unflushed = true;
        if let Some(live) = &mut self.live {
            live.log(channel, log_time, &self.buf);
        }
        let path = self.path.clone();
        self.writer
            .write_to_known_channel(&header, &self.buf)
            .map_err(|source| LogError::Mcap { path, source })
    }

    /// Writes a `/joint_state` message published at wall time `wall_ns`
    /// (the publish time; the log time follows the [`Timeline`]).
    /// With [`McapLog::with_arm`], also `/tf` (and `/arm` every
    /// [`ArmView::scene_every`] steps) at the same log time.
    pub fn state(&mut self, wall_ns: u64, r: &StateRecord) -> Result<(), LogError> {
        let log_time = self.write(CH_STATE, wall_ns, r.t, r)?;
        if let Some(arm) = self.arm {
            if r.seq.is_multiple_of(arm.scene_every) {
                let scene = arm.geometry.scene(log_time);
                self.write_at(CH_ARM, log_time, wall_ns, &scene)?;
            }
            let tf = arm.geometry.transforms(log_time, r.q);
            self.write_at(CH_TF, log_time, wall_ns, &tf)?;
        }
        Ok(())
    }

    /// Writes a `/torque` message.
    pub fn torque(&mut self, wall_ns: u64, r: &TorqueRecord) -> Result<(), LogError> {
        self.write(CH_TORQUE, wall_ns, r.t, r).map(drop)
    }

    /// Writes a `/timing` message.
    pub fn timing(&mut self, wall_ns: u64, r: &TimingRecord) -> Result<(), LogError> {
        self.write(CH_TIMING, wall_ns, r.t, r).map(drop)
    }

    /// Writes an `/events` message (and, with [`McapLog::with_arm`], the
    /// same as a `/log` line).
    pub fn event(&mut self, wall_ns: u64, r: &EventRecord) -> Result<(), LogError> {
        let log_time = self.write(CH_EVENTS, wall_ns, r.t, r)?;
        if self.arm.is_some() {
            let line = foxglove::log_line(log_time, r);
            self.write_at(CH_LOG, log_time, wall_ns, &line)?;
        }
        Ok(())
    }

    /// Ends the current chunk and pushes it to the file, so that a crash
    /// loses at most what came after. Does nothing when no message came
    /// since the last flush (no chunk without messages).
    pub fn flush(&mut self) -> Result<(), LogError> {
        if !self.unflushed {
            return Ok(());
        }
        self.unflushed = false;
        let e = self.mc();
        let r = self.writer.flush();
        r.map_err(e)
    }

    /// Writes the metadata record (config, mode, host, version, …).
    pub fn metadata(&mut self, entries: BTreeMap<String, String>) -> Result<(), LogError> {
        let e = self.mc();
        let r = self.writer.write_metadata(&Metadata {
            name: METADATA_NAME.into(),
            metadata: entries,
        });
        r.map_err(e)
    }

    /// Attaches a file (a histogram).
    pub fn attach(
        &mut self,
        name: &str,
        media_type: &str,
        data: &[u8],
        time_ns: u64,
    ) -> Result<(), LogError> {
        let e = self.mc();
        let r = self.writer.attach(&Attachment {
            log_time: time_ns,
            create_time: time_ns,
            name: name.into(),
            media_type: media_type.into(),
            data: std::borrow::Cow::Borrowed(data),
        });
        r.map_err(e)
    }

    /// Writes the summary and footer and flushes the file to the OS.
    pub fn finish(mut self) -> Result<(), LogError> {
        let path = self.path.clone();
        self.writer.finish().map_err(|source| LogError::Mcap {
            path: path.clone(),
            source,
        })?;
        let mut inner = self.writer.into_inner();
        inner
            .flush()
            .map_err(|source| LogError::Io { path, source })
    }
}

pub use crate::read::{RunLog, TopicStats, read_log, read_log_bytes};

/// Follows a log while its recorder writes it: each [`LogTail::poll`] reads
/// the chunks completed since the last one (the recorder completes one at
/// least once a second), from where the last poll stopped. For a live view
/// of a run that touches nothing of the loop (`npd run`'s progress line).
#[derive(Debug)]
pub struct LogTail {
    path: PathBuf,
    offset: u64,
    topics: std::collections::HashMap<u16, String>,
}

/// What [`LogTail::poll`] found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TailUpdate {
    /// The new `/timing` records, in file order.
    pub timings: Vec<TimingRecord>,
    /// The highest `/joint_state` seq among the new messages.
    pub last_state_seq: Option<u64>,
}

impl LogTail {
    /// Follows `path` (which may not exist yet).
    pub fn new(path: &Path) -> LogTail {
        LogTail {
            path: path.to_owned(),
            offset: 0,
            topics: std::collections::HashMap::new(),
        }
    }

    /// Reads what was completed since the last poll. A chunk still being
    /// written (or torn, or damaged) ends the poll; the next poll starts there.
    pub fn poll(&mut self) -> Result<TailUpdate, LogError> {
        use mcap::records::Record;
        use std::io::{Read, Seek, SeekFrom};
        let io = |source| LogError::Io {
            path: self.path.clone(),
            source,
        };
        let mut update = TailUpdate::default();
        let mut file = match File::open(&self.path) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(update),
            Err(e) => return Err(io(e)),
        };
        let mut bytes = Vec::new();
        file.seek(SeekFrom::Start(self.offset)).map_err(io)?;
        file.read_to_end(&mut bytes).map_err(io)?;
        let start = if self.offset == 0 {
            if bytes.len() < 8 {
                return Ok(update);
            }
            mcap::MAGIC.len()
        } else {
            0
        };
        let rest = &bytes[start..];
        let mut walk = crate::scan::Walk::new(rest, rest.len() as u64);
        let mut consumed = start as u64;
        loop {
            let records = match walk.next() {
                Some(Ok(crate::scan::Item::Chunk {
                    records: Ok(records),
                    ..
                })) => records,
                Some(Ok(crate::scan::Item::Record(r))) => vec![r],
                Some(Ok(crate::scan::Item::Bad(_))) => Vec::new(),
                _ => break,
            };
            consumed = start as u64 + walk.offset();
            for r in records {
                match r {
                    Record::Channel(c) => {
                        self.topics.insert(c.id, c.topic);
                    }
                    Record::Message { header, data } => {
                        match self.topics.get(&header.channel_id).map(String::as_str) {
                            Some(TOPIC_TIMING) => {
                                if let Ok(t) = serde_json::from_slice(&data) {
                                    update.timings.push(t);
                                }
                            }
                            Some(TOPIC_STATE) => {
                                if let Ok(s) = serde_json::from_slice::<StateRecord>(&data) {
                                    update.last_state_seq =
                                        Some(update.last_state_seq.map_or(s.seq, |m| m.max(s.seq)));
                                }
                            }
                            _ => {}
                        }
                    }
                    _ => {}
                }
            }
        }
        self.offset += consumed;
        Ok(update)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn write_then_read_round_trips_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.mcap");
        let mut log = McapLog::create(&path, Timeline::WallClock).unwrap();
        let s = StateRecord {
            seq: 0,
            t: 0.0,
            q: [0.1 + 0.2, std::f64::consts::PI],
            dq: [1e-300, -0.0],
            q_target: [1.0, 1.5],
        };
        log.state(1, &s).unwrap();
        let t = TorqueRecord {
            seq: 0,
            t: 0.0,
            tau_cmd: [600.000000001, -3.0],
            tau: [600.0, -3.0],
            tau_max: [600.0, 200.0],
            kp: Some([1.0, 2.0]),
            kd: None,
            e: Some([0.7, 0.8]),
            command_seq: Some(0),
        };
        log.torque(1, &t).unwrap();
        log.metadata(BTreeMap::from([("mode".to_owned(), "lockstep".to_owned())]))
            .unwrap();
        log.attach("x.hgrm", "text/plain", b"hello", 1).unwrap();
        log.finish().unwrap();
        let back = read_log(&path).unwrap();
        assert!(back.finished);
        assert_eq!(back.states, vec![s]);
        assert_eq!(back.states[0].q[0].to_bits(), (0.1f64 + 0.2).to_bits());
        assert_eq!(back.torques, vec![t]);
        assert_eq!(back.metadata["mode"], "lockstep");
        assert_eq!(back.attachments["x.hgrm"], b"hello");
    }

    #[test]
    fn not_mcap_is_a_clear_error() {
        let e = read_log_bytes(b"hello, world, not mcap", Path::new("x.mcap")).unwrap_err();
        assert!(e.to_string().contains("not a readable MCAP log"), "{e}");
    }

    fn state(seq: u64) -> StateRecord {
        StateRecord {
            seq,
            t: seq as f64 * 1e-3,
            q: [seq as f64 * 0.25, -1.0],
            dq: [0.5, seq as f64],
            q_target: [1.0, 1.5],
        }
    }

    /// A finished log of `n` states in chunks of `every`, as bytes.
    fn finished_log(n: u64, every: u64) -> Vec<u8> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("u.mcap");
        let mut log = McapLog::create(&path, Timeline::Simulated).unwrap();
        log.metadata(BTreeMap::from([("mode".to_owned(), "lockstep".to_owned())]))
            .unwrap();
        for k in 0..n {
            log.state(1_700_000_000_000_000_000 + k, &state(k)).unwrap();
            if (k + 1) % every == 0 {
                log.flush().unwrap();
            }
        }
        log.finish().unwrap();
        std::fs::read(&path).unwrap()
    }

    /// What a killed recorder leaves: the complete chunks of a log (up to
    /// the end of chunk `chunks`) and the placeholder header of the chunk it
    /// was writing (length all ones).
    fn unfinished_log(bytes: &[u8], chunks: usize) -> Vec<u8> {
        let summary = mcap::Summary::read(bytes).unwrap().unwrap();
        // The message indexes of a chunk follow it; the next chunk starts after them.
        let end = summary.chunk_indexes[chunks].chunk_start_offset as usize;
        let mut out = bytes[..end].to_vec();
        out.push(0x06);
        out.extend_from_slice(&[0xff; 8]);
        out.extend_from_slice(&[0u8; 20]);
        out
    }

    #[test]
    fn a_file_cut_anywhere_reads_as_unfinished_up_to_its_last_complete_chunk() {
        let bytes = finished_log(1000, 100);
        let torn = unfinished_log(&bytes, 9);
        let log = read_log_bytes(&torn, Path::new("u.mcap")).unwrap();
        assert!(!log.finished);
        assert_eq!(log.states, (0..900).map(state).collect::<Vec<_>>());
        let mut last = 0;
        let mut cuts = 0;
        for cut in (8..bytes.len() - 8).step_by(61) {
            let log = match read_log_bytes(&bytes[..cut], Path::new("u.mcap")) {
                Ok(log) => log,
                Err(LogError::Incomplete { .. }) => continue, // no chunk yet
                Err(e) => panic!("cut at {cut}: {e}"),
            };
            cuts += 1;
            assert!(!log.finished);
            let n = log.states.len();
            assert!(n >= last, "cut at {cut}: {n} < {last}");
            assert_eq!(n % 100, 0, "whole chunks only: {n} at {cut}");
            assert_eq!(log.states, (0..n as u64).map(state).collect::<Vec<_>>());
            last = n;
        }
        assert!(cuts > 50);
        assert_eq!(last, 1000);
    }

    #[test]
    fn a_damaged_chunk_of_an_unfinished_file_is_reported_not_read_as_recovered() {
        let mut bytes = finished_log(1000, 100);
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let c = &summary.chunk_indexes[4];
        let mid = (c.chunk_start_offset + c.chunk_length / 2) as usize;
        for b in &mut bytes[mid..mid + 8] {
            *b ^= 0x5a;
        }
        let torn = unfinished_log(&bytes, 9);
        let e = read_log_bytes(&torn, Path::new("u.mcap")).unwrap_err();
        assert!(
            matches!(e, LogError::CorruptUnfinished { steps: 400, .. }),
            "{e}"
        );
        assert!(e.to_string().contains("npd recover"), "{e}");
    }

    #[test]
    fn no_chunk_without_messages_and_simulated_log_times() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.mcap");
        let mut log = McapLog::create(&path, Timeline::Simulated).unwrap();
        log.metadata(BTreeMap::new()).unwrap();
        log.flush().unwrap(); // nothing written yet: no chunk
        let wall0 = 1_700_000_000_123_000_000;
        for k in 0..10 {
            // Lockstep: 10 steps of 1 ms within 10 µs of wall time.
            log.state(wall0 + k * 1_000, &state(k)).unwrap();
        }
        log.flush().unwrap();
        log.flush().unwrap(); // nothing new: no chunk
        log.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        assert_eq!(summary.chunk_indexes.len(), 1);
        let c = &summary.chunk_indexes[0];
        assert_eq!(c.message_start_time, wall0);
        assert_eq!(c.message_end_time, wall0 + 9_000_000);
        for (k, m) in mcap::MessageStream::new(&bytes).unwrap().enumerate() {
            let m = m.unwrap();
            assert_eq!(m.log_time, wall0 + k as u64 * 1_000_000);
            assert_eq!(m.publish_time, wall0 + k as u64 * 1_000);
        }
    }

    #[test]
    fn a_tail_reads_each_completed_chunk_once_while_the_file_grows() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("g.mcap");
        let mut tail = LogTail::new(&path);
        assert_eq!(tail.poll().unwrap(), TailUpdate::default(), "no file yet");
        let mut log = McapLog::create(&path, Timeline::WallClock).unwrap();
        let timing = |seq| TimingRecord {
            seq,
            t: seq as f64 * 1e-3,
            wake_late_ns: seq as i64,
            round_trip_ns: 2 * seq,
            compute_ns: 0,
            physics_ns: 0,
            state_latency_ns: 0,
            deadline_miss: seq % 7 == 0,
            torque_rejected: false,
            safe_action: false,
        };
        let mut seen = Vec::new();
        for round in 0..5u64 {
            for k in round * 10..round * 10 + 10 {
                log.state(k, &state(k)).unwrap();
                log.timing(k, &timing(k)).unwrap();
            }
            // Not yet flushed: the open chunk is not read.
            let before = tail.poll().unwrap();
            assert!(before.timings.is_empty(), "round {round}: {before:?}");
            log.flush().unwrap();
            let u = tail.poll().unwrap();
            assert_eq!(u.last_state_seq, Some(round * 10 + 9));
            seen.extend(u.timings);
        }
        log.finish().unwrap();
        assert!(tail.poll().unwrap().timings.is_empty(), "nothing twice");
        assert_eq!(seen, (0..50).map(timing).collect::<Vec<_>>());
    }
}
