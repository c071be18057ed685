//! `npd campaign` end to end: reproducible from its seed, every task's
//! figures re-simulated through `npd sim`, and the statistics recomputed
//! independently from the reported rows.

mod common;

use std::path::{Path, PathBuf};

use common::*;
use serde_json::Value;

/// The paper's config with the given gains (the tuned gains of the README,
/// which settle on the paper's step), written into `dir`.
fn with_gains(dir: &Path, name: &str, paper: &str, from: &str, to: &str) -> PathBuf {
    let text = std::fs::read_to_string(config(paper)).unwrap();
    assert!(text.contains(from));
    write_config(dir, name, &text.replace(from, to))
}

fn gains(dir: &Path) -> (PathBuf, PathBuf) {
    (
        with_gains(
            dir,
            "npd.toml",
            "paper-npd.toml",
            "ap = [90.0, 20.0]\nbp = [560.0, 950.0]\nad = [14.0, 0.6]",
            "ap = [29.0465, 33.595]\nbp = [191.3645, 11.8131]\nad = [1.6434, 0.1674]",
        ),
        with_gains(
            dir,
            "pd.toml",
            "paper-pd.toml",
            "kp = [460.0, 115.0]\nkd = [160.0, 28.0]",
            "kp = [436.265, 117.5809]\nkd = [163.6356, 30.5269]",
        ),
    )
}

fn campaign(args: &[&str]) -> (Value, String) {
    let mut all = vec!["campaign"];
    all.extend_from_slice(args);
    all.push("--json");
    let o = run(&all);
    assert!(o.status.success(), "{}", stderr(&o));
    (serde_json::from_str(&stdout(&o)).unwrap(), stderr(&o))
}

/// Two-sided exact Wilcoxon p by enumerating every sign pattern.
fn wilcoxon_by_enumeration(d: &[f64]) -> f64 {
    let d: Vec<f64> = d.iter().copied().filter(|x| *x != 0.0).collect();
    let n = d.len();
    if n == 0 {
        return 1.0;
    }
    let rank = |i: usize| {
        let a = d[i].abs();
        let smaller = d.iter().filter(|x| x.abs() < a).count() as f64;
        let equal = d.iter().filter(|x| x.abs() == a).count() as f64;
        1.0 + smaller + (equal - 1.0) / 2.0
    };
    let r: Vec<f64> = (0..n).map(rank).collect();
    let w: f64 = (0..n).filter(|&i| d[i] > 0.0).map(|i| r[i]).sum();
    let (mut le, mut ge) = (0.0, 0.0);
    for mask in 0u32..(1 << n) {
        let s: f64 = (0..n).filter(|i| mask >> i & 1 == 1).map(|i| r[i]).sum();
        le += f64::from(u8::from(s <= w + 1e-9));
        ge += f64::from(u8::from(s >= w - 1e-9));
    }
    let total = f64::from(1u32 << n);
    (2.0 * (le / total).min(ge / total)).min(1.0)
}

#[test]
fn campaign_re_simulates_and_its_statistics_recompute_and_the_seed_fixes_it() {
    let dir = tempfile::tempdir().unwrap();
    let (npd, pd) = gains(dir.path());
    let out = dir.path().join("out");
    let args = [
        config("paper-npd.toml").to_str().unwrap().to_owned(),
        "--tasks".into(),
        "8".into(),
        "--samples".into(),
        "2".into(),
        "--seed".into(),
        "5".into(),
        "--resamples".into(),
        "2000".into(),
        "--npd-gains".into(),
        npd.to_str().unwrap().into(),
        "--pd-gains".into(),
        pd.to_str().unwrap().into(),
        "--out".into(),
        out.to_str().unwrap().into(),
    ];
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let (v, _) = campaign(&args);
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 8);
    assert_eq!(rows[0]["task"]["target"], serde_json::json!([1.0, 1.5]));

    // Every task's nominal settling time is what `npd sim` gives for that
    // start, target and gains.
    let cens = v["censored_at_s"].as_f64().unwrap();
    let mut pairs = Vec::new();
    for r in rows {
        let t = &r["task"];
        let mut times = Vec::new();
        for (side, file) in [("npd", &npd), ("pd", &pd)] {
            let text = std::fs::read_to_string(file)
                .unwrap()
                .replace(
                    "q_rad = [0.0, 0.0]",
                    &format!("q_rad = [{}, {}]", t["start"][0], t["start"][1]),
                )
                .replace(
                    "q_rad = [1.0, 1.5]",
                    &format!("q_rad = [{}, {}]", t["target"][0], t["target"][1]),
                );
            let cfg = write_config(dir.path(), "task.toml", &text);
            let sim = run(&["sim", cfg.to_str().unwrap(), "--json"]);
            assert!(sim.status.success(), "{}", stderr(&sim));
            let s: Value = serde_json::from_str(&stdout(&sim)).unwrap();
            let later = s["joints"]
                .as_array()
                .unwrap()
                .iter()
                .map(|j| j["settling_time_s"].as_f64())
                .try_fold(0.0_f64, |a, x| x.map(|x| a.max(x)));
            assert_eq!(
                r[side]["settling_s"].as_f64(),
                later,
                "task {} {side}",
                r["index"]
            );
            for j in 0..2 {
                let row = r[side]["joints"][j].as_object().unwrap();
                assert_eq!(row.len(), 7);
                for (key, value) in row {
                    assert_eq!(
                        value, &s["joints"][j][key],
                        "task {} {side} {key}",
                        r["index"]
                    );
                }
            }
            times.push(later.unwrap_or(cens));
        }
        pairs.push((times[0], times[1]));
    }
    assert!(
        pairs.iter().filter(|(n, p)| n != p).count() >= 3,
        "enough tasks differ for the statistics to mean something: {pairs:?}"
    );

    // The statistics, recomputed from those times.
    let c = &v["nominal"];
    let npd_faster = pairs.iter().filter(|(n, p)| n < p).count();
    let pd_faster = pairs.iter().filter(|(n, p)| p < n).count();
    assert_eq!(c["npd_faster"], npd_faster);
    assert_eq!(c["pd_faster"], pd_faster);
    assert_eq!(c["ties"], 8 - npd_faster - pd_faster);
    let mut ratios: Vec<f64> = pairs.iter().map(|(n, p)| n / p).collect();
    ratios.sort_by(f64::total_cmp);
    let median = 0.5 * (ratios[3] + ratios[4]);
    assert!((c["median_ratio"].as_f64().unwrap() - median).abs() < 1e-12);
    let (lo, hi) = (
        c["ratio_ci95"][0].as_f64().unwrap(),
        c["ratio_ci95"][1].as_f64().unwrap(),
    );
    assert!(lo <= median && median <= hi, "{lo} {median} {hi}");
    assert!(lo >= ratios[0] && hi <= ratios[7]);
    let d: Vec<f64> = pairs.iter().map(|(n, p)| p - n).collect();
    let p = c["wilcoxon"]["p_two_sided"].as_f64().unwrap();
    assert!((p - wilcoxon_by_enumeration(&d)).abs() < 1e-12, "{p}");
    assert!(v["verdict"].as_str().unwrap().contains("of 8 tasks"));
    for f in [
        "tasks.csv",
        "campaign-settling.png",
        "campaign-settling.svg",
        "campaign-robustness.png",
        "campaign-robustness.svg",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    let csv = std::fs::read_to_string(out.join("tasks.csv")).unwrap();
    assert_eq!(csv.lines().count(), 9);

    // The same seed, the same campaign; another seed, other tasks.
    let (w, _) = campaign(&args);
    for key in ["rows", "nominal", "robust_p90", "verdict"] {
        assert_eq!(v[key], w[key], "{key}");
    }
    let other: Vec<&str> = args
        .iter()
        .map(|a| if *a == "5" { "6" } else { a })
        .collect();
    let (x, _) = campaign(&other);
    assert_ne!(v["rows"][1]["task"], x["rows"][1]["task"]);
}

