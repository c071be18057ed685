//! The MCAP log of a run: its topics, JSON records and JSON schemas, the
//! writer the recorder uses and the reader every other command uses.
//!
//! Messages are `json` with `jsonschema` schemas, so Foxglove opens and plots
//! the file with no plugin. The same serde structs write and read, so a log
//! round-trips exactly (f64 printed shortest-round-trip and parsed exactly).
//!
//! ```no_run
//! # fn main() -> Result<(), npd_recorder::log::LogError> {
//! let log = npd_recorder::log::read_log(std::path::Path::new("out/run/run.mcap"))?;
//! println!("{} states, {} torques", log.states.len(), log.torques.len());
//! # Ok(()) }
//! ```

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, Compression, WriteOptions, Writer};
use npd_common::{Config, JOINTS, StepRecord, Trajectory};
use serde::{Deserialize, Serialize};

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
}

/// `/torque`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TorqueRecord {
    /// Step k.
    pub seq: u64,
    /// Command applied in step k, before saturation, N·m.
    pub tau_cmd: [f64; JOINTS],
    /// Torque applied after saturation, N·m.
    pub tau: [f64; JOINTS],
    /// Proportional gain in force (`null` when no controller message applied).
    pub kp: Option<[f64; JOINTS]>,
    /// Derivative gain in force.
    pub kd: Option<[f64; JOINTS]>,
    /// Position error, rad.
    pub e: Option<[f64; JOINTS]>,
    /// Seq of the controller message applied (`null`: none yet).
    pub command_seq: Option<u64>,
}

/// `/timing`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TimingRecord {
    /// Step k.
    pub seq: u64,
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
    /// Machine-readable kind (`start`, `stop`, `deadline_miss`, …).
    pub kind: String,
    /// `plant`, `controller` or `recorder`.
    pub source: String,
    /// Human-readable.
    pub message: String,
}

const STATE_SCHEMA: &str = r#"{"title":"npd.JointState","type":"object","properties":{"seq":{"type":"integer","minimum":0},"t":{"type":"number","description":"simulated time [s]"},"q":{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2,"description":"joint positions [rad]"},"dq":{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2,"description":"joint velocities [rad/s]"}},"required":["seq","t","q","dq"],"additionalProperties":false}"#;
const TORQUE_SCHEMA: &str = r#"{"title":"npd.Torque","type":"object","properties":{"seq":{"type":"integer","minimum":0},"tau_cmd":{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2,"description":"commanded torque before saturation [N m]"},"tau":{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2,"description":"applied torque [N m]"},"kp":{"type":["array","null"],"items":{"type":"number"}},"kd":{"type":["array","null"],"items":{"type":"number"}},"e":{"type":["array","null"],"items":{"type":"number"},"description":"position error [rad]"},"command_seq":{"type":["integer","null"]}},"required":["seq","tau_cmd","tau","kp","kd","e","command_seq"],"additionalProperties":false}"#;
const TIMING_SCHEMA: &str = r#"{"title":"npd.Timing","type":"object","properties":{"seq":{"type":"integer","minimum":0},"wake_late_ns":{"type":"integer"},"round_trip_ns":{"type":"integer","minimum":0},"compute_ns":{"type":"integer","minimum":0},"physics_ns":{"type":"integer","minimum":0},"state_latency_ns":{"type":"integer","minimum":0},"deadline_miss":{"type":"boolean"},"torque_rejected":{"type":"boolean"},"safe_action":{"type":"boolean"}},"required":["seq","wake_late_ns","round_trip_ns","compute_ns","physics_ns","state_latency_ns","deadline_miss","torque_rejected","safe_action"],"additionalProperties":false}"#;
const EVENT_SCHEMA: &str = r#"{"title":"npd.Event","type":"object","properties":{"seq":{"type":"integer","minimum":0},"kind":{"type":"string"},"source":{"type":"string"},"message":{"type":"string"}},"required":["seq","kind","source","message"],"additionalProperties":false}"#;

/// The JSON schema of each topic, as written into the log.
pub const SCHEMAS: [(&str, &str, &str); 4] = [
    (TOPIC_STATE, "npd.JointState", STATE_SCHEMA),
    (TOPIC_TORQUE, "npd.Torque", TORQUE_SCHEMA),
    (TOPIC_TIMING, "npd.Timing", TIMING_SCHEMA),
    (TOPIC_EVENTS, "npd.Event", EVENT_SCHEMA),
];

/// Writes a run's log. Call [`McapLog::finish`]: dropping the writer would
/// swallow errors.
pub struct McapLog {
    path: PathBuf,
    writer: Writer<BufWriter<File>>,
    channels: [u16; 4],
    sequence: u32,
    buf: Vec<u8>,
}

