//! `npd run CONFIG [--mode realtime|lockstep] [--duration S] [--out DIR] [--json]`:
//! the three-process loop, launched from one config.
//!
//! Starts recorder, controller and plant as separate processes of this
//! binary (`npd recorder|controller|plant`, the same code as the standalone
//! `recorder`, `controller` and `plant` binaries), waits for them, removes
//! the run's shared-memory files, and summarises from what was recorded.

use std::path::PathBuf;

use anyhow::{Context, Result};
use npd_nodes::args::ProcessArgs;
use npd_protocol::services::{self, RunId};
use npd_realtime::StopSignal;
use serde::Serialize;

use npd_report::report::{LatencyLine, MetricsReport};

mod children;
mod render;
mod summarise;
mod supervise;
mod verdict;

use children::OutDirLock;
pub use children::{ExternalController, find_program, group_members, split_command};
use render::render;
use summarise::{describe, summarise};
use supervise::Supervisor;
pub use verdict::{FaultKinds, Outcome};
use verdict::{Findings, RunFacts};

/// Arguments of `npd run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// Experiment config (TOML), e.g. configs/paper-npd.toml.
    pub config: PathBuf,
    /// Loop mode (default: `[runtime] mode` of the config, else realtime).
    #[arg(long, value_enum)]
    pub mode: Option<npd_model::config::Mode>,
    /// Run length in seconds (default: `[loop] duration_s`).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Directory for run.mcap, histograms and summaries.
    #[arg(long, value_name = "DIR", default_value = "out/run")]
    pub out: PathBuf,
    /// Print the summary as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Restart the controller if it dies; the plant resumes closed-loop control.
    #[arg(long)]
    pub restart_controller: bool,
    /// Use this run id (default: a fresh one), e.g. to attach `npd replay` or a viewer.
    #[arg(long, value_name = "ID")]
    pub run_id: Option<String>,
    /// Override `[runtime] wake`.
    #[arg(long, value_enum)]
    pub wake: Option<npd_model::config::RawWake>,
    /// Override `[loop] rate_hz`.
    #[arg(long, value_name = "HZ")]
    pub rate: Option<f64>,
    /// Honour the config's `[fault_injection]` (for tests of the fault
    /// handling); without it such a config is refused with exit 2.
    #[arg(long)]
    pub allow_fault_injection: bool,
    /// Run this program as the controller instead of npd's own (protocol v1,
    /// docs/protocol.md), e.g. "python3 python/examples/pd_gravity.py".
    /// Overrides `[controller] command`. A program that cannot be found or
    /// started: exit status 2, before any process starts.
    #[arg(long, value_name = "\"PROGRAM ARGS...\"")]
    pub controller_cmd: Option<String>,
    /// Serve the log's topics (the arm in 3D, plots, events) over the Foxglove WebSocket
    /// protocol while the loop runs, from the recorder process [default ADDR: 127.0.0.1:8765].
    #[arg(long, value_name = "ADDR", num_args = 0..=1,
          default_missing_value = npd_nodes::live::DEFAULT_ADDR, value_parser = parse_live_addr)]
    pub live: Option<String>,
    /// With --live: send each topic at most HZ times a second of log time (the first message of
    /// each 1/HZ); every /events and /log record is sent. The log holds every step whatever HZ.
    #[arg(long, value_name = "HZ", requires = "live",
          default_value_t = npd_nodes::live::DEFAULT_RATE_HZ, value_parser = parse_live_rate)]
    pub live_rate: f64,
    /// Whether the recorder says where it serves the live view (`npd bench`
    /// runs many loops and says it once).
    #[arg(skip = true)]
    pub announce_live: bool,
}

/// A positive, finite rate in Hz (`--live-rate`).
pub fn parse_live_rate(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(r) if r.is_finite() && r > 0.0 => Ok(r),
        _ => Err(format!(
            "expected a positive number of Hz such as 100, got {s}"
        )),
    }
}

fn parse_live_addr(s: &str) -> Result<String, String> {
    s.parse::<std::net::SocketAddr>()
        .map(|_| s.to_owned())
        .map_err(|e| format!("expected HOST:PORT such as 127.0.0.1:8765 ({e})"))
}

/// How often `--restart-controller` restarts a dead controller.
const MAX_RESTARTS: u32 = 10;

