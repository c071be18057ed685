//! The recorder process: subscribes to states, torques, step reports and
//! events, and writes every step into the MCAP log.
//!
//! It checks sequence numbers and reports every gap as an `/events` record,
//! on stderr and in its summary: a gap is an error, never a silent loss.
//! Its queues hold [`RECORDER_QUEUE`] messages (4 s at 1 kHz); the log is
//! flushed (a chunk ended) at least once a second, so a crash loses at most
//! the last second.
//!
//! Here is the process shell (its inputs, the loop, the end of the run);
//! the parts with no IPC are beside it: `seq` (gaps), `steps` (the step
//! joiner), `watch` (flush and stop), `metadata` (the metadata record).
//! None of them imports this module.

mod metadata;
mod seq;
mod steps;
mod watch;

pub use metadata::CONTROLLER_COMMAND_ENV;
pub use seq::Gap;

use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use crate::args::ProcessArgs;
use anyhow::{Context, Result, bail};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ipc;
use npd_model::Config;
use npd_protocol::names::{self, hist};
use npd_protocol::run_dir::{self, Process, RunDir};
use npd_protocol::services::{self, LoopServices, RECORDER_QUEUE, RunId};
use npd_protocol::wire::{
    self, EventKind, JointState, STEP_DEADLINE_MISS, STEP_TORQUE_REJECTED, StepReport, Torque,
};
use npd_realtime::StopSignal;
use npd_realtime::latency::{Latency, Percentiles};
use npd_realtime::rt::{self, mono_ns, wall_ns};
use serde::{Deserialize, Serialize};

use metadata::run_metadata;
use seq::SeqCheck;
use steps::{Joined, StepJoiner};
use watch::{End, Watch};

use npd_log::npd_msgs::StepParts;
use npd_log::records::{EventRecord, StateRecord, TimingRecord, TorqueRecord};
use npd_log::robot::ArmGeometry;
use npd_log::write::{CHUNK_BYTES, McapLog, Timeline};

/// Environment variable that sets the chunk size of the log in bytes
/// (default [`CHUNK_BYTES`]). Large values leave the timed flush
/// alone to end chunks, which the tests use to see that it does.
pub const CHUNK_BYTES_ENV: &str = names::env::LOG_CHUNK_BYTES;

fn chunk_bytes() -> Result<u64> {
    match std::env::var(CHUNK_BYTES_ENV) {
        Err(_) => Ok(CHUNK_BYTES),
        Ok(v) => match v.parse::<u64>() {
            Ok(n) if n >= 1024 => Ok(n),
            // Bad input (exit status 2), like a bad config.
            _ => Err(crate::args::ArgsError::Environment {
                var: CHUNK_BYTES_ENV.into(),
                value: v,
                expected: "expected a number of bytes >= 1024",
            }
            .into()),
        },
    }
}

/// Messages of one topic the recorder takes per turn of its loop (it turns
/// every millisecond or faster): far more than the plant makes meanwhile, so
/// a backlog is caught up on in a few turns, topic by topic.
const DRAIN_BATCH: usize = 256;

/// The names of the plant's two streams a gap is reported in: its states
/// and its step reports (each step of the log joins one of each).
/// The stream of states in [`GapOwned::topic`]: a gap in it is steps
/// missing from the log.
pub const STATE_STREAM: &str = "states";
const REPORT_STREAM: &str = "step reports";

/// After a complete run, how long the recorder waits for the controller's
/// summary (its histograms) before it attaches what is there.
const CONTROLLER_GRACE_NS: u64 = 2_000_000_000;

