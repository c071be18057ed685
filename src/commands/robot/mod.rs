//! `npd robot FILE.urdf`: the serial chain npd-rt reads from a URDF (the
//! joints in order, their limits and friction, the mass each moves, G at
//! a pose), or one line naming what in the file it cannot take (exit 2).

mod config;

use std::path::PathBuf;

use anyhow::Result;
use npd_robot::{Chain, ChainSpec, JointKind, Workspace};
use serde::Serialize;

/// Arguments of `npd robot`.
#[derive(Debug, clap::Args)]
pub struct RobotArgs {
    /// A URDF file.
    pub urdf: PathBuf,
    /// The link fixed to the world (default: the URDF's root).
    #[arg(long)]
    pub base_link: Option<String>,
    /// The chain's last link (default: below the last moving joint).
    #[arg(long)]
    pub tip_link: Option<String>,
    /// Hold a moving joint at a position (rad or m), e.g. a gripper's
    /// finger: `--fix panda_finger_joint1=0`. Repeatable.
    #[arg(long = "fix", value_name = "JOINT=VALUE", value_parser = parse_fix)]
    pub fixed: Vec<(String, f64)>,
    /// Hold every other moving joint off the base → tip path (a mobile
    /// base's wheels, a head, fingers) at 0, or at its limit nearest 0.
    #[arg(long, requires = "tip_link")]
    pub hold_off_chain: bool,
    /// |g| along the base's −z, m/s².
    #[arg(long, default_value_t = 9.81)]
    pub gravity: f64,
    /// The joint positions at which to show G(q) (default: all 0).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub at: Option<Vec<f64>>,
    /// JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Write a config that runs this chain: from the pose --at (default:
    /// each joint's 0, or its limit nearest 0), a step of 0.2 rad (0.05 m)
    /// on every joint, gains from the arm's inertia (docs/dynamics.md).
    #[arg(long, value_name = "OUT.toml")]
    pub write_config: Option<PathBuf>,
    /// The law of the config --write-config writes.
    #[arg(long, value_enum, default_value_t = config::StarterLaw::Pd, requires = "write_config")]
    pub controller: config::StarterLaw,
    /// The natural frequency each joint gets under those gains, Hz: more
    /// against its friction, less under its torque limit or above 80 Hz.
    #[arg(long, default_value_t = 1.0, requires = "write_config")]
    pub frequency: f64,
}

/// `--at` as the pose a config starts from: within every joint's limits.
fn within_limits(chain: &Chain, q: Vec<f64>) -> Result<Vec<f64>> {
    for (j, &x) in chain.joints.iter().zip(&q) {
        if let Some((lo, hi)) = j.limits.range()
            && !(lo..=hi).contains(&x)
        {
            let x = npd_model::config::number(x);
            let why = format!("{x} is outside joint `{}`'s limits [{lo}, {hi}]", j.name);
            return Err(super::bad_arg("--at", why));
        }
    }
    Ok(q)
}

fn parse_fix(s: &str) -> Result<(String, f64), String> {
    let (joint, value) = s.split_once('=').ok_or("expected JOINT=VALUE")?;
    let v: f64 = value
        .parse()
        .map_err(|_| format!("{value:?} is not a number"))?;
    if joint.is_empty() || !v.is_finite() {
        return Err("expected JOINT=VALUE with a finite value".into());
    }
    Ok((joint.to_owned(), v))
}

/// One joint as shown.
#[derive(Serialize)]
struct JointView<'a> {
    name: &'a str,
    link: &'a str,
    kind: &'static str,
    axis: [f64; 3],
    lower: Option<f64>,
    upper: Option<f64>,
    effort: f64,
    velocity: f64,
    damping: f64,
    friction: f64,
    moves_kg: f64,
    gravity_torque: f64,
}

#[derive(Serialize)]
struct ChainView<'a> {
    name: &'a str,
    urdf: String,
    base_link: &'a str,
    dof: usize,
    at_q: Vec<f64>,
    joints: Vec<JointView<'a>>,
    /// The moving joints held still, and where.
    held: Vec<HeldView<'a>>,
}

#[derive(Serialize)]
struct HeldView<'a> {
    name: &'a str,
    at: f64,
}

/// Runs `npd robot`.
pub fn run(args: &RobotArgs) -> Result<()> {
    if !(args.gravity.is_finite() && args.gravity >= 0.0) {
        return Err(super::bad_arg(
            "--gravity",
            format!(
                "must be finite and ≥ 0 (|g|), got {}",
                npd_model::config::number(args.gravity)
            ),
        ));
    }
    if let Some((joint, _)) = args
        .fixed
        .iter()
        .enumerate()
        .find_map(|(i, f)| args.fixed[..i].iter().any(|e| e.0 == f.0).then_some(f))
    {
        return Err(super::bad_arg("--fix", format!("holds `{joint}` twice")));
    }
    if let Some(x) = args.at.iter().flatten().find(|x| !x.is_finite()) {
        return Err(super::bad_arg("--at", format!("{x} is not a position")));
    }
    let spec = ChainSpec {
        base_link: args.base_link.clone(),
        tip_link: args.tip_link.clone(),
        fixed_joints: args.fixed.clone(),
        hold_off_chain: args.hold_off_chain,
        gravity_mps2: args.gravity,
    };
    let chain = npd_robot::urdf::read_file(&args.urdf, &spec)?;
    let q = match &args.at {
        Some(q) if q.len() != chain.dof() => {
            let m = format!(
                "gives {} positions for {} joints ({})",
                q.len(),
                chain.dof(),
                chain.joint_names().join(", ")
            );
            return Err(super::bad_arg("--at", m));
        }
        Some(q) => q.clone(),
        None => vec![0.0; chain.dof()],
    };
    // With --write-config, G is shown where the config starts.
    let q = match &args.write_config {
        Some(out) => write_starter(args, &chain, q, out)?,
        None => q,
    };
    let view = view(&chain, args, q);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&view)?);
    } else {
        print_table(&view);
    }
    Ok(())
}

