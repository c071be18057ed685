//! The recorder process: subscribes to states, torques, step reports and
//! events, and writes every step into the MCAP log.
//!
//! It checks sequence numbers and reports every gap as an `/events` record,
//! on stderr and in its summary: a gap is an error, never a silent loss.
//! Its queues hold [`RECORDER_QUEUE`] messages (4 s at 1 kHz); the log is
//! flushed (a chunk ended) at least once a second, so a crash loses at most
//! the last second.

use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use crate::args::ProcessArgs;
use anyhow::{Context, Result, bail};
use npd_model::Config;
use npd_protocol::names::{self, hist};
use npd_protocol::run_dir::{self, Process, RunDir};
use npd_protocol::services::{self, LoopServices, RECORDER_QUEUE, RunId};
use npd_protocol::wire::{
    self, EventKind, STEP_DEADLINE_MISS, STEP_LAST, STEP_TORQUE_REJECTED, StepReport, Torque,
};
use npd_realtime::StopSignal;
use npd_realtime::latency::{Latency, Percentiles};
use npd_realtime::rt::{self, mono_ns, wall_ns};
use serde::{Deserialize, Serialize};

use npd_log::log::{
    ArmView, EventRecord, McapLog, StateRecord, Timeline, TimingRecord, TorqueRecord,
};

/// Environment variable that sets the chunk size of the log in bytes
/// (default [`npd_log::log::CHUNK_BYTES`]). Large values leave the timed flush
/// alone to end chunks, which the tests use to see that it does.
pub const CHUNK_BYTES_ENV: &str = names::env::LOG_CHUNK_BYTES;