/// What the recorder writes to `DIR/recorder-summary.json` at exit.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct RecorderSummary {
    /// The log.
    pub path: PathBuf,
    /// Steps written with their state (`/npd/step` messages with `q`).
    pub states: u64,
    /// Steps written with their torque (with `tau`).
    pub torques: u64,
    /// Steps written with their timing (with the plant's report: as many
    /// as `torques`).
    pub timings: u64,
    /// `/events` messages written.
    pub events: u64,
    /// Warm-up states seen before step 0 (not steps: not logged; the
    /// plant's `warm_up` event says how the warm-up went).
    #[serde(default)]
    pub warm_up_states: u64,
    /// Steps whose torque missed the deadline (from the step reports).
    pub deadline_misses: u64,
    /// Missing sequence numbers.
    pub gaps: Vec<GapOwned>,
    /// Why it stopped: `complete`, `plant_silent`, `signal`.
    pub ended_by: String,
    /// Attachments written (histograms).
    pub attachments: Vec<String>,
    /// Peak RSS, bytes.
    pub peak_rss_bytes: Option<u64>,
    /// RSS after the first second of recording, bytes.
    pub start_rss_bytes: Option<u64>,
    /// Lag from a state's publication to the write of its step into the
    /// log (after the step's report came), ns.
    pub lag: Percentiles,
}

/// [`Gap`] with an owned topic, for JSON.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct GapOwned {
    /// Topic.
    pub topic: String,
    /// First missing seq.
    pub first: u64,
    /// How many.
    pub count: u64,
}

/// Runs the recorder process until the run ends.
pub fn run(args: &ProcessArgs) -> Result<RecorderSummary> {
    crate::shell::run_process(args, |cfg, run, stop_signal| {
        run_loop(args, cfg, run, stop_signal)
    })
}

fn run_loop(
    args: &ProcessArgs,
    cfg: Config,
    run: &RunId,
    stop_signal: &StopSignal,
) -> Result<RecorderSummary> {
    let node = services::create_node(run, names::node::RECORDER)?;
    let services = LoopServices::open(&node, run)?;
    let inputs = Inputs::subscribe(&services)?;
    let mut rec = Recorder::open(args, &cfg, run)?;
    match rec.follow(&inputs, run, stop_signal)? {
        End::NoPlant => {
            rec.log.finish()?;
            bail!(
                "no message from the plant of run {run} within {} ms",
                cfg.runtime.startup_timeout_ms
            );
        }
        end => rec.close(args, run, end),
    }
}

type Sub<T> = Subscriber<ipc::Service, T, ()>;

/// The recorder's subscriptions, each [`RECORDER_QUEUE`] deep.
struct Inputs {
    state: Sub<JointState>,
    torque: Sub<Torque>,
    step: Sub<StepReport>,
    events: Sub<wire::Event>,
}

impl Inputs {
    fn subscribe(s: &LoopServices) -> Result<Inputs> {
        Ok(Inputs {
            state: services::subscriber(&s.state, RECORDER_QUEUE)?,
            torque: services::subscriber(&s.torque, RECORDER_QUEUE)?,
            step: services::subscriber(&s.step, RECORDER_QUEUE)?,
            events: services::subscriber(&s.events, RECORDER_QUEUE)?,
        })
    }
}

/// The recorder's state: the log being written and what it has seen.
struct Recorder<'a> {
    cfg: &'a Config,
    /// The config's file, named when a state of another arm comes.
    config_path: std::path::PathBuf,
    log: McapLog,
    summary: RecorderSummary,
    lag: Latency,
    state_seq: SeqCheck,
    step_seq: SeqCheck,
    steps: StepJoiner,
    /// The plant's stop event came.
    stop_seen: bool,
    /// The steps the plant says it ran (in its stop event).
    steps_run: Option<u64>,
    started: SystemTime,
}

/// A URDF arm's description for the log: the URDF file's text, the
/// chain's joint names in order, and every joint's frame for `/tf`.
fn urdf_description(
    config: &std::path::Path,
) -> Result<(String, Vec<String>, npd_robot::UrdfFrames)> {
    let (file, _) = npd_model::config::robot_urdf(config)?.context("a URDF arm names its URDF")?;
    let urdf = std::fs::read_to_string(&file)
        .with_context(|| format!("reading {} for /robot_description", file.display()))?;
    let chain = npd_model::config::robot_chain(config)?.context("a URDF arm has a chain")?;
    let names = chain.joint_names().into_iter().map(String::from).collect();
    let frames = npd_robot::UrdfFrames::from_str(&urdf, &chain)
        .with_context(|| format!("the frames of {}", file.display()))?;
    Ok((urdf, names, frames))
}

