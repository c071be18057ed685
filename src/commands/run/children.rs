//! The children of a run: npd's own processes, the user's controller
//! program (its environment, CPU and priority, its output), signals to
//! them and their process groups, and the run directory's lock.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use npd_nodes::args::ProcessArgs;
use npd_protocol::RunId;
use npd_protocol::names::env;
use npd_protocol::run_dir::RunDir;
use npd_protocol::services;

use super::args::RunArgs;

pub(super) fn spawn(role: &str, pargs: &ProcessArgs) -> Result<Child> {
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
    pub(super) log: PathBuf,
    /// `[runtime] controller_cpu` and `external_fifo_priority`, in realtime mode.
    rt: npd_realtime::rt::ChildRealtime,
    /// SCHED_FIFO was granted to the last program started.
    pub(super) fifo: std::cell::Cell<bool>,
}

impl ExternalController {
    /// From `--controller-cmd` or `[controller] command`, or `None` for
    /// npd's own controller. Checks that the program exists and may run: if
    /// not, a [`npd_model::ConfigError`] (exit status 2) naming the source.
    pub fn from_args(
        args: &RunArgs,
        cfg: &npd_model::Config,
        run_id: &RunId,
    ) -> Result<Option<ExternalController>> {
        let (command, source, field) = match &args.controller_cmd {
            Some(line) => (
                Some(split_command(line)?),
                PathBuf::from("--controller-cmd"),
                "program",
            ),
            None => (
                npd_model::config::external_command(&args.config)?,
                args.config.clone(),
                "controller.command",
            ),
        };
        let Some(command) = command else {
            return Ok(None);
        };
        find_program(&command[0]).map_err(|message| npd_model::ConfigError::Invalid {
            path: source,
            field: field.into(),
            message,
        })?;
        let abs = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_owned());
        let config = std::fs::canonicalize(&args.config).unwrap_or_else(|_| abs(&args.config));
        let mut env = vec![
            (env::RUN_ID, run_id.to_string()),
            (
                env::RUNS_ROOT,
                abs(&services::runs_root()).display().to_string(),
            ),
            (env::CONFIG, config.display().to_string()),
            (env::OUT, abs(&args.out).display().to_string()),
            (env::MODE, cfg.runtime.mode.name().into()),
            (env::RATE_HZ, format!("{}", cfg.loop_.rate_hz)),
            (env::DURATION_S, format!("{}", cfg.loop_.duration_s)),
            (env::WAKE, cfg.runtime.wake.name().into()),
            (
                env::PROTOCOL_VERSION,
                npd_protocol::wire::PROTOCOL_VERSION.to_string(),
            ),
            // Python's prints reach the terminal as they happen, not at exit.
            ("PYTHONUNBUFFERED", "1".into()),
        ];
        if args.allow_fault_injection {
            env.push((env::ALLOW_FAULT_INJECTION, "1".into()));
        }
        let realtime = cfg.runtime.mode == npd_model::config::Mode::Realtime;
        let rt = npd_realtime::rt::ChildRealtime {
            cpu: cfg.runtime.controller_cpu.filter(|_| realtime),
            fifo_priority: cfg.runtime.external_fifo_priority.filter(|_| realtime),
        };
        Ok(Some(ExternalController {
            command,
            env,
            log: RunDir::new(&args.out).controller_log(),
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
        if rt != npd_realtime::rt::ChildRealtime::default() {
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
            .map_err(|e| npd_model::ConfigError::Invalid {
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
pub fn split_command(line: &str) -> Result<Vec<String>, npd_model::ConfigError> {
    shlex::split(line)
        .filter(|w| !w.is_empty())
        .ok_or_else(|| npd_model::ConfigError::Invalid {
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

pub(super) fn signal_child(c: &Child, sig: i32) {
    // SAFETY: plain kill(2) on our own child's pid.
    unsafe { libc::kill(c.id() as libc::pid_t, sig) };
}

/// Sends `sig` to the process group led by `c` (an external controller,
/// started as its group's leader).
pub(super) fn signal_group(c: &Child, sig: i32) {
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
pub(super) fn end_group(pgid: u32) -> usize {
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
/// Returns its status, and whether it had to be killed.
pub(super) fn wait_with_timeout(
    c: &mut Child,
    timeout: Duration,
    group: bool,
) -> Result<(ExitStatus, bool)> {
    let end = Instant::now() + timeout;
    loop {
        if let Some(s) = c.try_wait()? {
            return Ok((s, false));
        }
        if Instant::now() > end {
            if group {
                signal_group(c, libc::SIGKILL);
            }
            let _ = c.kill();
            return Ok((c.wait()?, true));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// `DIR/.npd-run.lock`, locked (flock) for as long as a run writes into DIR:
/// a second run given the same `--out` would remove and overwrite the
/// first one's log, so it is refused (exit 2) instead. The lock goes with
/// the process, so a crashed run leaves none behind (the empty file stays).
pub(super) struct OutDirLock(#[allow(dead_code)] std::fs::File);

impl OutDirLock {
    pub(super) fn take(dir: &Path) -> Result<OutDirLock> {
        use std::io::{Read, Seek, Write};
        let path = npd_protocol::run_dir::RunDir::new(dir).lock();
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
                return Err(npd_model::ConfigError::Invalid {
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

/// npd's own controller, or the user's program.
pub(super) fn spawn_controller(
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
pub(super) struct LiveView<'a> {
    pub(super) addr: &'a str,
    pub(super) rate_hz: f64,
    /// Whether the recorder says where it serves.
    pub(super) announce: bool,
}

/// The recorder, told which external controller ran (for the log's
/// metadata) and how to serve the live view.
pub(super) fn spawn_recorder(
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
            npd_nodes::recorder::CONTROLLER_COMMAND_ENV,
            e.command.join(" "),
        );
    }
    if let Some(live) = live {
        c.env(npd_nodes::live::LIVE_ENV, live.addr)
            .env(npd_nodes::live::LIVE_RATE_ENV, live.rate_hz.to_string());
        if !live.announce {
            c.env(npd_nodes::live::LIVE_QUIET_ENV, "1");
        }
    }
    c.spawn().context("starting the recorder process")
}
