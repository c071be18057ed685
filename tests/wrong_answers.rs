//! A controller at fault is said to be: its misses get the controller's
//! causes (`controller_wrong_seq`, `controller_late`, `controller_silent`),
//! its rejected torques theirs, and `npd run` exits 3 (docs/faults.md). Each
//! misbehaviour by a Python controller (tests/controllers/misbehave.py) and
//! by npd's Rust controller (`[fault_injection]`).
//!
//! In lockstep the machine cannot make a step late (the plant waits for
//! each answer), so a miss or a rejection there is the answer's own doing:
//! those tests are deterministic. The realtime ones also run in CI, each
//! tried once more when its first run fails ([`on_a_second_try`]): on the
//! shared 2-core machine, with the debug build's slow plant, a stall now
//! and then moves a few misses to the machine. docs/faults.md gives the
//! figures of a release build.

mod common;

use std::path::Path;

use common::*;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// `npd run configs/paper-pd.toml` with `misbehave.py MODE 100` for 1 s of
/// real time → (status, summary, stderr).
fn run_misbehaving(mode: &str) -> (i32, serde_json::Value, String) {
    let _one = common::one_realtime_run_at_a_time();
    run_misbehaving_with(mode, &[])
}

/// The same, with more `npd run` arguments (`--mode lockstep`).
fn run_misbehaving_with(mode: &str, extra: &[&str]) -> (i32, serde_json::Value, String) {
    let dir = tempfile::tempdir().unwrap();
    let cmd = format!(
        "python3 {} {mode} 100",
        root().join("tests/controllers/misbehave.py").display()
    );
    let o = npd()
        .env("PATH", path_with_venv())
        .current_dir(root())
        .args(["run", config("paper-pd.toml").to_str().unwrap()])
        .args(["--duration", "1", "--json", "--out"])
        .arg(dir.path())
        .args(["--controller-cmd", &cmd])
        .args(extra)
        .output()
        .unwrap();
    let v = serde_json::from_slice(&o.stdout).unwrap_or(serde_json::Value::Null);
    (o.status.code().unwrap_or(-1), v, stderr(&o))
}

/// A realtime claim, tried once more if the first run fails it: the shared
/// 2-core machine stalls now and then for tens of ms, and a stall in the
/// wrong place can turn a few of a second's misses into the machine's (or
/// let a future seq slip by). Each claim was seen to hold in 27 of 27 runs
/// here under two busy loops; a claim that fails twice in a row is broken.
fn on_a_second_try(what: &str, check: impl Fn()) {
    let once = std::panic::catch_unwind(std::panic::AssertUnwindSafe(&check));
    if once.is_err() {
        eprintln!("{what}: failed once, trying again");
        check();
    }
}

/// The share of the run's misses whose cause is one of the controller's.
fn controllers_share(v: &serde_json::Value) -> f64 {
    let causes = v["miss_causes"].as_object().unwrap();
    let all: u64 = causes.values().map(|n| n.as_u64().unwrap()).sum();
    let own: u64 = causes
        .iter()
        .filter(|(c, _)| c.starts_with("controller_"))
        .map(|(_, n)| n.as_u64().unwrap())
        .sum();
    own as f64 / all.max(1) as f64
}

#[test]
fn a_controller_that_answers_the_previous_seq_is_at_fault() {
    on_a_second_try(
        "a_controller_that_answers_the_previous_seq_is_at_fault",
        || {
            let (code, v, err) = run_misbehaving("stale");
            assert_eq!(code, 3, "{err}\n{v}");
            // From step 100 on no state gets its answer: every step misses, the
            // watchdog holds the arm, and the misses are the controller's.
            assert!(v["deadline_misses"].as_u64().unwrap() >= 850, "{v}");
            assert!(v["safe_action_steps"].as_u64().unwrap() >= 850, "{v}");
            assert!(
                v["miss_causes"]["controller_wrong_seq"].as_u64().unwrap() > 0,
                "{v}"
            );
            assert!(controllers_share(&v) >= 0.9, "{}", v["miss_causes"]);
            assert_eq!(v["outcome"], "controller_fault", "{v}");
            assert_eq!(v["faults"].as_array().unwrap().len(), 1, "{v}");
        },
    );
}