/// The summary `npd run` prints.
#[derive(Debug, Default, Serialize)]
pub struct RunSummary {
    /// The run id (iceoryx2 namespace).
    pub run_id: String,
    /// `realtime` or `lockstep`.
    pub mode: String,
    /// The log.
    pub mcap: PathBuf,
    /// Steps stepped by the plant.
    pub steps_run: u64,
    /// Steps planned.
    pub steps_planned: u64,
    /// Deadline misses.
    pub deadline_misses: u64,
    /// One cause per deadline miss (see `npd_analysis::causes`), counted by
    /// name; the counts sum to `deadline_misses`.
    pub miss_causes: std::collections::BTreeMap<String, u64>,
    /// Timer wake-ups of the plant later than the torque budget.
    pub late_wakeups: u64,
    /// One cause per late wake-up (`machine`, `preempted`, `timer`), counted
    /// by name; the counts sum to `late_wakeups`.
    pub wakeup_causes: std::collections::BTreeMap<String, u64>,
    /// Watchdog trips none of whose misses was the controller's doing (the
    /// machine's, the plant's, or a late wake-up): these do not make the run
    /// a controller fault.
    pub watchdog_trips_not_controllers: u64,
    /// Torques rejected by the plant.
    pub torques_rejected: u64,
    /// The rejected torques by cause: `controller_bad_value` (NaN, ±∞, or
    /// beyond `absurd_torque_multiple` × the limit), `controller_wrong_seq`
    /// (the seq of a state not yet published); the counts sum to
    /// `torques_rejected`.
    pub rejection_causes: std::collections::BTreeMap<String, u64>,
    /// Answers to a state already answered, dropped by the plant.
    pub duplicate_answers: u64,
    /// Steps in the log (`/joint_state` messages).
    pub recorded_steps: u64,
    /// Missing seqs in the log.
    pub recorder_gaps: u64,
    /// Stopped by a signal.
    pub interrupted: bool,
    /// Lockstep steps per second (wall time of the plant's loop).
    pub steps_per_second: f64,
    /// Peak RSS per process, bytes.
    pub peak_rss_bytes: std::collections::BTreeMap<String, u64>,
    /// Peak RSS minus the RSS at the loop's start, per process, bytes.
    pub rss_growth_bytes: std::collections::BTreeMap<String, u64>,
    /// SCHED_FIFO granted (plant, controller).
    pub fifo: [bool; 2],
    /// Step metrics from the recorded trajectory.
    pub metrics: MetricsReport,
    /// Latency percentiles, ns.
    pub latency: Vec<LatencyLine>,
    /// Exit status of plant, controller, recorder.
    pub process_status: [Option<i32>; 3],
    /// Steps at which the plant's watchdog took the controller for lost.
    pub controller_lost_at: Vec<u64>,
    /// Steps at which closed-loop control resumed.
    pub controller_resumed_at: Vec<u64>,
    /// Steps under the safe action.
    pub safe_action_steps: u64,
    /// Times the controller was restarted.
    pub controller_restarts: u32,
    /// The controller processes whose CPU time, run delay and switches the
    /// miss-cause sampler read: npd's controller, or for an external one the
    /// process holding its iceoryx2 node (not a wrapper such as `sh -c`).
    #[serde(default)]
    pub controller_sampled_pids: Vec<u32>,
    /// Step at which the state became non-finite.
    pub non_finite_at: Option<u64>,
    /// Every step run is in the log.
    pub recording_complete: bool,
    /// Watchdog trips with at least one of the controller's own misses
    /// (all of them when its process died): these make a controller fault.
    pub watchdog_trips_controllers: u64,
    /// The causes of the misses that tripped the watchdog in the trips that
    /// were not the controller's, counted by name.
    pub watchdog_trip_causes: std::collections::BTreeMap<String, u64>,
    /// How the run ended, which decides the exit status.
    pub outcome: Outcome,
    /// Which kinds of fault the run had (the `faults` lines say what).
    pub fault_kinds: FaultKinds,
    /// One line per kind of fault, in words: the `FAULT:` lines of the
    /// summary. Empty for a run without a fault.
    pub faults: Vec<String>,
    /// What else happened that a user should know, in words (a watchdog
    /// trip that was the machine's, a restart): not faults.
    pub notes: Vec<String>,
    /// The external controller's command line, when one ran.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub controller_command: Option<Vec<String>>,
}

