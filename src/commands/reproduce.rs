//! `npd reproduce [--out DIR] [--json]`: the paper's section 5 beside this
//! simulation, and its Figs. 4-7.
//!
//! Honest by construction: the model and the metric are those of the
//! configs and of `npd sim`; nothing here is tuned to hit the paper's figures.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use npd_model::Trajectory;
use npd_model::metrics::JointMetrics;
use serde::Serialize;

use npd_report::report::{Run, error_figure, opt_s, step_response_figure, torque_figure};
use npd_sim::simulate;

/// Arguments of `npd reproduce`.
#[derive(Debug, clap::Args)]
pub struct ReproduceArgs {
    /// Directory for the figures.
    #[arg(long, value_name = "DIR", default_value = "out/reproduce")]
    pub out: PathBuf,
    /// Directory holding paper-npd.toml and paper-pd.toml.
    #[arg(long, value_name = "DIR", default_value = "configs")]
    pub configs: PathBuf,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// Settling times and final errors reported in section 5.
struct PaperFigures {
    settling_s: [f64; 2],
    final_error_rad: [f64; 2],
}

const PAPER_NPD: PaperFigures = PaperFigures {
    settling_s: [0.33, 0.2],
    final_error_rad: [0.003, 0.001],
};
const PAPER_PD: PaperFigures = PaperFigures {
    settling_s: [0.53, 0.52],
    final_error_rad: [0.0054, 0.0035],
};

/// Relative difference beyond which a figure is called different.
const AGREEMENT: f64 = 0.20;

#[derive(Debug, Serialize)]
struct Row {
    controller: &'static str,
    joint: usize,
    quantity: &'static str,
    paper: f64,
    measured: Option<f64>,
    relative_difference: Option<f64>,
    agrees: bool,
}

#[derive(Debug, Serialize)]
struct Verdict {
    claim: &'static str,
    paper: bool,
    measured: bool,
}

#[derive(Debug, Serialize)]
struct ReproduceReport {
    rows: Vec<Row>,
    verdicts: Vec<Verdict>,
    figures: PathBuf,
}

fn rows(controller: &'static str, paper: &PaperFigures, m: &[JointMetrics]) -> Vec<Row> {
    let mut out = Vec::new();
    for j in 0..2 {
        for (quantity, p, measured) in [
            (
                "settling time [s]",
                paper.settling_s[j],
                m[j].settling_time_s,
            ),
            (
                "|final error| [rad]",
                paper.final_error_rad[j],
                Some(m[j].final_error_rad.abs()),
            ),
        ] {
            let rel = measured.map(|v| (v - p) / p);
            out.push(Row {
                controller,
                joint: j + 1,
                quantity,
                paper: p,
                measured,
                relative_difference: rel,
                agrees: rel.is_some_and(|r| r.abs() <= AGREEMENT),
            });
        }
    }
    out
}

fn faster(a: Option<f64>, b: Option<f64>) -> bool {
    match (a, b) {
        (Some(a), Some(b)) => a < b,
        (Some(_), None) => true,
        _ => false,
    }
}

fn load(dir: &Path, name: &str) -> Result<(npd_model::Config, Trajectory)> {
    let path = dir.join(name);
    let cfg = super::load_config(&path)?;
    if !matches!(cfg.robot.arm, npd_model::config::ArmModel::Paper(_)) {
        return Err(super::bad_arg(
            "--configs",
            format!(
                "{} is a URDF arm's config: npd reproduce runs the paper's two-link arm (npd sim runs any config)",
                path.display()
            ),
        ));
    }
    let traj = simulate(&cfg).with_context(|| format!("simulating {}", path.display()))?;
    Ok((cfg, traj))
}

/// Runs `npd reproduce`.
pub fn run(args: &ReproduceArgs) -> Result<()> {
    let (_, npd) = load(&args.configs, "paper-npd.toml")?;
    let (_, pd) = load(&args.configs, "paper-pd.toml")?;
    let (mn, mp) = (npd.metrics(), pd.metrics());

    let mut all = rows("NPD", &PAPER_NPD, &mn);
    all.extend(rows("PD", &PAPER_PD, &mp));
    let verdicts = vec![
        Verdict {
            claim: "NPD settles faster than PD on joint 1",
            paper: true,
            measured: faster(mn[0].settling_time_s, mp[0].settling_time_s),
        },
        Verdict {
            claim: "NPD settles faster than PD on joint 2",
            paper: true,
            measured: faster(mn[1].settling_time_s, mp[1].settling_time_s),
        },
        Verdict {
            claim: "NPD has the smaller final error on both joints",
            paper: true,
            measured: (0..2).all(|j| mn[j].final_error_rad.abs() < mp[j].final_error_rad.abs()),
        },
        Verdict {
            claim: "neither controller overshoots (< 0.5 % of the step)",
            paper: true,
            measured: mn.iter().chain(&mp).all(|m| m.overshoot_pct < 0.5),
        },
        Verdict {
            claim: "no actuator saturation",
            paper: true,
            measured: mn.iter().chain(&mp).all(|m| m.saturated_steps == 0),
        },
    ];

    super::create_dir(&args.out)?;
    let npd_run = || Run::of("NPD", &npd);
    let pd_run = || Run::of("PD", &pd);
    let o = &args.out;
    step_response_figure("Fig. 4: step response of the NPD control", &[npd_run()])
        .save(o, "fig4-npd-position")?;
    error_figure("Fig. 5: position errors of the NPD control", &[npd_run()])
        .save(o, "fig5-npd-error")?;
    step_response_figure("Fig. 6: step response of the PD control", &[pd_run()])
        .save(o, "fig6-pd-position")?;
    error_figure("Fig. 7: position errors of the PD control", &[pd_run()])
        .save(o, "fig7-pd-error")?;
    step_response_figure("NPD against PD: step responses", &[npd_run(), pd_run()])
        .save(o, "compare-position")?;
    torque_figure("NPD against PD: torques", &[npd_run(), pd_run()]).save(o, "compare-torque")?;

    let report = ReproduceReport {
        rows: all,
        verdicts,
        figures: args.out.clone(),
    };
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
        return Ok(());
    }
    println!(
        "The paper's section 5 against this simulation ({}, settling band 2 %)",
        args.configs.join("paper-*.toml").display()
    );
    println!(
        "{:<11}{:<7}{:<22}{:>10}{:>14}{:>12}  agreement",
        "controller", "joint", "quantity", "paper", "measured", "difference"
    );
    for r in &report.rows {
        let measured = match r.measured {
            Some(v) if r.quantity.starts_with("settling") => opt_s(Some(v)),
            Some(v) => format!("{v:.5}"),
            None => "not settled".into(),
        };
        let diff = r
            .relative_difference
            .map_or_else(|| "-".into(), |d| format!("{:+.0} %", 100.0 * d));
        println!(
            "{:<11}{:<7}{:<22}{:>10}{:>14}{:>12}  {}",
            r.controller,
            r.joint,
            r.quantity,
            r.paper,
            measured,
            diff,
            if r.agrees {
                "agrees (within 20 %)"
            } else {
                "DIFFERS"
            }
        );
    }
    println!();
    println!("{:<54}{:>7}{:>16}", "claim", "paper", "this simulation");
    for v in &report.verdicts {
        println!("{:<54}{:>7}{:>16}", v.claim, yes(v.paper), yes(v.measured));
    }
    let differs = report.rows.iter().filter(|r| !r.agrees).count();
    println!();
    if differs == 0 {
        println!("Every reported figure is reproduced within 20 %.");
    } else {
        println!(
            "{differs} of {} reported figures differ by more than 20 %. The paper does not give its integrator, step size, \
             how T_d enters, or how it measured the final error; this simulation fixes those as docs/paper.md says and does not tune them.",
            report.rows.len()
        );
    }
    println!(
        "Figures 4-7 (PNG and SVG) written to {}",
        args.out.display()
    );
    Ok(())
}

fn yes(b: bool) -> &'static str {
    if b { "yes" } else { "no" }
}
