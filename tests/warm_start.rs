//! A run starts clean: the warm-up before step 0 (docs/protocol.md,
//! "Warm-up"), read back from the log with the mcap crate alone, and the
//! summary's `FAULT:` lines, which only faults get.

mod common;

use std::path::Path;

use common::*;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// What the log of `DIR/run.mcap` holds, read through the mcap crate and
/// the tests' own CDR reader (`common::cdr`), not npd's reader.
struct Logged {
    /// (log time, message) of every `/npd/events` record.
    events: Vec<(u64, serde_json::Value)>,
    /// (log time, message) of every `/npd/step` record.
    states: Vec<(u64, serde_json::Value)>,
}

fn logged(out: &Path) -> Logged {
    let bytes = std::fs::read(out.join("run.mcap")).unwrap();
    let mut l = Logged {
        events: Vec::new(),
        states: Vec::new(),
    };
    for (topic, log_time, v) in common::cdr::messages(&bytes) {
        match topic.as_str() {
            "/npd/events" => l.events.push((log_time, v)),
            "/npd/step" => l.states.push((log_time, v)),
            _ => {}
        }
    }
    l
}

fn json_file(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// Asserts the warm-up of the run in `out` happened before step 0, that the
/// controller answered it, and that no warm-up state reached the log.
fn assert_warmed_up(out: &Path, steps: u64) {
    let plant = json_file(&out.join("plant-summary.json"));
    let w = &plant["warm_up"];
    let needed = w["needed"].as_u64().unwrap();
    assert_eq!(needed, 50, "the default [runtime] warmup_answers: {w}");
    assert!(w["answered"].as_u64().unwrap() >= needed, "{w}");
    assert!(w["sent"].as_u64().unwrap() >= w["answered"].as_u64().unwrap());
    let log = logged(out);
    let warm: Vec<_> = log
        .events
        .iter()
        .filter(|(_, e)| e["kind"] == "warm_up")
        .collect();
    assert_eq!(warm.len(), 1, "one warm_up record: {:?}", log.events);
    let (warm_time, warm) = warm[0];
    assert_eq!(warm["source"], "plant", "{warm}");
    let answered = w["answered"].to_string();
    assert!(
        warm["message"]
            .as_str()
            .unwrap()
            .contains(&format!("answered {answered} of")),
        "{warm}"
    );
    let (first_time, first) = &log.states[0];
    assert_eq!(first["seq"], 0, "the log starts at step 0: {first}");
    assert!(
        warm_time < first_time,
        "the warm-up ({warm_time}) is logged before step 0 ({first_time})"
    );
    let start = log
        .events
        .iter()
        .find(|(_, e)| e["kind"] == "start")
        .expect("a start record");
    assert!(*warm_time <= start.0, "warm-up before the start record");
    assert_eq!(
        log.states.len() as u64,
        steps,
        "every step, no warm-up state"
    );
    assert!(
        log.states
            .iter()
            .enumerate()
            .all(|(k, (_, s))| s["seq"] == k as u64),
        "the logged seqs are the steps 0, 1, 2, …"
    );
}

#[test]
fn a_realtime_run_warms_up_before_step_0_without_moving_the_arm() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    // No watchdog trip on a loaded machine: the warm-up is the subject.
    let cfg = config_with_runtime(dir.path(), "paper-npd.toml", "watchdog_periods = 1000000");
    let (code, v, err) = npd_run(&cfg, &out, &["--duration", "0.3"]);
    assert_eq!(code, 0, "{err}\n{v}");
    assert_warmed_up(&out, 300);
    let ctl = json_file(&out.join("controller-summary.json"));
    assert!(ctl["warm_up_answered"].as_u64().unwrap() >= 50, "{ctl}");
    assert_run_states_answered_or_skipped(&ctl, 300);
    // The warm-up stepped a copy of the arm: step 0 is still x_0 exactly.
    let log = logged(&out);
    let q0 = &log.states[0].1["q"];
    let initial = npd_model::Config::load(&cfg).unwrap().initial_q;
    assert_eq!(
        q0.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap().to_bits())
            .collect::<Vec<_>>(),
        initial.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
        "q of step 0 is [initial] q_rad bit for bit"
    );
}

/// A controller answers or skips the run's states (a state lost to a full
/// queue on a loaded machine is neither), and the 50 or more warm-up states
/// are counted apart: counted in, they would take the sum past the steps.
fn assert_run_states_answered_or_skipped(ctl: &serde_json::Value, steps: u64) {
    let answered = ctl["answered"].as_u64().unwrap();
    let skipped = ctl["skipped"].as_u64().unwrap();
    assert!(answered + skipped <= steps && answered > 0, "{ctl}");
}

/// `npd run CONFIG --out OUT ARGS` from the repository root with the
/// Python environment first on PATH → (status, summary, stdout, stderr).
fn npd_run_py(cfg: &Path, out: &Path, args: &[&str]) -> (i32, serde_json::Value, String) {
    let o = npd()
        .env("PATH", path_with_venv())
        .current_dir(root())
        .args(["run", cfg.to_str().unwrap(), "--json", "--out"])
        .arg(out)
        .args(args)
        .output()
        .unwrap();
    let v = serde_json::from_slice(&o.stdout).unwrap_or(serde_json::Value::Null);
    (o.status.code().unwrap_or(-1), v, stderr(&o))
}

