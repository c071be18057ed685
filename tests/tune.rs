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

/// Where each row's gains come from ("config", "Table 1", "tuned", "robust").
fn gains_from(rows: &[Value]) -> Vec<&str> {
    rows.iter()
        .map(|r| r["gains_from"].as_str().unwrap())
        .collect()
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

/// The in-sample statistics of a robust row, recomputed from the written
/// config through the scalar simulator of `npd sim` on the sampled plants.
fn resimulate(tuned: &Path, p: f64, samples: usize, seed: u64) -> (usize, usize, Vec<f64>) {
    let cfg = npd_model::Config::load(tuned).unwrap();
    let plants = npd_analysis::tune::sample_plants(&cfg, p, samples, seed);
    let (mut violating, mut unsettled, mut both) = (0, 0, Vec::new());
    for (i, plant) in plants.iter().enumerate() {
        // Each plant is a perturbation of the nominal one within ±p %.
        for (a, b) in [
            (
                plant.robot.arm.paper().unwrap().masses_kg,
                cfg.robot.arm.paper().unwrap().masses_kg,
            ),
            (
                plant.robot.arm.paper().unwrap().lengths_m,
                cfg.robot.arm.paper().unwrap().lengths_m,
            ),
            (
                plant.robot.viscous_friction.pair(),
                cfg.robot.viscous_friction.pair(),
            ),
            (
                plant.robot.disturbance_amplitude_nm.pair(),
                cfg.robot.disturbance_amplitude_nm.pair(),
            ),
        ] {
            for j in 0..2 {
                assert!((a[j] / b[j] - 1.0).abs() <= p / 100.0 + 1e-12, "plant {i}");
                assert_ne!(a[j], b[j], "plant {i} is perturbed");
            }
        }
        assert_eq!(
            plant.controller, cfg.controller,
            "the controller keeps its model"
        );
        let m = npd_sim::simulate(plant).unwrap().metrics();
        if m.iter()
            .any(|j| j.overshoot_pct > 0.5 || j.saturated_steps > 0)
        {
            violating += 1;
        }
        let t = m
            .iter()
            .map(|j| j.settling_time_s.unwrap_or(f64::INFINITY))
            .fold(0.0, f64::max);
        unsettled += usize::from(t.is_infinite());
        both.push(t);
    }
    both.sort_by(f64::total_cmp);
    (violating, unsettled, both)
}

#[test]
fn robust_gains_meet_the_constraints_on_every_sampled_plant_and_the_figures_re_simulate() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = short(dir.path(), "paper-pd.toml", &[]);
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let args = [
        "--robust",
        "--uncertainty",
        "8",
        "--samples",
        "4",
        "--test-samples",
        "6",
        "--budget",
        "150",
        "--seed",
        "3",
    ];
    let oa = tune(&cfg, &a, &args);
    assert!(oa.status.success(), "{}", stderr(&oa));
    let v: Value = serde_json::from_str(&stdout(&oa)).unwrap();
    let rows = v["rows"].as_array().unwrap();
    let from = gains_from(rows);
    assert_eq!(from, ["config", "tuned", "robust"]);
    let robust = &rows[2];
    assert_eq!(v["robust"]["test_seed"], 1_000_003);

    // The written config holds the robust gains; `npd sim` on it gives the
    // row's nominal figures.
    let tuned = a.join("tuned-pd.toml");
    let sim = run(&["sim", tuned.to_str().unwrap(), "--json"]);
    assert!(sim.status.success(), "{}", stderr(&sim));
    let s: Value = serde_json::from_str(&stdout(&sim)).unwrap();
    for j in 0..2 {
        for key in [
            "settling_time_s",
            "overshoot_pct",
            "final_error_rad",
            "saturated_steps",
        ] {
            assert_eq!(
                robust["evaluation"]["joints"][j][key], s["joints"][j][key],
                "joint {j} {key}"
            );
        }
    }

    // In sample: feasible on every plant tuned on, and the reported
    // statistics are what the scalar simulator gives on those plants.
    let (violating, unsettled, both) = resimulate(&tuned, 8.0, 4, 3);
    assert_eq!(violating, 0, "the constraints hold on every sampled plant");
    let r = &robust["robustness"];
    assert_eq!(r["samples"], 4);
    assert_eq!(r["violating_plants"], violating);
    assert_eq!(r["unsettled_plants"], unsettled);
    let worst = both.last().copied().filter(|t| t.is_finite());
    assert_eq!(r["settling_both_worst_s"].as_f64(), worst);
    // Nearest-rank median of 4 values: the 2nd.
    assert_eq!(
        r["settling_both_median_s"].as_f64(),
        Some(both[1]).filter(|t| t.is_finite())
    );

    // Out of sample: a fresh set (seed 3 + 1e6), re-simulated the same way.
    let (violating, unsettled, both) = resimulate(&tuned, 8.0, 6, 1_000_003);
    let o = &robust["out_of_sample"];
    assert_eq!(o["samples"], 6);
    assert_eq!(o["violating_plants"], violating);
    assert_eq!(o["unsettled_plants"], unsettled);
    assert_eq!(
        o["settling_both_worst_s"].as_f64(),
        both.last().copied().filter(|t| t.is_finite())
    );
    assert!(a.join("tuned-pd-nominal.toml").exists());

    // The same seed gives the same gains and figures.
    let ob = tune(&cfg, &b, &args);
    assert!(ob.status.success(), "{}", stderr(&ob));
    assert_eq!(
        std::fs::read_to_string(&tuned).unwrap(),
        std::fs::read_to_string(b.join("tuned-pd.toml")).unwrap()
    );
    let w: Value = serde_json::from_str(&stdout(&ob)).unwrap();
    assert_eq!(v["rows"], w["rows"]);
}

