//! URDF arms in the three-process loop: the Panda (7 joints) and the UR5
//! (6) of configs/robots/, protocol v2, run in lockstep and equal `npd sim`
//! of the same config bit for bit; the Panda's log carries its URDF, its
//! joint names and its frames.

mod common;

use common::*;

#[test]
fn the_panda_and_the_ur5_in_lockstep_are_npd_sim_bit_for_bit() {
    for (name, dof) in [
        ("panda-pd.toml", 7),
        ("panda-npd.toml", 7),
        ("ur5-pd.toml", 6),
        ("ur5-npd.toml", 6),
    ] {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        let config = config(name);
        let (code, summary, err) =
            npd_run(&config, &out, &["--mode", "lockstep", "--duration", "0.3"]);
        assert_eq!(code, 0, "{name}: {err}");
        assert_eq!(summary["steps_run"], 300, "{name}: {summary}");
        let (_, traj, cfg) = recorded(&out);
        assert_eq!(traj.steps.len(), 300, "{name}: every step recorded");
        assert_eq!(traj.steps[0].q.len(), dof, "{name}: joints");
        let chain = npd_model::config::robot_chain(&config).unwrap();
        let short = cfg.with_duration(0.3, "test").unwrap();
        let sim = npd_sim::simulate_arm(&short, chain).unwrap();
        assert_bitwise_equal(&traj, &sim);
        // The arm moved towards its target (not a comparison of two arms at rest).
        let last = traj.steps.last().unwrap();
        assert!(
            (0..dof).all(|j| (last.q[j] - cfg.initial_q[j]).abs() > 0.05),
            "{name}: {:?}",
            last.q
        );
        if name.starts_with("panda") {
            check_viewer_topics(&out.join("run.mcap"));
        } else {
            check_replay(&out.join("run.mcap"));
        }
    }
}

/// The Panda's URDF file is attached byte for byte, `/robot_description`
/// is its copy drawn with primitives (a CDR string: 4 bytes of
/// encapsulation, a u32 length with the NUL, the text),
/// `/joint_states` names the chain's seven joints, and a `/tf` with each
/// places every link of the file (the frames' poses are checked against
/// the chain's in crates/robot/tests/frames.rs).
fn check_viewer_topics(log: &std::path::Path) {
    let bytes = std::fs::read(log).unwrap();
    let file = std::fs::read_to_string(root().join("configs/robots/panda.urdf")).unwrap();
    let attached = npd_log::run_log::read_log(log).unwrap().attachments;
    assert_eq!(
        attached
            .get(npd_log::format::ROBOT_URDF_ATTACHMENT)
            .map(Vec::as_slice),
        Some(file.as_bytes()),
        "the URDF as read, attached"
    );
    let urdf = npd_robot::viewer::viewer_urdf(&file).unwrap().into_bytes();
    assert!(!String::from_utf8_lossy(&urdf).contains("package://"));
    let (mut descriptions, mut joint_states, mut tf) = (0, 0, 0);
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        match m.channel.topic.as_str() {
            "/robot_description" => {
                descriptions += 1;
                let len = u32::from_le_bytes(m.data[4..8].try_into().unwrap()) as usize;
                assert_eq!(len, urdf.len() + 1, "the drawn URDF's length with its NUL");
                assert_eq!(&m.data[8..8 + urdf.len()], &urdf[..], "the drawn URDF");
            }
            "/joint_states" => {
                joint_states += 1;
                let text = String::from_utf8_lossy(&m.data);
                for j in 1..=7 {
                    assert!(text.contains(&format!("panda_joint{j}")), "joint {j}");
                }
                assert!(!text.contains("finger"), "the held fingers are not joints");
            }
            "/tf" => {
                tf += 1;
                // A CDR sequence: the u32 count after the encapsulation.
                let n = u32::from_le_bytes(m.data[4..8].try_into().unwrap());
                assert_eq!(
                    n, 13,
                    "world → base, and one for each of the URDF's 12 joints"
                );
                let text = String::from_utf8_lossy(&m.data);
                for link in ["panda_link7", "panda_hand", "panda_leftfinger"] {
                    assert!(text.contains(link), "{link} in /tf");
                }
            }
            _ => {}
        }
    }
    assert_eq!(descriptions, 1);
    assert_eq!(tf, joint_states, "a /tf with each /joint_states");
    assert!(joint_states >= 25, "{joint_states} /joint_states in 0.3 s");
}

