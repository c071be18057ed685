//! A controller of the user's in the loop: `npd run --controller-cmd` and
//! `[controller] kind = "external"`, with the Python package python/npd_rt.
//! The Python environment comes from python/setup-venv.sh (made under
//! target/ on first use), so a fresh clone needs nothing by hand.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::*;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// `npd ARGS` with the Python environment's `python3` first on PATH.
fn npd_py() -> Command {
    let mut c = npd();
    c.env("PATH", path_with_venv()).current_dir(root());
    c
}

/// `npd run CONFIG --run-id ID --out DIR --json EXTRA…` → (code, summary, stderr).
fn run_external(
    config: &Path,
    run_id: &str,
    out: &Path,
    extra: &[&str],
) -> (i32, serde_json::Value, String) {
    let o = npd_py()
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
        .output()
        .unwrap();
    let v = serde_json::from_slice(&o.stdout).unwrap_or(serde_json::Value::Null);
    (o.status.code().unwrap_or(-1), v, stderr(&o))
}

/// Nothing of the run is left: files, npd processes, the external controller.
fn assert_nothing_left(run_id: &str) {
    assert_run_left_nothing(run_id);
    assert!(
        processes_with_run_env(run_id).is_empty(),
        "the external controller of {run_id} is still running"
    );
}

fn misbehave(mode: &str, n: u64) -> String {
    format!(
        "python3 {} {mode} {n}",
        root().join("tests/controllers/misbehave.py").display()
    )
}