#[test]
fn campaign_tunes_both_once_reproducibly() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(config("paper-npd.toml"))
        .unwrap()
        .replace("rate_hz = 1000.0", "rate_hz = 250.0");
    let cfg = write_config(dir.path(), "npd250.toml", &text);
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let run_in = |out: &Path| {
        campaign(&[
            cfg.to_str().unwrap(),
            "--tuning",
            "once",
            "--tasks",
            "3",
            "--train-tasks",
            "2",
            "--budget",
            "40",
            "--samples",
            "1",
            "--resamples",
            "200",
            "--out",
            out.to_str().unwrap(),
        ])
        .0
    };
    let v = run_in(&a);
    assert_eq!(v["gains_from"][0], "tuned once on tasks 0-1");
    assert!(v["nominal_held_out"]["tasks"] == 1);
    let w = run_in(&b);
    for f in ["campaign-npd.toml", "campaign-pd.toml"] {
        let t = std::fs::read_to_string(a.join(f)).unwrap();
        assert_eq!(t, std::fs::read_to_string(b.join(f)).unwrap(), "{f}");
        // The written config loads.
        let sim = run(&["sim", a.join(f).to_str().unwrap(), "--json"]);
        assert!(sim.status.success(), "{}", stderr(&sim));
    }
    assert_eq!(v["rows"], w["rows"]);
}

#[test]
fn campaign_tunes_each_task_reproducibly() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(config("paper-npd.toml"))
        .unwrap()
        .replace("rate_hz = 1000.0", "rate_hz = 250.0");
    let cfg = write_config(dir.path(), "npd250.toml", &text);
    let run_in = |seed: &str| {
        campaign(&[
            cfg.to_str().unwrap(),
            "--tasks",
            "3",
            "--budget",
            "30",
            "--samples",
            "1",
            "--resamples",
            "200",
            "--seed",
            seed,
            "--out",
            dir.path().join(seed).to_str().unwrap(),
        ])
        .0
    };
    let v = run_in("2");
    assert_eq!(v["gains_from"][1], "tuned on each task");
    assert!(v["nominal_held_out"].is_null());
    let rows = v["rows"].as_array().unwrap();
    // Each task has its own gains (a search per task), and they re-simulate.
    assert_ne!(rows[0]["npd"]["gains"], rows[1]["npd"]["gains"]);
    assert_eq!(v["rows"], run_in("2")["rows"], "same seed, same campaign");
}

#[test]
fn bad_campaign_arguments_exit_2_with_one_line() {
    let npd = config("paper-npd.toml");
    let pd = config("paper-pd.toml");
    for (args, needle) in [
        (vec!["--tasks", "0"], "--tasks"),
        (vec!["--uncertainty=-3"], "--uncertainty"),
        (vec!["--npd-gains", pd.to_str().unwrap()], "--npd-gains"),
    ] {
        let mut all = vec!["campaign", npd.to_str().unwrap()];
        all.extend_from_slice(&args);
        let o = run(&all);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        let err = stderr(&o);
        assert!(err.contains(needle), "{args:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    }
}
