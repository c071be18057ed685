//! A controller that answers, but wrongly, is said to be at fault: its
//! misses get the controller's causes (`controller_wrong_seq`), its rejected
//! torques theirs, and `npd run` exits 3 (docs/faults.md).

mod common;

use std::path::Path;

use common::*;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// `npd run configs/paper-pd.toml` with `misbehave.py MODE 100` for 1 s of
/// real time → (status, summary, stderr).
fn run_misbehaving(mode: &str) -> (i32, serde_json::Value, String) {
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
        .output()
        .unwrap();
    let v = serde_json::from_slice(&o.stdout).unwrap_or(serde_json::Value::Null);
    (o.status.code().unwrap_or(-1), v, stderr(&o))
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
}

#[test]
fn a_controller_that_floods_duplicates_and_future_seqs_is_at_fault() {
    let (code, v, err) = run_misbehaving("flood");
    assert_eq!(code, 3, "{err}\n{v}");
    // Its future seqs are rejected, as the controller's wrong seqs, and its
    // duplicates are dropped and counted.
    let rejected = v["torques_rejected"].as_u64().unwrap();
    assert!(rejected > 0, "{v}");
    assert_eq!(
        v["rejection_causes"]["controller_wrong_seq"], rejected,
        "{v}"
    );
    assert_eq!(v["rejection_causes"]["controller_bad_value"], 0, "{v}");
    assert!(v["duplicate_answers"].as_u64().unwrap() > 0, "{v}");
    assert_eq!(v["outcome"], "controller_fault", "{v}");
}

#[test]
fn nan_torques_are_rejected_as_the_controllers_bad_values() {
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
}