/// `--write-config OUT`: the starter config written, from `q` (`--at`) or
/// the joints' rest; returns the pose it starts from.
fn write_starter(
    args: &RobotArgs,
    chain: &Chain,
    q: Vec<f64>,
    out: &std::path::Path,
) -> Result<Vec<f64>> {
    let q = match &args.at {
        Some(_) => within_limits(chain, q)?,
        None => chain.joints.iter().map(|j| j.limits.rest()).collect(),
    };
    if !(args.frequency.is_finite() && args.frequency > 0.0 && args.frequency <= 100.0) {
        let why = format!(
            "must be above 0 and at most 100 Hz, got {}",
            npd_model::config::number(args.frequency)
        );
        return Err(super::bad_arg("--frequency", why));
    }
    let omega = args.frequency * std::f64::consts::TAU;
    // The written config's period: 1 kHz.
    let starter = npd_analysis::starter::starter(chain, &q, omega, 1e-3)
        .map_err(|e| super::bad_arg("--write-config", e.to_string()))?;
    let request = config::Request {
        urdf: &args.urdf,
        base_link: args.base_link.as_deref(),
        tip_link: args.tip_link.as_deref(),
        fixed: &args.fixed,
        hold_off_chain: args.hold_off_chain,
        gravity: args.gravity,
        law: args.controller,
    };
    config::write(&request, chain, &starter, out)?;
    for note in &starter.notes {
        eprintln!("note: {note}");
    }
    eprintln!(
        "wrote {}: try `npd sim {0}`, then `npd tune {0}`",
        out.display()
    );
    Ok(q)
}

fn view<'a>(chain: &'a Chain, args: &RobotArgs, q: Vec<f64>) -> ChainView<'a> {
    let g = chain
        .gravity_torques(&mut Workspace::new(chain), &q)
        .to_vec();
    let finite = |x: f64| x.is_finite().then_some(x);
    let joints = chain
        .joints
        .iter()
        .zip(g)
        .map(|(j, gravity_torque)| JointView {
            name: &j.name,
            link: &j.link,
            kind: match j.kind {
                JointKind::Revolute => "revolute",
                JointKind::Prismatic => "prismatic",
            },
            axis: [j.axis().x, j.axis().y, j.axis().z],
            lower: finite(j.limits.lower),
            upper: finite(j.limits.upper),
            effort: j.limits.effort,
            velocity: j.limits.velocity,
            damping: j.limits.damping,
            friction: j.limits.friction,
            moves_kg: j.body.mass,
            gravity_torque,
        })
        .collect();
    ChainView {
        name: &chain.name,
        urdf: args.urdf.display().to_string(),
        base_link: &chain.base_link,
        dof: chain.dof(),
        at_q: q,
        joints,
        held: (chain.held.iter())
            .map(|(name, at)| HeldView { name, at: *at })
            .collect(),
    }
}

fn print_table(v: &ChainView) {
    println!(
        "{} ({}): {} joints from {}",
        v.name, v.urdf, v.dof, v.base_link
    );
    println!(
        "  {:<3} {:<22} {:<9} {:<24} {:<22} {:>7} {:>8} {:>8} {:>8} {:>9} {:>10}",
        "#",
        "joint",
        "type",
        "axis",
        "limits",
        "effort",
        "velocity",
        "damping",
        "friction",
        "moves kg",
        "G(q)"
    );
    for (i, j) in v.joints.iter().enumerate() {
        let limits = match (j.lower, j.upper) {
            (Some(a), Some(b)) => format!("[{a:.4}, {b:.4}]"),
            _ => "continuous".into(),
        };
        let axis = format!("({:.3}, {:.3}, {:.3})", j.axis[0], j.axis[1], j.axis[2]);
        println!(
            "  {:<3} {:<22} {:<9} {:<24} {:<22} {:>7} {:>8} {:>8} {:>8} {:>9.4} {:>10.4}",
            i + 1,
            j.name,
            j.kind,
            axis,
            limits,
            j.effort,
            j.velocity,
            j.damping,
            j.friction,
            j.moves_kg,
            j.gravity_torque
        );
    }
    println!("  G(q) at q = {:?}", v.at_q);
    if !v.held.is_empty() {
        let held: Vec<String> = (v.held.iter())
            .map(|h| format!("{} = {}", h.name, h.at))
            .collect();
        println!("  held: {}", held.join(", "));
    }
}
