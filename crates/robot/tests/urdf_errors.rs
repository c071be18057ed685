//! What a URDF reduces to, and each refusal with the element it names.

use npd_robot::{ChainSpec, UrdfError, urdf::chain_from_str};

const BODY: &str = r#"<inertial><origin xyz="0.1 0 0"/><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>"#;

fn link(name: &str) -> String {
    format!(r#"<link name="{name}">{BODY}</link>"#)
}

fn joint(name: &str, kind: &str, parent: &str, child: &str) -> String {
    format!(
        r#"<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/><origin xyz="0.2 0 0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="2"/></joint>"#
    )
}

fn robot(parts: &[String]) -> String {
    format!(
        r#"<robot name="t"><link name="base"/>{}</robot>"#,
        parts.concat()
    )
}

/// base → j1 → a → j2 → b, and `extra` parts.
fn two_joints(extra: &[String]) -> String {
    let mut parts = vec![
        link("a"),
        joint("j1", "revolute", "base", "a"),
        link("b"),
        joint("j2", "continuous", "a", "b"),
    ];
    parts.extend_from_slice(extra);
    robot(&parts)
}

fn err(text: &str, spec: &ChainSpec) -> UrdfError {
    chain_from_str(text, spec).unwrap_err()
}

#[test]
fn a_chain_with_fixed_links_folds_them_into_the_body_above() {
    let text = two_joints(&[link("tool"), joint("flange", "fixed", "b", "tool")]);
    let c = chain_from_str(&text, &ChainSpec::default()).unwrap();
    assert_eq!(c.joint_names(), ["j1", "j2"]);
    // The tool's 1 kg at 0.2 + 0.1 m joins b's 1 kg at 0.1 m.
    assert_eq!(c.joints[1].body.mass, 2.0);
    assert!((c.joints[1].body.com.x - 0.2).abs() < 1e-15);
    assert_eq!(c.joints[1].limits.upper, f64::INFINITY, "continuous");
}

#[test]
fn each_refusal_names_its_element() {
    let d = ChainSpec::default();
    let cases: Vec<(String, ChainSpec, &str)> = vec![
        ("<robot".into(), d.clone(), "does not parse as URDF"),
        (two_joints(&[link("c"), joint("j3", "revolute", "a", "c")]), d.clone(), "both move and neither is above the other"),
        (
            two_joints(&[link("c"), joint("j3", "revolute", "a", "c")]),
            ChainSpec { tip_link: Some("b".into()), ..d.clone() },
            "joint `j3` moves but is not between base_link and tip_link",
        ),
        (two_joints(&[link("c"), joint("free", "floating", "b", "c")]), d.clone(), "joint `free` is floating"),
        (two_joints(&[link("c"), joint("p", "planar", "b", "c")]), d.clone(), "joint `p` is planar"),
        (
            robot(&[
                r#"<link name="a"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>"#.into(),
                joint("j1", "revolute", "base", "a"),
            ]),
            d.clone(),
            "link `a`: <inertia> is not a body's",
        ),
        (
            robot(&[
                r#"<link name="a"><inertial><mass value="-1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>"#.into(),
                joint("j1", "revolute", "base", "a"),
            ]),
            d.clone(),
            "link `a`: <mass value> is -1",
        ),
        (
            robot(&[
                r#"<link name="shell"><visual><geometry><mesh filename="package://x/shell.stl"/></geometry></visual></link>"#.into(),
                joint("j1", "revolute", "base", "shell"),
            ]),
            d.clone(),
            "link `shell` has geometry but no <inertial> mass",
        ),
        (robot(&[r#"<link name="a"/>"#.into(), joint("j1", "revolute", "base", "a")]), d.clone(), "joint `j1` moves no mass"),
        (two_joints(&[]), ChainSpec { tip_link: Some("nowhere".into()), ..d.clone() }, "tip_link `nowhere` is not a link"),
        (two_joints(&[]), ChainSpec { base_link: Some("b".into()), tip_link: Some("a".into()), ..d.clone() }, "tip_link `a` is not below base_link `b`"),
        (two_joints(&[]), ChainSpec { fixed_joints: vec![("j9".into(), 0.0)], ..d.clone() }, "fixed_joints names `j9`"),
        (robot(&[link("a"), joint("j1", "fixed", "base", "a")]), d.clone(), "has no revolute, continuous or prismatic joint"),
        (two_joints(&[r#"<link name="orphan"/>"#.into()]), d.clone(), "has 2 root links (base, orphan)"),
        (robot(&[link("a"), joint("j1", "revolute", "base", "nope")]), d.clone(), "joint `j1` names link `nope`"),
        (
            robot(&[link("a"), joint("j1", "revolute", "base", "a").replace(r#"effort="10""#, r#"effort="0""#)]),
            d.clone(),
            "joint `j1`: <limit effort> is 0",
        ),
        (
            two_joints(&[link("c"), joint("m", "revolute", "b", "c").replace("</joint>", r#"<mimic joint="j2"/></joint>"#)]),
            d.clone(),
            "joint `m` mimics another joint",
        ),
        // Two joints of one name (a second `j2` drove its own branch and
        // the first's link vanished), two links of one name.
        (two_joints(&[link("c"), joint("j2", "continuous", "a", "c")]), d.clone(), "two joints are named `j2`"),
        (two_joints(&[r#"<link name="b"/>"#.into()]), d.clone(), "two links are named `b`"),
        (
            robot(&[link("a"), joint("j1", "revolute", "base", "a").replace(r#"lower="-1""#, r#"lower="nan""#)]),
            d.clone(),
            "joint `j1`: <limit lower> is NaN",
        ),
        (
            robot(&[link("a"), joint("j1", "revolute", "base", "a").replace(r#"<origin xyz="0.2 0 0"/>"#, r#"<origin xyz="nan 0 0"/>"#)]),
            d.clone(),
            "joint `j1`: <origin> is not finite",
        ),
        (
            robot(&[link("a").replace(r#"<origin xyz="0.1 0 0"/>"#, r#"<origin xyz="0.1 0 0" rpy="0 inf 0"/>"#), joint("j1", "revolute", "base", "a")]),
            d.clone(),
            "link `a`: <inertial> <origin> is not finite",
        ),
        (
            two_joints(&[]).replacen(r#"<mass value="1"/>"#, r#"<mass value="1e300"/>"#, 1),
            d.clone(),
            "joint `j2` moves no mass against the others: its M(q = 0) diagonal is 2.000e-2 of the largest 1.000e298",
        ),
        (
            two_joints(&[]).replace(r#"<mass value="1"/><inertia ixx="0.01""#, r#"<mass value="1e308"/><inertia ixx="1e308""#).replace(r#"izz="0.01""#, r#"izz="1e308""#),
            d.clone(),
            "the mass matrix at q = 0 is not finite",
        ),
        (two_joints(&[]), ChainSpec { fixed_joints: vec![("j2".into(), f64::NAN)], ..d.clone() }, "fixed_joints `j2` = NaN"),
        (two_joints(&[]), ChainSpec { fixed_joints: vec![("j1".into(), 5.0)], ..d.clone() }, "fixed_joints `j1` = 5.0 is outside its <limit> [-1, 1]"),
        (two_joints(&[]), ChainSpec { fixed_joints: vec![("j1".into(), 1e300)], ..d.clone() }, "fixed_joints `j1` = 1e300 is outside"),
        (two_joints(&[]), ChainSpec { hold_off_chain: true, ..d.clone() }, "hold_off_chain holds the moving joints off the base → tip path, and needs tip_link"),
        // A wrong tip is said as such, not as a mimic joint it would have held.
        (
            two_joints(&[link("c"), joint("m", "revolute", "b", "c").replace("</joint>", r#"<mimic joint="j2"/></joint>"#)]),
            ChainSpec { tip_link: Some("nowhere".into()), hold_off_chain: true, ..d.clone() },
            "tip_link `nowhere` is not a link",
        ),
        (
            two_joints(&[link("c"), joint("m", "revolute", "b", "c").replace("</joint>", r#"<mimic joint="j2"/></joint>"#)]),
            ChainSpec { tip_link: Some("nowhere".into()), ..d.clone() },
            "tip_link `nowhere` is not a link",
        ),
        // A tip at the base holds every joint: not "no joints".
        (
            two_joints(&[]),
            ChainSpec { tip_link: Some("base".into()), hold_off_chain: true, ..d.clone() },
            "all 2 of its moving joints below the base are held",
        ),
        // What it holds must still be a joint a chain can take.
        (
            two_joints(&[link("c"), joint("free", "floating", "a", "c")]),
            ChainSpec { tip_link: Some("b".into()), hold_off_chain: true, ..d.clone() },
            "joint `free` is floating",
        ),
    ];
    for (text, spec, want) in cases {
        let e = err(&text, &spec).to_string();
        assert!(e.contains(want), "wanted {want:?}, got {e:?}");
        assert!(!e.contains('\n'), "one line: {e:?}");
    }
}

#[test]
fn a_joint_the_config_fixes_is_folded_at_its_value() {
    // j2 held at 90°: b's centre of mass (0.1 m along b's x) turns to y.
    let text = two_joints(&[]);
    let spec = ChainSpec {
        fixed_joints: vec![("j2".into(), std::f64::consts::FRAC_PI_2)],
        ..ChainSpec::default()
    };
    let c = chain_from_str(&text, &spec).unwrap();
    assert_eq!(c.joint_names(), ["j1"]);
    let com = c.joints[0].body.com;
    // a: 1 kg at (0.1, 0, 0); b: 1 kg at (0.2, 0.1, 0).
    assert!(
        (com - nalgebra::Vector3::new(0.15, 0.05, 0.0)).norm() < 1e-15,
        "{com}"
    );
}

/// base → j1 → a → j2 → b, with a wheel on the base, a pan joint with
/// limits [0.2, 1] on `a` and a mimicking finger on `b`.
fn with_branches() -> String {
    two_joints(&[
        link("wheel"),
        joint("wheel_j", "continuous", "base", "wheel"),
        link("cam"),
        joint("pan", "revolute", "a", "cam").replace(r#"lower="-1""#, r#"lower="0.2""#),
        link("finger"),
        joint("grip", "prismatic", "b", "finger")
            .replace("</joint>", r#"<mimic joint="j2"/></joint>"#),
    ])
}

#[test]
fn hold_off_chain_holds_each_other_moving_joint_at_0_or_its_limit_nearest_0() {
    let auto = ChainSpec {
        tip_link: Some("b".into()),
        hold_off_chain: true,
        ..ChainSpec::default()
    };
    let c = chain_from_str(&with_branches(), &auto).unwrap();
    assert_eq!(c.joint_names(), ["j1", "j2"]);
    let held = [
        ("wheel_j".to_owned(), 0.0),
        ("pan".into(), 0.2),
        ("grip".into(), 0.0),
    ];
    assert_eq!(c.held, held);
    // The same joints held by hand give the same chain, bodies and all.
    let by_hand = ChainSpec {
        tip_link: Some("b".into()),
        fixed_joints: held.to_vec(),
        ..ChainSpec::default()
    };
    assert_eq!(chain_from_str(&with_branches(), &by_hand).unwrap(), c);
    // The cam's 1 kg turns with j1: a's body is a's and the cam's.
    assert_eq!(c.joints[0].body.mass, 2.0);
    // A joint held by the config keeps its value.
    let mut pinned = auto.clone();
    pinned.fixed_joints = vec![("pan".into(), 0.7)];
    let c = chain_from_str(&with_branches(), &pinned).unwrap();
    assert!(c.held.contains(&("pan".into(), 0.7)), "{:?}", c.held);
}

#[test]
fn what_is_fixed_to_the_world_is_not_checked_as_it_is_not_moved() {
    // A base whose <inertia> breaks the triangle inequality (Izz > Ixx + Iyy,
    // as a mobile base of example-robot-data's b1-z1 has), and the same
    // inertia on a moving link.
    let bad = r#"<inertial><mass value="1"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="3e-6"/></inertial>"#;
    let world = two_joints(&[]).replace(
        r#"<link name="base"/>"#,
        &format!(r#"<link name="base">{bad}</link>"#),
    );
    assert!(chain_from_str(&world, &ChainSpec::default()).is_ok());
    let moving = two_joints(&[]).replacen(BODY, bad, 1);
    let e = chain_from_str(&moving, &ChainSpec::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("link `a`: <inertia> is not a body's"), "{e}");
}