impl McapLog {
    /// Creates `path` (chunked, zstd) with the four topics registered.
    pub fn create(path: &Path) -> Result<McapLog, LogError> {
        let io = |source| LogError::Io {
            path: path.to_owned(),
            source,
        };
        let mc = |source| LogError::Mcap {
            path: path.to_owned(),
            source,
        };
        let file = File::create(path).map_err(io)?;
        let mut writer = WriteOptions::new()
            .compression(Some(Compression::Zstd))
            .chunk_size(Some(256 * 1024))
            // Compress in the recorder's thread; no zstd worker threads.
            .compression_threads(0)
            .profile("npd-rt")
            .create(BufWriter::new(file))
            .map_err(mc)?;
        let mut channels = [0u16; 4];
        for (i, (topic, name, schema)) in SCHEMAS.iter().enumerate() {
            let sid = writer
                .add_schema(name, "jsonschema", schema.as_bytes())
                .map_err(mc)?;
            channels[i] = writer
                .add_channel(sid, topic, "json", &BTreeMap::new())
                .map_err(mc)?;
        }
        Ok(McapLog {
            path: path.to_owned(),
            writer,
            channels,
            sequence: 0,
            buf: Vec::with_capacity(512),
        })
    }

    fn mc(&self) -> impl FnOnce(mcap::McapError) -> LogError + use<> {
        let path = self.path.clone();
        move |source| LogError::Mcap { path, source }
    }

    fn write<T: Serialize>(
        &mut self,
        channel: usize,
        log_time_ns: u64,
        msg: &T,
    ) -> Result<(), LogError> {
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, msg).expect("records serialise");
        self.sequence = self.sequence.wrapping_add(1);
        let header = MessageHeader {
            channel_id: self.channels[channel],
            sequence: self.sequence,
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        let path = self.path.clone();
        self.writer
            .write_to_known_channel(&header, &self.buf)
            .map_err(|source| LogError::Mcap { path, source })
    }

    /// Writes a `/joint_state` message at wall time `log_time_ns`.
    pub fn state(&mut self, log_time_ns: u64, r: &StateRecord) -> Result<(), LogError> {
        self.write(0, log_time_ns, r)
    }

    /// Writes a `/torque` message.
    pub fn torque(&mut self, log_time_ns: u64, r: &TorqueRecord) -> Result<(), LogError> {
        self.write(1, log_time_ns, r)
    }

    /// Writes a `/timing` message.
    pub fn timing(&mut self, log_time_ns: u64, r: &TimingRecord) -> Result<(), LogError> {
        self.write(2, log_time_ns, r)
    }

    /// Writes an `/events` message.
    pub fn event(&mut self, log_time_ns: u64, r: &EventRecord) -> Result<(), LogError> {
        self.write(3, log_time_ns, r)
    }

