//! `npd bench` mechanics on short durations: counts add up, JSON fields are
//! there, files are written. The figures themselves are benchmark output
//! and are not asserted here.

mod common;

use common::*;
use serde_json::Value;

#[test]
fn bench_measures_baselines_loop_and_lockstep_and_writes_its_files() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_with_runtime(dir.path(), "paper-npd.toml", "watchdog_periods = 1000000");
    let out = dir.path().join("bench");
    let o = run(&[
        "bench",
        "--config",
        cfg.to_str().unwrap(),
        "--duration",
        "0.3",
        "--wake",
        "event,spin-then-block",
        "--load",
        "1",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["rate_hz"], 1000.0);
    assert_eq!(v["load"], 1);
    let m = v["measurements"].as_array().unwrap();
    let by_name = |n: &str| {
        m.iter()
            .find(|x| x["name"] == n)
            .unwrap_or_else(|| panic!("no {n} in {m:?}"))
    };
    // 0.3 s at 1 kHz: 300 periods; a period already past after a stall is
    // backlog, not a wake-up, so at most 300 wake-ups.
    let wakes = |n: &str| by_name(n)["count"].as_u64().unwrap();
    assert!((1..=300).contains(&wakes("timer_wake_late")));
    for wake in ["event", "spin-then-block"] {
        let rtt = by_name(&format!("ipc_round_trip/{wake}"));
        let answered = rtt["count"].as_u64().unwrap();
        assert_eq!(
            answered + rtt["deadline_misses"].as_u64().unwrap(),
            300,
            "{wake}"
        );
        let loop_wakes = by_name(&format!("loop_plant_wake_late/{wake}"))["count"]
            .as_u64()
            .unwrap();
        assert!((1..=300).contains(&loop_wakes), "{loop_wakes}");
        assert_eq!(
            by_name(&format!("loop_plant_start_late/{wake}"))["count"],
            300,
            "every step starts"
        );
        for key in ["min", "p50", "p90", "p99", "p999", "p9999", "max"] {
            assert!(rtt.get(key).is_some(), "{key}");
        }
    }
    let mech = v["mechanisms"].as_array().unwrap();
    assert_eq!(mech.len(), 2);
    for x in mech {
        assert!(x["lockstep_steps_per_second"].as_f64().unwrap() > 0.0);
        assert!(x["wake_late_p99_ratio"].as_f64().is_some());
        assert!(x["round_trip_p50_ratio"].as_f64().is_some());
        assert!(x["loop_cpu_pct"].as_f64().is_some());
        assert!(x["peak_rss_bytes"]["plant"].as_u64().unwrap() > 0);
    }
    for f in [
        "bench.json",
        "percentiles.png",
        "percentiles.svg",
        "hgrm/timer_wake_late.hgrm",
        "hgrm/ipc_round_trip-event.hgrm",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    let ids = v["run_ids"].as_array().unwrap();
    assert_eq!(
        ids.len(),
        3 * 2,
        "IPC baseline, loop and lockstep per mechanism: {ids:?}"
    );
    for id in ids {
        assert_run_left_nothing(id.as_str().unwrap());
    }
}