/// `npd replay --resim` and `--verify` of a URDF arm's log rebuild its
/// plant and controller from the URDF and agree with the log bit for bit.
fn check_replay(log: &std::path::Path) {
    for (flag, says) in [
        (
            "--resim",
            "closed loop: npd sim of the recorded config equals the log bit for bit",
        ),
        ("--verify", "controller torques in the log equal the"),
    ] {
        let o = run(&["replay", log.to_str().unwrap(), flag]);
        assert_eq!(o.status.code(), Some(0), "{flag}: {}", stderr(&o));
        assert!(stdout(&o).contains(says), "{flag}: {}", stdout(&o));
    }
}

#[test]
fn a_urdf_log_reads_and_replays_after_its_config_and_urdf_are_gone() {
    // The config and the URDF in a folder of their own, deleted after the
    // run: the log's metadata holds the config, its attachment the URDF.
    let dir = tempfile::tempdir().unwrap();
    let arm = dir.path().join("arm");
    std::fs::create_dir_all(arm.join("robots")).unwrap();
    std::fs::copy(config("robots/ur5.urdf"), arm.join("robots/ur5.urdf")).unwrap();
    let cfg = arm.join("ur5-npd.toml");
    std::fs::copy(config("ur5-npd.toml"), &cfg).unwrap();
    let out = dir.path().join("out");
    let (code, _, err) = npd_run(&cfg, &out, &["--mode", "lockstep", "--duration", "0.2"]);
    assert_eq!(code, 0, "{err}");
    std::fs::remove_dir_all(&arm).unwrap();
    let log = out.join("run.mcap");
    let o = run(&["info", log.to_str().unwrap(), "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    check_replay(&log);
    // Without the attachment the run's URDF is gone with the file, and
    // the reader says so rather than guessing (the attachment is what
    // made the replay above work).
    let bytes = std::fs::read(&log).unwrap();
    let stripped = dir.path().join("no-urdf.mcap");
    strip_attachment(&bytes, npd_log::format::ROBOT_URDF_ATTACHMENT, &stripped);
    let o = run(&["replay", stripped.to_str().unwrap(), "--resim"]);
    assert_ne!(o.status.code(), Some(0), "{}", stdout(&o));
    assert!(stderr(&o).contains("ur5.urdf"), "{}", stderr(&o));
}

/// `bytes` rewritten by the mcap crate without the attachment `name`.
fn strip_attachment(bytes: &[u8], name: &str, to: &std::path::Path) {
    let mut w =
        mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(to).unwrap())).unwrap();
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    for m in mcap::MessageStream::new(bytes).unwrap() {
        w.write(&m.unwrap()).unwrap();
    }
    for a in &summary.attachment_indexes {
        let att = mcap::read::attachment(bytes, a).unwrap();
        if att.name != name {
            w.attach(&att).unwrap();
        }
    }
    for m in &summary.metadata_indexes {
        w.write_metadata(&mcap::read::metadata(bytes, m).unwrap())
            .unwrap();
    }
    w.finish().unwrap();
}

fn root() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The example's law itself, for `npd_sim::simulate_law` (its `main` is unused here).
#[allow(dead_code)]
#[path = "../examples/pid_gravity.rs"]
mod pid_gravity;

/// A Rust law of one's own on a URDF arm: examples/pid_gravity.rs, handed
/// the Panda's chain by `main_with`, runs the Panda in lockstep, and the
/// same law simulated offline with the same chain is that run bit for bit.
#[test]
fn the_rust_pid_example_runs_the_panda_as_offline() {
    let exe = pid_example();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let config = config("panda-pd.toml");
    let (code, summary, err) = npd_run(
        &config,
        &out,
        &[
            "--mode",
            "lockstep",
            "--duration",
            "0.3",
            "--controller-cmd",
            exe.to_str().unwrap(),
        ],
    );
    assert_eq!(code, 0, "{err}");
    assert_eq!(summary["steps_run"], 300, "{summary}");
    let (_, traj, cfg) = recorded(&out);
    let cfg = cfg.with_duration(0.3, "test").unwrap();
    let chain = npd_model::config::robot_chain(&config).unwrap();
    let law = pid_gravity::law(&cfg, chain.clone()).unwrap();
    let offline = npd_sim::simulate_law(&cfg, chain, law).unwrap();
    assert_bitwise_equal(&traj, &offline);
    assert_eq!(traj.steps[0].q.len(), 7);
}

