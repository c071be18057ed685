//! `npd run CONFIG [--mode realtime|lockstep] [--duration S] [--out DIR] [--json]`:
//! the three-process loop, launched from one config.
//!
//! Starts recorder, controller and plant as separate processes of this
//! binary (`npd recorder|controller|plant`, the same code as the standalone
//! `recorder`, `controller` and `plant` binaries), waits for them, removes
//! the run's shared-memory files, and summarises from what was recorded.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use npd_common::causes::{self, MissCause, MissRecord};
use npd_controller::process::ControllerSummary;
use npd_ipc::StopSignal;
use npd_ipc::args::ProcessArgs;
use npd_ipc::services::{self, RunId};
use npd_plant::process::PlantSummary;
use npd_recorder::process::RecorderSummary;
use serde::Serialize;

use crate::report::{LatencyLine, MetricsReport, latency_table};

mod verdict;
pub use verdict::{FaultKinds, Outcome};
use verdict::{Findings, RunFacts};

/// Arguments of `npd run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// Experiment config (TOML), e.g. configs/paper-npd.toml.
    pub config: PathBuf,
    /// Loop mode (default: `[runtime] mode` of the config, else realtime).
    #[arg(long, value_parser = ["realtime", "lockstep"])]
    pub mode: Option<String>,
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
    #[arg(long, value_parser = ["event", "spin", "spin-then-block"])]
    pub wake: Option<String>,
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
          default_missing_value = npd_recorder::live::DEFAULT_ADDR, value_parser = parse_live_addr)]
    pub live: Option<String>,
    /// With --live: send each topic at most HZ times a second of log time (the first message of
    /// each 1/HZ); every /events and /log record is sent. The log holds every step whatever HZ.
    #[arg(long, value_name = "HZ", requires = "live",
          default_value_t = npd_recorder::live::DEFAULT_RATE_HZ, value_parser = parse_live_rate)]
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

/// Exit status of a run stopped by SIGINT or SIGTERM.
pub const EXIT_INTERRUPTED: u8 = 130;
/// Exit status of a run in which the plant's watchdog engaged the safe action
/// or the plant rejected torques.
pub const EXIT_CONTROLLER_FAULT: u8 = 3;
/// Exit status of a run whose log misses steps (the recorder died or lagged).
pub const EXIT_RECORDING_INCOMPLETE: u8 = 4;
/// Exit status of a run stopped because the state became non-finite.
pub const EXIT_UNSTABLE: u8 = 5;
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
    /// One cause per deadline miss (see `npd_common::causes`), counted by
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

fn spawn(role: &str, pargs: &ProcessArgs) -> Result<Child> {
    let exe = std::env::current_exe().context("locating the npd binary")?;
    Command::new(exe)
        .arg(role)
        .args(pargs.to_args())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .with_context(|| format!("starting the {role} process"))
}

/// A controller program of the user's and what it is told about the run.
#[derive(Debug, Clone)]
pub struct ExternalController {
    /// Program and arguments.
    pub command: Vec<String>,
    env: Vec<(&'static str, String)>,
    log: PathBuf,
    /// `[runtime] controller_cpu` and `external_fifo_priority`, in realtime mode.
    rt: npd_ipc::rt::ChildRealtime,
    /// SCHED_FIFO was granted to the last program started.
    fifo: std::cell::Cell<bool>,
}

impl ExternalController {
    /// From `--controller-cmd` or `[controller] command`, or `None` for
    /// npd's own controller. Checks that the program exists and may run: if
    /// not, a [`npd_common::ConfigError`] (exit status 2) naming the source.
    pub fn from_args(
        args: &RunArgs,
        cfg: &npd_common::Config,
        run_id: &RunId,
    ) -> Result<Option<ExternalController>> {
        let (command, source, field) = match &args.controller_cmd {
            Some(line) => (
                Some(split_command(line)?),
                PathBuf::from("--controller-cmd"),
                "program",
            ),
            None => (
                npd_common::config::external_command(&args.config)?,
                args.config.clone(),
                "controller.command",
            ),
        };
        let Some(command) = command else {
            return Ok(None);
        };
        find_program(&command[0]).map_err(|message| npd_common::ConfigError::Invalid {
            path: source,
            field: field.into(),
            message,
        })?;
        let abs = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_owned());
        let config = std::fs::canonicalize(&args.config).unwrap_or_else(|_| abs(&args.config));
        let mut env = vec![
            ("NPD_RUN_ID", run_id.to_string()),
            (
                "NPD_RUNS_ROOT",
                abs(&services::runs_root()).display().to_string(),
            ),
            ("NPD_CONFIG", config.display().to_string()),
            ("NPD_OUT", abs(&args.out).display().to_string()),
            ("NPD_MODE", cfg.runtime.mode.name().into()),
            ("NPD_RATE_HZ", format!("{}", cfg.loop_.rate_hz)),
            ("NPD_DURATION_S", format!("{}", cfg.loop_.duration_s)),
            ("NPD_WAKE", cfg.runtime.wake.name().into()),
            (
                "NPD_PROTOCOL_VERSION",
                npd_ipc::wire::PROTOCOL_VERSION.to_string(),
            ),
            // Python's prints reach the terminal as they happen, not at exit.
            ("PYTHONUNBUFFERED", "1".into()),
        ];
        if args.allow_fault_injection {
            env.push(("NPD_ALLOW_FAULT_INJECTION", "1".into()));
        }
        let realtime = cfg.runtime.mode == npd_common::config::Mode::Realtime;
        let rt = npd_ipc::rt::ChildRealtime {
            cpu: cfg.runtime.controller_cpu.filter(|_| realtime),
            fifo_priority: cfg.runtime.external_fifo_priority.filter(|_| realtime),
        };
        Ok(Some(ExternalController {
            command,
            env,
            log: args.out.join("controller.log"),
            rt,
            fifo: std::cell::Cell::new(false),
        }))
    }

