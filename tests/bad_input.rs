//! Bad configs and command lines: one line naming the problem, exit 2.

mod common;

use common::*;

fn sim_with(text: &str) -> (i32, String) {
    let dir = tempfile::tempdir().unwrap();
    let p = write_config(dir.path(), "bad.toml", text);
    let o = run(&["sim", p.to_str().unwrap()]);
    (o.status.code().unwrap(), stderr(&o))
}

fn assert_bad(text: &str, needles: &[&str]) {
    let (code, err) = sim_with(text);
    assert_eq!(code, 2, "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(err.contains("bad.toml"), "names the file: {err}");
    for n in needles {
        assert!(err.contains(n), "expected {n:?} in {err}");
    }
    assert!(
        !err.contains("panicked") && !err.contains("backtrace"),
        "{err}"
    );
}

#[test]
fn missing_field() {
    assert_bad(
        &paper_npd_text().replace("gravity_mps2 = 9.8\n", ""),
        &["gravity_mps2"],
    );
}

#[test]
fn unknown_field() {
    assert_bad(
        &paper_npd_text().replace("[loop]", "[loop]\nspeed = 2"),
        &["speed"],
    );
}

#[test]
fn wrong_type() {
    assert_bad(
        &paper_npd_text().replace("duration_s = 2.0", "duration_s = \"long\""),
        &["duration_s"],
    );
    // In [controller], whose kind decides its keys, the error names the key
    // and its line (it gave the table's line and no key).
    let text = paper_npd_text();
    let line = |key: &str| 1 + text.lines().position(|l| l.starts_with(key)).unwrap();
    for (from, to, needles) in [
        (
            "epsilon = 0.001",
            "epsilon = \"x\"",
            vec![format!(
                "line {}: controller.epsilon: invalid type",
                line("epsilon")
            )],
        ),
        (
            "ap = [90.0, 20.0]",
            "ap = 90.0",
            vec![format!(
                "line {}: controller.ap: invalid type",
                line("ap =")
            )],
        ),
        (
            "kind = \"npd\"",
            "kind = \"npd\"\nfoo = 1",
            vec![format!(
                "line {}: controller: unknown field `foo`",
                line("kind =") + 1
            )],
        ),
        // A dotted key's error gives its own line (it gave [controller]'s,
        // then that of the first dotted line of the table).
        (
            "epsilon = 0.001",
            "epsilon = 0.001\ngravity_model.masses_kg = [10.0, 3.0]\ngravity_model . zz = 1",
            vec![format!(
                "line {}: controller.gravity_model: unknown field `zz`",
                line("epsilon") + 2
            )],
        ),
        (
            "epsilon = 0.001",
            "epsilon = 0.001\ngravity_model.masses_kg = [10.0, 3.0]\ngravity_model.lengths_m = \"x\"",
            vec![format!(
                "line {}: controller.gravity_model.lengths_m: invalid type",
                line("epsilon") + 2
            )],
        ),
        // A sub-table's error gives its key's line (it gave [controller]'s).
        (
            "epsilon = 0.001",
            "epsilon = 0.001\n[controller.gravity_model]\nmasses_kg = [10.0, 3.0]\nwobble = 2",
            vec![format!(
                "line {}: controller.gravity_model: unknown field `wobble`",
                line("epsilon") + 3
            )],
        ),
        (
            "kind = \"npd\"",
            "kind = \"npid\"",
            vec!["controller.kind: unknown variant `npid`".to_owned()],
        ),
    ] {
        let needles: Vec<&str> = needles.iter().map(String::as_str).collect();
        assert_bad(&text.replace(from, to), &needles);
    }
}

/// An inline `controller = {…}` is named once (it was "controller:
/// controller: unknown field").
#[test]
fn an_inline_controller_is_named_once() {
    let text = paper_npd_text();
    let (start, end) = (
        text.find("[controller]").unwrap(),
        text.find("[loop]").unwrap(),
    );
    let inline = "controller = { kind = \"npd\", ap = [90.0, 20.0], bp = [560.0, 950.0], ad = [14.0, 0.6], epsilon = 0.001, bogus = 1 }\n";
    let text = format!("{inline}{}{}", &text[..start], &text[end..]);
    let (code, err) = sim_with(&text);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("line 1: controller: unknown field `bogus`"),
        "{err}"
    );
    assert!(!err.contains("controller: controller"), "{err}");
}

#[test]
fn wrong_array_length() {
    assert_bad(
        &paper_npd_text().replace("ap = [90.0, 20.0]", "ap = [90.0]"),
        &["controller.ap", "expected 2 values"],
    );
}

