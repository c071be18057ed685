//! The writer the recorder uses: [`McapLog`] writes the records of
//! [`crate::records`] on the topics of [`crate::format`], chunked and zstd
//! compressed, on the log's [`Timeline`], with the Foxglove view of them
//! ([`crate::foxglove`]) when asked, and hands every message as written to
//! a [`MessageSink`] (the live view), serialised once for both.
//!
//! ```no_run
//! # fn main() -> Result<(), npd_log::error::LogError> {
//! use npd_log::records::StateRecord;
//! use npd_log::write::{McapLog, Timeline};
//! let mut log = McapLog::create(std::path::Path::new("run.mcap"), Timeline::Simulated)?;
//! let s = StateRecord { seq: 0, t: 0.0, q: [0.0; 2], dq: [0.0; 2], q_target: [1.0, 1.5] };
//! log.state(1_700_000_000_000_000_000, &s)?;
//! log.finish()?;
//! # Ok(()) }
//! ```
//!
//! Depends on the format, the records and the error type; never on the
//! reader or recovery (recovery uses [`CHUNK_BYTES`] and the write options
//! from here, so that a rebuilt log is written as the recorder writes).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Metadata};
use mcap::{Attachment, Compression, WriteOptions, Writer};
use serde::Serialize;

use crate::error::LogError;
use crate::format::{METADATA_NAME, SCHEMAS, channel};
use crate::foxglove::{self, ArmView};
use crate::records::{EventRecord, StateRecord, TimingRecord, TorqueRecord};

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
        let log_time = self.write(channel::STATE, wall_ns, r.t, r)?;
        if let Some(arm) = self.arm {
            if r.seq.is_multiple_of(arm.scene_every) {
                let scene = arm.geometry.scene(log_time);
                self.write_at(channel::ARM, log_time, wall_ns, &scene)?;
            }
            let tf = arm.geometry.transforms(log_time, r.q);
            self.write_at(channel::TF, log_time, wall_ns, &tf)?;
        }
        Ok(())
    }

    /// Writes a `/torque` message.
    pub fn torque(&mut self, wall_ns: u64, r: &TorqueRecord) -> Result<(), LogError> {
        self.write(channel::TORQUE, wall_ns, r.t, r).map(drop)
    }

    /// Writes a `/timing` message.
    pub fn timing(&mut self, wall_ns: u64, r: &TimingRecord) -> Result<(), LogError> {
        self.write(channel::TIMING, wall_ns, r.t, r).map(drop)
    }

    /// Writes an `/events` message (and, with [`McapLog::with_arm`], the
    /// same as a `/log` line).
    pub fn event(&mut self, wall_ns: u64, r: &EventRecord) -> Result<(), LogError> {
        let log_time = self.write(channel::EVENTS, wall_ns, r.t, r)?;
        if self.arm.is_some() {
            let line = foxglove::log_line(log_time, r);
            self.write_at(channel::LOG, log_time, wall_ns, &line)?;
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
