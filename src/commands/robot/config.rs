//! `npd robot FILE.urdf --write-config OUT.toml`: a config that runs the
//! arm, with a first task and gains from its inertia
//! (`npd_analysis::starter`), to check with `npd sim` and tune with
//! `npd tune`.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use npd_analysis::starter::{STEP_M, STEP_RAD, Starter};
use npd_robot::Chain;

/// What the config names of the chain, as `npd robot` was asked.
pub struct Request<'a> {
    /// The URDF file.
    pub urdf: &'a Path,
    /// `--base-link`, `--tip-link`.
    pub base_link: Option<&'a str>,
    /// The chain's last link.
    pub tip_link: Option<&'a str>,
    /// `--fix`.
    pub fixed: &'a [(String, f64)],
    /// `--hold-off-chain`.
    pub hold_off_chain: bool,
    /// |g|, m/s².
    pub gravity: f64,
    /// `--controller`.
    pub law: StarterLaw,
}

/// `--controller` of `--write-config`: the law of the config written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum StarterLaw {
    /// PD with gravity compensation, eqs. (9)-(10).
    Pd,
    /// NPD, eq. (6): the PD gains' twin (the same k_p and k_d at e = 0).
    Npd,
}

/// ε of the NPD starter's k_d(e) = a_d / (ε + e²) (eq. 4): k_d(e) halves
/// at |e| = 0.22 rad, about the step.
pub const STARTER_EPSILON: f64 = 0.05;

/// Writes the config of `starter` for `chain` (read as `args` asks) to
/// `out`, which must not exist yet.
pub fn write(args: &Request, chain: &Chain, starter: &Starter, out: &Path) -> Result<()> {
    if out.exists() {
        return Err(crate::commands::bad_arg(
            "--write-config",
            format!("{} exists; remove it or name another file", out.display()),
        ));
    }
    if let Some(folder) = out.parent().filter(|p| !p.as_os_str().is_empty())
        && !folder.is_dir()
    {
        return Err(crate::commands::bad_arg(
            "--write-config",
            format!("the folder {} does not exist", folder.display()),
        ));
    }
    let text = render(args, chain, starter, out)?;
    std::fs::write(out, text).with_context(|| format!("writing {}", out.display()))
}

fn render(args: &Request, chain: &Chain, s: &Starter, out: &Path) -> Result<String> {
    let mut t = String::new();
    let law = args.law;
    let omega_hz: Vec<String> = s
        .omega
        .iter()
        .map(|w| short(w / std::f64::consts::TAU))
        .collect();
    let law_name = match law {
        StarterLaw::Pd => "PD with gravity compensation (eqs. (9)-(10))",
        StarterLaw::Npd => "NPD (eq. (6))",
    };
    let mut header = vec![
        format!(
            "A first task for `{}` ({}), written by `npd robot --write-config`:",
            chain.name,
            args.urdf.display()
        ),
        format!(
            "a step of {STEP_RAD} rad ({STEP_M} m on a prismatic joint) on every joint, under {law_name},"
        ),
        "with gains that make each joint, alone, critically damped with its own friction:".into(),
        format!(
            "k_p = M_jj w^2 (more against Coulomb friction), k_d = 2 sqrt(k_p M_jj) - b_j, w/2pi = [{}] Hz.",
            omega_hz.join(", ")
        ),
    ];
    header.extend(s.notes.iter().map(|n| format!("Note: {n}.")));
    header.push("Check it with `npd sim`, then tune it with `npd tune` (docs/tuning.md).".into());
    header.push(format!(
        "Joints, base to tip: {}.",
        chain.joint_names().join(", ")
    ));
    for line in header {
        writeln!(t, "# {}", comment(&line))?;
    }
    writeln!(t, "\n[robot]")?;
    writeln!(
        t,
        "urdf = {}",
        quoted(&crate::commands::path_from_config(out, args.urdf)?)
    )?;
    for (key, value) in [("base_link", args.base_link), ("tip_link", args.tip_link)] {
        if let Some(v) = value {
            writeln!(t, "{key} = {}", quoted(v))?;
        }
    }
    if args.hold_off_chain {
        let held = format!(
            "Every other moving joint below the base is held: {}.",
            held(chain)
        );
        writeln!(t, "# {}", comment(&held))?;
        writeln!(t, "hold_off_chain = true")?;
    }
    if !args.fixed.is_empty() {
        let fixed: Vec<String> = args
            .fixed
            .iter()
            .map(|(j, v)| format!("{} = {}", quoted(j), float(*v)))
            .collect();
        writeln!(t, "fixed_joints = {{ {} }}", fixed.join(", "))?;
    }
    writeln!(t, "gravity_mps2 = {}", float(args.gravity))?;
    writeln!(t, "\n[initial]\nq_rad = {}", exact(&s.initial))?;
    writeln!(t, "dq_radps = {}", exact(&vec![0.0; s.initial.len()]))?;
    writeln!(t, "\n[target]\nq_rad = {}", exact(&s.target))?;
    writeln!(t, "\n[controller]")?;
    match law {
        StarterLaw::Pd => {
            writeln!(
                t,
                "kind = \"pd\"\nkp = {}\nkd = {}",
                array(&s.kp),
                array(&s.kd)
            )?;
        }
        StarterLaw::Npd => {
            let ad: Vec<f64> = s.kd.iter().map(|d| d * STARTER_EPSILON).collect();
            writeln!(
                t,
                "kind = \"npd\"\n# k_p(e) = ap + bp e^2 (eq. 3), k_d(e) = ad / (epsilon + e^2) (eq. 4)"
            )?;
            writeln!(
                t,
                "ap = {}\nbp = {}",
                array(&s.kp),
                array(&vec![1.0; s.kp.len()])
            )?;
            writeln!(t, "ad = {}\nepsilon = {STARTER_EPSILON}", array(&ad))?;
        }
    }
    writeln!(
        t,
        "\n[loop]\nrate_hz = 1000.0\nduration_s = 3.0\nintegrator_substeps = {}",
        s.substeps
    )?;
    Ok(t)
}

fn held(chain: &Chain) -> String {
    let held: Vec<String> = chain
        .held
        .iter()
        .map(|(j, v)| format!("{j} at {v}"))
        .collect();
    match held.is_empty() {
        true => "none".into(),
        false => held.join(", "),
    }
}

/// Text for a `#` comment: a name with a line break (or another control
/// character) would end the comment and write its rest as TOML.
fn comment(s: &str) -> String {
    s.chars()
        .map(|c| if c.is_control() { ' ' } else { c })
        .collect()
}

/// A TOML basic string (JSON's escapes, and DEL, which JSON leaves bare
/// and TOML does not take).
fn quoted(s: &str) -> String {
    let json = serde_json::to_string(s).expect("a string serialises");
    json.replace('\u{7f}', "\\u007F")
}

/// A TOML float (`1.0`, not `1`).
fn float(x: f64) -> String {
    format!("{x:?}")
}

/// Four significant digits, as a TOML float.
fn short(x: f64) -> String {
    let rounded: f64 = format!("{x:.3e}").parse().expect("a number parses");
    float(rounded)
}

/// Gains to four significant digits.
fn array(xs: &[f64]) -> String {
    let items: Vec<String> = xs.iter().map(|&x| short(x)).collect();
    format!("[{}]", items.join(", "))
}

/// Poses as computed (a limit rounded could fall outside itself).
fn exact(xs: &[f64]) -> String {
    let items: Vec<String> = xs.iter().map(|&x| float(x)).collect();
    format!("[{}]", items.join(", "))
}