#[test]
fn a_controller_that_floods_duplicates_and_future_seqs_is_at_fault() {
    on_a_second_try(
        "a_controller_that_floods_duplicates_and_future_seqs_is_at_fault",
        || {
            // 16 copies of each answer, then 16 future seqs, 32 torques a state
            // into the plant's queue of LOOP_QUEUE (8): the queue keeps the first
            // 8 (answer and duplicates) and the rest is lost at the full queue, so
            // the future seqs reach the plant only when it drains mid-flood (0 to
            // 32 of 900 in four runs here). The arm decides the exit: a rejected
            // future seq put a step under the safe action (exit 3); a flood that
            // never reached the plant cost the arm nothing (exit 0). Future seqs
            // that do reach it are tested deterministically in faults.rs.
            let (code, v, err) = run_misbehaving("flood");
            assert!(v["duplicate_answers"].as_u64().unwrap() > 0, "{v}");
            let rejected = v["torques_rejected"].as_u64().unwrap();
            assert_eq!(
                v["rejection_causes"]["controller_wrong_seq"], rejected,
                "{v}"
            );
            assert_eq!(v["rejection_causes"]["controller_bad_value"], 0, "{v}");
            if rejected > 0 {
                assert_eq!(code, 3, "{err}\n{v}");
                assert_eq!(v["outcome"], "controller_fault", "{v}");
            } else {
                assert_eq!(code, 0, "{err}\n{v}");
            }
        },
    );
}

#[test]
fn nan_torques_are_rejected_as_the_controllers_bad_values() {
    on_a_second_try(
        "nan_torques_are_rejected_as_the_controllers_bad_values",
        || {
            let (code, v, err) = run_misbehaving("nan");
            assert_eq!(code, 3, "{err}\n{v}");
            // Every NaN that reached the plant in time was rejected (how many did
            // depends on the machine's load: a late one is a miss instead).
            let rejected = v["torques_rejected"].as_u64().unwrap();
            assert!(rejected > 0, "{v}");
            assert_eq!(
                v["rejection_causes"]["controller_bad_value"], rejected,
                "{v}"
            );
            assert_eq!(v["rejection_causes"]["controller_wrong_seq"], 0, "{v}");
        },
    );
}

/// `npd run` of the PD paper config for 1 s of real time with npd's own
/// (Rust) controller misbehaving from step 100 as `[fault_injection] torque
/// = KIND` says → (status, summary, stderr).
fn run_rust_misbehaving(kind: &str) -> (i32, serde_json::Value, String) {
    let _one = common::one_realtime_run_at_a_time();
    run_rust_misbehaving_with(kind, &[])
}

/// The same, with more `npd run` arguments (`--mode lockstep`).
fn run_rust_misbehaving_with(kind: &str, extra: &[&str]) -> (i32, serde_json::Value, String) {
    let dir = tempfile::tempdir().unwrap();
    let cfg = write_config(
        dir.path(),
        "fault.toml",
        &format!(
            "{}\n[fault_injection]\ntorque = \"{kind}\"\nat_step = 100\nsteps = 100000\n",
            std::fs::read_to_string(config("paper-pd.toml")).unwrap()
        ),
    );
    let mut args = vec!["--duration", "1", "--allow-fault-injection"];
    args.extend_from_slice(extra);
    npd_run(&cfg, &dir.path().join("out"), &args)
}

/// Exit 3, most steps missed, and at least 90 % of the misses the
/// controller's.
fn assert_controllers_fault(what: &str, (code, v, err): (i32, serde_json::Value, String)) {
    assert_eq!(code, 3, "{what}: {err}\n{v}");
    assert!(
        v["deadline_misses"].as_u64().unwrap() >= 500,
        "{what}: {}",
        v["deadline_misses"]
    );
    assert!(controllers_share(&v) >= 0.9, "{what}: {}", v["miss_causes"]);
    assert_eq!(v["outcome"], "controller_fault", "{what}: {v}");
}

#[test]
fn a_controller_that_sleeps_in_its_own_code_is_late_not_the_machine() {
    on_a_second_try(
        "a_controller_that_sleeps_in_its_own_code_is_late_not_the_machine",
        || {
            assert_controllers_fault("python sleep", run_misbehaving("sleep"));
            assert_controllers_fault("rust sleep", run_rust_misbehaving("sleep"));
        },
    );
}