#[test]
fn the_python_package_answers_the_warm_up_without_its_law() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let cfg = config_with_runtime(dir.path(), "paper-pd.toml", "watchdog_periods = 1000000");
    let (code, v, err) = npd_run_py(
        &cfg,
        &out,
        &[
            "--duration",
            "0.3",
            "--controller-cmd",
            "python3 python/examples/pd_gravity.py",
        ],
    );
    assert_eq!(code, 0, "{err}\n{v}");
    assert_warmed_up(&out, 300);
    // pd_gravity prints what it answered and skipped: the run's states only.
    let said = std::fs::read_to_string(out.join("controller.log")).unwrap();
    let counts = said
        .lines()
        .find_map(|l| l.strip_prefix("pd_gravity: answered "))
        .unwrap_or_else(|| panic!("{said}"));
    let n: Vec<u64> = counts
        .split(|c: char| !c.is_ascii_digit())
        .filter_map(|w| w.parse().ok())
        .collect();
    assert!(n[0] + n[1] <= 300 && n[0] > 0, "answered + skipped: {said}");
}

#[test]
fn a_rust_control_law_answers_the_warm_up() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let cfg = config_with_runtime(dir.path(), "paper-pd.toml", "watchdog_periods = 1000000");
    let exe = pid_example();
    let (code, v, err) = npd_run(
        &cfg,
        &out,
        &[
            "--duration",
            "0.3",
            "--controller-cmd",
            exe.to_str().unwrap(),
        ],
    );
    assert_eq!(code, 0, "{err}\n{v}");
    assert_warmed_up(&out, 300);
    let ctl = json_file(&out.join("controller-summary.json"));
    assert_run_states_answered_or_skipped(&ctl, 300);
    assert!(ctl["warm_up_answered"].as_u64().unwrap() >= 50, "{ctl}");
}

#[test]
fn a_controller_that_never_answers_the_warm_up_fails_the_start_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let cfg = config_with_runtime(dir.path(), "paper-pd.toml", "startup_timeout_ms = 1500");
    let cmd = format!(
        "python3 {} mute-warmup",
        root().join("tests/controllers/misbehave.py").display()
    );
    let (code, v, err) = npd_run_py(&cfg, &out, &["--controller-cmd", &cmd]);
    assert_eq!(code, 1, "{err}\n{v}");
    let lines: Vec<&str> = err.lines().filter(|l| l.contains("warm-up")).collect();
    assert_eq!(lines.len(), 1, "one line says why: {err}");
    assert!(
        lines[0].starts_with("plant: error: the controller answered 0 of ")
            && lines[0].contains("(needed: 50, the last 3 in a row)")
            && lines[0].contains("1500 ms"),
        "{err}"
    );
    assert_eq!(v["steps_run"], 0, "{v}");
    assert_eq!(v["outcome"], "failed", "{v}");
    assert_eq!(v["fault_kinds"]["plant_failed"], true, "{v}");
    assert_run_left_nothing(v["run_id"].as_str().unwrap());
}

/// `npd run` as a user types it (no `--json`) → (status, stdout).
fn npd_run_text(cfg: &Path, out: &Path, args: &[&str]) -> (i32, String) {
    let o = npd()
        .env("PATH", path_with_venv())
        .current_dir(root())
        .args(["run", cfg.to_str().unwrap(), "--out"])
        .arg(out)
        .args(args)
        .output()
        .unwrap();
    (o.status.code().unwrap_or(-1), stdout(&o))
}

fn fault_lines(summary: &str) -> Vec<&str> {
    summary.lines().filter(|l| l.starts_with("FAULT")).collect()
}

#[test]
fn a_clean_run_has_no_fault_line() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_with_runtime(dir.path(), "paper-npd.toml", "watchdog_periods = 1000000");
    for mode in ["lockstep", "realtime"] {
        let out = dir.path().join(mode);
        let (code, text) = npd_run_text(&cfg, &out, &["--mode", mode, "--duration", "0.3"]);
        assert_eq!(code, 0, "{text}");
        assert_eq!(fault_lines(&text), Vec::<&str>::new(), "{text}");
    }
}

#[test]
fn a_controller_fault_run_has_exactly_one_fault_line() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config("paper-pd.toml");
    let script = root().join("tests/controllers/misbehave.py");
    // NaN torques from state 100 (rejected, the safe action), and a
    // controller that dies at state 100 (its process failed, the watchdog
    // trips, the external controller's status): each one FAULT line.
    for (mode, loop_mode) in [("nan", "lockstep"), ("die", "realtime")] {
        let out = dir.path().join(mode);
        let cmd = format!("python3 {} {mode} 100", script.display());
        let (code, text) = npd_run_text(
            &cfg,
            &out,
            &[
                "--mode",
                loop_mode,
                "--duration",
                "0.4",
                "--controller-cmd",
                &cmd,
            ],
        );
        assert_eq!(code, 3, "{mode}: {text}");
        let faults = fault_lines(&text);
        assert_eq!(faults.len(), 1, "{mode}: {text}");
        assert!(faults[0].starts_with("FAULT: controller: "), "{text}");
    }
}