    /// Starts the program; its stdout and stderr go, line by line, to this
    /// terminal's stderr prefixed `[controller]` and to `DIR/controller.log`.
    fn spawn(&self, outputs: &mut Vec<std::thread::JoinHandle<()>>) -> Result<Child> {
        use std::io::{BufRead, Write};
        use std::os::unix::process::CommandExt;
        let rt = self.rt;
        let mut command = Command::new(&self.command[0]);
        if rt != npd_ipc::rt::ChildRealtime::default() {
            // SAFETY: the closure makes only async-signal-safe system calls.
            unsafe {
                command.pre_exec(move || {
                    rt.apply_to_self();
                    Ok(())
                })
            };
        }
        let mut child = command
            .args(&self.command[1..])
            .envs(self.env.iter().map(|(k, v)| (k, v)))
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            // Its own process group, whose id is its pid: a wrapper (`sh -c`,
            // `cargo run`) and everything it starts are signalled and ended
            // together (see `signal_group`, `end_group`). The terminal's
            // Ctrl-C then reaches it through npd, which passes signals on.
            .process_group(0)
            .spawn()
            .map_err(|e| npd_common::ConfigError::Invalid {
                path: "controller command".into(),
                field: self.command[0].clone(),
                message: format!("cannot start it: {e}"),
            })?;
        let grant = rt.granted(child.id());
        for r in &grant.refusals {
            eprintln!("npd run: external controller: {r}");
        }
        self.fifo.set(grant.fifo);
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.log)
            .with_context(|| format!("opening {}", self.log.display()))?;
        let log = std::sync::Arc::new(std::sync::Mutex::new(log));
        let pipes: [Box<dyn std::io::Read + Send>; 2] = [
            Box::new(child.stdout.take().expect("piped")),
            Box::new(child.stderr.take().expect("piped")),
        ];
        for pipe in pipes {
            let log = log.clone();
            outputs.push(std::thread::spawn(move || {
                for line in std::io::BufReader::new(pipe).lines() {
                    let Ok(line) = line else { break };
                    eprintln!("[controller] {line}");
                    if let Ok(mut f) = log.lock() {
                        let _ = writeln!(f, "{line}");
                    }
                }
            }));
        }
        Ok(child)
    }
}

/// Splits `--controller-cmd "PROGRAM ARGS..."` as a POSIX shell would
/// (quotes, backslashes), without running a shell.
pub fn split_command(line: &str) -> Result<Vec<String>, npd_common::ConfigError> {
    shlex::split(line)
        .filter(|w| !w.is_empty())
        .ok_or_else(|| npd_common::ConfigError::Invalid {
            path: "--controller-cmd".into(),
            field: "command line".into(),
            message: format!("{line:?} is empty or has an unclosed quote"),
        })
}

/// The program `name` would run: a path, or a name found on PATH.
pub fn find_program(name: &str) -> Result<PathBuf, String> {
    use std::os::unix::fs::PermissionsExt;
    let runnable = |p: &Path| {
        p.metadata()
            .is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
    };
    if name.contains('/') {
        let p = Path::new(name);
        return match p.metadata() {
            Err(e) => Err(format!("{name}: {e}")),
            Ok(_) if !runnable(p) => Err(format!("{name} is not an executable file")),
            Ok(_) => Ok(p.to_owned()),
        };
    }
    std::env::var_os("PATH")
        .iter()
        .flat_map(std::env::split_paths)
        .map(|d| d.join(name))
        .find(|p| runnable(p))
        .ok_or_else(|| format!("program {name:?} not found on PATH"))
}