#[test]
fn a_controller_that_computes_too_long_is_late() {
    on_a_second_try("a_controller_that_computes_too_long_is_late", || {
        assert_controllers_fault("rust busy", run_rust_misbehaving("busy"));
        // A Python controller busy 3 ms a state, at SCHED_OTHER, also waits for
        // its CPU when the machine has other work (run delay): those misses go
        // to `preempted`, rightly, so on a loaded machine the run may not be
        // the controller's fault. From the arm's point of view it still failed:
        // most steps ran under the safe action, and that never exits 0.
        let (code, v, err) = run_misbehaving("busy");
        assert!(
            v["safe_action_steps"].as_u64().unwrap() * 2 > 1000,
            "{err}\n{v}"
        );
        assert!(
            (code == 3 && v["outcome"] == "controller_fault")
                || (code == 1 && v["outcome"] == "failed"),
            "{code}: {v}"
        );
        assert!(!v["faults"].as_array().unwrap().is_empty(), "{v}");
    });
}

#[test]
fn a_controller_whose_timestamps_lie_is_still_at_fault() {
    on_a_second_try(
        "a_controller_whose_timestamps_lie_is_still_at_fault",
        || {
            assert_controllers_fault("python lie", run_misbehaving("lie"));
            assert_controllers_fault("rust lie", run_rust_misbehaving("lie"));
        },
    );
}

#[test]
fn a_rust_controller_that_answers_the_previous_seq_is_at_fault() {
    on_a_second_try(
        "a_rust_controller_that_answers_the_previous_seq_is_at_fault",
        || {
            let r = run_rust_misbehaving("stale_seq");
            assert!(
                r.1["miss_causes"]["controller_wrong_seq"].as_u64().unwrap() > 0,
                "{}",
                r.1
            );
            assert_controllers_fault("rust stale_seq", r);
        },
    );
}

#[test]
fn a_silent_controller_with_its_node_alive_is_silent() {
    on_a_second_try("a_silent_controller_with_its_node_alive_is_silent", || {
        assert_controllers_fault("python hang", run_misbehaving("hang"));
        assert_controllers_fault("rust silent", run_rust_misbehaving("silent"));
    });
}

#[test]
fn a_rust_controller_that_sends_duplicates_or_future_seqs_or_nan_is_at_fault() {
    on_a_second_try(
        "a_rust_controller_that_sends_duplicates_or_future_seqs_or_nan_is_at_fault",
        || {
            let (code, v, err) = run_rust_misbehaving("duplicate");
            // Duplicates cost the arm nothing: dropped and counted, not a fault.
            assert_eq!(code, 0, "{err}\n{v}");
            assert!(v["duplicate_answers"].as_u64().unwrap() >= 900, "{v}");
            for (kind, cause) in [
                ("future_seq", "controller_wrong_seq"),
                ("nan", "controller_bad_value"),
            ] {
                let (code, v, err) = run_rust_misbehaving(kind);
                assert_eq!(code, 3, "{kind}: {err}\n{v}");
                let rejected = v["torques_rejected"].as_u64().unwrap();
                assert!(rejected > 0, "{kind}: {v}");
                assert_eq!(v["rejection_causes"][cause], rejected, "{kind}: {v}");
            }
        },
    );
}

#[test]
fn a_python_controller_that_sends_duplicates_or_future_seqs() {
    on_a_second_try("python duplicate", || {
        // Duplicates cost the arm nothing: dropped and counted, not a fault.
        let (code, v, err) = run_misbehaving("duplicate");
        assert_eq!(code, 0, "{err}\n{v}");
        assert!(v["duplicate_answers"].as_u64().unwrap() >= 900, "{v}");
        assert_eq!(v["torques_rejected"], 0, "{v}");
    });
    on_a_second_try("python future", || {
        // Every answer names a state not yet published: each is rejected
        // as the controller's wrong seq, and the arm is held.
        let (code, v, err) = run_misbehaving("future");
        assert_eq!(code, 3, "{err}\n{v}");
        let rejected = v["torques_rejected"].as_u64().unwrap();
        assert!(rejected >= 850, "{v}");
        assert_eq!(
            v["rejection_causes"]["controller_wrong_seq"], rejected,
            "{v}"
        );
        assert_eq!(v["outcome"], "controller_fault", "{v}");
    });
}

const LOCKSTEP: &[&str] = &["--mode", "lockstep"];

