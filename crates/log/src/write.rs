//! The writer the recorder uses: [`McapLog`] writes the records of
//! [`crate::records`] on the topics of [`crate::format`] in CDR
//! ([`crate::npd_msgs`], [`crate::ros2`]), a step as one message, chunked
//! and zstd compressed, on the log's [`Timeline`]; with them a step's
//! `sensor_msgs/JointState` every 10 ms,
//! each event as a `/rosout` line and, when given, the robot's URDF; and
//! hands every message as written to a [`MessageSink`] (the live view),
//! serialised once for both.
//!
//! ```no_run
//! # fn main() -> Result<(), npd_log::error::LogError> {
//! use npd_log::npd_msgs::StepParts;
//! use npd_log::records::StateRecord;
//! use npd_log::write::{McapLog, Timeline};
//! let mut log = McapLog::create(std::path::Path::new("run.mcap"), Timeline::Simulated)?;
//! let s = StateRecord { seq: 0, t: 0.0, q: [0.0; 2].into(), dq: [0.0; 2].into(), q_target: [1.0, 1.5].into() };
//! log.step(1_700_000_000_000_000_000, StepParts { state: Some(&s), report: None })?;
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
use npd_model::JointVec;
use serde::Serialize;

use crate::error::LogError;
use crate::format::{METADATA_NAME, TOPICS, channel, offered_qos_profiles};
use crate::npd_msgs::{EventOut, StepOut, StepParts};
use crate::records::EventRecord;
use crate::robot::{ArmGeometry, JOINT_NAMES, ROOT_LINK};
use crate::ros2::{
    self, Header, JointState, Quaternion, TfMessage, Time, Transform, TransformStamped, Vector3,
};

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
    /// The message of the topic at `channel` (an index into [`TOPICS`]),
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
    channels: Option<[u16; TOPICS.len()]>,
    timeline: Timeline,
    /// The URDF for `/robot_description`, until written (in the first
    /// chunk, at the earliest log time in it: [`McapLog::with_robot`]).
    robot: Option<String>,
    /// The arm, for `/tf` with each `/joint_states`.
    arm: Option<ArmGeometry>,
    /// The names of `/joint_states`, in the chain's order.
    joint_names: Vec<String>,
    /// A URDF arm's frames, for its `/tf`.
    frames: Option<npd_robot::UrdfFrames>,
    /// The earliest (log time, wall time) written so far, while the URDF waits.
    earliest: Option<(u64, u64)>,
    /// Bytes of messages written so far, while the URDF waits.
    written: u64,
    chunk_bytes: u64,
    /// The `JOINT_STATES_PERIOD_NS` slot of log time of the last
    /// `/joint_states` written.
    joint_states_slot: Option<u64>,
    live: Option<Box<dyn MessageSink>>,
    /// Wall-clock ns of simulated time 0 (set by the first message).
    origin_ns: Option<u64>,
    sequence: u32,
    unflushed: bool,
    buf: Vec<u8>,
}

/// A step's state as `/joint_states` and `/tf` take it.
#[derive(Debug, Clone, Copy)]
struct ViewState<'a> {
    log_time: u64,
    wall_ns: u64,
    q: &'a JointVec,
    dq: &'a JointVec,
}

/// A pose as a ROS transform (the rotation as a unit quaternion).
fn transform_of(p: &npd_robot::spatial::Pose) -> Transform {
    // A pose's rotation is orthonormal already: converted in closed form,
    // not by `from_matrix`'s iterative fit (16 % of a Panda step's write).
    let rot = nalgebra::Rotation3::from_matrix_unchecked(p.rot);
    let r = nalgebra::UnitQuaternion::from_rotation_matrix(&rot);
    Transform {
        translation: Vector3 {
            x: p.pos.x,
            y: p.pos.y,
            z: p.pos.z,
        },
        rotation: Quaternion {
            x: r.i,
            y: r.j,
            z: r.k,
            w: r.w,
        },
    }
}

/// `/joint_states` is for viewers (the 3D panel, ROS tools): it is
/// written for the first step of each 10 ms of log time, 100 Hz; every
/// step's state and torque are in `/npd/step`.
pub const JOINT_STATES_PERIOD_NS: u64 = 10_000_000;

/// Bytes of uncompressed records after which a chunk is ended (besides the
/// timed flush of the recorder).
pub const CHUNK_BYTES: u64 = 256 * 1024;

/// The zstd level of every chunk (chosen by measurement: docs/logs.md,
/// "Size and speed").
pub const ZSTD_LEVEL: u32 = 1;