/// Runs `npd run`; returns the exit status to use.
pub fn run(args: &RunArgs) -> Result<u8> {
    let (summary, code) = launch(args)?;
    if args.json {
        println!("{}", serde_json::to_string(&summary)?);
    } else {
        print!("{}", render(&summary));
    }
    Ok(code)
}

/// Runs the three processes of one loop and summarises it, printing
/// nothing on stdout; returns the summary and the exit status.
pub fn launch(args: &RunArgs) -> Result<(RunSummary, u8)> {
    let (run_id, pargs) = process_args(args)?;
    // Bad input is reported here, before any process starts.
    let (cfg, _) = pargs.settings()?;
    super::create_dir(&args.out)?;
    let _out_lock = OutDirLock::take(&args.out)?;
    let external = ExternalController::from_args(args, &cfg, &run_id)?;
    supervise::clear_run_dir(&args.out);
    let cleaned = services::remove_stale_runs();
    if !cleaned.is_empty() && !args.json {
        eprintln!(
            "npd run: removed the shared memory of {} crashed earlier run(s)",
            cleaned.len()
        );
    }
    let stop = StopSignal::install().context("installing signal handlers")?;
    let mut sup = Supervisor::start(args, &cfg, (run_id.clone(), pargs), external, stop)?;
    let (plant_status, machine) = sup.watch(&cfg)?;
    let status = sup.wind_down(plant_status)?;
    let mut summary = summarise(args, &cfg, &run_id, status, &machine, &sup.controller_dead)?;
    summary.controller_restarts = sup.restarts;
    sup.sampled_pids.dedup();
    summary.controller_sampled_pids = std::mem::take(&mut sup.sampled_pids);
    if let Some(e) = &sup.external {
        summary.fifo[1] = e.fifo.get();
    }
    summary.controller_command = sup.external.take().map(|e| e.command);
    if sup.controller_failed {
        // A dead controller's silence is its own, whatever the machine did.
        summary.watchdog_trips_not_controllers = 0;
        summary.watchdog_trip_causes.clear();
        summary.watchdog_trips_controllers = summary.controller_lost_at.len() as u64;
    }
    let interrupted = sup.stop.raised();
    let code = conclude(
        &mut summary,
        std::mem::take(&mut sup.found),
        interrupted,
        status,
    );
    Ok((summary, code))
}

/// The run's id and the arguments of its three processes.
fn process_args(args: &RunArgs) -> Result<(RunId, ProcessArgs)> {
    let run_id = match &args.run_id {
        Some(id) => RunId::new(id).map_err(npd_nodes::args::ArgsError::from)?,
        None => RunId::unique(),
    };
    let pargs = ProcessArgs {
        config: args.config.clone(),
        run_id: run_id.to_string(),
        mode: args.mode,
        duration: args.duration,
        wake: args.wake,
        rate: args.rate,
        out: args.out.clone(),
        allow_fault_injection: args.allow_fault_injection,
    };
    Ok((run_id, pargs))
}

/// The outcome, the fault kinds, the FAULT lines and notes of a summarised
/// run; returns its exit status.
fn conclude(
    summary: &mut RunSummary,
    mut found: Findings,
    interrupted: bool,
    [plant, controller, recorder]: supervise::Statuses,
) -> u8 {
    found.judge(summary);
    let facts = RunFacts {
        interrupted: interrupted || summary.interrupted,
        plant_ok: plant.success(),
        unstable: summary.non_finite_at.is_some(),
        recording_complete: summary.recording_complete && recorder.success(),
        controller_fault: summary.watchdog_trips_controllers > 0 || summary.torques_rejected > 0,
        processes_ok: plant.success() && controller.success() && recorder.success(),
        mostly_safe_action: 2 * summary.safe_action_steps > summary.steps_run,
    };
    summary.outcome = facts.outcome();
    summary.fault_kinds = FaultKinds {
        controller: !found.controller.is_empty(),
        recording_incomplete: !facts.recording_complete,
        unstable: facts.unstable,
        plant_failed: !facts.plant_ok && !facts.unstable,
        mostly_safe_action: facts.mostly_safe_action,
    };
    (summary.faults, summary.notes) = found.lines(summary);
    summary.outcome.exit_status()
}