#[test]
fn non_finite_and_negative_physical_values() {
    assert_bad(
        &paper_npd_text().replace("lengths_m = [1.1, 0.8]", "lengths_m = [1.1, -0.8]"),
        &["robot.lengths_m[1]", "-0.8"],
    );
    assert_bad(
        &paper_npd_text().replace("masses_kg = [10.0, 3.0]", "masses_kg = [nan, 3.0]"),
        &["robot.masses_kg[0]", "NaN"],
    );
    assert_bad(
        &paper_npd_text().replace(
            "viscous_friction = [3.0, 2.0]",
            "viscous_friction = [3.0, -inf]",
        ),
        &["robot.viscous_friction[1]"],
    );
}

#[test]
fn rate_zero_and_duration_zero() {
    assert_bad(
        &paper_npd_text().replace("rate_hz = 1000.0", "rate_hz = 0"),
        &["loop.rate_hz", "0"],
    );
    assert_bad(
        &paper_npd_text().replace("duration_s = 2.0", "duration_s = 0.0"),
        &["loop.duration_s"],
    );
    assert_bad(
        &paper_npd_text().replace("integrator_substeps = 10", "integrator_substeps = 0"),
        &["loop.integrator_substeps"],
    );
    // 1e9 steps kept in memory (about 1.9 TB) ended in an abort.
    assert_bad(
        &paper_npd_text().replace("duration_s = 2.0", "duration_s = 1e6"),
        &[
            "loop.duration_s",
            "1000000000 steps keep about",
            "GB of trajectory in memory",
        ],
    );
    // A huge or tiny value is shown in scientific notation, not in
    // three hundred digits.
    assert_bad(
        &paper_npd_text().replace("duration_s = 2.0", "duration_s = 1e300"),
        &["loop.duration_s", "1e300 s at 1000 Hz gives 1e303 steps"],
    );
    assert_bad(
        &paper_npd_text().replace("duration_s = 2.0", "duration_s = -1e-300"),
        &["loop.duration_s", "got -1e-300"],
    );
    let o = run(&["run", "configs/paper-npd.toml", "--duration", "1e300"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("got 1e300 s"), "{}", stderr(&o));
    // A billion substeps ran for ever.
    assert_bad(
        &paper_npd_text().replace(
            "integrator_substeps = 10",
            "integrator_substeps = 1000000000",
        ),
        &["loop.integrator_substeps", "from 1 to 1000, got 1000000000"],
    );
    for args in [
        &[
            "campaign",
            "configs/paper-npd.toml",
            "--tasks",
            "1000000000",
        ][..],
        &["bench", "--load", "100000"],
    ] {
        let o = npd().args(args).current_dir(config("..")).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(
            stderr(&o).contains("1000000000") || stderr(&o).contains("100000"),
            "{args:?}: {}",
            stderr(&o)
        );
    }
}

#[test]
fn unknown_controller_kind() {
    assert_bad(
        &paper_npd_text().replace("kind = \"npd\"", "kind = \"lqr\""),
        &["lqr"],
    );
}

#[test]
fn not_toml() {
    assert_bad("this is = = not toml [", &["line 1"]);
}

#[test]
fn file_that_does_not_exist() {
    let o = run(&["sim", "/nonexistent/dir/x.toml"]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(
        err.contains("/nonexistent/dir/x.toml") && err.contains("cannot read"),
        "{err}"
    );
}

#[test]
fn bad_command_lines_are_clap_errors_with_status_2() {
    for args in [&["sim"][..], &["frobnicate"], &["sim", "a.toml", "--bogus"]] {
        let o = run(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(stderr(&o).contains("error:"), "{args:?}");
    }
    // npd replay --publish's numbers and run id (exit 1, or taken: a wait
    // of 1e300 s returned at once), and a start after the log's end.
    let log = config("../tests/data/format2-paper-npd-lockstep.mcap");
    let log = log.to_str().unwrap();
    for (bad, needle) in [
        ("--rate=-1", "-1 is not a number ≥ 0"),
        ("--rate=nan", "nan is not a number ≥ 0"),
        ("--linger=nan", "not a number of seconds"),
        ("--wait=1e300", "not a number of seconds"),
        ("--run-id=../x", "invalid run id"),
        ("--start=100", "100 s is after the log's last step"),
    ] {
        let o = run(&["replay", "--publish", log, bad, "--wait=0"]);
        assert_eq!(o.status.code(), Some(2), "{bad}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{bad}: {}", stderr(&o));
    }
    // An option of another action is refused, not ignored.
    let pd = config("paper-pd.toml");
    for args in [
        vec!["replay", log, "--verify", "--rate=5"],
        vec![
            "replay",
            log,
            "--resim",
            "--controller",
            pd.to_str().unwrap(),
        ],
    ] {
        let o = run(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(
            stderr(&o).contains("cannot be used with"),
            "{args:?}: {}",
            stderr(&o)
        );
    }
}

#[test]
fn bad_runtime_and_fault_sections() {
    assert_bad(
        &format!("{}\n[runtime]\nsafe_action = \"brake\"\n", paper_npd_text()),
        &["runtime.safe_action", "brake"],
    );
    assert_bad(
        &format!("{}\n[runtime]\nwatchdog_periods = 0\n", paper_npd_text()),
        &["runtime.watchdog_periods"],
    );
    assert_bad(
        &format!("{}\n[runtime]\nsafe_damping = [1.0]\n", paper_npd_text()),
        &["runtime.safe_damping", "expected 2 values"],
    );
    assert_bad(
        &format!("{}\n[runtime]\nmode = \"fast\"\n", paper_npd_text()),
        &["runtime.mode", "fast"],
    );
    assert_bad(
        &format!(
            "{}\n[fault_injection]\ntorque = \"nan\"\n",
            paper_npd_text()
        ),
        &["at_step"],
    );
}

/// `npd robot` on URDFs it cannot take: one line naming the file and the
/// element, exit 2 (the refusals themselves are tested in npd-robot).
#[test]
fn npd_robot_refuses_a_bad_urdf_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let panda = config("robots/panda.urdf");
    let branchy = std::fs::read_to_string(&panda).unwrap().replace(
        r#"<joint name="panda_finger_joint2" type="prismatic">"#,
        r#"<joint name="panda_finger_joint2" type="floating">"#,
    );
    let floating = write_config(dir.path(), "floating.urdf", &branchy);
    let not_xml = write_config(dir.path(), "broken.urdf", "<robot name=\"x\"><link name=");
    let cases: Vec<(Vec<String>, &str, &str)> = vec![
        (
            vec![panda.display().to_string()],
            "panda.urdf",
            "joint `panda_finger_joint2` mimics another joint",
        ),
        (
            vec![floating.display().to_string()],
            "floating.urdf",
            "joint `panda_finger_joint2` is floating",
        ),
        (
            vec![not_xml.display().to_string()],
            "broken.urdf",
            "does not parse as URDF",
        ),
        (
            vec![
                panda.display().to_string(),
                "--fix".into(),
                "panda_joint9=0".into(),
            ],
            "panda.urdf",
            "fixed_joints names `panda_joint9`",
        ),
        (
            vec![
                config("robots/ur5.urdf").display().to_string(),
                "--at".into(),
                "1,2".into(),
            ],
            "--at",
            "gives 2 positions for 6 joints",
        ),
        (
            vec![
                config("robots/ur5.urdf").display().to_string(),
                "--at=nan,0,0,0,0,0".into(),
            ],
            "--at",
            "NaN is not a position",
        ),
        (
            vec![
                config("robots/ur5.urdf").display().to_string(),
                "--gravity=-9.81".into(),
            ],
            "--gravity",
            "must be finite and ≥ 0",
        ),
        (
            vec![
                panda.display().to_string(),
                "--fix=panda_finger_joint1=0".into(),
                "--fix=panda_finger_joint1=0.01".into(),
            ],
            "--fix",
            "holds `panda_finger_joint1` twice",
        ),
    ];
    for (args, file, needle) in cases {
        let o = npd().arg("robot").args(&args).output().unwrap();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
        assert!(
            err.contains(file) && err.contains(needle),
            "{args:?}: {err}"
        );
    }
}

/// `[robot] mass_scale`: a URDF arm's only, one positive factor per joint.
#[test]
fn a_bad_mass_scale_is_named() {
    assert_bad(
        &paper_npd_text().replace("[robot]", "[robot]\nmass_scale = [1.0, 1.0]"),
        &["robot.mass_scale", "only with robot.urdf"],
    );
    let ur5 = std::fs::read_to_string(config("ur5-pd.toml"))
        .unwrap()
        .replace(
            "\"robots/ur5.urdf\"",
            &format!("{:?}", config("robots/ur5.urdf").to_str().unwrap()),
        );
    for (scale, needles) in [
        ("[1.0, 1.0]", ["robot.mass_scale", "expected 6 values"]),
        (
            "[1.0, 1.0, 0.0, 1.0, 1.0, 1.0]",
            ["robot.mass_scale[2]", "0"],
        ),
    ] {
        let text = ur5.replace("[robot]", &format!("[robot]\nmass_scale = {scale}"));
        assert_bad(&text, &needles);
    }
}

/// `[robot] hold_off_chain` without a URDF, or without the tip whose chain
/// it keeps: one line naming the key.
#[test]
fn a_hold_off_chain_without_a_urdf_or_a_tip_is_named() {
    assert_bad(
        &paper_npd_text().replace("[robot]", "[robot]\nhold_off_chain = true"),
        &["robot.hold_off_chain", "only with robot.urdf"],
    );
    let panda = std::fs::read_to_string(config("panda-npd.toml"))
        .unwrap()
        .replace(
            "\"robots/panda.urdf\"",
            &format!("{:?}", config("robots/panda.urdf").to_str().unwrap()),
        );
    assert_bad(
        &panda.replace("[robot]", "[robot]\nhold_off_chain = true"),
        &["robot.hold_off_chain", "needs robot.tip_link"],
    );
}

/// A pose outside the URDF's joint limits, and a held joint outside them:
/// one line naming the key, the joint and its limits (both were taken).
#[test]
fn a_pose_outside_the_urdfs_limits_is_refused() {
    let panda = std::fs::read_to_string(config("panda-npd.toml"))
        .unwrap()
        .replace(
            "\"robots/panda.urdf\"",
            &format!("{:?}", config("robots/panda.urdf").to_str().unwrap()),
        );
    let target = panda
        .lines()
        .find(|l| l.starts_with("q_rad") && panda.find(l) > panda.find("[target]"))
        .unwrap()
        .to_owned();
    let far = format!("q_rad = [10.0{}", &target[target.find(',').unwrap()..]);
    assert_bad(
        &panda.replace(&target, &far),
        &[
            "target.q_rad[0]",
            "10 is outside joint `panda_joint1`'s <limit> [-2.8973, 2.8973]",
        ],
    );
    assert_bad(
        &panda.replace("panda_finger_joint1 = 0.0", "panda_finger_joint1 = 5.0"),
        &["fixed_joints `panda_finger_joint1` = 5.0 is outside its <limit> [0, 0.04]"],
    );
}

/// A controller or gains made for an arm with another number of joints:
/// one line naming the file and both counts, exit 2 (they panicked, or ran
/// joints 1-2 of 7).
#[test]
fn a_config_for_an_arm_with_other_joints_is_refused() {
    let log = config("../tests/data/format2-paper-npd-lockstep.mcap");
    let replay = vec![
        "replay".to_owned(),
        "--verify".into(),
        "--controller".into(),
        config("panda-npd.toml").display().to_string(),
        log.display().to_string(),
    ];
    let dir = tempfile::tempdir().unwrap();
    let campaign = vec![
        "campaign".to_owned(),
        config("paper-npd.toml").display().to_string(),
        "--tasks".into(),
        "1".into(),
        "--npd-gains".into(),
        config("ur5-npd.toml").display().to_string(),
        "--out".into(),
        dir.path().display().to_string(),
    ];
    for (args, needle) in [
        (
            replay,
            "panda-npd.toml: --controller: this config's arm has 7 joints, the log's arm 2",
        ),
        (
            campaign,
            "ur5-npd.toml: --npd-gains: this config's arm has 6 joints, the campaign's arm 2",
        ),
    ] {
        let o = npd().args(&args).output().unwrap();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

/// `npd reproduce --configs DIR` with a URDF arm's configs under the
/// paper's names: one line saying so, exit 2 (it blamed `kind = "external"`).
#[test]
fn reproduce_refuses_a_urdf_arm_by_name() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("robots")).unwrap();
    std::fs::copy(
        config("robots/panda.urdf"),
        dir.path().join("robots/panda.urdf"),
    )
    .unwrap();
    for (from, to) in [
        ("panda-npd.toml", "paper-npd.toml"),
        ("panda-pd.toml", "paper-pd.toml"),
    ] {
        std::fs::copy(config(from), dir.path().join(to)).unwrap();
    }
    let out = dir.path().join("out");
    let o = npd()
        .args(["reproduce", "--configs"])
        .arg(dir.path())
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(
        err.contains("paper-npd.toml is a URDF arm's config"),
        "{err}"
    );
}

/// A budget below one generation of the search, for `npd tune` and
/// `npd campaign`: one line, exit 2, nothing written (tune reported the
/// range's centre after 0 evaluations; campaign called 0 evaluations a tie).
#[test]
fn a_budget_below_one_generation_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    for (command, budget) in [("tune", "8"), ("campaign", "3")] {
        let out = dir.path().join(command);
        let o = run(&[
            command,
            config("paper-npd.toml").to_str().unwrap(),
            "--budget",
            budget,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{command}: {}", stderr(&o));
        let says = format!(
            "--budget: {budget} is below one generation of the npd search on 2 joints (9 candidates)"
        );
        assert!(stderr(&o).contains(&says), "{command}: {}", stderr(&o));
        assert!(!out.exists(), "{command} wrote {}", out.display());
    }
}
