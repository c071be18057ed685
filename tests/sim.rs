//! `npd sim` and `npd reproduce` end to end.

mod common;

use common::*;
use serde_json::Value;

#[test]
fn sim_json_has_the_documented_fields() {
    let o = run(&["sim", config("paper-npd.toml").to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: Value = serde_json::from_str(&stdout(&o)).unwrap();
    let joints = v["joints"].as_array().unwrap();
    assert_eq!(joints.len(), 2);
    for j in joints {
        for key in [
            "settling_time_s",
            "overshoot_pct",
            "rise_time_s",
            "final_error_rad",
            "iae",
            "max_abs_torque_cmd_nm",
            "saturated_steps",
        ] {
            assert!(j.get(key).is_some(), "missing {key} in {j}");
        }
    }
    assert_eq!(v["steps"], 2000);
    assert_eq!(v["controller"], "npd");
}

#[test]
fn sim_out_writes_a_csv_with_one_row_per_step() {
    let dir = tempfile::tempdir().unwrap();
    let o = run(&[
        "sim",
        config("paper-pd.toml").to_str().unwrap(),
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(dir.path().join("trajectory.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 2001);
    assert!(lines[1].starts_with("0,0,0,0,"), "{}", lines[1]);
    assert!(dir.path().join("pd-position.png").exists());
}

#[test]
fn every_config_in_configs_loads_and_simulates() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
    let mut n = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "toml") {
            let o = run(&["sim", p.to_str().unwrap(), "--json"]);
            assert!(o.status.success(), "{}: {}", p.display(), stderr(&o));
            n += 1;
        }
    }
    assert!(n >= 2);
}

#[test]
fn reproduce_prints_both_columns_and_writes_figures_4_to_7() {
    let dir = tempfile::tempdir().unwrap();
    let o = npd()
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["reproduce", "--out", dir.path().to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let v: Value = serde_json::from_str(&stdout(&o)).unwrap();
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 8);
    // The paper's own figures appear unchanged beside the measurement.
    let paper: Vec<f64> = rows.iter().map(|r| r["paper"].as_f64().unwrap()).collect();
    assert_eq!(paper, [0.33, 0.003, 0.2, 0.001, 0.53, 0.0054, 0.52, 0.0035]);
    for stem in [
        "fig4-npd-position",
        "fig5-npd-error",
        "fig6-pd-position",
        "fig7-pd-error",
    ] {
        for ext in ["png", "svg"] {
            let p = dir.path().join(format!("{stem}.{ext}"));
            assert!(
                std::fs::metadata(&p).unwrap().len() > 1000,
                "{}",
                p.display()
            );
        }
    }
    let svg = std::fs::read_to_string(dir.path().join("fig4-npd-position.svg")).unwrap();
    assert!(svg.contains("time t [s]") && svg.contains("joint position q [rad]"));
}