#[test]
fn python_wire_types_have_the_rust_layouts() {
    let python = python_venv_bin().join("python3");
    let o = Command::new(python)
        .args(["-m", "npd_rt.wire"])
        .current_dir(root().join("python"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let py: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let real = common::wire::real_layouts();
    assert_eq!(py.as_object().unwrap().len(), real.len(), "{py}");
    for (name, (size, fields)) in &real {
        let p = &py[*name];
        assert_eq!(p[0].as_u64(), Some(*size as u64), "size of {name}: {p}");
        let pf: Vec<(String, u64, u64)> = p[1]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| {
                (
                    f[0].as_str().unwrap().to_owned(),
                    f[1].as_u64().unwrap(),
                    f[2].as_u64().unwrap(),
                )
            })
            .collect();
        let rf: Vec<(String, u64, u64)> = fields
            .iter()
            .map(|(n, o, s)| (n.to_string(), *o as u64, *s as u64))
            .collect();
        assert_eq!(pf, rf, "fields of {name} in python/npd_rt/wire.py");
    }
}

#[test]
fn python_names_are_the_rust_ones() {
    use npd_protocol::names::env;
    use npd_protocol::services;
    let o = Command::new(python_venv_bin().join("python3"))
        .args([
            "-c",
            "import json, npd_rt.names as n; print(json.dumps(n._names()))",
        ])
        .current_dir(root().join("python"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let py: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    // Every variable the package reads is one npd run sets, under the same name.
    let py_env = py["env"].as_object().unwrap();
    assert!(py_env.len() >= 9, "{py}");
    for (key, value) in py_env {
        let name = value.as_str().unwrap();
        assert!(
            env::ALL.contains(&name),
            "npd_rt.names.ENV_{key} = {name} is not in names::env"
        );
        assert_eq!(name, format!("NPD_{key}"), "ENV_{key}");
    }
    assert_eq!(py["runs_root"], services::RUNS_ROOT);
    let run = npd_protocol::RunId::new("RUN").unwrap();
    assert_eq!(py["shm_prefix"], services::shm_prefix(&run));
    let n = services::ServiceNames::of(&run).unwrap();
    let rust: Vec<&str> = [
        &n.state,
        &n.torque,
        &n.step,
        &n.events,
        &n.state_ready,
        &n.torque_ready,
    ]
    .iter()
    .map(|s| s.as_str())
    .collect();
    assert_eq!(py["services"], serde_json::json!(rust));
    assert_eq!(py["node_controller"], npd_protocol::names::node::CONTROLLER);
}

#[test]
fn python_pd_in_lockstep_reproduces_npd_sim_and_the_log_knows_it_was_external() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let run_id = format!("extls{}", std::process::id());
    let cfg_path = config("paper-pd.toml");
    let (code, v, err) = run_external(
        &cfg_path,
        &run_id,
        &out,
        &[
            "--mode",
            "lockstep",
            "--controller-cmd",
            "python3 python/examples/pd_gravity.py",
        ],
    );
    assert_eq!(code, 0, "{err}\n{v}");
    assert_eq!(v["process_status"][1], 0, "controller's exit status: {v}");
    assert_eq!(
        v["controller_command"],
        serde_json::json!(["python3", "python/examples/pd_gravity.py"])
    );
    assert!(err.contains("[controller] pd_gravity: run "), "{err}");
    let log = std::fs::read_to_string(out.join("controller.log")).unwrap();
    assert!(log.contains("answered 2000 states"), "{log}");
    assert_nothing_left(&run_id);

    // Independent reference: the in-process simulation of the same config
    // with the Rust PD law.
    let (rlog, traj, cfg) = recorded(&out);
    let sim = npd_sim::simulate(&cfg).unwrap();
    assert_eq!(traj.steps.len(), 2000);
    assert_eq!(sim.steps.len(), 2000);
    let mut worst = 0.0_f64;
    for (a, b) in traj.steps.iter().zip(&sim.steps) {
        assert_eq!(a.k, b.k);
        for j in 0..2 {
            let d = (a.q[j] - b.q[j]).abs().max((a.dq[j] - b.dq[j]).abs());
            assert!(d <= 1e-9, "step {} joint {j}: |Δ| = {d:e}", a.k);
            worst = worst.max(d);
        }
    }
    // The arm did move to the target, so agreement is not trivial.
    let last = traj.steps.last().unwrap();
    assert!((last.q[0] - 1.0).abs() < 0.05 && (last.q[1] - 1.5).abs() < 0.05);
    eprintln!("largest |Δq|, |Δq̇| against npd sim: {worst:e}");
    assert_eq!(
        rlog.metadata["controller_command"],
        "python3 python/examples/pd_gravity.py"
    );
    assert_eq!(rlog.metadata["controller"], "external");

    // --verify cannot re-run a program of the user's, and says so.
    let mcap = out.join("run.mcap");
    let o = run(&["replay", mcap.to_str().unwrap(), "--verify"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains(
            "external program (python3 python/examples/pd_gravity.py); npd cannot re-run it"
        ),
        "{}",
        stderr(&o)
    );
    // --resim still checks the plant against the recorded commands.
    let o = run(&["replay", mcap.to_str().unwrap(), "--resim", "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["plant_reproduces_log"], true);
    assert!(
        r["closed_loop_not_compared"]
            .as_str()
            .unwrap()
            .contains("external program")
    );
    // Not compared is neither identical nor different.
    assert_eq!(r["closed_loop_identical"], serde_json::Value::Null, "{r}");
    assert_eq!(
        r["max_abs_q_difference_rad"],
        serde_json::Value::Null,
        "{r}"
    );
}

#[test]
fn python_realtime_run_at_1_khz_records_every_step() {
    let dir = tempfile::tempdir().unwrap();
    let run_id = format!("extrt{}", std::process::id());
    let (code, v, err) = run_external(
        &config("paper-pd.toml"),
        &run_id,
        dir.path(),
        &[
            "--mode",
            "realtime",
            "--controller-cmd",
            "python3 python/examples/pd_gravity.py",
        ],
    );
    // A stall of the VM may cost deadline misses (even a watchdog trip,
    // exit 3); it must not cost a step of the log.
    assert!(code == 0 || code == 3, "exit {code}: {err}\n{v}");
    assert_eq!(v["steps_run"], 2000, "{v}");
    assert_eq!(v["recorded_steps"], 2000, "{v}");
    assert_eq!(v["recording_complete"], true, "{v}");
    assert_eq!(v["process_status"][1], 0, "{v}");
    // Every step was answered in time or counted as a miss: nothing else.
    let rtt = v["latency"]
        .as_array()
        .unwrap()
        .iter()
        .find(|l| l["name"] == "plant_round_trip")
        .unwrap_or_else(|| panic!("no round trip histogram: {v}"));
    let answered = rtt["count"].as_u64().unwrap();
    let misses = v["deadline_misses"].as_u64().unwrap();
    assert!(answered > 0, "{v}");
    assert_eq!(answered + misses, 2000, "{v}");
    assert_nothing_left(&run_id);
}

#[test]
fn a_program_that_cannot_start_is_one_line_and_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    for (n, cmd, says) in [
        (
            0,
            "no-such-controller-npd --fast",
            "\"no-such-controller-npd\" not found on PATH",
        ),
        (1, "./python", "./python is not an executable file"),
        (
            2,
            "./nowhere/ctl",
            "./nowhere/ctl: No such file or directory",
        ),
        (3, "python3 'unclosed", "unclosed quote"),
    ] {
        let run_id = format!("extbad{n}x{}", std::process::id());
        let (code, _, err) = run_external(
            &config("paper-pd.toml"),
            &run_id,
            dir.path(),
            &["--controller-cmd", cmd],
        );
        assert_eq!(code, 2, "{cmd}: {err}");
        assert!(err.contains(says), "{cmd}: {err:?}");
        assert_eq!(
            err.trim_end().lines().count(),
            1,
            "{cmd}: one line: {err:?}"
        );
        assert!(!dir.path().join("run.mcap").exists(), "{cmd}: nothing ran");
        assert_nothing_left(&run_id);
    }
    // The same from the config.
    let text = paper_pd_with_controller("kind = \"external\"\ncommand = []\n");
    let cfg = write_config(dir.path(), "empty.toml", &text);
    let (code, _, err) = run_external(&cfg, "extbadcfg", dir.path(), &[]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("controller.command: must name a program"),
        "{err}"
    );
    // Commands that run a built-in law in-process refuse an external one.
    let cfg = write_config(
        dir.path(),
        "ext.toml",
        &paper_pd_with_controller("kind = \"external\"\ncommand = [\"python3\", \"x.py\"]\n"),
    );
    let o = run(&["sim", cfg.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("which npd sim cannot run"),
        "{}",
        stderr(&o)
    );
}

/// paper-pd.toml with its `[controller]` table replaced by `body`.
fn paper_pd_with_controller(body: &str) -> String {
    let text = std::fs::read_to_string(config("paper-pd.toml")).unwrap();
    let start = text.find("[controller]").unwrap();
    let end = text.find("[loop]").unwrap();
    format!("{}[controller]\n{body}\n{}", &text[..start], &text[end..])
}

#[test]
fn kind_external_runs_its_command_with_the_runs_coordinates() {
    let dir = tempfile::tempdir().unwrap();
    let run_id = format!("extenv{}", std::process::id());
    let script = root().join("tests/controllers/misbehave.py");
    write_config(
        dir.path(),
        "ext.toml",
        &paper_pd_with_controller(&format!(
            "kind = \"external\"\ncommand = [\"python3\", \"{}\", \"well\"]\n",
            script.display()
        )),
    );
    // Relative config and output paths: the program gets absolute ones.
    let o = npd_py()
        .current_dir(dir.path())
        .args([
            "run", "ext.toml", "--run-id", &run_id, "--out", "out", "--json",
        ])
        .args(["--mode", "lockstep", "--duration", "0.2", "--rate", "500"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let log = std::fs::read_to_string(dir.path().join("out/controller.log")).unwrap();
    let env_line = log.lines().find_map(|l| l.strip_prefix("env ")).unwrap();
    let env: serde_json::Value = serde_json::from_str(env_line).unwrap();
    let here = std::fs::canonicalize(dir.path()).unwrap();
    assert_eq!(env["NPD_RUN_ID"], run_id.as_str());
    assert_eq!(env["NPD_CONFIG"], here.join("ext.toml").to_str().unwrap());
    assert_eq!(
        PathBuf::from(env["NPD_OUT"].as_str().unwrap()),
        std::path::absolute(dir.path().join("out")).unwrap()
    );
    assert_eq!(env["NPD_MODE"], "lockstep");
    assert_eq!(env["NPD_RATE_HZ"], "500");
    assert_eq!(env["NPD_RUNS_ROOT"], "/tmp/npd-rt");
    assert_eq!(env["NPD_PROTOCOL_VERSION"], "2", "protocol v2");
    assert!(log.contains("answered 100, ended by last_step"), "{log}");
    assert!(
        stderr(&o).contains("[controller] answered 100"),
        "{}",
        stderr(&o)
    );
    assert_nothing_left(&run_id);
}

#[test]
fn an_external_controller_that_dies_is_a_controller_fault() {
    let dir = tempfile::tempdir().unwrap();
    let run_id = format!("extdie{}", std::process::id());
    let (code, v, err) = run_external(
        &config("paper-pd.toml"),
        &run_id,
        dir.path(),
        &[
            "--duration",
            "0.5",
            "--controller-cmd",
            &misbehave("die", 100),
        ],
    );
    assert_eq!(code, 3, "{err}\n{v}");
    assert_eq!(v["process_status"][1], 7, "{v}");
    assert!(
        !v["controller_lost_at"].as_array().unwrap().is_empty(),
        "{v}"
    );
    assert_eq!(v["recorded_steps"], 500, "{v}");
    let faults = v["faults"].to_string();
    assert!(
        faults.contains("the external controller failed with status 7"),
        "{faults}"
    );
    assert_nothing_left(&run_id);
}

#[test]
fn an_external_controller_that_sends_nan_gets_its_torques_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let run_id = format!("extnan{}", std::process::id());
    let (code, v, err) = run_external(
        &config("paper-pd.toml"),
        &run_id,
        dir.path(),
        &[
            "--mode",
            "lockstep",
            "--duration",
            "0.3",
            "--controller-cmd",
            &misbehave("nan", 100),
        ],
    );
    assert_eq!(code, 3, "{err}\n{v}");
    assert_eq!(v["torques_rejected"], 200, "{v}");
    assert_eq!(v["safe_action_steps"], 200, "{v}");
    assert_eq!(v["process_status"][1], 0, "{v}");
    assert_nothing_left(&run_id);
}

#[test]
fn an_external_controller_that_hangs_is_lost_then_killed() {
    let dir = tempfile::tempdir().unwrap();
    let run_id = format!("exthang{}", std::process::id());
    let (code, v, err) = run_external(
        &config("paper-pd.toml"),
        &run_id,
        dir.path(),
        &[
            "--duration",
            "0.5",
            "--controller-cmd",
            &misbehave("hang", 100),
        ],
    );
    assert_eq!(code, 3, "{err}\n{v}");
    assert!(
        !v["controller_lost_at"].as_array().unwrap().is_empty(),
        "{v}"
    );
    assert_eq!(v["recorded_steps"], 500, "{v}");
    // It never exits by itself: npd run kills it after the run, 1 s after
    // the plant's end, not 5: the plant's watchdog held it for lost then.
    assert!(v["process_status"][1].is_null(), "killed by a signal: {v}");
    let plant = common::plant_summary(dir.path());
    assert_eq!(
        plant["controller_lost_at_end"], true,
        "lost at {}, resumed at {}",
        plant["controller_lost_at"], plant["controller_resumed_at"]
    );
    let notes = v["notes"].to_string();
    assert!(
        notes.contains("did not end within 1 s of the plant's end and was killed"),
        "{notes}"
    );
    assert_nothing_left(&run_id);
}

/// Live (not zombie) processes whose process group is `pgid`, from /proc.
fn group_members(pgid: u32) -> Vec<u32> {
    std::fs::read_dir("/proc")
        .unwrap()
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
        .filter(|pid| {
            let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
            let f: Vec<&str> = stat
                .rsplit_once(')')
                .map_or("", |(_, r)| r)
                .split_whitespace()
                .collect();
            f.len() > 2 && f[0] != "Z" && f[2] == pgid.to_string()
        })
        .collect()
}

#[test]
fn a_wrapped_external_controller_that_hangs_is_ended_with_its_whole_process_group() {
    let dir = tempfile::tempdir().unwrap();
    let run_id = format!("extwrap{}", std::process::id());
    // A wrapper that starts the real controller and waits for it: killing
    // the wrapper alone would leave the hung Python process running.
    let cmd = format!("sh -c '{} & wait'", misbehave("hang", 100));
    let (code, v, err) = run_external(
        &config("paper-pd.toml"),
        &run_id,
        dir.path(),
        &["--duration", "0.5", "--controller-cmd", &cmd],
    );
    // As for a hung controller started directly: a controller fault.
    assert_eq!(code, 3, "{err}\n{v}");
    assert!(
        !v["controller_lost_at"].as_array().unwrap().is_empty(),
        "{v}"
    );
    assert_eq!(v["recorded_steps"], 500, "{v}");
    assert!(
        v["process_status"][1].is_null(),
        "the wrapper was killed: {v}"
    );
    let log = std::fs::read_to_string(dir.path().join("controller.log")).unwrap();
    assert!(log.contains("hanging at state"), "{log}");
    let python: u32 = log
        .lines()
        .find_map(|l| l.strip_prefix("pid "))
        .and_then(|p| p.trim().parse().ok())
        .unwrap_or_else(|| panic!("no pid in {log}"));
    // The sampler followed the process holding the node, not the wrapper.
    let sampled: Vec<u64> = v["controller_sampled_pids"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_u64().unwrap())
        .collect();
    let wrapper = sampled[0] as u32;
    assert_ne!(wrapper, python, "{sampled:?}");
    assert_eq!(sampled.last(), Some(&u64::from(python)), "{sampled:?}");
    // Nothing of the group is left: not the wrapper, not the Python process.
    assert!(
        group_members(wrapper).is_empty(),
        "left of group {wrapper}: {:?}",
        group_members(wrapper)
    );
    assert_nothing_left(&run_id);
}

#[test]
fn an_external_controller_that_never_connects_stops_the_plant_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let run_id = format!("extnever{}", std::process::id());
    let cfg = config_with_runtime(dir.path(), "paper-pd.toml", "startup_timeout_ms = 3000");
    let (code, _, err) = run_external(&cfg, &run_id, dir.path(), &["--controller-cmd", "sleep 30"]);
    assert_eq!(code, 1, "{err}");
    assert!(
        err.contains("plant: error: within 3000 ms of start")
            && err.contains("had 0 torque publisher(s) (the controller's; 1 needed)"),
        "{err}"
    );
    assert_nothing_left(&run_id);
}

/// A controller program that exits at once (a Python script with an
/// import error, say) stops the run then, not after the start-up timeout
/// (10 s by default, 30 s here: the test fails on the wait), with exit 1,
/// one FAULT line that names it, its output's file and no table of NaN.
#[test]
fn an_external_controller_that_exits_at_start_stops_the_run_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let run_id = format!("extexit{}", std::process::id());
    let cfg = config_with_runtime(dir.path(), "paper-pd.toml", "startup_timeout_ms = 30000");
    let started = std::time::Instant::now();
    let o = npd()
        .args(["run", cfg.to_str().unwrap(), "--run-id", &run_id, "--out"])
        .arg(dir.path())
        .args([
            "--controller-cmd",
            "sh -c 'echo no module named numpy >&2; exit 1'",
        ])
        .output()
        .unwrap();
    let waited = started.elapsed();
    let text = stdout(&o);
    assert_eq!(o.status.code(), Some(1), "{text}{}", stderr(&o));
    assert!(
        waited < std::time::Duration::from_secs(20),
        "waited {waited:?}"
    );
    let faults: Vec<&str> = text.lines().filter(|l| l.starts_with("FAULT")).collect();
    assert_eq!(faults.len(), 1, "{text}");
    assert!(
        faults[0].contains("ended before it joined the loop")
            && faults[0].contains("controller.log"),
        "{text}"
    );
    assert!(
        !text.contains("NaN") && text.contains("no step was run"),
        "{text}"
    );
    let log = std::fs::read_to_string(dir.path().join("controller.log")).unwrap();
    assert!(log.contains("no module named numpy"), "{log}");
    assert_nothing_left(&run_id);
}

/// A wrapper that starts the controller in the background and exits 0 at
/// once is no controller that ended before joining: the run goes on with
/// the controller it started, exit 0, every step recorded.
#[test]
fn a_wrapper_that_starts_the_controller_and_exits_is_not_stopped() {
    let dir = tempfile::tempdir().unwrap();
    let run_id = format!("extbgwrap{}", std::process::id());
    let wrapper = dir.path().join("wrap.sh");
    std::fs::write(
        &wrapper,
        format!(
            "#!/bin/sh\n{} controller \"$NPD_CONFIG\" --run-id \"$NPD_RUN_ID\" --out \"$NPD_OUT/ctl\" --mode \"$NPD_MODE\" &\nexit 0\n",
            env!("CARGO_BIN_EXE_npd")
        ),
    )
    .unwrap();
    let (code, v, err) = run_external(
        &config("paper-pd.toml"),
        &run_id,
        dir.path(),
        &[
            "--mode",
            "lockstep",
            "--duration",
            "0.3",
            "--controller-cmd",
            &format!("sh {}", wrapper.display()),
        ],
    );
    assert_eq!(code, 0, "{err}\n{v}");
    assert_eq!(v["recorded_steps"], 300, "{v}");
    assert_nothing_left(&run_id);
}

/// The example's law itself, for `npd_sim::simulate_law` (its `main` is unused here).
#[allow(dead_code)]
#[path = "../examples/pid_gravity.rs"]
mod pid_gravity;

#[test]
fn rust_pid_example_in_lockstep_matches_an_independent_simulation() {
    let exe = pid_example();
    let dir = tempfile::tempdir().unwrap();
    let run_id = format!("extpid{}", std::process::id());
    let (code, v, err) = run_external(
        &config("paper-pd.toml"),
        &run_id,
        dir.path(),
        &[
            "--mode",
            "lockstep",
            "--controller-cmd",
            exe.to_str().unwrap(),
        ],
    );
    assert_eq!(code, 0, "{err}\n{v}");
    assert_nothing_left(&run_id);
    // The generic controller process wrote its summary and histograms.
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("controller-summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["law"], "pid_gravity");
    assert_eq!(summary["answered"], 2000);
    assert_eq!(summary["ended_by"], "last_step");
    assert!(dir.path().join("latency/controller_compute.hlog").exists());

    // Reference: the plant stepped in-process under a PID written here
    // from its definition (K_i = [300, 60], integral separation at 0.05 rad).
    let (_, traj, cfg) = recorded(dir.path());
    let mut plant = npd_plant::Plant::from_config(&cfg);
    let arm = npd_model::Arm::new(cfg.controller.gravity_model.paper().unwrap());
    let (kp, kd, ki) = ([460.0, 115.0], [160.0, 28.0], [300.0, 60.0]);
    let target = [1.0, 1.5];
    let mut integral = [0.0_f64; 2];
    assert_eq!(traj.steps.len(), 2000);
    let mut integrated = 0;
    for s in &traj.steps {
        let (q, dq) = (plant.q(), plant.dq());
        for j in 0..2 {
            assert!((s.q[j] - q[j]).abs() <= 1e-9, "q{j} at step {}", s.k);
            assert!((s.dq[j] - dq[j]).abs() <= 1e-9, "dq{j} at step {}", s.k);
        }
        let g = arm.gravity(&q);
        let mut tau = nalgebra::Vector2::zeros();
        for j in 0..2 {
            let e = target[j] - q[j];
            if e.abs() < 0.05 {
                integral[j] += e * 0.001;
                integrated += 1;
            }
            tau[j] = kp[j] * e + ki[j] * integral[j] - kd[j] * dq[j] + g[j];
            assert!(
                (s.tau_cmd[j] - tau[j]).abs() <= 1e-6,
                "tau{j} at step {}",
                s.k
            );
        }
        plant.step(&tau);
    }
    // The integral term did act (the comparison would not see it otherwise).
    assert!(
        integrated > 1000 && integral[0].abs() > 1e-5,
        "{integral:?}"
    );

    // The same law simulated offline, through the `ControlLaw` trait, is
    // the loop run bit for bit.
    let offline = npd_sim::simulate_law(&cfg, None, pid_gravity::law(&cfg, None).unwrap()).unwrap();
    assert_eq!(offline.steps.len(), traj.steps.len());
    for (o, s) in offline.steps.iter().zip(&traj.steps) {
        assert_eq!(
            (o.q, o.dq, o.tau_cmd),
            (s.q, s.dq, s.tau_cmd),
            "step {}",
            s.k
        );
    }
}

#[test]
fn bench_measures_an_external_controller_beside_the_baselines() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bench");
    let o = npd_py()
        .args([
            "bench",
            "--config",
            "configs/paper-pd.toml",
            "--duration",
            "0.3",
            "--rounds",
            "2",
        ])
        .args(["--wake", "event", "--json", "--out"])
        .arg(&out)
        .args(["--controller-cmd", "python3 python/examples/pd_gravity.py"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        v["controller"],
        "external: python3 python/examples/pd_gravity.py"
    );
    let m = v["measurements"].as_array().unwrap();
    let by_name = |n: &str| {
        m.iter()
            .find(|x| x["name"] == n)
            .unwrap_or_else(|| panic!("no {n} in {m:?}"))
    };
    // The baselines and the loop with the user's controller, side by side.
    assert!(by_name("timer_wake_late")["count"].as_u64().unwrap() > 0);
    assert!(by_name("ipc_round_trip/event")["count"].as_u64().unwrap() > 0);
    let rtt = by_name("loop_plant_round_trip/event");
    assert_eq!(
        rtt["count"].as_u64().unwrap() + rtt["deadline_misses"].as_u64().unwrap(),
        300,
        "{rtt}"
    );
    // Its own log says which controller ran.
    let log = npd_log::run_log::read_log(&out.join("loop-event/round-0/run.mcap")).unwrap();
    assert_eq!(
        log.metadata["controller_command"],
        "python3 python/examples/pd_gravity.py"
    );
    assert!(out.join("loop-event/round-0/controller.log").exists());
    let lockstep = v["mechanisms"][0]["lockstep_steps_per_second"]["estimate"]
        .as_f64()
        .unwrap();
    assert!(lockstep > 0.0, "{v}");
    // A program that is not there is bad input before any measurement.
    let o = npd_py()
        .args(["bench", "--duration", "0.3", "--out"])
        .arg(&out)
        .args(["--controller-cmd", "no-such-controller-npd"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert_eq!(stderr(&o).trim_end().lines().count(), 1, "{}", stderr(&o));
}

#[test]
fn a_dead_external_controller_is_restarted_and_control_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let run_id = format!("extrestart{}", std::process::id());
    let (code, v, err) = run_external(
        &config("paper-pd.toml"),
        &run_id,
        dir.path(),
        // 2 s: the restarted Python program must start (import, node,
        // ports) and answer before the end, also on a loaded machine.
        &[
            "--duration",
            "2",
            "--restart-controller",
            "--controller-cmd",
            &misbehave("die-once", 100),
        ],
    );
    assert_eq!(code, 3, "{err}\n{v}");
    assert_eq!(v["controller_restarts"], 1, "{v}");
    assert!(
        !v["controller_resumed_at"].as_array().unwrap().is_empty(),
        "{v}"
    );
    // The restarted program ended the run normally.
    assert_eq!(v["process_status"][1], 0, "{v}");
    assert_eq!(v["recorded_steps"], 2000, "{v}");
    let log = std::fs::read_to_string(dir.path().join("controller.log")).unwrap();
    // It dies at the first state with seq >= 100 it sees; under a stall of
    // the VM that can be a later one (it reads only the newest state).
    let died_at: u64 = log
        .lines()
        .find_map(|l| l.strip_prefix("dying once at state "))
        .and_then(|n| n.trim().parse().ok())
        .unwrap_or_else(|| panic!("no death in {log}"));
    assert!((100..2000).contains(&died_at), "{log}");
    assert!(log.contains("ended by last_step"), "{log}");
    assert_nothing_left(&run_id);
}

#[test]
fn a_controller_given_a_bad_npd_number_says_which_and_exits_2() {
    // The environment of `npd run --controller-cmd`, with one value broken
    // as a user's wrapper script might: refused, not the config's value.
    let exe = pid_example();
    let dir = tempfile::tempdir().unwrap();
    for (var, value) in [
        ("NPD_RATE_HZ", "1 kHz"),
        ("NPD_DURATION_S", "2s"),
        ("NPD_MODE", "fast"),
    ] {
        let run_id = format!("extenvbad{}", std::process::id());
        let o = Command::new(&exe)
            .env("NPD_CONFIG", config("paper-pd.toml"))
            .env("NPD_RUN_ID", &run_id)
            .env("NPD_OUT", dir.path())
            .env(var, value)
            .output()
            .unwrap();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{var}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "one line: {err:?}");
        assert!(
            err.contains(&format!("{var}={value:?}")) && !err.contains("panicked"),
            "{err}"
        );
        assert_nothing_left(&run_id);
    }
    // The Python package and its example do the same.
    for (var, value) in [
        ("NPD_PROTOCOL_VERSION", "one"),
        ("NPD_WAKE", "poll"),
        ("NPD_RATE_HZ", "1 kHz"),
        ("NPD_DURATION_S", "-2"),
    ] {
        let o = Command::new(python_venv_bin().join("python3"))
            .arg(root().join("python/examples/pd_gravity.py"))
            .env("NPD_CONFIG", config("paper-pd.toml"))
            .env("NPD_RUN_ID", format!("extpyenvbad{}", std::process::id()))
            .env(var, value)
            .output()
            .unwrap();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{var}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "one line: {err:?}");
        assert!(err.contains(&format!("{var}='{value}'")), "{err}");
    }
}

#[test]
fn the_python_package_takes_the_runs_rate_and_duration_from_the_environment() {
    // `npd run --rate 250 --duration 3.5` puts them in NPD_RATE_HZ and
    // NPD_DURATION_S; the config file still says 1000 Hz and 2 s.
    let loop_of = |extra: &[(&str, &str)]| {
        let mut c = Command::new(python_venv_bin().join("python3"));
        c.args([
            "-c",
            "import json, os, npd_rt; \
             print(json.dumps(npd_rt.settings_from_env(os.environ)['config']['loop']))",
        ])
        .env("PYTHONPATH", root().join("python"))
        .env("NPD_CONFIG", config("paper-pd.toml"))
        .env("NPD_RUN_ID", "unused");
        for (k, v) in extra {
            c.env(k, v);
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()
    };
    let file = loop_of(&[]);
    assert_eq!(
        (file["rate_hz"].as_f64(), file["duration_s"].as_f64()),
        (Some(1000.0), Some(2.0))
    );
    let run = loop_of(&[("NPD_RATE_HZ", "250"), ("NPD_DURATION_S", "3.5")]);
    assert_eq!(run["rate_hz"].as_f64(), Some(250.0));
    assert_eq!(run["duration_s"].as_f64(), Some(3.5));
    // The rest of [loop] is the file's.
    assert_eq!(run["integrator_substeps"], file["integrator_substeps"]);
}

#[test]
fn sigint_to_npd_run_reaches_an_external_controller_in_its_own_group() {
    // The program is not in the terminal's foreground group any more, so a
    // Ctrl-C reaches it only through npd: SIGINT to npd alone must stop it.
    let dir = tempfile::tempdir().unwrap();
    let run_id = format!("extint{}", std::process::id());
    let child = npd_py()
        .args([
            "run",
            config("paper-pd.toml").to_str().unwrap(),
            "--run-id",
            &run_id,
            "--json",
            "--duration",
            "30",
            "--controller-cmd",
            "python3 python/examples/pd_gravity.py",
            "--out",
        ])
        .arg(dir.path())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    wait_for_logged_steps(&run_id, dir.path());
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let (code, v, err) = finish_run(child);
    assert_eq!(code, 130, "{err}\n{v}");
    // The Python controller saw the signal and ended by itself (status 0),
    // not killed after the 5 s grace.
    assert_eq!(v["process_status"][1], 0, "{v}");
    let log = std::fs::read_to_string(dir.path().join("controller.log")).unwrap();
    assert!(log.contains("ended by signal"), "{log}");
    assert_nothing_left(&run_id);
}

#[test]
fn the_python_controller_waits_out_a_stopped_plant_whose_node_lives_and_control_resumes() {
    // The plant stops (SIGSTOP) for 2.5 s, more than two liveness timeouts
    // (1 s): silent, but its node is alive. The Python controller must not
    // take that for the end of the run (it did, and the plant then ran on
    // under the safe action to the end).
    let dir = tempfile::tempdir().unwrap();
    let run_id = format!("extplantstop{}", std::process::id());
    let cfg = config_with_runtime(dir.path(), "paper-pd.toml", "watchdog_periods = 1000000");
    let out = dir.path().join("out");
    let child = npd_py()
        .args(["run", cfg.to_str().unwrap(), "--run-id", &run_id, "--json"])
        .args(["--duration", "4", "--out"])
        .arg(&out)
        .args(["--controller-cmd", "python3 python/examples/pd_gravity.py"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let seen = wait_for_logged_steps(&run_id, &out);
    let plant = role_pid("plant", &run_id).expect("a plant");
    unsafe { libc::kill(plant as i32, libc::SIGSTOP) };
    std::thread::sleep(std::time::Duration::from_millis(2500));
    unsafe { libc::kill(plant as i32, libc::SIGCONT) };
    let (code, v, err) = finish_run(child);
    // The plant's catch-up after its stop may cost misses; with the large
    // watchdog none of them is a controller fault.
    assert_eq!(code, 0, "{err}\n{v}");
    assert_eq!(v["recorded_steps"], 4000, "{v}");
    assert_eq!(v["process_status"][1], 0, "{v}");
    let log = std::fs::read_to_string(out.join("controller.log")).unwrap();
    assert!(log.contains("ended by last_step"), "{log}");
    // Control resumed: the stop is where the plant's steps start more than a
    // second late (it then catches up on the periods it slept through);
    // from there the controller answered again, many times, not a stray one.
    let (rlog, traj, _) = recorded(&out);
    let stop = rlog
        .timings
        .iter()
        .position(|t| t.wake_late_ns > 1_000_000_000)
        .expect("the stop is in the log");
    assert!(
        stop as u64 >= seen,
        "stopped at {stop}, {seen} logged before"
    );
    let after = rlog.torques[stop..]
        .iter()
        .filter(|t| t.command_seq == Some(t.seq))
        .count();
    assert!(
        after > 500,
        "{after} of {} answered after the stop",
        4000 - stop
    );
    let last = traj.steps.last().unwrap();
    assert!(
        (last.q[0] - 1.0).abs() < 0.05 && (last.q[1] - 1.5).abs() < 0.05,
        "{:?}",
        last.q
    );
    assert_nothing_left(&run_id);
}

#[test]
fn the_python_controller_stops_when_the_plant_is_killed() {
    // The other side of the rule: silence and a dead plant node end the loop
    // (no wait for npd run to kill the program after its 5 s of grace).
    let dir = tempfile::tempdir().unwrap();
    let run_id = format!("extplantkill{}", std::process::id());
    let child = npd_py()
        .args([
            "run",
            config("paper-pd.toml").to_str().unwrap(),
            "--run-id",
            &run_id,
            "--json",
        ])
        .args(["--duration", "20", "--out"])
        .arg(dir.path())
        .args(["--controller-cmd", "python3 python/examples/pd_gravity.py"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    kill_role_after(
        "plant",
        &run_id,
        dir.path(),
        std::time::Duration::ZERO,
        libc::SIGKILL,
    );
    let (code, v, err) = finish_run(child);
    assert_eq!(code, 1, "{err}\n{v}");
    assert_eq!(v["process_status"][1], 0, "ended by itself: {v}");
    let log = std::fs::read_to_string(dir.path().join("controller.log")).unwrap();
    assert!(log.contains("ended by plant_silent"), "{log}");
    assert_nothing_left(&run_id);
}
