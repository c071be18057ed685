//! Reading a log takes memory independent of its length: `npd info` and
//! `npd report` on a log and on one ten times longer peak at about the same
//! RSS (a wide margin: the test fails on growth with the log, not on noise).
//!
//! The logs are written here with the recorder's own writer, as a lockstep
//! run writes them (states, torques, timings, events; without the arm's
//! /tf, which the readers skip), which is much faster than running the loop
//! for 200 s.

mod common;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Stdio};

use npd_log::npd_msgs::StepParts;
use npd_log::records::{EventRecord, StateRecord, TimingRecord, TorqueRecord};
use npd_log::write::{McapLog, Timeline};

/// Writes a lockstep log of `steps` steps of the paper's PD config.
fn write_log(path: &Path, steps: u64) {
    let text = std::fs::read_to_string(common::config("paper-pd.toml")).unwrap();
    let cfg = npd_model::Config::from_toml_str(&text, Path::new("paper-pd.toml")).unwrap();
    let rate = cfg.loop_.rate_hz;
    let duration = steps as f64 / rate;
    let mut log = McapLog::create(path, Timeline::Simulated).unwrap();
    log.metadata(BTreeMap::from([
        ("config".to_owned(), text),
        ("config_path".to_owned(), "configs/paper-pd.toml".to_owned()),
        ("mode".to_owned(), "lockstep".to_owned()),
        ("duration_s".to_owned(), format!("{duration}")),
        ("rate_hz".to_owned(), format!("{rate}")),
        ("steps".to_owned(), steps.to_string()),
        ("controller".to_owned(), "pd".to_owned()),
    ]))
    .unwrap();
    let wall0 = 1_700_000_000_000_000_000u64;
    for k in 0..steps {
        let t = k as f64 / rate;
        let wall = wall0 + k * 20_000;
        // A response that settles, with a spike now and then.
        let x = (-t * 3.0).exp();
        let spike = if k % 997 == 0 { 0.3 } else { 0.0 };
        let q = [
            cfg.target_q[0] * (1.0 - x) + spike,
            cfg.target_q[1] * (1.0 - x),
        ];
        let state = StateRecord {
            seq: k,
            t,
            q: q.into(),
            dq: [3.0 * x, 2.0 * x].into(),
            q_target: cfg.target_q,
        };
        let e = [cfg.target_q[0] - q[0], cfg.target_q[1] - q[1]];
        let torque = TorqueRecord {
            seq: k,
            t,
            tau_cmd: [900.0 * e[0], 400.0 * e[1]].into(),
            tau: [900.0 * e[0], 400.0 * e[1]].into(),
            tau_max: cfg.robot.torque_limits_nm,
            kp: Some([900.0, 400.0].into()),
            kd: Some([50.0, 30.0].into()),
            e: Some(e.into()),
            command_seq: Some(k),
        };
        let timing = TimingRecord {
            seq: k,
            t,
            wake_late_ns: (k % 13) as i64 * 1000,
            round_trip_ns: 40_000 + k % 7,
            compute_ns: 900,
            physics_ns: 3000,
            state_latency_ns: 20_000,
            deadline_miss: k % 10_007 == 5,
            torque_rejected: false,
            safe_action: false,
        };
        let parts = StepParts {
            state: Some(&state),
            report: Some((&torque, &timing)),
        };
        log.step(wall, parts).unwrap();
        if k % 50_000 == 0 {
            log.event(
                wall,
                &EventRecord {
                    seq: k,
                    t,
                    kind: "note".into(),
                    source: "plant".into(),
                    message: format!("step {k}"),
                },
            )
            .unwrap();
        }
        if k % 1000 == 999 {
            log.flush().unwrap();
        }
    }
    log.finish().unwrap();
}

/// Runs `cmd` to its end, its stdout into `out`, and returns its peak RSS
/// in kB (from wait4).
// wait4 reaps the child (std's `wait` has no rusage), which clippy cannot see.
#[allow(clippy::zombie_processes)]
fn peak_rss_kb(cmd: &mut Command, out: &Path) -> i64 {
    let child = cmd
        .stdout(std::fs::File::create(out).unwrap())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("npd starts");
    let mut status = 0;
    // SAFETY: an all-zero rusage is a valid value to be overwritten.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: wait4 on our own child's pid, with valid out-pointers.
    let r = unsafe { libc::wait4(child.id() as libc::pid_t, &mut status, 0, &mut usage) };
    assert_eq!(r, child.id() as libc::pid_t, "wait4");
    assert!(
        libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0,
        "{cmd:?} failed: {status}"
    );
    usage.ru_maxrss
}

#[test]
fn reading_a_log_ten_times_longer_takes_about_the_same_memory() {
    let dir = tempfile::tempdir().unwrap();
    let (short, long) = (dir.path().join("short.mcap"), dir.path().join("long.mcap"));
    write_log(&short, 10_000);
    write_log(&long, 100_000);
    let long_len = std::fs::metadata(&long).unwrap().len();
    // Far more than a reader may grow by (its decoded records are larger still).
    assert!(long_len > 5 << 20, "the long log is {long_len} bytes");

    let stdout = dir.path().join("stdout.json");
    let info = |p: &Path| {
        peak_rss_kb(
            common::npd().args(["info", p.to_str().unwrap(), "--json"]),
            &stdout,
        )
    };
    let report = |p: &Path| {
        let plots = dir.path().join("plots");
        let args = [
            "report",
            p.to_str().unwrap(),
            "--out",
            plots.to_str().unwrap(),
            "--json",
        ];
        peak_rss_kb(common::npd().args(args), &stdout)
    };
    let (info_short, info_long) = (info(&short), info(&long));
    // What was read is all of it.
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&stdout).unwrap()).unwrap();
    assert_eq!(v["steps_recorded"], 100_000);
    assert_eq!(v["steps_planned"], 100_000);
    // k % 10_007 == 5 for k < 100_000: 5, 10_012, …, 90_068.
    assert_eq!(v["deadline_misses"], 10);
    let (report_short, report_long) = (report(&short), report(&long));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&stdout).unwrap()).unwrap();
    assert_eq!(v["steps"], 100_000);
    eprintln!(
        "peak RSS [kB]: info {info_short} / {info_long}, report {report_short} / {report_long} (log of {long_len} bytes)"
    );
    // A reader that held the long log (or its records) whole would peak
    // at more than the log's size above the short one.
    for (what, a, b) in [
        ("npd info", info_short, info_long),
        ("npd report", report_short, report_long),
    ] {
        assert!(
            (b as f64) < 2.0 * a as f64,
            "{what}: peak RSS {b} kB on a log of 100000 steps, {a} kB on one of 10000"
        );
    }
}
