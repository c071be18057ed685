//! The n-joint dynamics of npd-robot against Pinocchio (PyPI `pin`, in the
//! tests' virtual environment): M (CRBA), G, C q̇, ABA and RNEA at random
//! states of real arms' URDFs (configs/robots/, from example-robot-data),
//! to 1e-9 relative. The states and Pinocchio's answers come from
//! python/tests/pinocchio_ref.py; npd-robot reads the same URDF itself.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use npd_robot::{ChainSpec, Workspace, urdf};
use serde_json::Value;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Pinocchio's answers for `samples` random states of `robot`.
fn pinocchio(robot: &str, locks: &[(&str, f64)], gravity: f64, seed: u64) -> Value {
    pinocchio_scaled(robot, locks, &[], gravity, seed)
}

/// The same, with the bodies of the joints in `scales` made heavier in
/// Pinocchio's own model (`--mass-scale`).
fn pinocchio_scaled(
    robot: &str,
    locks: &[(&str, f64)],
    scales: &[(&str, f64)],
    gravity: f64,
    seed: u64,
) -> Value {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ref.json");
    let mut cmd = Command::new(common::python_venv_bin().join("python3"));
    cmd.arg(root().join("python/tests/pinocchio_ref.py"))
        .arg("--urdf")
        .arg(urdf_path(robot))
        .args(["--gravity", &gravity.to_string(), "--samples", "40"])
        .args(["--seed", &seed.to_string(), "--out"])
        .arg(&out);
    for (j, v) in locks {
        cmd.arg("--lock").arg(format!("{j}={v}"));
    }
    for (j, s) in scales {
        cmd.arg("--mass-scale").arg(format!("{j}={s}"));
    }
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap()
}

/// configs/robots/ROBOT.urdf, or the file `robot` names from the root.
fn urdf_path(robot: &str) -> PathBuf {
    match robot.ends_with(".urdf") {
        true => root().join(robot),
        false => root().join("configs/robots").join(format!("{robot}.urdf")),
    }
}

