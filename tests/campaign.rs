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

/// `task`'s start and target and the `gains` of a campaign row (its JSON)
/// put into the config `cfg`, as a user would write them.
fn task_config(cfg: &Path, task: &Value, gains: &Value, dir: &Path) -> PathBuf {
    let mut t: toml::Table = std::fs::read_to_string(cfg).unwrap().parse().unwrap();
    let list = |v: &Value| -> toml::Value {
        let xs = v.as_array().unwrap().iter();
        toml::Value::Array(
            xs.map(|x| toml::Value::Float(x.as_f64().unwrap()))
                .collect(),
        )
    };
    t["initial"].as_table_mut().unwrap()["q_rad"] = list(&task["start"]);
    t["target"].as_table_mut().unwrap()["q_rad"] = list(&task["target"]);
    let mut c = toml::Table::new();
    let (kind, g) = gains.as_object().unwrap().iter().next().unwrap();
    c.insert("kind".into(), toml::Value::String(kind.to_lowercase()));
    for (k, v) in g.as_object().unwrap() {
        let value = match v {
            Value::Array(_) => list(v),
            x => toml::Value::Float(x.as_f64().unwrap()),
        };
        c.insert(k.clone(), value);
    }
    t.insert("controller".into(), toml::Value::Table(c));
    write_config(dir, "task.toml", &toml::to_string(&t).unwrap())
}

#[test]
fn a_urdf_arm_campaign_draws_its_tasks_near_the_configs_pose_and_its_rows_are_npd_sims() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = ur5_config(dir.path(), 0.8);
    let out = dir.path().join("out");
    // NPD tuned on each task, PD's gains given (so that every task has a
    // side with gains).
    let pd = config("ur5-pd.toml");
    let args = [
        cfg.to_str().unwrap(),
        "--pd-gains",
        pd.to_str().unwrap(),
        "--tasks",
        "3",
        "--budget",
        "15",
        "--samples",
        "2",
        "--resamples",
        "200",
        "--seed",
        "2",
        "--out",
        out.to_str().unwrap(),
    ];
    let (v, _) = campaign(&args);
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3);
    let nominal = npd_model::Config::load(&cfg).unwrap();
    let chain = npd_model::config::robot_chain(&cfg).unwrap().unwrap();
    assert_eq!(
        rows[0]["task"]["start"],
        serde_json::json!(*nominal.initial_q)
    );
    assert_eq!(
        rows[0]["task"]["target"],
        serde_json::json!(*nominal.target_q)
    );
    for r in &rows[1..] {
        for (j, joint) in chain.joints.iter().enumerate() {
            let (a, b) = (
                r["task"]["start"][j].as_f64().unwrap(),
                r["task"]["target"][j].as_f64().unwrap(),
            );
            let step = (b - a).abs();
            assert!((0.1..=1.2).contains(&step), "joint {j}: {r}");
            for q in [a, b] {
                assert!((q - nominal.initial_q[j]).abs() <= 0.6, "joint {j}: {r}");
                let l = &joint.limits;
                assert!(
                    l.lower >= l.upper || (l.lower..=l.upper).contains(&q),
                    "{j}"
                );
            }
        }
    }
    // Each row's nominal figures are `npd sim`'s on that task with its gains.
    let mut checked = 0;
    for r in rows {
        for side in ["npd", "pd"] {
            let Some(gains) = r[side]["gains"].as_object().map(|_| &r[side]["gains"]) else {
                // No feasible gains found: the side counts as violating.
                assert_eq!(r[side]["violates"], true, "{r}");
                assert!(r[side]["settling_s"].is_null(), "{r}");
                continue;
            };
            let file = task_config(&cfg, &r["task"], gains, dir.path());
            let sim = run(&["sim", file.to_str().unwrap(), "--json"]);
            assert!(sim.status.success(), "{}", stderr(&sim));
            let mut s: Value = serde_json::from_str(&stdout(&sim)).unwrap();
            // `npd sim` numbers its joints; the figures are the same.
            for j in s["joints"].as_array_mut().unwrap() {
                j.as_object_mut().unwrap().remove("joint");
            }
            assert_eq!(r[side]["joints"], s["joints"], "task {} {side}", r["index"]);
            checked += 1;
        }
    }
    assert!(checked >= 3, "{checked} of 6 sides had gains");
    let csv = std::fs::read_to_string(out.join("tasks.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(header.starts_with("task,training,q1_start,"), "{header}");
    assert!(header.contains(",q6_start,q1_target,") && header.contains(",q6_target,"));
    assert_eq!(csv.lines().count(), 4);
}
