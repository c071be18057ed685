//! `npd bench` mechanics on short durations: interleaved rounds (every
//! condition once per round, seeded order), counts that add up, intervals
//! and verdicts in the JSON, merged histograms equal to the rounds', miss
//! causes that sum to the misses, files written, nothing left behind; and
//! `npd bench --compare` on synthetic results with a known difference, on a
//! real result against itself and on files that are not results. The
//! timing figures themselves are benchmark output and are not asserted.

mod common;

use std::collections::BTreeSet;
use std::path::Path;
use std::time::{Duration, SystemTime};

use common::*;
use hdrhistogram::Histogram;
use npd_realtime::latency::{Latency, read_hlog, write_hlog};
use rand::{Rng, SeedableRng};
use serde_json::{Value, json};

fn merged(hlogs: &Value) -> Histogram<u64> {
    let mut m = Latency::new("m").hist;
    for t in hlogs.as_array().unwrap() {
        m.add(read_hlog(t.as_str().unwrap().as_bytes()).unwrap())
            .unwrap();
    }
    m
}

fn bench_short(out: &Path, cfg: &Path) -> Value {
    let o = run(&[
        "bench",
        "--config",
        cfg.to_str().unwrap(),
        "--duration",
        "0.2",
        "--rounds",
        "2",
        "--seed",
        "7",
        "--wake",
        "event,spin-then-block",
        "--load",
        "1",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        !stderr(&o).contains("round 1/2"),
        "no progress with --json: {}",
        stderr(&o)
    );
    serde_json::from_str(&stdout(&o)).unwrap()
}

#[test]
fn bench_runs_interleaved_rounds_with_intervals_and_causes_and_compares_with_itself() {
    let _one = common::one_realtime_run_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_with_runtime(dir.path(), "paper-npd.toml", "watchdog_periods = 1000000");
    let out = dir.path().join("bench");
    let v = bench_short(&out, &cfg);
    assert_eq!(v["rate_hz"], 1000.0);
    assert_eq!(v["load"], 1);
    assert_eq!(v["rounds"], 2);
    assert_eq!(v["seed"], 7);

    // Every condition once per round.
    let all: BTreeSet<&str> = [
        "timer",
        "ipc/event",
        "loop/event",
        "lockstep/event",
        "ipc/spin-then-block",
        "loop/spin-then-block",
        "lockstep/spin-then-block",
    ]
    .into();
    let order = v["rounds_data"]["order"].as_array().unwrap();
    assert_eq!(order.len(), 2);
    for round in order {
        let labels: Vec<&str> = round
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_str().unwrap())
            .collect();
        assert_eq!(labels.len(), all.len(), "{labels:?}");
        assert_eq!(labels.iter().copied().collect::<BTreeSet<_>>(), all);
    }

    let m = v["measurements"].as_array().unwrap();
    let by_name = |n: &str| {
        m.iter()
            .find(|x| x["name"] == n)
            .unwrap_or_else(|| panic!("no {n} in {m:?}"))
    };
    // 2 rounds of 0.1 s at 1 kHz: 200 periods; a period already past after
    // a stall is backlog, not a wake-up, so at most 200 wake-ups.
    let count = |n: &str| by_name(n)["count"].as_u64().unwrap();
    assert!((1..=200).contains(&count("timer_wake_late")));
    let hlog = &v["rounds_data"]["hlog"];
    for wake in ["event", "spin-then-block"] {
        let rtt = by_name(&format!("ipc_round_trip/{wake}"));
        assert_eq!(
            rtt["count"].as_u64().unwrap() + rtt["deadline_misses"].as_u64().unwrap(),
            200,
            "{wake}"
        );
        assert!((1..=200).contains(&count(&format!("loop_plant_wake_late/{wake}"))));
        assert_eq!(count(&format!("loop_plant_start_late/{wake}")), 200);

        // The table's histograms are the rounds' merged, and the ratio
        // estimates are the merged quantiles' ratios.
        for name in [
            "timer_wake_late".to_owned(),
            format!("loop_plant_round_trip/{wake}"),
        ] {
            assert_eq!(hlog[&name].as_array().unwrap().len(), 2, "{name}");
            let h = merged(&hlog[&name]);
            assert_eq!(by_name(&name)["p99"], h.value_at_quantile(0.99), "{name}");
            assert_eq!(by_name(&name)["count"], h.len(), "{name}");
        }
        let mech = v["mechanisms"]
            .as_array()
            .unwrap()
            .iter()
            .find(|x| x["wake"] == wake)
            .unwrap();
        let late = merged(&hlog[&format!("loop_plant_wake_late/{wake}")]);
        let timer = merged(&hlog["timer_wake_late"]);
        let rtt_loop = merged(&hlog[&format!("loop_plant_round_trip/{wake}")]);
        let rtt_ipc = merged(&hlog[&format!("ipc_round_trip/{wake}")]);
        let q = |h: &Histogram<u64>, q: f64| h.value_at_quantile(q) as f64;
        for (key, expected) in [
            ("wake_late_p50_ratio", q(&late, 0.5) / q(&timer, 0.5)),
            ("wake_late_p99_ratio", q(&late, 0.99) / q(&timer, 0.99)),
            ("round_trip_p50_ratio", q(&rtt_loop, 0.5) / q(&rtt_ipc, 0.5)),
            (
                "round_trip_p99_ratio",
                q(&rtt_loop, 0.99) / q(&rtt_ipc, 0.99),
            ),
        ] {
            let r = &mech[key];
            let est = r["estimate"].as_f64().unwrap();
            assert!((est - expected).abs() < 1e-12, "{key}: {r} vs {expected}");
            let (lo, hi) = (
                r["ci95"][0].as_f64().unwrap(),
                r["ci95"][1].as_f64().unwrap(),
            );
            // With 2 rounds the resample of both rounds is drawn about 1000
            // times in 2000, so the interval holds the estimate.
            assert!(lo <= est && est <= hi, "{key}: {r}");
            let verdict = r["verdict"].as_str().unwrap();
            assert_eq!(
                verdict.starts_with("no measurable difference"),
                lo <= 1.0 && 1.0 <= hi,
                "{key}: {r}"
            );
        }
        // How far from the limits: the loop's round trip p50 over two
        // one-way hops and the compute, from the merged rounds.
        let hops = merged(&hlog[&format!("ipc_one_way/{wake}")]);
        let compute = merged(&hlog[&format!("loop_controller_compute/{wake}")]);
        let over = (q(&rtt_loop, 0.5) - 2.0 * q(&hops, 0.5) - q(&compute, 0.5)) / 1000.0;
        let lim = &mech["limits"]["round_trip_p50_over_hops_and_compute_us"];
        assert!(
            (lim["estimate"].as_f64().unwrap() - over).abs() < 1e-9,
            "{lim} vs {over}"
        );
        let ls = &mech["lockstep_steps_per_second"];
        assert!(ls["estimate"].as_f64().unwrap() > 0.0);
        assert!(ls["ci95"][0].as_f64().unwrap() <= ls["ci95"][1].as_f64().unwrap());
        // One cause per deadline miss, summed over the rounds.
        let causes: u64 = mech["miss_causes"]
            .as_object()
            .unwrap()
            .values()
            .map(|c| c.as_u64().unwrap())
            .sum();
        assert_eq!(
            causes,
            by_name(&format!("loop_plant_round_trip/{wake}"))["deadline_misses"]
                .as_u64()
                .unwrap(),
            "{wake}: {}",
            mech["miss_causes"]
        );
        let ipc_causes: u64 = mech["ipc_miss_causes"]
            .as_object()
            .unwrap()
            .values()
            .map(|c| c.as_u64().unwrap())
            .sum();
        assert_eq!(
            ipc_causes,
            rtt["deadline_misses"].as_u64().unwrap(),
            "{wake}: {}",
            mech["ipc_miss_causes"]
        );
        assert!(mech["loop_cpu_pct"].as_f64().is_some());
        assert!(mech["peak_rss_bytes"]["plant"].as_u64().unwrap() > 0);
    }
    for f in [
        "bench.json",
        "percentiles.png",
        "percentiles.svg",
        "hgrm/timer_wake_late.hgrm",
        "hgrm/ipc_round_trip-event.hgrm",
        "hgrm/loop_plant_round_trip-event.hgrm",
        "loop-event/round-0/run.mcap",
        "loop-event/round-1/run.mcap",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    let ids = v["run_ids"].as_array().unwrap();
    assert_eq!(
        ids.len(),
        2 * 3 * 2,
        "IPC baseline, loop and lockstep per mechanism per round: {ids:?}"
    );
    for id in ids {
        assert_run_left_nothing(id.as_str().unwrap());
    }

    // The saved result against itself: no figure differs.
    let saved = out.join("bench.json");
    let o = run(&[
        "bench",
        "--compare",
        saved.to_str().unwrap(),
        saved.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let c: Value = serde_json::from_str(&stdout(&o)).unwrap();
    let rows = c["figures"].as_array().unwrap();
    assert!(rows.len() > 20, "{}", rows.len());
    for r in rows {
        assert_eq!(r["significant"], false, "{r}");
        assert!(
            r["verdict"]
                .as_str()
                .unwrap()
                .starts_with("no significant difference"),
            "{r}"
        );
        assert!((r["b_over_a"]["estimate"].as_f64().unwrap() - 1.0).abs() < 1e-12);
        // Only a ratio of two conditions of the same rounds is within-run.
        let label = r["figure"].as_str().unwrap();
        assert_eq!(r["within_run"], label.contains(" / "), "{r}");
    }
    let figures: Vec<&str> = rows.iter().map(|r| r["figure"].as_str().unwrap()).collect();
    for f in [
        "timer_wake_late p99 [us]",
        "loop_plant_wake_late/event / timer_wake_late p99",
        "loop_plant_round_trip/spin-then-block / ipc_round_trip/spin-then-block p50",
        "lockstep/event [steps/s]",
    ] {
        assert!(figures.contains(&f), "{f} not in {figures:?}");
    }
}

#[test]
fn bench_without_json_prints_its_table_and_no_progress_when_not_a_terminal() {
    let _one = common::one_realtime_run_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bench");
    let o = run(&[
        "bench",
        "--config",
        config("paper-npd.toml").to_str().unwrap(),
        "--mode",
        "lockstep",
        "--wake",
        "event",
        "--duration",
        "0.1",
        "--rounds",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    assert!(text.contains("2 interleaved rounds (seed "), "{text}");
    assert!(text.contains("lockstep [steps/s]"), "{text}");
    assert!(!stderr(&o).contains("round "), "{}", stderr(&o));
}

/// A saved result of `rounds` rounds whose timer wake-ups are `scale` times
/// a common pattern (with a round effect of their own), and whose lockstep
/// rates are `rate_scale` times 100,000.
fn synthetic(seed: u64, rounds: usize, scale: f64, rate_scale: f64) -> Value {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut timer = Vec::new();
    let mut same = Vec::new();
    let mut rates = Vec::new();
    for _ in 0..rounds {
        let effect: f64 = rng.gen_range(0.9..1.1);
        let mut h = Latency::new("timer_wake_late").hist;
        let mut s = Latency::new("ipc_round_trip/event").hist;
        for _ in 0..500 {
            let x: f64 = rng.gen_range(10_000.0..30_000.0);
            h.record((scale * effect * x) as u64).unwrap();
            s.record(rng.gen_range(5_000..6_000)).unwrap();
        }
        let text = |h: &Histogram<u64>| {
            let mut b = Vec::new();
            write_hlog(h, &mut b, "x", SystemTime::UNIX_EPOCH, Duration::ZERO).unwrap();
            String::from_utf8(b).unwrap()
        };
        timer.push(text(&h));
        same.push(text(&s));
        rates.push(rate_scale * 100_000.0 * rng.gen_range(0.95..1.05));
    }
    json!({
        "rounds": rounds, "seed": seed, "machine": "synthetic", "rate_hz": 1000.0,
        "duration_s": 10.0, "load": 0, "fifo": true, "measurements": [],
        "mechanisms": [{"wake": "event", "miss_causes": {}, "lockstep_miss_causes": {}, "peak_rss_bytes": {}}],
        "run_ids": [], "controller": "synthetic",
        "rounds_data": {
            "order": [],
            "hlog": {"timer_wake_late": timer, "ipc_round_trip/event": same},
            "lockstep_steps_per_second": {"event": rates}
        }
    })
}

#[test]
fn compare_finds_a_known_difference_and_only_that() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.json");
    let b = dir.path().join("b.json");
    std::fs::write(&a, synthetic(1, 10, 1.0, 1.0).to_string()).unwrap();
    // B: timer wake-ups twice as late, lockstep 0.8 times as fast, the
    // other distribution the same (fresh samples of it).
    std::fs::write(&b, synthetic(2, 8, 2.0, 0.8).to_string()).unwrap();
    let o = run(&[
        "bench",
        "--compare",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let c: Value = serde_json::from_str(&stdout(&o)).unwrap();
    let row = |f: &str| {
        c["figures"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["figure"] == f)
            .unwrap_or_else(|| panic!("no {f} in {c}"))
            .clone()
    };
    for (f, truth) in [
        ("timer_wake_late p50 [us]", 2.0),
        ("timer_wake_late p99 [us]", 2.0),
        ("lockstep/event [steps/s]", 0.8),
    ] {
        let r = row(f);
        // An absolute figure of two runs: a change or the machine's drift.
        assert_eq!(r["within_run"], false, "{f}: {r}");
        assert!(
            r["verdict"]
                .as_str()
                .unwrap()
                .contains("cannot separate a change from drift"),
            "{f}: {r}"
        );
        let d = &r["b_over_a"];
        let (lo, hi) = (
            d["ci95"][0].as_f64().unwrap(),
            d["ci95"][1].as_f64().unwrap(),
        );
        assert!(lo <= truth && truth <= hi, "{f}: {r}");
        assert_eq!(r["significant"], true, "{f}: {r}");
        // Later wake-ups and fewer steps per second are both worse.
        assert!(r["verdict"].as_str().unwrap().contains("worse"), "{f}: {r}");
    }
    for f in [
        "ipc_round_trip/event p50 [us]",
        "ipc_round_trip/event p99 [us]",
    ] {
        let r = row(f);
        assert_eq!(r["significant"], false, "{f}: {r}");
    }
    // The table says the same.
    let o = run(&[
        "bench",
        "--compare",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("absolute figures: 3 of 5 moved beyond their runs' own scatter"),
        "{}",
        stdout(&o)
    );
}

#[test]
fn compare_refuses_files_that_are_not_bench_results_with_one_line_and_status_2() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.json");
    std::fs::write(&good, synthetic(1, 4, 1.0, 1.0).to_string()).unwrap();
    let mut torn = synthetic(1, 4, 1.0, 1.0);
    torn["rounds"] = json!(5);
    let cases = [
        ("text.json", "not json at all".to_owned()),
        (
            "summary.json",
            r#"{"run_id": "x", "steps_run": 3}"#.to_owned(),
        ),
        ("torn.json", torn.to_string()),
    ];
    for (name, text) in cases {
        let bad = dir.path().join(name);
        std::fs::write(&bad, text).unwrap();
        for args in [[&good, &bad], [&bad, &good]] {
            let o = run(&[
                "bench",
                "--compare",
                args[0].to_str().unwrap(),
                args[1].to_str().unwrap(),
            ]);
            assert_eq!(o.status.code(), Some(2), "{name}: {}", stderr(&o));
            let e = stderr(&o);
            assert_eq!(e.lines().count(), 1, "{e}");
            assert!(e.contains(name) && !e.contains("panicked"), "{e}");
        }
    }
    let missing = dir.path().join("missing.json");
    let o = run(&[
        "bench",
        "--compare",
        good.to_str().unwrap(),
        missing.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("missing.json"));
    // One round gives no interval: refused before anything runs.
    let o = run(&["bench", "--rounds", "1"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

#[test]
fn bench_measures_an_external_controller_in_every_round() {
    let _one = common::one_realtime_run_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bench");
    let o = npd()
        .env("PATH", path_with_venv())
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args([
            "bench",
            "--config",
            config("paper-pd.toml").to_str().unwrap(),
            "--mode",
            "lockstep",
            "--wake",
            "spin-then-block",
            "--duration",
            "0.1",
            "--rounds",
            "2",
            "--controller-cmd",
            "python3 python/examples/pd_gravity.py",
            "--json",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let v: Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(
        v["controller"],
        "external: python3 python/examples/pd_gravity.py"
    );
    let rate = &v["mechanisms"][0]["lockstep_steps_per_second"];
    assert!(rate["estimate"].as_f64().unwrap() > 0.0, "{rate}");
    // Each round: 20 x 0.05 s of lockstep at 1 kHz, all answered by the
    // external program.
    for k in 0..2 {
        let log = std::fs::read_to_string(
            out.join(format!("lockstep-spin-then-block/round-{k}/controller.log")),
        )
        .unwrap();
        assert!(log.contains("answered 1000 states"), "{log}");
    }
    for id in v["run_ids"].as_array().unwrap() {
        assert_run_left_nothing(id.as_str().unwrap());
        assert!(processes_with_run_env(id.as_str().unwrap()).is_empty());
    }
    // A program that does not exist: one line, status 2, before any round.
    let o = run(&[
        "bench",
        "--controller-cmd",
        "no-such-program-npd",
        "--out",
        dir.path().join("never").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(!dir.path().join("never").exists());
}

#[test]
fn bench_live_measures_the_loop_with_a_viewer_beside_the_same_loop_without() {
    let _one = common::one_realtime_run_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_with_runtime(dir.path(), "paper-pd.toml", "watchdog_periods = 1000000");
    let out = dir.path().join("bench");
    let o = run(&[
        "bench",
        "--config",
        cfg.to_str().unwrap(),
        "--duration",
        "1",
        "--rounds",
        "2",
        "--seed",
        "3",
        "--mode",
        "realtime",
        "--wake",
        "event",
        "--live",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The loops' recorders do not each announce their live view.
    assert!(!stderr(&o).contains("live view on ws://"), "{}", stderr(&o));
    let v: Value = serde_json::from_str(&stdout(&o)).unwrap();
    // The live loop is one more condition of every round.
    for round in v["rounds_data"]["order"].as_array().unwrap() {
        let labels: BTreeSet<&str> = round
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_str().unwrap())
            .collect();
        assert_eq!(
            labels,
            ["timer", "ipc/event", "loop/event", "live/event"].into()
        );
    }
    let hlog = &v["rounds_data"]["hlog"];
    let live = &v["mechanisms"][0]["live"];
    let q = |name: &str, q: f64| merged(&hlog[name]).value_at_quantile(q) as f64;
    for (key, what, p) in [
        ("wake_late_p50_ratio", "plant_wake_late", 0.5),
        ("wake_late_p99_ratio", "plant_wake_late", 0.99),
        ("round_trip_p50_ratio", "plant_round_trip", 0.5),
        ("round_trip_p99_ratio", "plant_round_trip", 0.99),
    ] {
        let expected =
            q(&format!("live_loop_{what}/event"), p) / q(&format!("loop_{what}/event"), p);
        let r = &live[key];
        let est = r["estimate"].as_f64().unwrap();
        assert!((est - expected).abs() < 1e-12, "{key}: {r} vs {expected}");
        let (lo, hi) = (
            r["ci95"][0].as_f64().unwrap(),
            r["ci95"][1].as_f64().unwrap(),
        );
        assert_eq!(
            r["verdict"]
                .as_str()
                .unwrap()
                .starts_with("no measurable difference"),
            lo <= 1.0 && 1.0 <= hi,
            "{key}: {r}"
        );
    }
    // The viewer got what the live loops' recorders served: some of the
    // messages their logs hold (it may connect after the first ones), never
    // more.
    let mut logged = 0u64;
    for r in 0..2 {
        let bytes = std::fs::read(out.join(format!("live-event/round-{r}/run.mcap"))).unwrap();
        logged += mcap::MessageStream::new(&bytes).unwrap().count() as u64;
    }
    let received = live["viewer_messages"].as_u64().unwrap();
    assert!(
        received > 0 && received <= logged,
        "{received} received, {logged} logged"
    );
    assert_eq!(
        live["plain_deadline_misses"],
        v["measurements"]
            .as_array()
            .unwrap()
            .iter()
            .find(|m| m["name"] == "loop_plant_round_trip/event")
            .unwrap()["deadline_misses"]
    );
    for id in v["run_ids"].as_array().unwrap() {
        assert_run_left_nothing(id.as_str().unwrap());
    }
}

#[test]
fn bench_vs_gives_every_loop_figure_b_over_a_with_a_paired_interval() {
    let _one = common::one_realtime_run_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_with_runtime(dir.path(), "paper-npd.toml", "watchdog_periods = 1000000");
    let out = dir.path().join("bench");
    let wake = "spin-then-block";
    let o = run(&[
        "bench",
        "--config",
        cfg.to_str().unwrap(),
        "--vs",
        cfg.to_str().unwrap(),
        "--duration",
        "0.3",
        "--rounds",
        "3",
        "--seed",
        "5",
        "--wake",
        wake,
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: Value = serde_json::from_str(&stdout(&o)).unwrap();

    // A and B once each in every round, in its shuffled order.
    for round in v["rounds_data"]["order"].as_array().unwrap() {
        let labels: Vec<&str> = round
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_str().unwrap())
            .collect();
        for c in ["loop", "vs-loop", "lockstep", "vs-lockstep"] {
            let c = format!("{c}/{wake}");
            assert_eq!(labels.iter().filter(|l| **l == c).count(), 1, "{labels:?}");
        }
    }
    let misses = &v["rounds_data"]["deadline_misses"];
    for c in ["loop", "vs-loop"] {
        assert_eq!(misses[format!("{c}/{wake}")].as_array().unwrap().len(), 3);
    }

    // A B/A (or B - A) row with an interval for every loop figure: p50 and
    // p99 of the seven loop distributions, misses per round, lockstep.
    let vs = &v["vs"];
    assert!(vs["a"].as_str().unwrap().contains("npd's own"), "{vs}");
    let rows = vs["figures"].as_array().unwrap();
    let mut expected: Vec<String> = [
        "controller_compute",
        "controller_state_latency",
        "plant_physics",
        "plant_round_trip",
        "plant_start_late",
        "plant_wake_late",
        "recorder_lag",
    ]
    .iter()
    .flat_map(|d| ["p50", "p99"].map(|p| format!("{d}/{wake} {p} [us]")))
    .collect();
    expected.push(format!("deadline misses/{wake} [per round]"));
    expected.push(format!("lockstep/{wake} [steps/s]"));
    let names: Vec<&str> = rows.iter().map(|r| r["figure"].as_str().unwrap()).collect();
    assert_eq!(names, expected);
    let mut same = 0;
    for r in rows {
        let change = if r["figure"].as_str().unwrap().starts_with("deadline misses") {
            &r["b_minus_a"]
        } else {
            &r["b_over_a"]
        };
        let [lo, hi] = [0, 1].map(|i| change["ci95"][i].as_f64().unwrap());
        assert!(lo.is_finite() && lo <= hi, "{r}");
        assert!(
            r["a"].as_f64().is_some() && r["b"].as_f64().is_some(),
            "{r}"
        );
        let verdict = change["verdict"].as_str().unwrap();
        same += usize::from(verdict.starts_with("no measurable difference"));
    }
    assert_eq!(vs["no_measurable_difference"], same);

    // The round trip p50's B/A is the merged histograms' (computed here
    // from the saved rounds, not by the code under test).
    let hlog = &v["rounds_data"]["hlog"];
    let q = |d: &str| merged(&hlog[format!("{d}/{wake}")]).value_at_quantile(0.5) as f64;
    let rtt = rows
        .iter()
        .find(|r| r["figure"] == format!("plant_round_trip/{wake} p50 [us]"))
        .unwrap();
    let expected = q("vs_loop_plant_round_trip") / q("loop_plant_round_trip");
    assert!((rtt["b_over_a"]["estimate"].as_f64().unwrap() - expected).abs() < 1e-12);
    for id in v["run_ids"].as_array().unwrap() {
        assert_run_left_nothing(id.as_str().unwrap());
    }

    // Bad input of B: one line, status 2, before anything runs.
    let missing = dir.path().join("missing-b.toml");
    for args in [
        ["--vs", missing.to_str().unwrap()],
        ["--vs-controller-cmd", "no-such-program-npd-b"],
    ] {
        let o = run(&[
            "bench",
            "--rounds",
            "2",
            "--out",
            out.to_str().unwrap(),
            args[0],
            args[1],
        ]);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        let e = stderr(&o);
        assert_eq!(e.lines().count(), 1, "{e}");
        assert!(e.contains(args[1]) || e.contains(args[0]), "{e}");
    }
}