fn vector(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// ‖ours − theirs‖∞ ≤ 1e-9 ‖theirs‖∞ (absolute below 1e-9).
fn assert_close(what: &str, k: usize, ours: &[f64], theirs: &[f64]) {
    assert_eq!(ours.len(), theirs.len(), "{what}");
    let scale = theirs.iter().fold(1e-9_f64, |m, x| m.max(x.abs()));
    let err = ours
        .iter()
        .zip(theirs)
        .fold(0.0_f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(
        err <= 1e-9 * scale,
        "sample {k}: {what} differs from Pinocchio's by {:.3e} relative\n ours   {ours:?}\n theirs {theirs:?}",
        err / scale
    );
}

fn check(robot: &str, locks: &[(&str, f64)], gravity: f64, seed: u64) -> usize {
    check_scaled(robot, locks, &[], gravity, seed)
}

/// [`check`] with the bodies of `scales` heavier, in Pinocchio's model and
/// by [`npd_robot::Chain::with_mass_scale`] in ours.
fn check_scaled(
    robot: &str,
    locks: &[(&str, f64)],
    scales: &[(&str, f64)],
    gravity: f64,
    seed: u64,
) -> usize {
    let spec = ChainSpec {
        fixed_joints: locks.iter().map(|(j, v)| (j.to_string(), *v)).collect(),
        gravity_mps2: gravity,
        ..ChainSpec::default()
    };
    check_spec(robot, locks, scales, &spec, seed)
}

/// [`check_scaled`] with our chain read by `spec`, Pinocchio's with `locks`.
fn check_spec(
    robot: &str,
    locks: &[(&str, f64)],
    scales: &[(&str, f64)],
    spec: &ChainSpec,
    seed: u64,
) -> usize {
    let reference = pinocchio_scaled(robot, locks, scales, spec.gravity_mps2, seed);
    let chain = urdf::read_file(&urdf_path(robot), spec).unwrap();
    let factor = |name: &str| scales.iter().find(|(j, _)| *j == name).map_or(1.0, |s| s.1);
    let scale: Vec<f64> = chain.joint_names().into_iter().map(factor).collect();
    let chain = chain.with_mass_scale(&scale);
    let names: Vec<&str> = reference["joint_names"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_str().unwrap())
        .collect();
    assert_eq!(
        chain.joint_names(),
        names,
        "the same joints in the same order"
    );
    let mut w = Workspace::new(&chain);
    let samples = reference["samples"].as_array().unwrap();
    for (k, s) in samples.iter().enumerate() {
        let (q, v, a, tau) = (
            vector(&s["q"]),
            vector(&s["v"]),
            vector(&s["a"]),
            vector(&s["tau"]),
        );
        let m: Vec<f64> = s["M"].as_array().unwrap().iter().flat_map(vector).collect();
        let ours = chain.mass_matrix(&mut w, &q).transpose();
        assert_close("M", k, ours.as_slice(), &m);
        assert_close("G", k, chain.gravity_torques(&mut w, &q), &vector(&s["g"]));
        assert_close(
            "C q̇",
            k,
            chain.coriolis_torques(&mut w, &q, &v),
            &vector(&s["c"]),
        );
        assert_close(
            "ABA",
            k,
            chain.forward_dynamics(&mut w, &q, &v, &tau),
            &vector(&s["aba"]),
        );
        assert_close(
            "RNEA",
            k,
            chain.inverse_dynamics(&mut w, &q, &v, &a),
            &vector(&s["rnea"]),
        );
    }
    samples.len()
}

#[test]
fn ur5_matches_pinocchio() {
    assert_eq!(check("ur5", &[], 9.81, 1), 40);
}

#[test]
fn panda_with_its_fingers_held_matches_pinocchio() {
    let fingers = [("panda_finger_joint1", 0.02), ("panda_finger_joint2", 0.03)];
    assert_eq!(check("panda", &fingers, 9.81, 2), 40);
}

#[test]
fn a_ur5_with_heavier_bodies_matches_pinocchio_with_the_same() {
    // What a perturbed plant of `npd tune --robust` is for a URDF arm.
    let scales = [
        ("shoulder_lift_joint", 1.3),
        ("elbow_joint", 0.7),
        ("wrist_3_joint", 2.0),
    ];
    assert_eq!(check_scaled("ur5", &[], &scales, 9.81, 6), 40);
}

#[test]
fn a_mobile_arm_with_its_off_chain_joints_held_matches_pinocchio_with_them_locked() {
    // tests/data/mobile-arm.urdf: wheels on the base, a camera panning on
    // the arm's second link (limits [0.2, 1]), mimicking fingers past the
    // tip. hold_off_chain holds them at 0, or at the limit nearest 0; the
    // locks here are written by hand from the file.
    let locks = [
        ("wheel_left_joint", 0.0),
        ("wheel_right_joint", 0.0),
        ("camera_pan_joint", 0.2),
        ("finger_left_joint", 0.0),
        ("finger_right_joint", 0.0),
    ];
    let spec = ChainSpec {
        tip_link: Some("tool".into()),
        hold_off_chain: true,
        ..ChainSpec::default()
    };
    let robot = "tests/data/mobile-arm.urdf";
    assert_eq!(check_spec(robot, &locks, &[], &spec, 7), 40);
    let chain = urdf::read_file(&urdf_path(robot), &spec).unwrap();
    let held: Vec<(&str, f64)> = chain.held.iter().map(|(n, v)| (n.as_str(), *v)).collect();
    assert_eq!(held, locks, "the joints held, in the file's order");
}

#[test]
fn kinova_matches_pinocchio() {
    assert_eq!(check("kinova", &[], 9.81, 3), 40);
}

#[test]
fn the_paper_arm_matches_pinocchio() {
    assert_eq!(check("paper-2link", &[], 9.8, 4), 40);
}

/// `npd robot --json` shows Pinocchio's G(q) at the pose asked for.
#[test]
fn npd_robot_shows_the_gravity_torques_pinocchio_gives() {
    let reference = pinocchio("ur5", &[], 9.81, 5);
    let s = &reference["samples"][0];
    let q: Vec<String> = vector(&s["q"]).iter().map(|x| format!("{x:e}")).collect();
    let o = common::npd()
        .arg("robot")
        .arg(urdf_path("ur5"))
        .args(["--json", "--at", &q.join(",")])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", common::stderr(&o));
    let view: Value = serde_json::from_slice(&o.stdout).unwrap();
    let ours: Vec<f64> = view["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j["gravity_torque"].as_f64().unwrap())
        .collect();
    assert_close("npd robot's G", 0, &ours, &vector(&s["g"]));
    assert_eq!(view["dof"], 6);
}