fn signal_child(c: &Child, sig: i32) {
    // SAFETY: plain kill(2) on our own child's pid.
    unsafe { libc::kill(c.id() as libc::pid_t, sig) };
}

/// Sends `sig` to the process group led by `c` (an external controller,
/// started as its group's leader).
fn signal_group(c: &Child, sig: i32) {
    // SAFETY: kill(2) on the (negated) id of a group we created.
    unsafe { libc::kill(-(c.id() as libc::pid_t), sig) };
}

/// The live (not zombie) processes of process group `pgid`, from /proc.
/// Orphans of a group are not always reaped on this kind of machine (its
/// pid 1 may not reap), so `kill(-pgid, 0)` alone would see zombies.
pub fn group_members(pgid: u32) -> Vec<u32> {
    let Ok(procs) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    procs
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
        .filter(|pid| {
            let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
                return false;
            };
            // pid (comm) state ppid pgrp ...: comm may hold spaces and parentheses.
            let mut rest = stat
                .rsplit_once(')')
                .map_or("", |(_, r)| r)
                .split_whitespace();
            let state = rest.next();
            let pgrp = rest.nth(1).and_then(|g| g.parse::<u32>().ok());
            state != Some("Z") && pgrp == Some(pgid)
        })
        .collect()
}

/// Ends what is left of the process group `pgid` of an external controller
/// whose leader has exited: SIGTERM (so a controller can drop its node),
/// up to a second, then SIGKILL. Returns how many processes were left.
fn end_group(pgid: u32) -> usize {
    let left = group_members(pgid).len();
    if left == 0 {
        return 0;
    }
    // SAFETY: kill(2) on the (negated) id of a group we created.
    unsafe { libc::kill(-(pgid as libc::pid_t), libc::SIGTERM) };
    let end = Instant::now() + Duration::from_secs(1);
    while !group_members(pgid).is_empty() && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(10));
    }
    if !group_members(pgid).is_empty() {
        // SAFETY: as above.
        unsafe { libc::kill(-(pgid as libc::pid_t), libc::SIGKILL) };
        let end = Instant::now() + Duration::from_secs(1);
        while !group_members(pgid).is_empty() && Instant::now() < end {
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    left
}

/// Waits up to `timeout` for `c`, then kills it: its whole process group
/// when `group` (an external controller and whatever its wrapper started).
fn wait_with_timeout(c: &mut Child, timeout: Duration, group: bool) -> Result<ExitStatus> {
    let end = Instant::now() + timeout;
    loop {
        if let Some(s) = c.try_wait()? {
            return Ok(s);
        }
        if Instant::now() > end {
            if group {
                signal_group(c, libc::SIGKILL);
            }
            let _ = c.kill();
            return Ok(c.wait()?);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// `DIR/.npd-run.lock`, locked (flock) for as long as a run writes into DIR:
/// a second run given the same `--out` would remove and overwrite the
/// first one's log, so it is refused (exit 2) instead. The lock goes with
/// the process, so a crashed run leaves none behind.
struct OutDirLock(#[allow(dead_code)] std::fs::File);

impl OutDirLock {
    const NAME: &'static str = ".npd-run.lock";

    fn take(dir: &Path) -> Result<OutDirLock> {
        use std::io::{Read, Seek, Write};
        let path = dir.join(Self::NAME);
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .read(true)
            .write(true)
            .open(&path)
            .with_context(|| format!("cannot open {}", path.display()))?;
        match f.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let mut pid = String::new();
                let _ = f.read_to_string(&mut pid);
                return Err(npd_common::ConfigError::Invalid {
                    path: "--out".into(),
                    field: dir.display().to_string(),
                    message: format!(
                        "another npd run (pid {}) is writing into this directory; give another --out",
                        pid.trim()
                    ),
                }
                .into());
            }
            Err(std::fs::TryLockError::Error(e)) => {
                return Err(e).with_context(|| format!("cannot lock {}", path.display()));
            }
        }
        f.set_len(0)?;
        f.rewind()?;
        write!(f, "{}", std::process::id())?;
        Ok(OutDirLock(f))
    }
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
    let run_id = match &args.run_id {
        Some(id) => RunId::new(id).map_err(npd_ipc::args::ArgsError::from)?,
        None => RunId::unique(),
    };
    let pargs = ProcessArgs {
        config: args.config.clone(),
        run_id: run_id.to_string(),
        mode: args.mode.clone(),
        duration: args.duration,
        wake: args.wake.clone(),
        rate: args.rate,
        out: args.out.clone(),
        allow_fault_injection: args.allow_fault_injection,
    };
    // Bad input is reported here, before any process starts.
    let (cfg, _) = pargs.settings()?;
    super::create_dir(&args.out)?;
    let _out_lock = OutDirLock::take(&args.out)?;
    let external = ExternalController::from_args(args, &cfg, &run_id)?;
    let mut outputs = Vec::new();
    for f in [
        "run.mcap",
        "plant-summary.json",
        "controller-summary.json",
        "recorder-summary.json",
        "controller.log",
        super::recover::UNFINISHED_NAME,
    ] {
        let _ = std::fs::remove_file(args.out.join(f));
    }
    // Histograms of an earlier run in the same directory must not pass for this run's.
    let _ = std::fs::remove_dir_all(args.out.join("latency"));
    let cleaned = services::remove_stale_runs();
    if !cleaned.is_empty() && !args.json {
        eprintln!(
            "npd run: removed the shared memory of {} crashed earlier run(s)",
            cleaned.len()
        );
    }
    let stop = StopSignal::install().context("installing signal handlers")?;

    // An external controller first: if it cannot start, nothing else has.
    let mut controller = spawn_controller(external.as_ref(), &pargs, &mut outputs)?;
    let live = args.live.as_deref().map(|addr| LiveView {
        addr,
        rate_hz: args.live_rate,
        announce: args.announce_live,
    });
    let mut recorder = spawn_recorder(external.as_ref(), &pargs, live)?;
    let controller_pid = Arc::new(AtomicU32::new(controller.id()));
    let mut sampled_pids = vec![controller.id()];
    // An external program may be a wrapper: the sampler is moved to the
    // process that holds the controller's iceoryx2 node once it has one.
    let mut node_pid_found = external.is_none();
    let mut polls = 0u64;
    let plant_pid = Arc::new(AtomicU32::new(0));
    let sampler = crate::machine::Sampler::start(
        &args.out,
        cfg.runtime.plant_cpu,
        cfg.runtime.controller_cpu,
        controller_pid.clone(),
        plant_pid.clone(),
    )
    .with_context(|| format!("starting the machine sampler in {}", args.out.display()))?;
    let mut plant = spawn("plant", &pargs)?;
    plant_pid.store(plant.id(), Ordering::Relaxed);
    let mut forwarded = false;
    let mut found = Findings::default();
    let mut controller_exit = None;
    let mut recorder_exit = None;
    let mut restarts = 0u32;
    // A controller process that failed while the loop ran: its silence is
    // its own, whatever the miss causes make of the machine meanwhile.
    let mut controller_failed = false;
    // When the controller's process was dead ([death seen, restart]), for
    // the miss causes: the machine samples cannot tell a dead process.
    let mut controller_dead: Vec<(u64, u64)> = Vec::new();
    let mut live = super::progress::LiveProgress::new(
        super::progress::wanted(args.json),
        &args.out.join("run.mcap"),
        cfg.loop_.steps(),
        cfg.loop_.rate_hz,
    );
    let plant_status = loop {
        live.tick();
        if let Some(s) = plant.try_wait()? {
            break s;
        }
        if let Some(sig) = stop.signal()
            && !forwarded
        {
            // The terminal's Ctrl-C reaches npd's own three already; a
            // signal sent to npd alone is passed on, the plant first so it
            // ends the run, and to an external controller's whole group (it
            // is not in the terminal's foreground group).
            signal_child(&plant, sig);
            if external.is_some() {
                signal_group(&controller, sig);
            } else {
                signal_child(&controller, sig);
            }
            signal_child(&recorder, sig);
            forwarded = true;
        }
        polls += 1;
        // Every ~100 ms (listing the nodes reads the run's iceoryx2 root): a
        // program that never names a node `controller` is looked for all run.
        if !node_pid_found
            && polls % 10 == 1
            && let Some(pid) = services::node_pid(&run_id, "controller")
        {
            node_pid_found = true;
            if pid != controller.id() {
                controller_pid.store(pid, Ordering::Relaxed);
                sampled_pids.push(pid);
            }
        }
        // A dead controller or recorder does not stop the loop: the plant's
        // watchdog keeps the arm safe, and the loop goes on unrecorded.
        if controller_exit.is_none()
            && let Some(s) = controller.try_wait()?
        {
            // Status 0 is the controller's normal end (it answered the last
            // state, or the plant stopped): not a fault.
            if !s.success() {
                controller_failed = true;
                controller_dead.push((npd_ipc::rt::mono_ns(), u64::MAX));
                found
                    .controller
                    .push(format!("the controller {} during the run", describe(s)));
                // What its wrapper started goes with it (it may hold the
                // node, and a restarted controller must be the only one).
                if external.is_some() {
                    end_group(controller.id());
                }
                // Let iceoryx2 release the dead node's ports now, so that
                // no publisher waits on its full queues.
                let _ = services::remove_stale_nodes(&run_id);
            }
            if !s.success() && args.restart_controller && !stop.raised() && restarts < MAX_RESTARTS
            {
                controller = spawn_controller(external.as_ref(), &pargs, &mut outputs)?;
                controller_pid.store(controller.id(), Ordering::Relaxed);
                sampled_pids.push(controller.id());
                node_pid_found = external.is_none();
                if let Some(d) = controller_dead.last_mut() {
                    d.1 = npd_ipc::rt::mono_ns();
                }
                restarts += 1;
                found
                    .notes
                    .push(format!("the controller was restarted ({restarts})"));
            } else {
                controller_exit = Some(s);
            }
        }
        if recorder_exit.is_none()
            && let Some(s) = recorder.try_wait()?
        {
            if !s.success() {
                found
                    .recording
                    .push(format!("recording stopped: the recorder {}", describe(s)));
                let _ = services::remove_stale_nodes(&run_id);
            }
            recorder_exit = Some(s);
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let machine = sampler
        .finish()
        .context("storing the machine sampler's samples")?;
    live.finish();
    if !plant_status.success() {
        found
            .plant
            .push(format!("the plant {}", describe(plant_status)));
    }
    let controller_status = match controller_exit {
        Some(s) => s,
        None => wait_with_timeout(&mut controller, Duration::from_secs(5), external.is_some())?,
    };
    if external.is_some() {
        // Before the run's files are removed: a process left of the group
        // (a wrapper's child) may still hold the controller's node.
        let left = end_group(controller.id());
        if left > 0 {
            found.notes.push(format!(
                "{left} process(es) of the external controller's group outlived it and were ended"
            ));
        }
    }
    let recorder_status = match recorder_exit {
        Some(s) => s,
        None => {
            let s = wait_with_timeout(&mut recorder, Duration::from_secs(10), false)?;
            if !s.success() {
                found
                    .recording
                    .push(format!("the recorder {}", describe(s)));
            }
            s
        }
    };
    let _ = services::remove_stale_nodes(&run_id);
    match services::alive_nodes(&run_id) {
        Ok(0) => {
            services::remove_run_files(&run_id).context("removing the run's shared-memory files")?
        }
        // A viewer or a replay attached with --run-id is still there.
        Ok(n) => found.notes.push(format!(
            "{n} other process(es) still use run {run_id}; its shared memory is left to them"
        )),
        Err(e) => found
            .notes
            .push(format!("could not list the nodes of run {run_id}: {e}")),
    }
    // A recorder that died left a log without its end: rebuild it.
    found
        .recording
        .extend(super::recover::after_recorder_died(&args.out));

    // The pipes close when the controller and any child of it exit; a child
    // that keeps them open must not keep npd waiting.
    let end = Instant::now() + Duration::from_secs(2);
    while outputs.iter().any(|o| !o.is_finished()) && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(5));
    }
    if let Some(e) = &external
        && !controller_status.success()
    {
        found.controller.push(format!(
            "the external controller {} (its output is in {})",
            describe(controller_status),
            e.log.display()
        ));
    }
    let mut summary = summarise(
        args,
        &cfg,
        &run_id,
        [plant_status, controller_status, recorder_status],
        &machine,
        &controller_dead,
    )?;
    summary.controller_restarts = restarts;
    sampled_pids.dedup();
    summary.controller_sampled_pids = sampled_pids;
    if let Some(e) = &external {
        summary.fifo[1] = e.fifo.get();
    }
    summary.controller_command = external.map(|e| e.command);
    if controller_failed {
        // A dead controller's silence is its own, whatever the machine did.
        summary.watchdog_trips_not_controllers = 0;
        summary.watchdog_trip_causes.clear();
        summary.watchdog_trips_controllers = summary.controller_lost_at.len() as u64;
    }
    found.judge(&summary);
    let facts = RunFacts {
        interrupted: stop.raised() || summary.interrupted,
        plant_ok: plant_status.success(),
        unstable: summary.non_finite_at.is_some(),
        recording_complete: summary.recording_complete && recorder_status.success(),
        controller_fault: summary.watchdog_trips_controllers > 0 || summary.torques_rejected > 0,
        processes_ok: plant_status.success()
            && controller_status.success()
            && recorder_status.success(),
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
    (summary.faults, summary.notes) = found.lines(&summary);
    let code = summary.outcome.exit_status();
    Ok((summary, code))
}

/// How a child ended, in words.
fn describe(s: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (s.code(), s.signal()) {
        (Some(0), _) => "exited".into(),
        (Some(c), _) => format!("failed with status {c}"),
        (None, Some(sig)) => format!("was killed by signal {sig}"),
        _ => "ended".into(),
    }
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Option<T> {
    serde_json::from_slice(&std::fs::read(path).ok()?).ok()
}

fn summarise(
    args: &RunArgs,
    cfg: &npd_common::Config,
    run_id: &RunId,
    status: [ExitStatus; 3],
    machine: &crate::machine::SampleFile,
    controller_dead: &[(u64, u64)],
) -> Result<RunSummary> {
    let plant: PlantSummary = read_json(&args.out.join("plant-summary.json")).unwrap_or_default();
    let timing = causes::Timing {
        period_ns: (1e9 / cfg.loop_.rate_hz) as u64,
        budget_ns: (cfg.runtime.torque_deadline_fraction * 1e9 / cfg.loop_.rate_hz) as u64,
        steal_resolution_ns: 10_000_000,
        last_step: plant.steps_run.saturating_sub(1),
    };
    // Only the samples around the misses and late wake-ups, read in one
    // pass: the run's samples stay on disk whatever its length.
    let machine = causes::evidence(
        machine.samples(),
        &causes::windows(&plant.misses, &plant.late_wakeups, timing),
    );
    let machine = &machine[..];
    let mut explained = causes::explain(&plant.misses, machine, timing);
    causes::dead_controller(&mut explained, controller_dead, timing);
    let lockstep = cfg.runtime.mode == npd_common::config::Mode::Lockstep;
    if lockstep {
        // In lockstep a miss is a whole liveness timeout of silence: no stall
        // of the machine or late wake-up explains that, so it is the
        // controller's.
        for e in &mut explained {
            e.cause = if e.miss.answer.is_some() {
                MissCause::ControllerLate
            } else {
                MissCause::ControllerSilent
            };
        }
    }
    let miss_cause: Vec<MissCause> = explained.iter().map(|e| e.cause).collect();
    // Every miss with its cause and evidence, for a user who doubts a verdict.
    let misses_json = args.out.join("misses.json");
    write_misses(&misses_json, &explained)
        .with_context(|| format!("writing {}", misses_json.display()))?;
    let mut miss_causes = causes::count(&miss_cause);
    if plant.misses_not_kept > 0 {
        miss_causes.insert("not_recorded".into(), plant.misses_not_kept);
    }
    let mut wakeup_causes = causes::count_wakeups(&causes::classify_wakeups(
        &plant.late_wakeups,
        machine,
        timing,
    ));
    if plant.late_wakeups_not_kept > 0 {
        wakeup_causes.insert("not_recorded".into(), plant.late_wakeups_not_kept);
    }
    let (watchdog_trips_not_controllers, watchdog_trip_causes) = machine_trips(
        &plant.controller_lost_at,
        &plant.misses,
        &miss_cause,
        if lockstep {
            1
        } else {
            cfg.runtime.watchdog_periods
        },
    );
    let controller: ControllerSummary =
        read_json(&args.out.join("controller-summary.json")).unwrap_or_default();
    let recorder: Option<RecorderSummary> = read_json(&args.out.join("recorder-summary.json"));
    let mcap = args.out.join("run.mcap");
    if !mcap.exists() {
        bail!("the recorder wrote no log ({} is missing)", mcap.display());
    }
    let (log, steps) = super::stream_steps(&mcap, cfg)?;
    let metrics = MetricsReport::of_score(
        &mcap.display().to_string(),
        cfg.controller.law.kind(),
        &steps.score,
    );
    let latency = crate::report::LATENCY_NAMES
        .iter()
        .filter_map(|name| {
            let bytes =
                std::fs::read(args.out.join("latency").join(format!("{name}.hlog"))).ok()?;
            LatencyLine::from_hlog(name, &bytes)
        })
        .collect();
    let mut growth = std::collections::BTreeMap::new();
    for (name, peak, start) in [
        ("plant", plant.peak_rss_bytes, plant.start_rss_bytes),
        (
            "controller",
            controller.peak_rss_bytes,
            controller.start_rss_bytes,
        ),
        (
            "recorder",
            recorder.as_ref().and_then(|r| r.peak_rss_bytes),
            recorder.as_ref().and_then(|r| r.start_rss_bytes),
        ),
    ] {
        if let (Some(p), Some(s)) = (peak, start) {
            growth.insert(name.to_string(), p.saturating_sub(s));
        }
    }
    let mut rss = std::collections::BTreeMap::new();
    if let Some(b) = plant.peak_rss_bytes {
        rss.insert("plant".into(), b);
    }
    if let Some(b) = controller.peak_rss_bytes {
        rss.insert("controller".into(), b);
    }
    if let Some(b) = recorder.as_ref().and_then(|r| r.peak_rss_bytes) {
        rss.insert("recorder".into(), b);
    }
    Ok(RunSummary {
        run_id: run_id.to_string(),
        mode: cfg.runtime.mode.name().into(),
        mcap,
        steps_run: plant.steps_run,
        steps_planned: cfg.loop_.steps(),
        deadline_misses: plant.deadline_misses,
        miss_causes,
        late_wakeups: plant.late_wakeups.len() as u64 + plant.late_wakeups_not_kept,
        wakeup_causes,
        watchdog_trips_not_controllers,
        watchdog_trips_controllers: (plant.controller_lost_at.len() as u64)
            .saturating_sub(watchdog_trips_not_controllers),
        watchdog_trip_causes,
        outcome: Outcome::Ok,
        fault_kinds: FaultKinds::default(),
        notes: Vec::new(),
        torques_rejected: plant.torques_rejected,
        rejection_causes: [
            (
                "controller_bad_value".to_owned(),
                plant.rejected_not_finite + plant.rejected_absurd,
            ),
            ("controller_wrong_seq".to_owned(), plant.rejected_future_seq),
        ]
        .into_iter()
        .collect(),
        duplicate_answers: plant.duplicate_answers,
        recorded_steps: log.states,
        recorder_gaps: recorder
            .as_ref()
            .map_or(0, |r| r.gaps.iter().map(|g| g.count).sum()),
        interrupted: plant.interrupted_by.is_some(),
        steps_per_second: if plant.loop_seconds > 0.0 {
            plant.steps_run as f64 / plant.loop_seconds
        } else {
            0.0
        },
        peak_rss_bytes: rss,
        rss_growth_bytes: growth,
        fifo: [plant.fifo, controller.fifo],
        metrics,
        latency,
        process_status: status.map(|s| s.code()),
        controller_lost_at: plant.controller_lost_at.clone(),
        controller_resumed_at: plant.controller_resumed_at.clone(),
        safe_action_steps: plant.safe_action_steps,
        controller_restarts: 0,
        controller_sampled_pids: Vec::new(),
        non_finite_at: plant.non_finite_at,
        recording_complete: log.states >= plant.steps_run
            && log.timings >= plant.steps_run
            && plant.recorder_drops == 0
            && recorder.as_ref().is_some_and(|r| r.gaps.is_empty()),
        faults: Vec::new(),
        controller_command: None,
    })
}

/// Writes `DIR/misses.json` as it serialises (no copy of it in memory).
fn write_misses(path: &Path, explained: &[causes::Explained]) -> Result<()> {
    use std::io::Write;
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    serde_json::to_writer_pretty(&mut w, explained)?;
    w.flush()?;
    Ok(())
}

/// Watchdog trips whose misses (the `watchdog_periods` consecutive ones
/// that tripped it) are all causes other than the controller's, and the
/// causes of those misses counted by name.
fn machine_trips(
    lost_at: &[u64],
    misses: &[MissRecord],
    cause: &[MissCause],
    w: u32,
) -> (u64, std::collections::BTreeMap<String, u64>) {
    let mut causes = std::collections::BTreeMap::new();
    let mut trips = 0;
    for &k in lost_at {
        let first = k.saturating_sub(u64::from(w) - 1);
        let trip: Vec<MissCause> = misses
            .iter()
            .zip(cause)
            .filter(|(m, _)| (first..=k).contains(&m.step))
            .map(|(_, c)| *c)
            .collect();
        if trip.len() as u64 == k - first + 1 && trip.iter().all(|c| !c.is_controllers()) {
            trips += 1;
            for c in trip {
                *causes.entry(c.name().to_owned()).or_insert(0) += 1;
            }
        }
    }
    (trips, causes)
}

/// npd's own controller, or the user's program.
fn spawn_controller(
    external: Option<&ExternalController>,
    pargs: &ProcessArgs,
    outputs: &mut Vec<std::thread::JoinHandle<()>>,
) -> Result<Child> {
    match external {
        Some(e) => e.spawn(outputs),
        None => spawn("controller", pargs),
    }
}

/// Where and how the recorder serves the live view (`--live`, `--live-rate`).
struct LiveView<'a> {
    addr: &'a str,
    rate_hz: f64,
    /// Whether the recorder says where it serves.
    announce: bool,
}

/// The recorder, told which external controller ran (for the log's
/// metadata) and how to serve the live view.
fn spawn_recorder(
    external: Option<&ExternalController>,
    pargs: &ProcessArgs,
    live: Option<LiveView>,
) -> Result<Child> {
    let exe = std::env::current_exe().context("locating the npd binary")?;
    let mut c = Command::new(exe);
    c.arg("recorder")
        .args(pargs.to_args())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit());
    if let Some(e) = external {
        c.env(
            npd_recorder::process::CONTROLLER_COMMAND_ENV,
            e.command.join(" "),
        );
    }
    if let Some(live) = live {
        c.env(npd_recorder::live::LIVE_ENV, live.addr)
            .env(npd_recorder::live::LIVE_RATE_ENV, live.rate_hz.to_string());
        if !live.announce {
            c.env(npd_recorder::live::LIVE_QUIET_ENV, "1");
        }
    }
    c.spawn().context("starting the recorder process")
}

fn render(s: &RunSummary) -> String {
    let mut o = format!(
        "run {} ({} mode): {} of {} steps, {} deadline misses, {} torques rejected, {} steps recorded{}\n",
        s.run_id,
        s.mode,
        s.steps_run,
        s.steps_planned,
        s.deadline_misses,
        s.torques_rejected,
        s.recorded_steps,
        if s.recorder_gaps > 0 {
            format!(", {} MISSING from the log", s.recorder_gaps)
        } else {
            String::new()
        }
    );
    o += &format!(
        "log: {}   {:.0} steps/s   SCHED_FIFO plant/controller: {}/{}   peak RSS: {}\n\n",
        s.mcap.display(),
        s.steps_per_second,
        s.fifo[0],
        s.fifo[1],
        s.peak_rss_bytes
            .iter()
            .map(|(k, v)| format!("{k} {:.1} MB", *v as f64 / 1e6))
            .collect::<Vec<_>>()
            .join(", ")
    );
    if s.deadline_misses > 0 {
        let causes: Vec<String> = s
            .miss_causes
            .iter()
            .filter(|(_, n)| **n > 0)
            .map(|(c, n)| format!("{c} {n}"))
            .collect();
        o += &format!("deadline misses by cause: {}\n", causes.join(", "));
    }
    if s.torques_rejected > 0 || s.duplicate_answers > 0 {
        let causes: Vec<String> = s
            .rejection_causes
            .iter()
            .filter(|(_, n)| **n > 0)
            .map(|(c, n)| format!("{c} {n}"))
            .collect();
        o += &format!(
            "torques rejected by cause: {}; duplicate answers dropped: {}\n",
            if causes.is_empty() {
                "none".to_owned()
            } else {
                causes.join(", ")
            },
            s.duplicate_answers
        );
    }
    if s.late_wakeups > 0 {
        let causes: Vec<String> = s
            .wakeup_causes
            .iter()
            .filter(|(_, n)| **n > 0)
            .map(|(c, n)| format!("{c} {n}"))
            .collect();
        o += &format!(
            "plant wake-ups later than the torque budget: {} ({})\n",
            s.late_wakeups,
            causes.join(", ")
        );
    }
    if let (Some(cmd), Some(status)) = (&s.controller_command, s.process_status[1]) {
        o += &format!(
            "external controller `{}`: exit status {status}\n",
            cmd.join(" ")
        );
    } else if let Some(cmd) = &s.controller_command {
        o += &format!(
            "external controller `{}`: killed by a signal\n",
            cmd.join(" ")
        );
    }
    for f in &s.faults {
        o += &format!("FAULT: {f}\n");
    }
    for n in &s.notes {
        o += &format!("{n}\n");
    }
    if !s.faults.is_empty() || !s.notes.is_empty() {
        o += "\n";
    }
    o += &s.metrics.table();
    o += "\n";
    o += &latency_table(&s.latency);
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    fn misses(steps: std::ops::Range<u64>) -> Vec<MissRecord> {
        steps
            .map(|step| MissRecord {
                step,
                publish_mono_ns: step * 1_000_000,
                plant_late_ns: 0,
                answer: None,
                wrong_answers: 0,
                earlier_answers: 0,
            })
            .collect()
    }

    #[test]
    fn a_trip_is_the_machines_only_when_none_of_its_misses_is_the_controllers() {
        // Two trips with W = 3: at step 12 (misses 10-12) and at 22 (20-22).
        let m: Vec<MissRecord> = misses(10..13).into_iter().chain(misses(20..23)).collect();
        let machine = [
            MissCause::Machine,
            MissCause::Preempted,
            MissCause::StateLate,
        ];
        let mut c: Vec<MissCause> = machine.iter().chain(&machine).copied().collect();
        assert_eq!(machine_trips(&[12, 22], &m, &c, 3).0, 2);
        // One silent miss in the second trip makes it the controller's.
        c[4] = MissCause::ControllerSilent;
        assert_eq!(machine_trips(&[12, 22], &m, &c, 3).0, 1);
        // A miss before the W that tripped it does not count.
        assert_eq!(machine_trips(&[12], &m, &c, 2).0, 1);
        // A trip whose misses were not all kept is not exonerated.
        assert_eq!(machine_trips(&[30], &m, &c, 3).0, 0);
    }
}