/// A stale controller in lockstep: every step from 100 on misses, each
/// for its wrong seq, and the run is the controller's fault.
fn assert_stale_in_lockstep(what: &str, (code, v, err): (i32, serde_json::Value, String)) {
    assert_eq!(code, 3, "{what}: {err}\n{v}");
    let misses = v["deadline_misses"].as_u64().unwrap();
    assert!(misses >= 850, "{what}: {v}");
    let wrong = v["miss_causes"]["controller_wrong_seq"].as_u64().unwrap();
    assert!(10 * wrong >= 9 * misses, "{what}: {}", v["miss_causes"]);
    assert_eq!(v["outcome"], "controller_fault", "{what}: {v}");
}

#[test]
fn in_lockstep_a_controller_answering_the_previous_seq_is_given_controller_wrong_seq() {
    assert_stale_in_lockstep("python stale", run_misbehaving_with("stale", LOCKSTEP));
    assert_stale_in_lockstep(
        "rust stale_seq",
        run_rust_misbehaving_with("stale_seq", LOCKSTEP),
    );
}

/// Torques rejected for `cause`, all of them, and exit 3.
fn assert_rejected_in_lockstep(
    what: &str,
    cause: &str,
    (code, v, err): (i32, serde_json::Value, String),
) {
    assert_eq!(code, 3, "{what}: {err}\n{v}");
    let rejected = v["torques_rejected"].as_u64().unwrap();
    assert!(rejected > 0, "{what}: {v}");
    assert_eq!(v["rejection_causes"][cause], rejected, "{what}: {v}");
    assert_eq!(v["outcome"], "controller_fault", "{what}: {v}");
}

#[test]
fn in_lockstep_future_seqs_and_nan_are_rejected_as_the_controllers() {
    let flood = run_misbehaving_with("flood", LOCKSTEP);
    assert!(
        flood.1["duplicate_answers"].as_u64().unwrap() > 0,
        "{}",
        flood.1
    );
    assert_rejected_in_lockstep("python flood", "controller_wrong_seq", flood);
    assert_rejected_in_lockstep(
        "rust future_seq",
        "controller_wrong_seq",
        run_rust_misbehaving_with("future_seq", LOCKSTEP),
    );
    let nan = run_misbehaving_with("nan", LOCKSTEP);
    // Every state from 100 on got a NaN, and every one was rejected.
    assert!(
        nan.1["torques_rejected"].as_u64().unwrap() >= 900,
        "{}",
        nan.1
    );
    assert_rejected_in_lockstep("python nan", "controller_bad_value", nan);
    assert_rejected_in_lockstep(
        "rust nan",
        "controller_bad_value",
        run_rust_misbehaving_with("nan", LOCKSTEP),
    );
}

/// Two busy processes, one per CPU of a 2-core machine, at normal
/// priority: what `stress-ng --cpu 2` does, without needing it. Killed
/// when dropped.
struct CpuLoad(Vec<std::process::Child>);

impl CpuLoad {
    fn start(n: usize) -> CpuLoad {
        CpuLoad(
            (0..n)
                .map(|_| {
                    std::process::Command::new("sh")
                        .args(["-c", "while :; do :; done"])
                        .spawn()
                        .unwrap()
                })
                .collect(),
        )
    }
}

impl Drop for CpuLoad {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

#[test]
fn a_healthy_controller_on_a_loaded_machine_is_not_blamed() {
    // The correct Python controller with both CPUs kept busy: its misses
    // (the machine runs it late) must go to the machine, and the run exits
    // 0. Measured with stress-ng --cpu 2 instead: 218 misses in 3 s,
    // preempted 211, state_late 7, exit 0 (docs/faults.md).
    let _one = common::one_realtime_run_at_a_time();
    let _load = CpuLoad::start(2);
    let (code, v, err) = run_misbehaving_with("well", &[]);
    assert_eq!(code, 0, "{err}\n{v}");
    assert_eq!(v["outcome"], "ok", "{v}");
    let misses = v["deadline_misses"].as_u64().unwrap();
    // At most a tenth of the misses, or one: of 6 misses in a quiet
    // round, one taken for the controller's (a wake-up at the budget's
    // edge) is 17 % and failed a CI run; a controller blamed for its own
    // misses has them all.
    let own: u64 = v["miss_causes"]
        .as_object()
        .unwrap()
        .iter()
        .filter(|(c, _)| c.starts_with("controller_"))
        .map(|(_, n)| n.as_u64().unwrap())
        .sum();
    assert!(
        own <= (misses / 10).max(1),
        "{misses} misses, {own} the controller's: {}",
        v["miss_causes"]
    );
}
