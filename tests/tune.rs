//! `npd tune` end to end, on a 1 s experiment and small budgets so the
//! debug-build tests stay quick.

mod common;

use std::path::{Path, PathBuf};

use common::*;
use serde_json::Value;

fn short(dir: &Path, paper: &str, replace: &[(&str, &str)]) -> PathBuf {
    let mut text = std::fs::read_to_string(config(paper))
        .unwrap()
        .replace("duration_s = 2.0", "duration_s = 1.0");
    for (a, b) in replace {
        text = text.replace(a, b);
    }
    write_config(dir, paper, &text)
}

fn tune(cfg: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "tune",
        cfg.to_str().unwrap(),
        "--json",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    run(&args)
}

#[test]
fn tuned_gains_meet_the_constraints_when_re_simulated_and_the_seed_fixes_them() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = short(dir.path(), "paper-pd.toml", &[]);
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let oa = tune(&cfg, &a, &["--budget", "240", "--seed", "7"]);
    assert!(oa.status.success(), "{}", stderr(&oa));
    let v: Value = serde_json::from_str(&stdout(&oa)).unwrap();
    assert!(v["candidates_per_second"].as_f64().unwrap() > 0.0);
    let tuned = a.join("tuned-pd.toml");
    let sim = run(&["sim", tuned.to_str().unwrap(), "--json"]);
    assert!(
        sim.status.success(),
        "the tuned config loads: {}",
        stderr(&sim)
    );
    let s: Value = serde_json::from_str(&stdout(&sim)).unwrap();
    for j in s["joints"].as_array().unwrap() {
        assert!(j["overshoot_pct"].as_f64().unwrap() <= 0.5, "{j}");
        assert_eq!(j["saturated_steps"], 0, "{j}");
    }
    let row = v["rows"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["gains_from"] == "tuned")
        .unwrap();
    assert_eq!(row["evaluation"]["feasible"], true);
    assert_eq!(
        row["evaluation"]["joints"][0]["overshoot_pct"],
        s["joints"][0]["overshoot_pct"]
    );

    let ob = tune(&cfg, &b, &["--budget", "240", "--seed", "7"]);
    assert!(ob.status.success());
    assert_eq!(
        std::fs::read_to_string(&tuned).unwrap(),
        std::fs::read_to_string(b.join("tuned-pd.toml")).unwrap(),
        "same seed, same gains"
    );
}

#[test]
fn torque_limits_too_low_to_hold_the_arm_give_a_clear_message() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = short(
        dir.path(),
        "paper-npd.toml",
        &[(
            "torque_limits_nm = [600.0, 200.0]",
            "torque_limits_nm = [50.0, 10.0]",
        )],
    );
    let o = tune(&cfg, &dir.path().join("out"), &["--budget", "50"]);
    assert_eq!(o.status.code(), Some(1));
    let err = stderr(&o);
    assert!(
        err.contains("no gains can meet the constraints") && err.contains("joint 1"),
        "{err}"
    );
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
}

#[test]
fn compare_tunes_both_and_gives_a_verdict_with_robustness() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = short(dir.path(), "paper-npd.toml", &[]);
    let out = dir.path().join("out");
    let o = tune(
        &cfg,
        &out,
        &[
            "--compare",
            "--budget",
            "160",
            "--uncertainty",
            "10",
            "--samples",
            "8",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let v: Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert!(v["verdict"].as_str().is_some());
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 4, "paper and tuned gains of both controllers");
    for r in rows {
        assert_eq!(r["robustness"]["samples"], 8);
    }
    for f in [
        "tuned-npd.toml",
        "tuned-pd.toml",
        "tuned-position.png",
        "tuned-position.svg",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
}