    /// Ends the current chunk and pushes it to the file, so that a crash
    /// loses at most what came after.
    pub fn flush(&mut self) -> Result<(), LogError> {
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

/// Everything read back from a log.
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
    /// False when the file had no end (a recorder that crashed): what was
    /// read is everything up to the last complete chunk.
    pub finished: bool,
    /// Per topic: message count and first and last log time (ns).
    pub topics: BTreeMap<String, TopicStats>,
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

impl RunLog {
    /// Fails unless the log has the topics every run writes.
    pub fn require_loop_topics(&self, path: &Path) -> Result<(), LogError> {
        for topic in [TOPIC_STATE, TOPIC_TORQUE] {
            if !self.topics.contains_key(topic) {
                return Err(LogError::Incomplete {
                    path: path.to_owned(),
                    message: format!("has no {topic} messages: not a log of npd run"),
                });
            }
        }
        Ok(())
    }

    /// Seqs missing from `/joint_state` (first, count), given the planned steps.
    pub fn state_gaps(&self) -> Vec<(u64, u64)> {
        let mut gaps = Vec::new();
        let mut next = 0;
        for s in &self.states {
            if s.seq > next {
                gaps.push((next, s.seq - next));
            }
            next = next.max(s.seq + 1);
        }
        gaps
    }

    /// The config the run used (from the metadata).
    pub fn config(&self, path: &Path) -> Result<Config, LogError> {
        let text = self
            .metadata
            .get("config")
            .ok_or_else(|| LogError::Incomplete {
                path: path.to_owned(),
                message: "no config in the metadata".into(),
            })?;
        Config::from_toml_str(text, path).map_err(|e| LogError::Incomplete {
            path: path.to_owned(),
            message: format!("config in the metadata does not load: {e}"),
        })
    }

    /// Rebuilds the step records from `/joint_state` and `/torque`, joined on seq.
    pub fn trajectory(&self, cfg: &Config) -> Trajectory {
        let torques: BTreeMap<u64, &TorqueRecord> =
            self.torques.iter().map(|t| (t.seq, t)).collect();
        let steps = self
            .states
            .iter()
            .filter_map(|s| {
                let t = torques.get(&s.seq)?;
                let nan = [f64::NAN; JOINTS];
                Some(StepRecord {
                    k: s.seq,
                    t: s.t,
                    q: s.q,
                    dq: s.dq,
                    tau_cmd: t.tau_cmd,
                    tau: t.tau,
                    kp: t.kp.unwrap_or(nan),
                    kd: t.kd.unwrap_or(nan),
                    e: t.e.unwrap_or(nan),
                })
            })
            .collect();
        Trajectory {
            steps,
            target: cfg.target_q,
            torque_limits: cfg.robot.torque_limits_nm,
            period_s: cfg.loop_.period_s(),
        }
    }
}

/// Reads a whole log. A file without its end (crashed recorder) is read up
/// to its last complete chunk and marked `finished = false`.
pub fn read_log(path: &Path) -> Result<RunLog, LogError> {
    let bytes = std::fs::read(path).map_err(|source| LogError::Io {
        path: path.to_owned(),
        source,
    })?;
    read_log_bytes(&bytes, path)
}

/// [`read_log`] on bytes in memory; `path` is for messages.
pub fn read_log_bytes(bytes: &[u8], path: &Path) -> Result<RunLog, LogError> {
    use mcap::read::{LinearReader, Options};
    use mcap::records::Record;
    let mc = |source| LogError::Mcap {
        path: path.to_owned(),
        source,
    };
    if bytes.len() < 8 || &bytes[..8] != mcap::MAGIC {
        return Err(LogError::Mcap {
            path: path.to_owned(),
            source: mcap::McapError::BadMagic,
        });
    }
    let finished = bytes.len() >= 16 && &bytes[bytes.len() - 8..] == mcap::MAGIC;
    let options = if finished {
        Options::ValidateChunkCrcs.into()
    } else {
        Options::IgnoreEndMagic | Options::ValidateChunkCrcs
    };
    let mut log = RunLog {
        finished,
        ..RunLog::default()
    };
    // Metadata and attachments are top-level records.
    for rec in LinearReader::new_with_options(bytes, options).map_err(mc)? {
        match rec {
            Ok(Record::Metadata(m)) if m.name == METADATA_NAME => log.metadata = m.metadata,
            Ok(Record::Attachment { header, data, .. }) => {
                log.attachments
                    .insert(header.name.clone(), data.into_owned());
            }
            Ok(_) => {}
            // A torn record at the end of an unfinished file is expected.
            Err(_) if !finished => break,
            Err(e) => return Err(mc(e)),
        }
    }
    let stream = mcap::MessageStream::new_with_options(bytes, options).map_err(mc)?;
    for (index, m) in stream.enumerate() {
        let m = match m {
            Ok(m) => m,
            Err(_) if !finished => break,
            Err(e) => return Err(mc(e)),
        };
        let st = log.topics.entry(m.channel.topic.clone()).or_default();
        if st.count == 0 {
            st.first_ns = m.log_time;
        }
        st.count += 1;
        st.last_ns = st.last_ns.max(m.log_time);
        let schema_err = |e: serde_json::Error| LogError::Schema {
            path: path.to_owned(),
            topic: m.channel.topic.clone(),
            index,
            message: e.to_string(),
        };
        match m.channel.topic.as_str() {
            TOPIC_STATE => {
                log.states
                    .push(serde_json::from_slice(&m.data).map_err(schema_err)?);
                log.state_log_times.push(m.log_time);
            }
            TOPIC_TORQUE => log
                .torques
                .push(serde_json::from_slice(&m.data).map_err(schema_err)?),
            TOPIC_TIMING => log
                .timings
                .push(serde_json::from_slice(&m.data).map_err(schema_err)?),
            TOPIC_EVENTS => log
                .events
                .push(serde_json::from_slice(&m.data).map_err(schema_err)?),
            _ => {}
        }
    }
    if log.states.is_empty() && log.metadata.is_empty() {
        return Err(LogError::Incomplete {
            path: path.to_owned(),
            message: format!("no {TOPIC_STATE} messages and no metadata: not a log of npd run"),
        });
    }
    Ok(log)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn write_then_read_round_trips_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.mcap");
        let mut log = McapLog::create(&path).unwrap();
        let s = StateRecord {
            seq: 0,
            t: 0.0,
            q: [0.1 + 0.2, std::f64::consts::PI],
            dq: [1e-300, -0.0],
        };
        log.state(1, &s).unwrap();
        let t = TorqueRecord {
            seq: 0,
            tau_cmd: [600.000000001, -3.0],
            tau: [600.0, -3.0],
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
}