/// The log with the arm of `cfg` (loaded from `config`) for viewers: the
/// paper's arm drawn, or a URDF arm's file with primitives for
/// `/robot_description`, its `/tf` and the file itself attached.
pub fn with_arm(log: McapLog, cfg: &Config, config: &Path) -> Result<McapLog> {
    if let Some(arm) = ArmGeometry::of(cfg) {
        return Ok(log.with_robot(arm));
    }
    let (urdf, names, frames) = urdf_description(config)?;
    let drawn = npd_robot::viewer::viewer_urdf(&urdf)
        .context("the URDF with primitives for /robot_description")?;
    let mut log = log.with_urdf(drawn, names, frames);
    log.attach(
        npd_log::format::ROBOT_URDF_ATTACHMENT,
        "application/xml",
        urdf.as_bytes(),
        wall_ns(),
    )?;
    Ok(log)
}

/// The viewers' layout for the arm's `joints` joints, beside the log.
fn write_layout(dir: &RunDir, joints: usize) -> Result<()> {
    let path = dir.layout();
    std::fs::write(&path, npd_log::layout::layout_file(joints))
        .with_context(|| format!("writing {}", path.display()))
}

impl<'a> Recorder<'a> {
    /// Creates the log in `args.out` and writes its metadata.
    fn open(args: &ProcessArgs, cfg: &'a Config, run: &RunId) -> Result<Recorder<'a>> {
        std::fs::create_dir_all(&args.out)
            .with_context(|| format!("creating output directory {}", args.out.display()))?;
        let dir = RunDir::new(&args.out);
        let path = dir.log();
        let timeline = Timeline::for_mode(cfg.runtime.mode);
        let mut log = McapLog::create_with_chunk_size(&path, timeline, chunk_bytes()?)?;
        log = with_arm(log, cfg, &args.config)?;
        if let Some(live) = live_view()? {
            log = log.with_live(live);
        }
        log.metadata(run_metadata(args, cfg, run, timeline)?)?;
        write_layout(&dir, cfg.target_q.len())?;
        Ok(Recorder {
            cfg,
            config_path: args.config.clone(),
            log,
            summary: RecorderSummary {
                path,
                ..RecorderSummary::default()
            },
            lag: Latency::new(hist::RECORDER_LAG),
            state_seq: SeqCheck::new(STATE_STREAM),
            step_seq: SeqCheck::new(REPORT_STREAM),
            steps: StepJoiner::default(),
            stop_seen: false,
            steps_run: None,
            started: SystemTime::now(),
        })
    }

    /// Writes what comes until the run ends; says why it ended.
    fn follow(&mut self, inputs: &Inputs, run: &RunId, stop_signal: &StopSignal) -> Result<End> {
        let mut watch = Watch::new(mono_ns());
        loop {
            let stop_was_seen = self.stop_seen;
            // At most DRAIN_BATCH messages of each topic per turn: a recorder
            // that writes slower than the plant steps for a while (a debug
            // build, a loaded machine) must still write torques and timings and
            // flush, not stay in the state drain while states keep coming. After
            // the plant's stop a turn takes everything that is left.
            let batch = if stop_was_seen {
                usize::MAX
            } else {
                DRAIN_BATCH
            };
            let got = self.turn(inputs, batch, stop_was_seen)?;
            let now = mono_ns();
            if got {
                watch.last_message = Some(now);
            }
            if watch.flush_due(now) {
                self.flush()?;
            }
            // One full pass after the plant's stop event, so nothing published
            // before it is left behind.
            if stop_was_seen && self.steps.is_empty() {
                return Ok(End::Complete);
            }
            if let Some(end) = watch.end(now, self.cfg, run, stop_signal) {
                return Ok(end);
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// One turn of the loop: takes what came on each topic and writes it;
    /// whether anything came. `end`: the plant's stop came before this
    /// turn, so every report is in and a state still waiting has none.
    fn turn(&mut self, inputs: &Inputs, batch: usize, end: bool) -> Result<bool> {
        let mut got = self.take_states(&inputs.state, batch)?;
        got |= self.take_torques(&inputs.torque, batch);
        got |= self.take_reports(&inputs.step, batch);
        self.write_ready_steps(&inputs.torque, end)?;
        got |= self.write_events(&inputs.events)?;
        Ok(got)
    }

    /// Takes up to `batch` states for their steps (warm-up states are
    /// counted, not written); whether any came.
    fn take_states(&mut self, sub: &Sub<JointState>, batch: usize) -> Result<bool> {
        let mut taken = 0;
        while taken < batch
            && let Ok(Some(m)) = sub.receive()
        {
            taken += 1;
            let m = *m.payload();
            if m.dof as usize != self.cfg.target_q.len() {
                let n = self.cfg.target_q.len();
                return Err(crate::shell::other_arm(&self.config_path, m.dof, n));
            }
            if m.flags & wire::STATE_WARMUP != 0 {
                self.summary.warm_up_states += 1;
                continue;
            }
            if let Some(g) = self.state_seq.see(m.seq) {
                self.report_gap(g)?;
            }
            if let Some(old) = self.steps.keep_state(m) {
                self.write_joined(Joined::State(old))?;
            }
        }
        Ok(taken > 0)
    }

    /// A state as its step's record.
    fn state_record(&self, m: &JointState) -> StateRecord {
        StateRecord {
            seq: m.seq,
            t: m.t,
            q: m.q(),
            dq: m.dq(),
            q_target: self.cfg.target_q,
        }
    }

    /// Takes up to `batch` torques; whether any came.
    fn take_torques(&mut self, sub: &Sub<Torque>, batch: usize) -> bool {
        let mut taken = 0;
        while taken < batch
            && let Ok(Some(m)) = sub.receive()
        {
            taken += 1;
            self.steps.keep(*m.payload());
        }
        taken > 0
    }

    /// Takes up to `batch` step reports; whether any came.
    fn take_reports(&mut self, sub: &Sub<StepReport>, batch: usize) -> bool {
        let mut taken = 0;
        while taken < batch
            && let Ok(Some(m)) = sub.receive()
        {
            taken += 1;
            self.steps.push_report(*m.payload(), mono_ns());
        }
        taken > 0
    }

    /// Writes each step whose torque message and state are here, in order
    /// (with `end`, also every state left without a report).
    fn write_ready_steps(&mut self, torque_sub: &Sub<Torque>, end: bool) -> Result<()> {
        let more = || torque_sub.receive().ok().flatten().map(|m| *m.payload());
        while let Some(j) = self.steps.next_joined(more, mono_ns, end) {
            self.write_joined(j)?;
        }
        Ok(())
    }

    /// Writes what is left at the end of the recording: every step, whether
    /// or not its torque or state came, and every state.
    fn write_the_rest(&mut self) -> Result<()> {
        while let Some(j) = self.steps.next_joined(|| None, || u64::MAX, true) {
            self.write_joined(j)?;
        }
        Ok(())
    }

    /// Writes a step, or a state alone.
    fn write_joined(&mut self, j: Joined) -> Result<()> {
        match j {
            Joined::State(m) => self.write_step(None, Some(&m)),
            Joined::Step((r, applied, torque, state)) => {
                if let Some(g) = self.step_seq.see(r.seq) {
                    self.report_gap(g)?;
                }
                self.write_step(Some((&r, applied, torque)), state.as_ref())?;
                self.steps.retire(&r, applied);
                Ok(())
            }
        }
    }

    /// Writes a step's `/npd/step` message: its state and the plant's
    /// report of it (with the controller torque it applied), each if it came.
    fn write_step(
        &mut self,
        report: Option<(&StepReport, Option<u64>, Option<Torque>)>,
        state: Option<&JointState>,
    ) -> Result<()> {
        let s = state.map(|m| self.state_record(m));
        let report = report.map(|(r, applied, t)| self.report_records(r, applied, t));
        let wall = state.map_or_else(|| report.map_or(0, |r| r.2), |m| m.publish_wall_ns);
        let parts = StepParts {
            state: s.as_ref(),
            report: report.as_ref().map(|(t, m, _)| (t, m)),
        };
        self.log.step(wall, parts)?;
        if let Some(m) = state {
            self.summary.states += 1;
            self.lag.record(mono_ns().saturating_sub(m.publish_mono_ns));
        }
        if let Some((_, timing, _)) = &report {
            self.summary.torques += 1;
            self.summary.timings += 1;
            self.summary.deadline_misses += u64::from(timing.deadline_miss);
        }
        Ok(())
    }

    /// A step report, and the controller torque it applied, as the step's
    /// torque and timing records, with the step's wall time.
    fn report_records(
        &self,
        r: &StepReport,
        applied: Option<u64>,
        t: Option<Torque>,
    ) -> (TorqueRecord, TimingRecord, u64) {
        let time = self.cfg.loop_.time_of_step(r.seq);
        let torque = TorqueRecord {
            seq: r.seq,
            t: time,
            tau_cmd: r.tau_cmd(),
            tau: r.tau(),
            tau_max: self.cfg.robot.torque_limits_nm,
            kp: t.map(|t| t.kp()),
            kd: t.map(|t| t.kd()),
            e: t.map(|t| t.e()),
            command_seq: applied,
        };
        let timing = TimingRecord {
            seq: r.seq,
            t: time,
            wake_late_ns: r.wake_late_ns,
            round_trip_ns: r.round_trip_ns,
            compute_ns: r.compute_ns,
            physics_ns: r.physics_ns,
            state_latency_ns: r.state_latency_ns,
            deadline_miss: r.flags & STEP_DEADLINE_MISS != 0,
            torque_rejected: r.flags & STEP_TORQUE_REJECTED != 0,
            safe_action: r.flags & wire::STEP_SAFE_ACTION != 0,
        };
        (torque, timing, r.step_wall_ns)
    }

    /// Writes every event that came (noting the plant's stop); whether any came.
    fn write_events(&mut self, sub: &Sub<wire::Event>) -> Result<bool> {
        let mut got = false;
        while let Ok(Some(m)) = sub.receive() {
            let e = *m.payload();
            got = true;
            if e.source == wire::SOURCE_PLANT && e.kind == EventKind::Stop as u32 {
                self.stop_seen = true;
                self.steps_run = Some(e.a.max(0) as u64);
            }
            self.write_event(&e)?;
        }
        Ok(got)
    }

    /// Ends the current chunk (and notes the RSS after the first flush).
    fn flush(&mut self) -> Result<()> {
        self.log.flush()?;
        if self.summary.start_rss_bytes.is_none() {
            self.summary.start_rss_bytes = rt::rss_bytes();
        }
        Ok(())
    }

    /// A gap is an error, never a silent loss: an `/events` record, a line
    /// on stderr and an entry in the summary.
    fn report_gap(&mut self, g: Gap) -> Result<()> {
        eprintln!(
            "recorder: error: {} missed {} message(s) from seq {}",
            g.topic, g.count, g.first
        );
        let e = wire::Event {
            kind: EventKind::RecorderGap as u32,
            source: wire::SOURCE_RECORDER,
            seq: g.first,
            wall_ns: wall_ns(),
            a: g.first as i64,
            b: g.count as i64,
        };
        self.write_event(&e)?;
        self.summary.gaps.push(GapOwned {
            topic: g.topic.into(),
            first: g.first,
            count: g.count,
        });
        Ok(())
    }

    fn write_event(&mut self, e: &wire::Event) -> Result<()> {
        let kind = EventKind::from_code(e.kind).map_or("unknown", EventKind::name);
        let source = match e.source {
            wire::SOURCE_PLANT => "plant",
            wire::SOURCE_CONTROLLER => "controller",
            wire::SOURCE_RECORDER => "recorder",
            _ => "unknown",
        };
        self.log.event(
            e.wall_ns,
            &EventRecord {
                seq: e.seq,
                t: self.cfg.loop_.time_of_step(e.seq),
                kind: kind.into(),
                source: source.into(),
                message: e.message(),
            },
        )?;
        self.summary.events += 1;
        Ok(())
    }

    /// The end of the run: the gaps at the very end, the histograms, the
    /// log finished and the summary written. Fails if the log misses
    /// messages.
    fn close(mut self, args: &ProcessArgs, run: &RunId, end: End) -> Result<RecorderSummary> {
        self.summary.ended_by = end.name().into();
        self.write_the_rest()?;
        // Messages lost at the very end show no later seq: compare with the
        // number of steps the plant says it ran.
        if let Some(n) = self.steps_run {
            let lost = [
                self.state_seq.missing_before(n),
                self.step_seq.missing_before(n),
            ];
            for g in lost.into_iter().flatten() {
                self.report_gap(g)?;
            }
        }
        let run_dir = RunDir::new(&args.out);
        // The plant and the controller write their histograms as they exit;
        // attach what is there, waiting briefly for the controller's while
        // its node lives (npd's controller writes them before its node goes;
        // an external one may write none).
        if end == End::Complete {
            let deadline = mono_ns() + CONTROLLER_GRACE_NS;
            while !run_dir.summary(Process::Controller).exists()
                && services::node_alive(run, names::node::CONTROLLER)
                && mono_ns() < deadline
            {
                std::thread::sleep(Duration::from_millis(5));
            }
        }
        self.summary.lag = self.lag.percentiles();
        let elapsed = self.started.elapsed().unwrap_or_default();
        self.lag
            .write_files(&run_dir.latency(), self.started, elapsed)
            .with_context(|| {
                format!(
                    "writing recorder histograms to {}",
                    run_dir.latency().display()
                )
            })?;
        self.summary.attachments = attach_histograms(&mut self.log, &run_dir.latency())?;
        self.summary.peak_rss_bytes = rt::peak_rss_bytes(self.summary.start_rss_bytes);
        self.log.finish()?;
        let summary = self.summary;
        let spath = run_dir.summary(Process::Recorder);
        std::fs::write(&spath, serde_json::to_vec_pretty(&summary)?)
            .with_context(|| format!("writing {}", spath.display()))?;
        if !summary.gaps.is_empty() {
            bail!("the log misses messages: {}", gap_list(&summary.gaps));
        }
        Ok(summary)
    }
}

/// `/joint_state seq 3..5, /timing seq 3..5`.
fn gap_list(gaps: &[GapOwned]) -> String {
    gaps.iter()
        .map(|g| format!("{} seq {}..{}", g.topic, g.first, g.first + g.count - 1))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The live view, if `npd run --live` asked for one.
fn live_view() -> Result<Option<crate::live::LiveServer>> {
    use crate::live::{DEFAULT_RATE_HZ, LIVE_ENV, LIVE_QUIET_ENV, LIVE_RATE_ENV, LiveServer};
    let Ok(addr) = std::env::var(LIVE_ENV) else {
        return Ok(None);
    };
    let rate = match std::env::var(LIVE_RATE_ENV) {
        Ok(r) => r
            .parse::<f64>()
            .with_context(|| format!("{LIVE_RATE_ENV}={r} is not a number"))?,
        Err(_) => DEFAULT_RATE_HZ,
    };
    let live = LiveServer::start(&addr, rate)?;
    if std::env::var_os(LIVE_QUIET_ENV).is_none() {
        eprintln!(
            "recorder: live view on ws://{addr} at {rate} Hz per topic (Foxglove or Lichtblick: Open connection)"
        );
    }
    Ok(Some(live))
}

fn attach_histograms(log: &mut McapLog, dir: &Path) -> Result<Vec<String>> {
    let mut names = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(names);
    };
    let mut files: Vec<PathBuf> = entries.flatten().map(|e| e.path()).collect();
    files.sort();
    for f in files {
        let ext = f.extension().and_then(|e| e.to_str()).unwrap_or("");
        if ext != "hgrm" && ext != "hlog" {
            continue;
        }
        let data = std::fs::read(&f).with_context(|| format!("reading {}", f.display()))?;
        let name = format!(
            "{}/{}",
            run_dir::LATENCY,
            f.file_name().unwrap_or_default().to_string_lossy()
        );
        log.attach(&name, "text/plain", &data, wall_ns())?;
        names.push(name);
    }
    Ok(names)
}
