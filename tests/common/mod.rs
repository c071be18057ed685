//! Helpers shared by the end-to-end tests: the `npd` binary, the repository's
//! configs, and commands that return their output.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub mod cdr;
pub mod wire;

/// The `npd` binary under test.
pub fn npd() -> Command {
    Command::new(env!("CARGO_BIN_EXE_npd"))
}

/// A file in configs/.
pub fn config(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("configs")
        .join(name)
}

/// Runs `npd ARGS`, returning its output.
pub fn run(args: &[&str]) -> Output {
    npd().args(args).output().expect("npd starts")
}

/// stdout as text.
pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// stderr as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Writes `text` as a config file in `dir` and returns its path.
pub fn write_config(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// `configs/ur5-npd.toml` in `dir`, its URDF path made absolute and its
/// run `duration_s` long (the debug-build tests keep them short).
pub fn ur5_config(dir: &Path, duration_s: f64) -> PathBuf {
    let urdf = config("robots/ur5.urdf");
    let text = std::fs::read_to_string(config("ur5-npd.toml"))
        .unwrap()
        .replace("duration_s = 3.0", &format!("duration_s = {duration_s:?}"))
        .replace(
            "\"robots/ur5.urdf\"",
            &format!("{:?}", urdf.to_str().unwrap()),
        );
    write_config(dir, "ur5-npd.toml", &text)
}

/// The paper's NPD config as text, for tests that alter one line.
pub fn paper_npd_text() -> String {
    std::fs::read_to_string(config("paper-npd.toml")).unwrap()
}

/// A paper config with extra `[runtime]` settings, written into `dir`.
pub fn config_with_runtime(dir: &Path, paper: &str, runtime: &str) -> PathBuf {
    let text = std::fs::read_to_string(config(paper)).unwrap();
    write_config(dir, paper, &format!("{text}\n[runtime]\n{runtime}\n"))
}

/// Runs `npd run CONFIG --out DIR --json EXTRA…` and returns (exit code, summary JSON).
pub fn npd_run(config: &Path, out: &Path, extra: &[&str]) -> (i32, serde_json::Value, String) {
    let mut args = vec![
        "run",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--json",
    ];
    args.extend_from_slice(extra);
    let o = run(&args);
    let code = o.status.code().unwrap_or(-1);
    let v = serde_json::from_str(&stdout(&o)).unwrap_or(serde_json::Value::Null);
    (code, v, stderr(&o))
}

/// Asserts that a run under the default runs root (/tmp/npd-rt) left
/// nothing behind: no shared-memory file with its prefix, no iceoryx2 root,
/// no process with its id on the command line. A test that sets
/// `NPD_RUNS_ROOT` must use [`assert_run_left_nothing_in`]: this one would
/// look for the iceoryx2 root in the wrong place and could not fail.
pub fn assert_run_left_nothing(run_id: &str) {
    assert_left_nothing(run_id, Path::new(npd_protocol::services::RUNS_ROOT));
}

/// Like [`assert_run_left_nothing`], for a run made with
/// `NPD_RUNS_ROOT=runs_root`. The runs root itself must exist (npd makes it
/// and leaves it), so a root the run never used is caught, not passed.
pub fn assert_run_left_nothing_in(run_id: &str, runs_root: &Path) {
    assert!(
        runs_root.is_dir(),
        "{} is not the runs root of {run_id}: no such directory",
        runs_root.display()
    );
    assert_left_nothing(run_id, runs_root);
}

/// The shared-memory files of run `run_id` (in /dev/shm).
pub fn shm_files(run_id: &str) -> Vec<PathBuf> {
    let prefix = format!("npd_{run_id}_");
    std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        .map(|e| e.path())
        .collect()
}

fn assert_left_nothing(run_id: &str, runs_root: &Path) {
    let left = shm_files(run_id);
    assert!(left.is_empty(), "shared memory left behind: {left:?}");
    assert!(
        !runs_root.join(run_id).exists(),
        "iceoryx2 root of {run_id} left behind in {}",
        runs_root.display()
    );
    assert!(
        processes_with(run_id).is_empty(),
        "stray processes of {run_id}"
    );
}

/// Pids of live, non-zombie processes other than this one for which
/// `file` of /proc/PID (e.g. `cmdline`, `environ`) satisfies `pred`.
fn live_pids_where(file: &str, pred: impl Fn(&[u8]) -> bool) -> Vec<u32> {
    let me = std::process::id();
    std::fs::read_dir("/proc")
        .unwrap()
        .flatten()
        .filter_map(|e| e.file_name().to_string_lossy().parse::<u32>().ok())
        .filter(|&pid| pid != me)
        .filter(|pid| {
            let bytes = std::fs::read(format!("/proc/{pid}/{file}")).unwrap_or_default();
            let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
            // Zombies are reaped by their parent; they hold nothing.
            let zombie = stat
                .rsplit(')')
                .next()
                .is_some_and(|s| s.trim_start().starts_with('Z'));
            !zombie && pred(&bytes)
        })
        .collect()
}

/// Pids of live processes whose command line contains `needle`.
pub fn processes_with(needle: &str) -> Vec<u32> {
    live_pids_where("cmdline", |cmd| {
        String::from_utf8_lossy(cmd).contains(needle)
    })
}

/// The trajectory recorded in `DIR/run.mcap`, with the config it ran.
pub fn recorded(
    out: &Path,
) -> (
    npd_log::run_log::RunLog,
    npd_model::Trajectory,
    npd_model::Config,
) {
    let path = out.join("run.mcap");
    let log = npd_log::run_log::read_log(&path).unwrap();
    let cfg = log.config(&path).unwrap();
    let traj = log.trajectory(&cfg);
    (log, traj, cfg)
}

/// The bits of each value, for comparisons bit for bit.
pub fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Asserts two trajectories are equal bit for bit in q, q̇, τ_cmd and τ.
pub fn assert_bitwise_equal(a: &npd_model::Trajectory, b: &npd_model::Trajectory) {
    assert_eq!(a.steps.len(), b.steps.len(), "number of steps");
    for (x, y) in a.steps.iter().zip(&b.steps) {
        let bits = |v: npd_model::JointVec| bits(&v);
        assert_eq!(x.k, y.k);
        assert_eq!(bits(x.q), bits(y.q), "q at step {}", x.k);
        assert_eq!(bits(x.dq), bits(y.dq), "dq at step {}", x.k);
        assert_eq!(bits(x.tau_cmd), bits(y.tau_cmd), "tau_cmd at step {}", x.k);
        assert_eq!(bits(x.tau), bits(y.tau), "tau at step {}", x.k);
        assert_eq!(x.t.to_bits(), y.t.to_bits(), "t at step {}", x.k);
    }
}

/// Pid of the `npd ROLE … --run-id RUN` process, once it runs.
pub fn role_pid(role: &str, run_id: &str) -> Option<u32> {
    std::fs::read_dir("/proc").ok()?.flatten().find_map(|e| {
        let pid: u32 = e.file_name().to_string_lossy().parse().ok()?;
        let cmd = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
        let cmd = String::from_utf8_lossy(&cmd);
        (cmd.contains(&format!("\0{role}\0")) && cmd.contains(&format!("\0{run_id}\0")))
            .then_some(pid)
    })
}

/// Starts `npd run CONFIG --run-id ID --out DIR --json EXTRA…` in the background.
pub fn spawn_run(config: &Path, run_id: &str, out: &Path, extra: &[&str]) -> std::process::Child {
    npd()
        .args([
            "run",
            config.to_str().unwrap(),
            "--run-id",
            run_id,
            "--json",
            "--out",
        ])
        .arg(out)
        .args(extra)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap()
}

/// Waits (up to 30 s) until the log in `out` holds completed steps, so the
/// loop has really stepped (all three processes are connected: the plant
/// steps only then), and returns how many steps the log held. A plant that
/// ends with nothing logged fails at once. A fixed sleep
/// after the processes appear does not tell that: a slow start-up or a stall
/// of the VM can keep the first step back for longer than the sleep. The
/// recorder completes a chunk every 256 KiB (about 400 steps) or second.
pub fn wait_for_logged_steps(run_id: &str, out: &Path) -> u64 {
    let start = std::time::Instant::now();
    let mut tail = npd_log::tail::LogTail::new(&out.join("run.mcap"));
    let (mut seen, mut plant_seen) = (0u64, false);
    loop {
        let plant = role_pid("plant", run_id).is_some();
        if let Ok(u) = tail.poll() {
            seen += u.timings.len() as u64;
        }
        if seen > 0 {
            return seen;
        }
        // A run that failed at start-up (a peer that did not start in time
        // on an overloaded machine) is said as such, not waited on.
        assert!(
            !(plant_seen && !plant && seen == 0),
            "the plant of {run_id} ended before its log held a step"
        );
        plant_seen |= plant;
        assert!(
            start.elapsed().as_secs() < 30,
            "the loop of {run_id} logged no step in 30 s (plant seen: {plant_seen})"
        );
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
}

/// Waits until the loop of `run_id` has logged steps (see
/// [`wait_for_logged_steps`]), then `after` more, then sends `sig` to the
/// process of `role`. Returns the number of steps the log held before the
/// signal: those were stepped, and written, before it.
pub fn kill_role_after(
    role: &str,
    run_id: &str,
    out: &Path,
    after: std::time::Duration,
    sig: i32,
) -> u64 {
    let seen = wait_for_logged_steps(run_id, out);
    std::thread::sleep(after);
    let pid = role_pid(role, run_id).unwrap_or_else(|| panic!("no {role} process"));
    unsafe { libc::kill(pid as i32, sig) };
    seen
}

/// Waits for a background `npd run` and returns (exit code, summary, stderr).
pub fn finish_run(child: std::process::Child) -> (i32, serde_json::Value, String) {
    let o = child.wait_with_output().unwrap();
    let v = serde_json::from_slice(&o.stdout).unwrap_or(serde_json::Value::Null);
    (
        o.status.code().unwrap_or(-1),
        v,
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// Pids of live processes started for run `run_id` by `npd run
/// --controller-cmd` (external controllers have the id in their environment,
/// not on their command line).
pub fn processes_with_run_env(run_id: &str) -> Vec<u32> {
    let needle = format!("NPD_RUN_ID={run_id}");
    live_pids_where("environ", |env| {
        env.split(|b| *b == 0).any(|v| v == needle.as_bytes())
    })
}

/// The repository's Python environment (python/setup-venv.sh makes it under
/// target/ on first use, with python/requirements.txt): its `bin` directory.
pub fn python_venv_bin() -> PathBuf {
    static BIN: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    BIN.get_or_init(|| {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let o = Command::new("bash")
            .arg(root.join("python/setup-venv.sh"))
            .output()
            .expect("bash runs");
        assert!(
            o.status.success(),
            "python/setup-venv.sh failed: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let python = PathBuf::from(String::from_utf8(o.stdout).unwrap().trim());
        python.parent().unwrap().to_owned()
    })
    .clone()
}

/// PATH with the Python environment first, so `python3` in a
/// `--controller-cmd` finds iceoryx2.
pub fn path_with_venv() -> std::ffi::OsString {
    let mut dirs = vec![python_venv_bin()];
    dirs.extend(std::env::split_paths(
        &std::env::var_os("PATH").unwrap_or_default(),
    ));
    std::env::join_paths(dirs).unwrap()
}

/// Builds examples/pid_gravity.rs (a no-op when it is up to date) and
/// returns its path: examples sit beside the test binaries' deps/ directory.
pub fn pid_example() -> PathBuf {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let o = Command::new(cargo)
        .args(["build", "--offline", "--example", "pid_gravity"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().unwrap().parent().unwrap();
    dir.join("examples/pid_gravity")
}

/// One realtime loop at a time within a test binary: each is four
/// processes (the spinning wake-ups keep CPUs busy) on a 2-core machine,
/// and two at once starve each other (a warm-up that never gets its
/// answers in a row, a recorder that lags).
pub fn one_realtime_run_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// The chunks of a finished log up to the start of chunk `keep`, then the
/// placeholder header of a chunk never finished: what a killed recorder leaves.
pub fn tear(bytes: &[u8], keep: usize) -> Vec<u8> {
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    let end = summary.chunk_indexes[keep].chunk_start_offset as usize;
    let mut out = bytes[..end].to_vec();
    out.push(0x06);
    out.extend_from_slice(&[0xff; 8]);
    out.extend_from_slice(&[0u8; 40]);
    out
}

/// The plant's `plant-summary.json` of the run whose output directory is `out`.
pub fn plant_summary(out: &Path) -> serde_json::Value {
    use npd_protocol::run_dir::{Process, RunDir};
    let path = RunDir::new(out).summary(Process::Plant);
    serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap()
}