/// The Panda config `name` with its fingers held by `hold_off_chain` and a
/// tip, not by name, written into `dir`.
fn panda_held_off_chain(dir: &std::path::Path, name: &str) -> std::path::PathBuf {
    let urdf = config("robots/panda.urdf");
    let text = std::fs::read_to_string(config(name)).unwrap();
    let held = "fixed_joints = { panda_finger_joint1 = 0.0, panda_finger_joint2 = 0.0 }";
    assert!(text.contains(held), "{name} holds its fingers by name");
    let text = text
        .replace(held, "tip_link = \"panda_link8\"\nhold_off_chain = true")
        .replace(
            "\"robots/panda.urdf\"",
            &format!("{:?}", urdf.to_str().unwrap()),
        );
    write_config(dir, name, &text)
}

/// `[robot] hold_off_chain` holds the Panda's fingers at 0 as
/// `fixed_joints` does: the loop in lockstep equals `npd sim` of
/// configs/panda-npd.toml bit for bit, its log draws the fingers, and
/// `replay --resim` rebuilds the chain from the recorded config.
#[test]
fn the_panda_with_its_fingers_held_off_chain_runs_as_with_them_held_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let held = panda_held_off_chain(dir.path(), "panda-npd.toml");
    let (code, summary, err) = npd_run(&held, &out, &["--mode", "lockstep", "--duration", "0.3"]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(summary["steps_run"], 300, "{summary}");
    let (_, traj, cfg) = recorded(&out);
    let by_name = config("panda-npd.toml");
    let chain = npd_model::config::robot_chain(&by_name).unwrap();
    let sim = npd_sim::simulate_arm(&cfg.with_duration(0.3, "test").unwrap(), chain).unwrap();
    assert_bitwise_equal(&traj, &sim);
    check_viewer_topics(&out.join("run.mcap"));
    check_replay(&out.join("run.mcap"));
}

/// A Python law on a URDF arm: python/examples/pd_gravity.py compensates
/// the Panda's gravity with Pinocchio's RNEA on its URDF (an implementation
/// other than npd-rt's), and in lockstep follows `npd sim` with npd's PD to
/// 1e-9 rad; the same with the fingers held by `hold_off_chain`, which the
/// example works out with Pinocchio's own tree.
#[test]
fn the_python_pd_example_runs_the_panda_with_pinocchios_gravity() {
    let dir = tempfile::tempdir().unwrap();
    for (k, config) in [
        config("panda-pd.toml"),
        panda_held_off_chain(dir.path(), "panda-pd.toml"),
        camera_held_at_one_radian(dir.path()),
    ]
    .iter()
    .enumerate()
    {
        python_pd_on_the_panda(config, &dir.path().join(format!("out{k}")));
    }
}

