//! `npd tune CONFIG [--controller npd|pd] [--objective settling|itae|iae]
//! [--budget N] [--seed S] [--out DIR] [--json] [--compare]
//! [--uncertainty P --samples N]`: each controller's best gains under the
//! paper's own constraints, so that NPD and PD are compared fairly.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use npd_common::config::{ControlLawConfig, RawConfig, RawController};
use npd_common::{Config, JOINTS};
use serde::Serialize;

use crate::report::{Run, opt_s, step_response_figure};
use crate::sim::simulate;
use crate::tune::{
    Constraints, Evaluation, Law, Objective, Robustness, TuneSettings, evaluate, robustness, tune,
};

/// Arguments of `npd tune`.
#[derive(Debug, clap::Args)]
pub struct TuneArgs {
    /// Experiment config (TOML); its plant, target, rate and duration are used.
    pub config: PathBuf,
    /// Controller to tune (default: the config's).
    #[arg(long, value_parser = ["npd", "pd"])]
    pub controller: Option<String>,
    /// What to minimise among the feasible gains.
    #[arg(long, default_value = "settling", value_parser = ["settling", "itae", "iae"])]
    pub objective: String,
    /// Candidate evaluations per controller.
    #[arg(long, default_value_t = 10_000, value_name = "N")]
    pub budget: usize,
    /// Seed of the search (same seed, same gains).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Largest overshoot allowed, % of the step.
    #[arg(long, default_value_t = 0.5, value_name = "PCT")]
    pub max_overshoot: f64,
    /// Tune both controllers and print the verdict.
    #[arg(long)]
    pub compare: bool,
    /// Evaluate over random plants with masses, lengths and friction off by up to ±P %.
    #[arg(long, value_name = "P")]
    pub uncertainty: Option<f64>,
    /// Plants for --uncertainty.
    #[arg(long, default_value_t = 200, value_name = "N")]
    pub samples: usize,
    /// Directory for tuned-*.toml and plots.
    #[arg(long, default_value = "out/tune", value_name = "DIR")]
    pub out: PathBuf,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Table 1 of the paper, the reference for a controller the config does not hold.
const TABLE_1_NPD: ControlLawConfig = ControlLawConfig::Npd {
    ap: [90.0, 20.0],
    bp: [560.0, 950.0],
    ad: [14.0, 0.6],
    epsilon: 0.001,
};
const TABLE_1_PD: ControlLawConfig = ControlLawConfig::Pd {
    kp: [460.0, 115.0],
    kd: [160.0, 28.0],
};

#[derive(Debug, Serialize)]
struct Row {
    controller: &'static str,
    gains_from: &'static str,
    evaluation: Evaluation,
    robustness: Option<Robustness>,
}

#[derive(Debug, Serialize)]
struct TuneReport {
    config: PathBuf,
    objective: String,
    budget: usize,
    seed: u64,
    max_overshoot_pct: f64,
    rows: Vec<Row>,
    tuned_configs: Vec<PathBuf>,
    candidates_per_second: f64,
    verdict: Option<String>,
}

fn gains_text(g: &ControlLawConfig) -> String {
    let f = |v: [f64; 2]| format!("[{}, {}]", sig(v[0]), sig(v[1]));
    match g {
        ControlLawConfig::Npd { ap, bp, ad, .. } => {
            format!("ap={} bp={} ad={}", f(*ap), f(*bp), f(*ad))
        }
        ControlLawConfig::Pd { kp, kd } => format!("kp={} kd={}", f(*kp), f(*kd)),
        ControlLawConfig::External => "external".into(),
    }
}

fn sig(x: f64) -> String {
    format!("{:.4}", x)
        .trim_end_matches('0')
        .trim_end_matches('.')
        .to_owned()
}

fn write_tuned(args: &TuneArgs, law: Law, gains: &ControlLawConfig) -> Result<PathBuf> {
    let text = std::fs::read_to_string(&args.config)
        .with_context(|| format!("reading {}", args.config.display()))?;
    let mut raw = RawConfig::from_toml_str(&text, &args.config)?;
    let model = match &raw.controller {
        RawController::Npd { gravity_model, .. }
        | RawController::Pd { gravity_model, .. }
        | RawController::External { gravity_model, .. } => gravity_model.clone(),
    };
    raw.controller = match *gains {
        ControlLawConfig::Npd {
            ap,
            bp,
            ad,
            epsilon,
        } => RawController::Npd {
            ap: ap.to_vec(),
            bp: bp.to_vec(),
            ad: ad.to_vec(),
            epsilon,
            gravity_model: model,
        },
        ControlLawConfig::Pd { kp, kd } => RawController::Pd {
            kp: kp.to_vec(),
            kd: kd.to_vec(),
            gravity_model: model,
        },
        ControlLawConfig::External => anyhow::bail!("npd tune tunes the built-in laws only"),
    };
    let body = toml::to_string(&raw).context("writing the tuned config")?;
    let path = args.out.join(format!("tuned-{}.toml", law.name()));
    let header = format!(
        "# Gains tuned by `npd tune` from {} (objective {}, seed {}, budget {}, overshoot <= {} %, no saturation).\n\n",
        args.config.display(),
        args.objective,
        args.seed,
        args.budget,
        args.max_overshoot
    );
    std::fs::write(&path, header + &body).with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// Runs `npd tune`.
pub fn run(args: &TuneArgs) -> Result<()> {
    let cfg = super::load_config(&args.config)?;
    super::require_builtin_law(&cfg, &args.config, "npd tune")?;
    if !(args.max_overshoot.is_finite() && args.max_overshoot >= 0.0) {
        anyhow::bail!(
            "--max-overshoot must be a non-negative number, got {}",
            args.max_overshoot
        );
    }
    if let Some(p) = args.uncertainty
        && !(p.is_finite() && (0.0..100.0).contains(&p))
    {
        anyhow::bail!("--uncertainty must be between 0 and 100 %, got {p}");
    }
    let objective = match args.objective.as_str() {
        "itae" => Objective::Itae,
        "iae" => Objective::Iae,
        _ => Objective::Settling,
    };
    let own = if cfg.controller.law.kind() == "npd" {
        Law::Npd
    } else {
        Law::Pd
    };
    let laws: Vec<Law> = if args.compare {
        vec![Law::Npd, Law::Pd]
    } else {
        match args.controller.as_deref() {
            Some("npd") => vec![Law::Npd],
            Some("pd") => vec![Law::Pd],
            _ => vec![own],
        }
    };
    let constraints = Constraints {
        max_overshoot_pct: args.max_overshoot,
    };
    super::create_dir(&args.out)?;
    let mut rows = Vec::new();
    let mut tuned_configs = Vec::new();
    let mut tuned_trajs = Vec::new();
    let started = Instant::now();
    let mut evaluations = 0u64;
    for &law in &laws {
        let reference = if law == own {
            cfg.controller.law
        } else if law == Law::Npd {
            TABLE_1_NPD
        } else {
            TABLE_1_PD
        };
        let bar = indicatif::ProgressBar::new(args.budget as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template(&format!(
                "tuning {} {{bar:40}} {{pos}}/{{len}} candidates {{per_sec}} {{eta}}",
                law.name().to_uppercase()
            ))
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        let progress = || bar.inc(1);
        let settings = TuneSettings {
            law,
            objective,
            constraints,
            budget: args.budget,
            seed: args.seed,
        };
        let tuned = tune(&cfg, &settings, &progress);
        bar.finish_and_clear();
        let tuned = tuned?;
        evaluations += tuned.evaluations;
        let from = if law == own { "config" } else { "Table 1" };
        let reference_eval = evaluate(&cfg, reference, objective, &constraints);
        let with_law = |g: ControlLawConfig| -> Config {
            let mut c = cfg;
            c.controller.law = g;
            c
        };
        let rob = |g| {
            args.uncertainty
                .map(|p| robustness(&with_law(g), p, args.samples, args.seed))
        };
        rows.push(Row {
            controller: law.name(),
            gains_from: from,
            robustness: rob(reference),
            evaluation: reference_eval,
        });
        rows.push(Row {
            controller: law.name(),
            gains_from: "tuned",
            robustness: rob(tuned.best.gains),
            evaluation: tuned.best.clone(),
        });
        tuned_configs.push(write_tuned(args, law, &tuned.best.gains)?);
        tuned_trajs.push((law, simulate(&with_law(tuned.best.gains))?));
    }
    let elapsed = started.elapsed().as_secs_f64();
    let verdict = args.compare.then(|| verdict(&rows));
    if tuned_trajs.len() > 1 {
        let names: Vec<String> = tuned_trajs
            .iter()
            .map(|(l, _)| format!("tuned {}", l.name().to_uppercase()))
            .collect();
        let runs: Vec<Run<'_>> = tuned_trajs
            .iter()
            .zip(&names)
            .map(|((_, t), n)| Run { name: n, traj: t })
            .collect();
        step_response_figure("Step responses of the tuned NPD and PD controllers", &runs)
            .save(&args.out, "tuned-position")?;
    }
    let report = TuneReport {
        config: args.config.clone(),
        objective: args.objective.clone(),
        budget: args.budget,
        seed: args.seed,
        max_overshoot_pct: args.max_overshoot,
        rows,
        tuned_configs,
        candidates_per_second: evaluations as f64 / elapsed.max(1e-9),
        verdict,
    };
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print!("{}", render(&report, &args.out));
    }
    Ok(())
}

fn worst_settling(e: &Evaluation) -> Option<f64> {
    e.joints
        .iter()
        .map(|j| j.settling_time_s)
        .try_fold(0.0_f64, |acc, s| s.map(|s| acc.max(s)))
}

fn verdict(rows: &[Row]) -> String {
    let tuned = |c: &str| {
        rows.iter()
            .find(|r| r.controller == c && r.gains_from == "tuned")
    };
    match (
        tuned("npd").and_then(|r| worst_settling(&r.evaluation)),
        tuned("pd").and_then(|r| worst_settling(&r.evaluation)),
    ) {
        (Some(n), Some(p)) => {
            let (fast, slow, a, b) = if n <= p {
                ("NPD", "PD", n, p)
            } else {
                ("PD", "NPD", p, n)
            };
            format!(
                "each tuned under the same constraints, {fast} settles both joints in {a:.3} s and {slow} in {b:.3} s: {fast} is faster by {:.0} %",
                100.0 * (b - a) / b
            )
        }
        _ => "one of the tuned controllers does not settle within the run".into(),
    }
}

fn render(r: &TuneReport, out: &Path) -> String {
    let mut o = format!(
        "npd tune: objective {}, overshoot <= {} %, no saturation; {:.0} candidates/s\n\n",
        r.objective, r.max_overshoot_pct, r.candidates_per_second
    );
    o += &format!(
        "{:<5}{:<9}{:<54}{:>26}{:>16}{:>22}{:>18}{:>12}\n",
        "",
        "gains",
        "",
        "settling [s]",
        "overshoot [%]",
        "|final error| [rad]",
        "max |tau| [N m]",
        "saturated"
    );
    for row in &r.rows {
        let e = &row.evaluation;
        let j = |f: &dyn Fn(usize) -> String| {
            (0..JOINTS.min(e.joints.len()))
                .map(f)
                .collect::<Vec<_>>()
                .join(", ")
        };
        o += &format!(
            "{:<5}{:<9}{:<54}{:>26}{:>16}{:>22}{:>18}{:>12}{}\n",
            row.controller.to_uppercase(),
            row.gains_from,
            gains_text(&e.gains),
            j(&|i| opt_s(e.joints[i].settling_time_s)),
            j(&|i| format!("{:.2}", e.joints[i].overshoot_pct)),
            j(&|i| format!("{:.1e}", e.joints[i].final_error_rad.abs())),
            j(&|i| format!("{:.0}", e.joints[i].max_abs_torque_cmd_nm)),
            j(&|i| e.joints[i].saturated_steps.to_string()),
            if e.feasible {
                String::new()
            } else {
                format!("  infeasible: {}", e.violations.join(", "))
            }
        );
    }
    if r.rows.iter().any(|x| x.robustness.is_some()) {
        o += "\nrobustness over perturbed plants (controller keeps its nominal model):\n";
        for row in &r.rows {
            if let Some(b) = &row.robustness {
                o += &format!(
                    "{:<5}{:<9} ±{}% x {}: settling median {} / worst {} s, not settled {:?}; overshoot worst {:.2} / {:.2} %; |final error| worst {:.1e} / {:.1e} rad; diverged {}\n",
                    row.controller.to_uppercase(),
                    row.gains_from,
                    b.uncertainty_pct,
                    b.samples,
                    b.settling_median_s.map(opt_s).join(", "),
                    b.settling_worst_s.map(opt_s).join(", "),
                    b.not_settled,
                    b.overshoot_worst_pct[0],
                    b.overshoot_worst_pct[1],
                    b.final_error_worst_rad[0],
                    b.final_error_worst_rad[1],
                    b.diverged
                );
            }
        }
    }
    if let Some(v) = &r.verdict {
        o += &format!("\nverdict: {v}\n");
    }
    o += &format!(
        "\nwrote {} (ready for `npd sim` and `npd run`){}\n",
        r.tuned_configs
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
        if r.verdict.is_some() {
            format!(" and {}/tuned-position.png", out.display())
        } else {
            String::new()
        }
    );
    o
}