/// The write options of every log this crate writes (also of recovered ones).
pub(crate) fn write_options(chunk_bytes: u64, zstd_level: u32) -> WriteOptions {
    WriteOptions::new()
        .compression(Some(Compression::Zstd))
        .compression_level(zstd_level)
        .chunk_size(Some(chunk_bytes))
        // Compress in the recorder's thread; no zstd worker threads.
        .compression_threads(0)
        .profile(ros2::PROFILE)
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
        McapLog::create_with(path, timeline, chunk_bytes, ZSTD_LEVEL)
    }

    /// [`McapLog::create`] with chunks of `chunk_bytes` (uncompressed),
    /// compressed at zstd level `zstd_level` (1..=22; 0: zstd's default).
    pub fn create_with(
        path: &Path,
        timeline: Timeline,
        chunk_bytes: u64,
        zstd_level: u32,
    ) -> Result<McapLog, LogError> {
        let file = File::create(path).map_err(|source| LogError::Io {
            path: path.to_owned(),
            source,
        })?;
        let writer = write_options(chunk_bytes, zstd_level)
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
            robot: None,
            arm: None,
            joint_names: JOINT_NAMES.map(String::from).to_vec(),
            frames: None,
            earliest: None,
            written: 0,
            chunk_bytes,
            joint_states_slot: None,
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

    /// Also writes `urdf` on `/robot_description`, once, in the first chunk
    /// at the earliest log time of that chunk's messages (so that it comes
    /// first in log time, although a plant's event may carry an earlier
    /// time than the first state written; viewers draw the robot from it
    /// and move it with `/tf`, written with each `/joint_states`).
    pub fn with_robot(mut self, arm: ArmGeometry) -> McapLog {
        self.robot = Some(arm.urdf());
        self.arm = Some(arm);
        self
    }

    /// Also writes the URDF text `urdf` of a serial arm on
    /// `/robot_description`, as [`McapLog::with_robot`] does, names the
    /// joints of `/joint_states` as the chain `frames` was read with (in its
    /// order), and writes `/tf` of every joint of the file with each
    /// `/joint_states`, and `world` → the chain's base (identity).
    pub fn with_urdf(
        mut self,
        urdf: String,
        joint_names: Vec<String>,
        frames: npd_robot::UrdfFrames,
    ) -> McapLog {
        self.robot = Some(urdf);
        self.joint_names = joint_names;
        self.frames = Some(frames);
        self
    }

    /// Also sends the messages, as written, to the viewers of `live` (at
    /// its rate; every `/npd/events`, `/robot_description` and `/rosout` record).
    pub fn with_live(mut self, live: impl MessageSink + 'static) -> McapLog {
        self.live = Some(Box::new(live));
        self
    }

    fn channels(&mut self) -> Result<[u16; TOPICS.len()], LogError> {
        if let Some(c) = self.channels {
            return Ok(c);
        }
        let mut channels = [0u16; TOPICS.len()];
        for (i, def) in TOPICS.iter().enumerate() {
            let e = self.mc();
            let schema = (def.schema)();
            let sid = self
                .writer
                .add_schema(def.schema_name, ros2::SCHEMA_ENCODING, schema.as_bytes())
                .map_err(e)?;
            let qos = BTreeMap::from([(
                "offered_qos_profiles".to_owned(),
                offered_qos_profiles(def.latched),
            )]);
            let e = self.mc();
            channels[i] = self
                .writer
                .add_channel(sid, def.topic, ros2::MESSAGE_ENCODING, &qos)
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
        ros2::encode(&mut self.buf, msg).map_err(|message| LogError::Schema {
            path: self.path.clone(),
            topic: TOPICS[channel].topic.to_owned(),
            index: self.sequence as usize,
            message,
        })?;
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
        // The path is cloned on an error only: a message costs no allocation.
        if let Err(source) = self.writer.write_to_known_channel(&header, &self.buf) {
            return Err(LogError::Mcap {
                path: self.path.clone(),
                source,
            });
        }
        if self.robot.is_some() {
            let e = self.earliest.get_or_insert((log_time, wall_ns));
            if log_time < e.0 {
                *e = (log_time, wall_ns);
            }
            self.written += self.buf.len() as u64;
            // Well inside the first chunk, which ends at `chunk_bytes`.
            if self.written >= self.chunk_bytes / 2 {
                self.write_robot()?;
            }
        }
        Ok(())
    }

    /// Writes the URDF that waits, at the earliest time written so far.
    fn write_robot(&mut self) -> Result<(), LogError> {
        let Some((log_time, wall_ns)) = self.earliest else {
            return Ok(());
        };
        let Some(urdf) = self.robot.take() else {
            return Ok(());
        };
        let description = ros2::StringMsg { data: urdf };
        self.write_at(channel::ROBOT_DESCRIPTION, log_time, wall_ns, &description)
    }

    /// Writes step k as one `/npd/step` message, logged at the wall time
    /// `wall_ns` of its state's publication (the publish time; the log time
    /// follows the [`Timeline`]), and, once each [`JOINT_STATES_PERIOD_NS`]
    /// of log time, its `/joint_states` (and `/tf`) when it has both its
    /// state and its torque.
    pub fn step(&mut self, wall_ns: u64, parts: StepParts<'_>) -> Result<(), LogError> {
        let msg = StepOut::from(parts);
        let log_time = self.write(channel::STEP, wall_ns, msg.t, &msg)?;
        let (Some(s), Some((r, _))) = (parts.state, parts.report) else {
            return Ok(());
        };
        let view = ViewState {
            log_time,
            wall_ns,
            q: &s.q,
            dq: &s.dq,
        };
        self.joint_states(&view, &r.tau)
    }

    /// The `/joint_states` of a step: its state, at the state's time, with
    /// the torque applied in the step as the effort; only the first step of
    /// each [`JOINT_STATES_PERIOD_NS`] of log time.
    fn joint_states(&mut self, s: &ViewState<'_>, tau: &[f64]) -> Result<(), LogError> {
        let slot = s.log_time / JOINT_STATES_PERIOD_NS;
        if self.joint_states_slot.is_some_and(|last| slot <= last) {
            return Ok(());
        }
        self.joint_states_slot = Some(slot);
        let names = std::mem::take(&mut self.joint_names);
        let js = JointState {
            header: Header {
                stamp: Time::from_ns(s.log_time),
                frame_id: "",
            },
            name: &names,
            position: s.q,
            velocity: s.dq,
            effort: tau,
        };
        let written = self.write_at(channel::JOINT_STATES, s.log_time, s.wall_ns, &js);
        self.joint_names = names;
        written?;
        if self.frames.is_some() {
            return self.urdf_tf(s);
        }
        let Some(arm) = self.arm else {
            return Ok(());
        };
        let transforms = arm
            .transforms(s.q.pair())
            .map(|(parent, child, transform)| TransformStamped {
                header: Header {
                    stamp: Time::from_ns(s.log_time),
                    frame_id: parent,
                },
                child_frame_id: child,
                transform,
            });
        let tf = TfMessage {
            transforms: &transforms,
        };
        self.write_at(channel::TF, s.log_time, s.wall_ns, &tf)
    }

    /// The `/tf` of a URDF arm at state `s`: every joint of the file, parent
    /// link → child link (fixed joints too: a viewer's URDF layer places
    /// each link by its frame).
    fn urdf_tf(&mut self, s: &ViewState<'_>) -> Result<(), LogError> {
        let frames = self.frames.take().expect("called with frames");
        let stamp = Time::from_ns(s.log_time);
        // The viewers' fixed frame (the layout follows `world`, the paper
        // arm's root) carries the arm's base.
        let base = (
            ROOT_LINK,
            frames.base(),
            npd_robot::spatial::Pose::identity(),
        );
        let transforms: Vec<TransformStamped> = std::iter::once(base)
            .chain(frames.at(s.q))
            .map(|(parent, child, pose)| TransformStamped {
                header: Header {
                    stamp,
                    frame_id: parent,
                },
                child_frame_id: child,
                transform: transform_of(&pose),
            })
            .collect();
        let written = self.write_at(
            channel::TF,
            s.log_time,
            s.wall_ns,
            &TfMessage {
                transforms: &transforms,
            },
        );
        drop(transforms);
        self.frames = Some(frames);
        written
    }

    /// Writes an `/npd/events` message and the same as a `/rosout` line.
    pub fn event(&mut self, wall_ns: u64, r: &EventRecord) -> Result<(), LogError> {
        let log_time = self.write(channel::EVENTS, wall_ns, r.t, &EventOut::from(r))?;
        let line = log_line(log_time, r);
        self.write_at(channel::ROSOUT, log_time, wall_ns, &line)
    }

    /// Ends the current chunk and pushes it to the file, so that a crash
    /// loses at most what came after. Does nothing when no message came
    /// since the last flush (no chunk without messages).
    pub fn flush(&mut self) -> Result<(), LogError> {
        if !self.unflushed {
            return Ok(());
        }
        self.write_robot()?;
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
        // Before the attachment, in the chunk the messages are in.
        self.write_robot()?;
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
        self.write_robot()?;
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

/// The `/rosout` level of an `/npd/events` kind: a miss or a rejected
/// torque a warning, a lost controller or missing log messages an error, a
/// non-finite state fatal, the rest information.
pub fn log_level(kind: &str) -> u8 {
    use ros2::level;
    match kind {
        "deadline_miss" | "torque_rejected" | "realtime_refused" | "interrupted" => level::WARN,
        "controller_lost" | "recorder_gap" => level::ERROR,
        "state_non_finite" => level::FATAL,
        _ => level::INFO,
    }
}

/// The `/rosout` line of an event.
pub fn log_line(stamp_ns: u64, e: &EventRecord) -> ros2::Log {
    ros2::Log {
        stamp: Time::from_ns(stamp_ns),
        level: log_level(&e.kind),
        name: e.source.clone(),
        msg: format!(
            "{} at step {} (t = {:.3} s): {}",
            e.kind, e.seq, e.t, e.message
        ),
        file: String::new(),
        function: String::new(),
        line: 0,
    }
}