/// tests/data/mobile-arm.urdf with its camera's pan made continuous and
/// held at 1 rad (a continuous joint is two numbers in Pinocchio: the
/// example put it at 0), the rest held off the chain: a config from
/// `npd robot --write-config`.
fn camera_held_at_one_radian(dir: &std::path::Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string(root().join("tests/data/mobile-arm.urdf")).unwrap();
    let pan = r#"<joint name="camera_pan_joint" type="revolute">"#;
    assert!(text.contains(pan));
    let urdf = dir.join("mobile-arm-pan.urdf");
    let turned = r#"<joint name="camera_pan_joint" type="continuous">"#;
    std::fs::write(&urdf, text.replace(pan, turned)).unwrap();
    let out = dir.join("mobile-arm-pan.toml");
    let o = npd()
        .arg("robot")
        .arg(&urdf)
        .args(["--tip-link", "tool", "--hold-off-chain"])
        .args(["--fix", "camera_pan_joint=1.0", "--write-config"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    out
}

fn python_pd_on_the_panda(config: &std::path::Path, out: &std::path::Path) {
    let o = npd()
        .env("PATH", path_with_venv())
        .current_dir(root())
        .args(["run", config.to_str().unwrap(), "--json", "--out"])
        .arg(out)
        .args(["--mode", "lockstep", "--duration", "0.3"])
        .args(["--controller-cmd", "python3 python/examples/pd_gravity.py"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let (_, traj, cfg) = recorded(out);
    let cfg = cfg.with_duration(0.3, "test").unwrap();
    let chain = npd_model::config::robot_chain(config).unwrap();
    let sim = npd_sim::simulate_arm(&cfg, chain).unwrap();
    assert_eq!(traj.steps.len(), 300);
    let mut worst = 0.0_f64;
    for (a, b) in traj.steps.iter().zip(&sim.steps) {
        for j in 0..a.q.len() {
            worst = worst.max((a.q[j] - b.q[j]).abs());
        }
    }
    eprintln!("Python + Pinocchio against npd sim: max |Δq| {worst:e} rad");
    assert!(worst <= 1e-9, "max |Δq| {worst:e} rad");
    // Not a comparison of two arms at rest.
    let last = traj.steps.last().unwrap();
    let moved = (0..last.q.len()).map(|j| (last.q[j] - cfg.initial_q[j]).abs());
    assert!(moved.fold(0.0, f64::max) > 0.02, "{:?}", last.q);
}

/// `[robot] mass_scale` makes the plant's bodies heavier, not the
/// controller's model: under PD with gravity compensation (eqs. (9)-(10))
/// the arm comes to rest where K_p e = G_plant(q) − G_model(q), and with
/// every body 1.25 times heavier G_plant = 1.25 G, so K_p e = 0.25 G(q)
/// (the steady state worked out by hand; G(q) from `npd robot --at`, whose
/// RNEA tests/pinocchio.rs checks against Pinocchio).
#[test]
fn heavier_bodies_leave_the_steady_error_that_the_gravity_mismatch_gives() {
    let dir = tempfile::tempdir().unwrap();
    let urdf = root().join("configs/robots/ur5.urdf");
    let text = std::fs::read_to_string(config("ur5-pd.toml"))
        .unwrap()
        .replace(
            "\"robots/ur5.urdf\"",
            &format!("{:?}", urdf.to_str().unwrap()),
        )
        .replace("duration_s = 3.0", "duration_s = 6.0")
        .replace(
            "viscous_friction = [",
            "mass_scale = [1.25, 1.25, 1.25, 1.25, 1.25, 1.25]\nviscous_friction = [",
        );
    let cfg = write_config(dir.path(), "ur5-heavier.toml", &text);
    let o = npd()
        .args(["sim", cfg.to_str().unwrap(), "--json"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let sim: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let c = npd_model::Config::load(&cfg).unwrap();
    let npd_model::config::ControlLawConfig::Pd { kp, .. } = c.controller.law else {
        panic!("a PD config")
    };
    let e: Vec<f64> = (0..6)
        .map(|j| sim["joints"][j]["final_error_rad"].as_f64().unwrap())
        .collect();
    let q: Vec<String> = (0..6)
        .map(|j| format!("{:e}", c.target_q[j] - e[j]))
        .collect();
    let o = npd()
        .arg("robot")
        .arg(&urdf)
        .args(["--json", "--at", &q.join(",")])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let view: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for j in 0..6 {
        let g = view["joints"][j]["gravity_torque"].as_f64().unwrap();
        let (lhs, rhs) = (kp[j] * e[j], 0.25 * g);
        assert!(
            (lhs - rhs).abs() <= 1e-6 * g.abs().max(1.0),
            "joint {j}: K_p e = {lhs}, 0.25 G = {rhs} (e {e:?})"
        );
    }
    // And the mismatch is real: the nominal plant's steady error is ~0.
    assert!(e[1].abs() > 1e-3, "{e:?}");
}

/// `npd robot --write-config` writes a config that runs: for each URDF arm
/// shipped and the mobile arm of tests/data, `npd sim` of it settles every
/// joint within the run with no saturated step (its gains come from M(q0),
/// which tests/pinocchio.rs checks; the gains' rule against a hand
/// computation is in npd-analysis's `starter`), and its URDF path is
/// relative to the config.
#[test]
fn a_config_written_for_an_arm_runs_it_and_settles() {
    let dir = tempfile::tempdir().unwrap();
    let robots = root().join("configs/robots");
    // The UR5 with friction on every joint: Coulomb friction that k_p must
    // beat, and damping that takes its share of k_d (the config written
    // when both were ignored left the wrist where it started). The
    // substeps for damping over a light inertia are npd_analysis::starter's
    // unit test.
    let rough = dir.path().join("ur5-rough.urdf");
    let text = std::fs::read_to_string(robots.join("ur5.urdf")).unwrap();
    let plain = r#"<dynamics damping="0.0" friction="0.0"/>"#;
    assert_eq!(text.matches(plain).count(), 6);
    let text = text.replace(plain, r#"<dynamics damping="5.0" friction="0.2"/>"#);
    std::fs::write(&rough, text).unwrap();
    let cases: Vec<(&str, PathBufArgs)> = vec![
        ("ur5", (robots.join("ur5.urdf"), vec![])),
        ("ur5-rough", (rough.clone(), vec![])),
        (
            "ur5-npd",
            (robots.join("ur5.urdf"), vec!["--controller", "npd"]),
        ),
        (
            "panda",
            (
                robots.join("panda.urdf"),
                vec![
                    "--fix",
                    "panda_finger_joint1=0",
                    "--fix",
                    "panda_finger_joint2=0",
                ],
            ),
        ),
        ("kinova", (robots.join("kinova.urdf"), vec![])),
        (
            "mobile",
            (
                root().join("tests/data/mobile-arm.urdf"),
                vec!["--tip-link", "tool", "--hold-off-chain"],
            ),
        ),
    ];
    for (name, (urdf, extra)) in cases {
        let out = dir.path().join(format!("{name}.toml"));
        let o = npd()
            .arg("robot")
            .arg(&urdf)
            .args(&extra)
            .arg("--write-config")
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        let text = std::fs::read_to_string(&out).unwrap();
        let o = npd()
            .args(["sim", out.to_str().unwrap(), "--json"])
            .output()
            .unwrap();
        assert!(o.status.success(), "{name}: {}\n{text}", stderr(&o));
        let sim: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        for (j, joint) in sim["joints"].as_array().unwrap().iter().enumerate() {
            assert!(
                joint["settling_time_s"].is_number(),
                "{name} joint {j}: {joint}\n{text}"
            );
            assert_eq!(joint["saturated_steps"], 0, "{name} joint {j}: {joint}");
        }
    }
    // A config written into the folder of its URDF names it from there.
    let beside = dir.path().join("arm");
    std::fs::create_dir_all(beside.join("robots")).unwrap();
    std::fs::copy(robots.join("ur5.urdf"), beside.join("robots/ur5.urdf")).unwrap();
    let o = npd()
        .current_dir(&beside)
        .args(["robot", "robots/ur5.urdf", "--write-config", "ur5.toml"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(beside.join("ur5.toml")).unwrap();
    assert!(text.contains("urdf = \"robots/ur5.urdf\""), "{text}");
}

type PathBufArgs = (std::path::PathBuf, Vec<&'static str>);

/// What `--write-config` cannot take: one line, exit 2, the file untouched.
#[test]
fn a_config_is_not_written_over_a_file_or_from_a_pose_outside_the_limits() {
    let dir = tempfile::tempdir().unwrap();
    let ur5 = config("robots/ur5.urdf");
    let kept = dir.path().join("kept.toml");
    std::fs::write(&kept, "mine").unwrap();
    let fresh = dir.path().join("fresh.toml");
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec!["--write-config".into(), kept.display().to_string()],
            "exists; remove it or name another file",
        ),
        (
            vec![
                "--write-config".into(),
                fresh.display().to_string(),
                "--at".into(),
                "0,0,4,0,0,0".into(),
            ],
            "--at: 4 is outside joint `elbow_joint`'s limits",
        ),
        (
            vec![
                "--write-config".into(),
                fresh.display().to_string(),
                "--frequency".into(),
                "0".into(),
            ],
            "--frequency: must be above 0",
        ),
        (vec!["--controller".into(), "npd".into()], "--write-config"),
        (
            vec![
                "--write-config".into(),
                dir.path().join("nowhere/c.toml").display().to_string(),
            ],
            "nowhere does not exist",
        ),
    ];
    for (args, says) in cases {
        let o = npd().arg("robot").arg(&ur5).args(&args).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(says), "{args:?}: {}", stderr(&o));
    }
    assert_eq!(std::fs::read_to_string(&kept).unwrap(), "mine");
    assert!(!fresh.exists());
}