fn chunk_bytes() -> Result<u64> {
    match std::env::var(CHUNK_BYTES_ENV) {
        Err(_) => Ok(npd_log::log::CHUNK_BYTES),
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

/// A run of missing sequence numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Gap {
    /// Topic.
    pub topic: &'static str,
    /// First missing seq.
    pub first: u64,
    /// How many.
    pub count: u64,
}

/// What the recorder writes to `DIR/recorder-summary.json` at exit.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct RecorderSummary {
    /// The log.
    pub path: PathBuf,
    /// `/joint_state` messages written.
    pub states: u64,
    /// `/torque` messages written.
    pub torques: u64,
    /// `/timing` messages written.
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
    /// Lag from state publication to its write into the log, ns.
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

struct SeqCheck {
    topic: &'static str,
    next: u64,
}

impl SeqCheck {
    fn see(&mut self, seq: u64) -> Option<Gap> {
        let gap = (seq > self.next).then(|| Gap {
            topic: self.topic,
            first: self.next,
            count: seq - self.next,
        });
        self.next = self.next.max(seq + 1);
        gap
    }
}

/// Runs the recorder process until the run ends.
pub fn run(args: &ProcessArgs) -> Result<RecorderSummary> {
    crate::shell::run_process(args, |cfg, run, stop_signal| {
        run_loop(args, cfg, run, stop_signal)
    })
}

/// Set by `npd run` to the command line of an external controller; the
/// recorder writes it into the metadata as `controller_command` (and
/// `controller = "external"`).
pub const CONTROLLER_COMMAND_ENV: &str = names::env::CONTROLLER_COMMAND;

fn run_loop(
    args: &ProcessArgs,
    cfg: Config,
    run: &RunId,
    stop_signal: &StopSignal,
) -> Result<RecorderSummary> {
    let node = services::create_node(run, "recorder")?;
    let s = LoopServices::open(&node, run)?;
    let state_sub = services::subscriber(&s.state, RECORDER_QUEUE)?;
    let torque_sub = services::subscriber(&s.torque, RECORDER_QUEUE)?;
    let step_sub = services::subscriber(&s.step, RECORDER_QUEUE)?;
    let events_sub = services::subscriber(&s.events, RECORDER_QUEUE)?;

    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating output directory {}", args.out.display()))?;
    let path = RunDir::new(&args.out).log();
    let timeline = Timeline::for_mode(cfg.runtime.mode);
    let mut log = McapLog::create_with_chunk_size(&path, timeline, chunk_bytes()?)?
        .with_arm(ArmView::of(&cfg));
    if let Ok(addr) = std::env::var(crate::live::LIVE_ENV) {
        let rate = match std::env::var(crate::live::LIVE_RATE_ENV) {
            Ok(r) => r
                .parse::<f64>()
                .with_context(|| format!("{}={r} is not a number", crate::live::LIVE_RATE_ENV))?,
            Err(_) => crate::live::DEFAULT_RATE_HZ,
        };
        let live = crate::live::LiveServer::start(&addr, rate)?;
        if std::env::var_os(crate::live::LIVE_QUIET_ENV).is_none() {
            eprintln!(
                "recorder: live view on ws://{addr} at {rate} Hz per topic (Foxglove or Lichtblick: Open connection)"
            );
        }
        log = log.with_live(live);
    }
    let config_text = std::fs::read_to_string(&args.config)
        .with_context(|| format!("reading {}", args.config.display()))?;
    let mut metadata = BTreeMap::from([
        ("config".into(), config_text),
        ("config_path".into(), args.config.display().to_string()),
        ("mode".into(), cfg.runtime.mode.name().into()),
        ("log_time".into(), timeline.name().into()),
        ("wake".into(), cfg.runtime.wake.name().into()),
        ("duration_s".into(), format!("{}", cfg.loop_.duration_s)),
        ("rate_hz".into(), format!("{}", cfg.loop_.rate_hz)),
        ("steps".into(), cfg.loop_.steps().to_string()),
        ("controller".into(), cfg.controller.law.kind().into()),
        ("run_id".into(), run.to_string()),
        ("host".into(), hostname()),
        ("program".into(), "npd-rt".into()),
        ("version".into(), env!("CARGO_PKG_VERSION").into()),
        (
            "protocol_version".into(),
            wire::PROTOCOL_VERSION.to_string(),
        ),
    ]);
    if let Ok(cmd) = std::env::var(CONTROLLER_COMMAND_ENV) {
        metadata.insert("controller_command".into(), cmd);
        metadata.insert("controller".into(), "external".into());
    }
    log.metadata(metadata)?;

    let mut summary = RecorderSummary {
        path: path.clone(),
        ..RecorderSummary::default()
    };
    let mut lag = Latency::new(hist::RECORDER_LAG);
    let mut state_seq = SeqCheck {
        topic: npd_log::log::TOPIC_STATE,
        next: 0,
    };
    let mut step_seq = SeqCheck {
        topic: npd_log::log::TOPIC_TIMING,
        next: 0,
    };
    let mut torques: BTreeMap<u64, Torque> = BTreeMap::new();
    let mut pending: VecDeque<(StepReport, u64)> = VecDeque::new();
    let started = SystemTime::now();
    let start_mono = mono_ns();
    let mut last_message = None::<u64>;
    let mut last_flush = mono_ns();
    let mut stop_seen = false;
    let mut steps_run = None::<u64>;
    let mut signal_at = None::<u64>;
    let liveness = cfg.runtime.liveness_timeout_ms * 1_000_000;

    let ended_by = loop {
        let stop_was_seen = stop_seen;
        let mut got = false;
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
        let mut taken = 0;
        while taken < batch
            && let Ok(Some(m)) = state_sub.receive()
        {
            taken += 1;
            let m = *m.payload();
            got = true;
            if m.flags & wire::STATE_WARMUP != 0 {
                summary.warm_up_states += 1;
                continue;
            }
            if let Some(g) = state_seq.see(m.seq) {
                report_gap(&mut log, &mut summary, &cfg, g)?;
            }
            log.state(
                m.publish_wall_ns,
                &StateRecord {
                    seq: m.seq,
                    t: m.t,
                    q: m.q,
                    dq: m.dq,
                    q_target: cfg.target_q,
                },
            )?;
            summary.states += 1;
            lag.record(mono_ns().saturating_sub(m.publish_mono_ns));
        }
        let mut taken = 0;
        while taken < batch
            && let Ok(Some(m)) = torque_sub.receive()
        {
            taken += 1;
            got = true;
            // Answers to warm-up states belong to no step.
            if !wire::is_warmup_seq(m.seq) {
                torques.insert(m.seq, *m.payload());
            }
        }
        let mut taken = 0;
        while taken < batch
            && let Ok(Some(m)) = step_sub.receive()
        {
            taken += 1;
            got = true;
            pending.push_back((*m.payload(), mono_ns()));
        }
        // Write each step once its torque message is here (it always is,
        // unless the controller never sent it: then after 50 ms without).
        while let Some((r, seen)) = pending.front().copied() {
            let applied = (r.command_seq != u64::MAX).then_some(r.command_seq);
            let t = match applied {
                Some(c) => {
                    if !torques.contains_key(&c) {
                        while let Ok(Some(m)) = torque_sub.receive() {
                            if !wire::is_warmup_seq(m.seq) {
                                torques.insert(m.seq, *m.payload());
                            }
                        }
                    }
                    match torques.get(&c) {
                        Some(t) => Some(*t),
                        None if mono_ns() < seen + 50_000_000 => break,
                        None => None,
                    }
                }
                None => None,
            };
            pending.pop_front();
            if let Some(g) = step_seq.see(r.seq) {
                report_gap(&mut log, &mut summary, &cfg, g)?;
            }
            log.torque(
                r.step_wall_ns,
                &TorqueRecord {
                    seq: r.seq,
                    t: cfg.loop_.time_of_step(r.seq),
                    tau_cmd: r.tau_cmd,
                    tau: r.tau,
                    tau_max: cfg.robot.torque_limits_nm,
                    kp: t.map(|t| t.kp),
                    kd: t.map(|t| t.kd),
                    e: t.map(|t| t.e),
                    command_seq: applied,
                },
            )?;
            let miss = r.flags & STEP_DEADLINE_MISS != 0;
            log.timing(
                r.step_wall_ns,
                &TimingRecord {
                    seq: r.seq,
                    t: cfg.loop_.time_of_step(r.seq),
                    wake_late_ns: r.wake_late_ns,
                    round_trip_ns: r.round_trip_ns,
                    compute_ns: r.compute_ns,
                    physics_ns: r.physics_ns,
                    state_latency_ns: r.state_latency_ns,
                    deadline_miss: miss,
                    torque_rejected: r.flags & STEP_TORQUE_REJECTED != 0,
                    safe_action: r.flags & wire::STEP_SAFE_ACTION != 0,
                },
            )?;
            summary.torques += 1;
            summary.timings += 1;
            summary.deadline_misses += u64::from(miss);
            if r.flags & STEP_LAST != 0 {
                // The last step: nothing older can still come.
                torques.clear();
            }
            if let Some(c) = applied {
                // Keep a few older torques for steps that held one.
                let keep = torques.split_off(&c.saturating_sub(64));
                torques = keep;
            }
        }
        while let Ok(Some(m)) = events_sub.receive() {
            let e = *m.payload();
            got = true;
            if e.source == wire::SOURCE_PLANT && e.kind == EventKind::Stop as u32 {
                stop_seen = true;
                steps_run = Some(e.a.max(0) as u64);
            }
            write_event(&mut log, &mut summary, &cfg, &e)?;
        }

        let now = mono_ns();
        if got {
            last_message = Some(now);
        }
        if now - last_flush >= 1_000_000_000 {
            log.flush()?;
            last_flush = now;
            if summary.start_rss_bytes.is_none() {
                summary.start_rss_bytes = rt::rss_bytes();
            }
        }
        // One full pass after the plant's stop event, so nothing published
        // before it is left behind.
        if stop_was_seen && pending.is_empty() {
            break "complete";
        }
        if stop_signal.raised() {
            let at = *signal_at.get_or_insert(now);
            if now - at > 2_000_000_000 {
                break "signal";
            }
        }
        match last_message {
            // Silent but alive is slow or stopped, not gone: look again
            // after another liveness timeout.
            Some(t) if now - t > liveness && services::node_alive(run, "plant") => {
                last_message = Some(now);
            }
            Some(t) if now - t > liveness => {
                eprintln!(
                    "recorder: nothing from the plant for {} ms and its node is gone; finishing the log",
                    cfg.runtime.liveness_timeout_ms
                );
                break "plant_silent";
            }
            None if now - start_mono > cfg.runtime.startup_timeout_ms * 1_000_000 => {
                if stop_signal.raised() {
                    break "signal";
                }
                log.finish()?;
                bail!(
                    "no message from the plant of run {run} within {} ms",
                    cfg.runtime.startup_timeout_ms
                );
            }
            _ => {}
        }
        std::thread::sleep(Duration::from_millis(1));
    };
    summary.ended_by = ended_by.into();
    // Messages lost at the very end show no later seq: compare with the
    // number of steps the plant says it ran.
    if let Some(n) = steps_run {
        for check in [&state_seq, &step_seq] {
            if check.next < n {
                let g = Gap {
                    topic: check.topic,
                    first: check.next,
                    count: n - check.next,
                };
                report_gap(&mut log, &mut summary, &cfg, g)?;
            }
        }
    }

    // The plant and the controller write their histograms as they exit;
    // attach what is there (waiting briefly for the controller's).
    if ended_by == "complete" {
        let deadline = mono_ns() + 2_000_000_000;
        while !RunDir::new(&args.out).summary(Process::Controller).exists() && mono_ns() < deadline
        {
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    summary.lag = lag.percentiles();
    let run_dir = RunDir::new(&args.out);
    lag.write_files(
        &run_dir.latency(),
        started,
        started.elapsed().unwrap_or_default(),
    )
    .with_context(|| {
        format!(
            "writing recorder histograms to {}",
            run_dir.latency().display()
        )
    })?;
    summary.attachments = attach_histograms(&mut log, &run_dir.latency())?;
    summary.peak_rss_bytes = rt::peak_rss_bytes();
    log.finish()?;
    let spath = run_dir.summary(Process::Recorder);
    std::fs::write(&spath, serde_json::to_vec_pretty(&summary)?)
        .with_context(|| format!("writing {}", spath.display()))?;
    if !summary.gaps.is_empty() {
        bail!(
            "the log misses messages: {}",
            summary
                .gaps
                .iter()
                .map(|g| format!("{} seq {}..{}", g.topic, g.first, g.first + g.count - 1))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    Ok(summary)
}

fn report_gap(
    log: &mut McapLog,
    summary: &mut RecorderSummary,
    cfg: &Config,
    g: Gap,
) -> Result<()> {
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
    write_event(log, summary, cfg, &e)?;
    summary.gaps.push(GapOwned {
        topic: g.topic.into(),
        first: g.first,
        count: g.count,
    });
    Ok(())
}

fn write_event(
    log: &mut McapLog,
    summary: &mut RecorderSummary,
    cfg: &Config,
    e: &wire::Event,
) -> Result<()> {
    let kind = EventKind::from_code(e.kind).map_or("unknown", EventKind::name);
    let source = match e.source {
        wire::SOURCE_PLANT => "plant",
        wire::SOURCE_CONTROLLER => "controller",
        wire::SOURCE_RECORDER => "recorder",
        _ => "unknown",
    };
    log.event(
        e.wall_ns,
        &EventRecord {
            seq: e.seq,
            t: cfg.loop_.time_of_step(e.seq),
            kind: kind.into(),
            source: source.into(),
            message: e.message(),
        },
    )?;
    summary.events += 1;
    Ok(())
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

fn hostname() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: buf is writable for its length; gethostname NUL-terminates or truncates.
    let r = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) };
    if r != 0 {
        return "unknown".into();
    }
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    String::from_utf8_lossy(&buf[..end]).into_owned()
}