#[test]
fn bad_robust_arguments_exit_2_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = short(dir.path(), "paper-pd.toml", &[]);
    for (args, needle) in [
        (vec!["--robust", "--quantile", "1.5"], "--quantile"),
        (vec!["--quantile", "0.9"], "needs --robust"),
        (vec!["--test-seed", "3"], "--test-seed: needs --robust"),
        (
            vec!["--test-samples", "3"],
            "--test-samples: needs --robust",
        ),
        (vec!["--robust", "--samples", "0"], "--samples"),
        (vec!["--robust", "--uncertainty", "nan"], "--uncertainty"),
    ] {
        let o = tune(&cfg, &dir.path().join("out"), &args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        let err = stderr(&o);
        assert!(err.contains(needle), "{args:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    }
}

#[test]
fn a_urdf_arm_is_tuned_in_six_joints_and_its_tuned_config_simulates_as_reported() {
    let dir = tempfile::tempdir().unwrap();
    // The config names its URDF from its own folder, as configs/ does, and
    // the tuned configs go elsewhere: they name it from theirs (they named
    // `robots/ur5.urdf` from out/, where it is not).
    let arm = dir.path().join("arm");
    std::fs::create_dir_all(arm.join("robots")).unwrap();
    std::fs::copy(config("robots/ur5.urdf"), arm.join("robots/ur5.urdf")).unwrap();
    let text = std::fs::read_to_string(config("ur5-npd.toml"))
        .unwrap()
        .replace("duration_s = 3.0", "duration_s = 1.5");
    assert!(text.contains("urdf = \"robots/ur5.urdf\""));
    let cfg = write_config(&arm, "ur5-npd.toml", &text);
    let out = dir.path().join("out");
    let o = tune(&cfg, &out, &["--budget", "100", "--seed", "3"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: Value = serde_json::from_str(&stdout(&o)).unwrap();
    let rows = v["rows"].as_array().unwrap();
    // No Table 1 for a UR5: the config's gains, then the tuned ones.
    let from = gains_from(rows);
    assert_eq!(from, ["config", "tuned"], "{v}");
    // The config's gains overshoot; the search's do not.
    assert_eq!(rows[0]["evaluation"]["feasible"], false, "{}", rows[0]);
    let tuned = &rows[1]["evaluation"];
    assert_eq!(tuned["feasible"], true, "{tuned}");
    for p in ["ap", "bp", "ad"] {
        assert_eq!(
            tuned["gains"]["Npd"][p].as_array().unwrap().len(),
            6,
            "{tuned}"
        );
    }
    // npd sim of the written config (the trajectory's metrics, not the
    // tuner's streaming score) gives the reported figures.
    let file = out.join("tuned-npd.toml");
    let sim = run(&["sim", file.to_str().unwrap(), "--json"]);
    assert!(sim.status.success(), "{}", stderr(&sim));
    let s: Value = serde_json::from_str(&stdout(&sim)).unwrap();
    let joints = s["joints"].as_array().unwrap();
    assert_eq!(joints.len(), 6);
    for (j, m) in joints.iter().enumerate() {
        for f in ["overshoot_pct", "settling_time_s", "saturated_steps"] {
            assert_eq!(m[f], tuned["joints"][j][f], "joint {} {f}", j + 1);
        }
        assert!(m["overshoot_pct"].as_f64().unwrap() <= 0.5, "{m}");
    }
}

/// `npd sim` of the written config `tuned` on the perturbed `plant`, its
/// `[robot]` rewritten as a user would (mass_scale, friction, disturbance):
/// the joints' metrics, from a file, not from the tuner's memory.
fn sim_on_plant(tuned: &Path, plant: &npd_model::Config, dir: &Path) -> Vec<Value> {
    let mut t: toml::Table = std::fs::read_to_string(tuned).unwrap().parse().unwrap();
    let robot = t["robot"].as_table_mut().unwrap();
    let r = &plant.robot;
    for (key, v) in [
        ("mass_scale", &r.mass_scale),
        ("viscous_friction", &r.viscous_friction),
        ("coulomb_friction_nm", &r.coulomb_friction_nm),
        ("disturbance_amplitude_nm", &r.disturbance_amplitude_nm),
    ] {
        let values = v.iter().map(|x| toml::Value::Float(*x)).collect();
        robot.insert(key.into(), toml::Value::Array(values));
    }
    let file = dir.join("plant.toml");
    std::fs::write(&file, toml::to_string(&t).unwrap()).unwrap();
    let sim = run(&["sim", file.to_str().unwrap(), "--json"]);
    assert!(sim.status.success(), "{}", stderr(&sim));
    let s: Value = serde_json::from_str(&stdout(&sim)).unwrap();
    s["joints"].as_array().unwrap().clone()
}

#[test]
fn a_urdf_arm_is_tuned_robustly_and_its_figures_are_npd_sims_on_the_perturbed_plants() {
    let dir = tempfile::tempdir().unwrap();
    // 0.8 s runs keep this debug-build test short.
    let cfg = ur5_config(dir.path(), 0.8);
    let out = dir.path().join("out");
    let args = [
        "--robust",
        "--samples",
        "3",
        "--test-samples",
        "2",
        "--budget",
        "48",
        "--seed",
        "3",
    ];
    let o = tune(&cfg, &out, &args);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: Value = serde_json::from_str(&stdout(&o)).unwrap();
    let rows = v["rows"].as_array().unwrap();
    let from = gains_from(rows);
    assert_eq!(from, ["config", "tuned", "robust"], "{v}");
    let robust = &rows[2]["robustness"];
    assert_eq!(robust["samples"], 3);
    assert_eq!(robust["overshoot_worst_pct"].as_array().unwrap().len(), 6);
    // Each sampled plant: its bodies, friction and disturbance within
    // ±10 % of the nominal ones, and the controller's model unchanged.
    let tuned = out.join("tuned-npd.toml");
    let nominal = npd_model::Config::load(&tuned).unwrap();
    let plants = npd_analysis::tune::sample_plants(&nominal, 10.0, 3, 3);
    let (mut violating, mut worst, mut worst_error) = (0, [f64::NAN; 6], [f64::NAN; 6]);
    for (i, plant) in plants.iter().enumerate() {
        for j in 0..6 {
            let s = plant.robot.mass_scale[j];
            assert!(
                (s - 1.0).abs() <= 0.1 && s != 1.0,
                "plant {i} joint {j}: {s}"
            );
            let f = plant.robot.viscous_friction[j] / nominal.robot.viscous_friction[j];
            assert!(
                !(f.is_finite() && (f - 1.0).abs() > 0.1),
                "plant {i} joint {j}"
            );
        }
        assert_eq!(plant.controller, nominal.controller, "plant {i}");
        let joints = sim_on_plant(&tuned, plant, dir.path());
        violating += usize::from(joints.iter().any(|j| {
            j["overshoot_pct"].as_f64().is_none_or(|o| o > 0.5)
                || j["saturated_steps"].as_u64() != Some(0)
        }));
        for (j, m) in joints.iter().enumerate() {
            worst[j] = worst[j].max(m["overshoot_pct"].as_f64().unwrap());
            let e = m["final_error_rad"].as_f64().unwrap().abs();
            worst_error[j] = worst_error[j].max(e);
        }
    }
    // The figures are those of `npd sim` on the plants' files.
    assert_eq!(robust["violating_plants"], violating, "{robust}");
    assert_eq!(
        robust["overshoot_worst_pct"],
        serde_json::json!(worst),
        "{robust}"
    );
    let e = &robust["final_error_worst_rad"];
    assert_eq!(e, &serde_json::json!(worst_error), "{robust}");
    // Heavier or lighter bodies than the controller's model leave other
    // final errors than the nominal plant's.
    let nominal_error = rows[2]["evaluation"]["joints"][1]["final_error_rad"].as_f64();
    assert_ne!(e[1].as_f64(), nominal_error.map(f64::abs), "{robust}");
    // The robust search keeps the constraints on every plant it tuned on.
    assert_eq!(violating, 0, "{robust}");
}
