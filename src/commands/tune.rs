//! `npd tune CONFIG [--controller npd|pd] [--objective settling|itae|iae]
//! [--budget N] [--seed S] [--out DIR] [--json] [--compare]
//! [--uncertainty P --samples N] [--robust [--quantile Q] [--test-samples N]
//! [--test-seed S]]`: each controller's best gains under the paper's own
//! constraints, so that NPD and PD are compared fairly; with `--robust`, the
//! gains that do best on the worst (or a high quantile) of N perturbed
//! plants, with figures in sample and on a fresh set of plants.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Result;
use npd_model::config::ControlLawConfig;
use npd_model::{Config, JointVec};
use serde::Serialize;

use npd_analysis::tune::{
    Aggregate, Constraints, Evaluation, Law, Objective, Robustness, TuneSettings, Tuned, evaluate,
    later_settling, robustness, sample_plants, tune, tune_on,
};
use npd_report::report::{Run, opt_s, step_response_figure};
use npd_robot::Chain;
use npd_sim::simulate_arm;

use super::bad_arg;

/// `--controller`: which law to tune.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LawArg {
    /// NPD, eq. (6).
    Npd,
    /// PD, eqs. (9)-(10).
    Pd,
}

impl From<LawArg> for Law {
    fn from(l: LawArg) -> Law {
        match l {
            LawArg::Npd => Law::Npd,
            LawArg::Pd => Law::Pd,
        }
    }
}

/// `--objective`: what "best" means among the feasible gains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ObjectiveArg {
    /// The later joint's settling time.
    Settling,
    /// Σ_j ∫ t |e_j| dt.
    Itae,
    /// Σ_j ∫ |e_j| dt.
    Iae,
}

impl ObjectiveArg {
    /// The command-line spelling.
    fn name(self) -> &'static str {
        match self {
            ObjectiveArg::Settling => "settling",
            ObjectiveArg::Itae => "itae",
            ObjectiveArg::Iae => "iae",
        }
    }
}

impl From<ObjectiveArg> for Objective {
    fn from(o: ObjectiveArg) -> Objective {
        match o {
            ObjectiveArg::Settling => Objective::Settling,
            ObjectiveArg::Itae => Objective::Itae,
            ObjectiveArg::Iae => Objective::Iae,
        }
    }
}

/// Arguments of `npd tune`.
#[derive(Debug, clap::Args)]
pub struct TuneArgs {
    /// Experiment config (TOML); its plant, target, rate and duration are used.
    pub config: PathBuf,
    /// Controller to tune (default: the config's).
    #[arg(long, value_enum)]
    pub controller: Option<LawArg>,
    /// What to minimise among the feasible gains.
    #[arg(long, value_enum, default_value_t = ObjectiveArg::Settling)]
    pub objective: ObjectiveArg,
    /// Candidate evaluations per controller (default 10000, 1500 for a URDF
    /// arm; with --robust, 1500 per search, each candidate simulated on every
    /// sampled plant).
    #[arg(long, value_name = "N")]
    pub budget: Option<usize>,
    /// Seed of the search (same seed, same gains).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Largest overshoot allowed, % of the step.
    #[arg(long, default_value_t = 0.5, value_name = "PCT")]
    pub max_overshoot: f64,
    /// Tune both controllers and print the verdict.
    #[arg(long)]
    pub compare: bool,
    /// Evaluate over random plants with masses, lengths, friction and disturbance off by up to ±P % (default 10 with --robust).
    #[arg(long, value_name = "P")]
    pub uncertainty: Option<f64>,
    /// Plants for --uncertainty (default 200); with --robust, the plants tuned on (default 16).
    #[arg(long, value_name = "N")]
    pub samples: Option<usize>,
    /// Also tune for the worst case (or --quantile) over --samples perturbed plants, the constraints required on each.
    #[arg(long)]
    pub robust: bool,
    /// With --robust: minimise this quantile (0.5-1) of the objective over the plants instead of the worst case.
    #[arg(long, value_name = "Q")]
    pub quantile: Option<f64>,
    /// With --robust: fresh plants for the out-of-sample figures.
    #[arg(long, default_value_t = 200, value_name = "N")]
    pub test_samples: usize,
    /// With --robust: seed of the out-of-sample plants (default: --seed + 1000000).
    #[arg(long, value_name = "S")]
    pub test_seed: Option<u64>,
    /// Directory for tuned-*.toml and plots.
    #[arg(long, default_value = "out/tune", value_name = "DIR")]
    pub out: PathBuf,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Table 1 of the paper, the reference for a controller the config does not hold.
const TABLE_1_NPD: ControlLawConfig = ControlLawConfig::Npd {
    ap: JointVec::new([90.0, 20.0]),
    bp: JointVec::new([560.0, 950.0]),
    ad: JointVec::new([14.0, 0.6]),
    epsilon: 0.001,
};
const TABLE_1_PD: ControlLawConfig = ControlLawConfig::Pd {
    kp: JointVec::new([460.0, 115.0]),
    kd: JointVec::new([160.0, 28.0]),
};

#[derive(Debug, Serialize)]
struct Row {
    controller: &'static str,
    /// "config" or "Table 1", "tuned" (nominal plant), "robust".
    gains_from: &'static str,
    /// On the nominal plant.
    evaluation: Evaluation,
    /// Over the perturbed plants of --uncertainty; with --robust, the plants tuned on (in sample).
    robustness: Option<Robustness>,
    /// With --robust: over the fresh plants of --test-seed (out of sample).
    out_of_sample: Option<Robustness>,
}

/// The robust search as run.
#[derive(Debug, Clone, Copy, Serialize)]
struct RobustInfo {
    uncertainty_pct: f64,
    samples: usize,
    seed: u64,
    aggregate: Aggregate,
    test_samples: usize,
    test_seed: u64,
    budget: usize,
}

#[derive(Debug, Serialize)]
struct TuneReport {
    config: PathBuf,
    objective: String,
    budget: usize,
    seed: u64,
    max_overshoot_pct: f64,
    robust: Option<RobustInfo>,
    rows: Vec<Row>,
    tuned_configs: Vec<PathBuf>,
    candidates_per_second: f64,
    verdict: Option<String>,
}

fn gains_text(g: &ControlLawConfig) -> String {
    let f = |v: JointVec| {
        let each: Vec<String> = v.iter().map(|&x| sig(x)).collect();
        format!("[{}]", each.join(", "))
    };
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

fn write_tuned(
    args: &TuneArgs,
    file: &str,
    how: &str,
    budget: usize,
    gains: &ControlLawConfig,
) -> Result<PathBuf> {
    let header = format!(
        "# Gains tuned by `npd tune` from {} ({how}objective {}, seed {}, budget {budget}, overshoot <= {} %, no saturation).\n\n",
        args.config.display(),
        args.objective.name(),
        args.seed,
        args.max_overshoot
    );
    super::write_config_with(&args.config, &args.out.join(file), &header, gains)
}

/// What `npd tune` will do, from its validated arguments.
struct Plan {
    objective: Objective,
    constraints: Constraints,
    /// Evaluations per nominal search.
    budget: usize,
    /// The config's own law (its gains are the reference; the other's are Table 1's).
    own: Law,
    laws: Vec<Law>,
    robust: Option<RobustInfo>,
    /// The config's URDF arm, `None` for the paper's.
    chain: Option<Chain>,
}

/// Default candidates per search: a URDF arm's candidate is a scalar run of
/// ABA (about 0.2 s for the UR5's 3 s), the paper's a batched lane.
const BUDGET: usize = 10_000;
const URDF_BUDGET: usize = 1_500;

impl Plan {
    fn new(args: &TuneArgs, cfg: &Config, chain: Option<Chain>) -> Plan {
        let own = if cfg.controller.law.kind() == "npd" {
            Law::Npd
        } else {
            Law::Pd
        };
        let laws = match (args.compare, args.controller) {
            (true, _) => vec![Law::Npd, Law::Pd],
            (false, Some(l)) => vec![l.into()],
            (false, None) => vec![own],
        };
        Plan {
            objective: args.objective.into(),
            constraints: Constraints {
                max_overshoot_pct: args.max_overshoot,
            },
            budget: args
                .budget
                .unwrap_or(if chain.is_some() { URDF_BUDGET } else { BUDGET }),
            own,
            laws,
            chain,
            robust: args.robust.then(|| RobustInfo {
                uncertainty_pct: args.uncertainty.unwrap_or(10.0),
                samples: args.samples.unwrap_or(16),
                seed: args.seed,
                aggregate: args.quantile.map_or(Aggregate::Worst, Aggregate::Quantile),
                test_samples: args.test_samples,
                test_seed: args.test_seed.unwrap_or(args.seed.wrapping_add(1_000_000)),
                budget: args.budget.unwrap_or(1_500),
            }),
        }
    }
}

fn validate(args: &TuneArgs, urdf: bool) -> Result<()> {
    super::check_max_overshoot(args.max_overshoot)?;
    // Perturbed plants are section 4's masses and lengths.
    for (flag, set) in [
        ("--robust", args.robust),
        ("--uncertainty", args.uncertainty.is_some()),
    ] {
        if urdf && set {
            return Err(bad_arg(
                flag,
                "perturbs the paper's arm (section 4's masses and lengths); a [robot] urdf arm is tuned on its nominal plant only".into(),
            ));
        }
    }
    if let Some(p) = args.uncertainty {
        super::check_uncertainty(p)?;
    }
    if let Some(q) = args.quantile
        && !(q.is_finite() && (0.5..=1.0).contains(&q))
    {
        return Err(bad_arg(
            "--quantile",
            format!("must be between 0.5 and 1, got {q}"),
        ));
    }
    if args.quantile.is_some() && !args.robust {
        return Err(bad_arg("--quantile", "needs --robust".into()));
    }
    super::check_counts(&[
        ("--budget", args.budget.unwrap_or(1)),
        ("--samples", args.samples.unwrap_or(1)),
        ("--test-samples", args.test_samples),
    ])
}

/// Everything the searches produced.
#[derive(Default)]
struct Results {
    rows: Vec<Row>,
    tuned_configs: Vec<PathBuf>,
    /// Per law, the run of the gains written to tuned-LAW.toml.
    trajectories: Vec<(Law, npd_model::Trajectory)>,
    /// Candidate simulations in all.
    evaluations: u64,
}

/// Runs `npd tune`.
pub fn run(args: &TuneArgs) -> Result<()> {
    let cfg = super::load_config(&args.config)?;
    super::require_builtin_law(&cfg, &args.config, "npd tune")?;
    let chain = npd_model::config::robot_chain(&args.config)?;
    validate(args, chain.is_some())?;
    let plan = Plan::new(args, &cfg, chain);
    super::create_dir(&args.out)?;
    let started = Instant::now();
    let mut results = Results::default();
    for &law in &plan.laws {
        tune_law(args, &cfg, &plan, law, &mut results)?;
    }
    let elapsed = started.elapsed().as_secs_f64();
    let verdict = args
        .compare
        .then(|| verdict(&results.rows, plan.robust.is_some()));
    if results.trajectories.len() > 1 {
        tuned_figure(&results.trajectories, &args.out)?;
    }
    let report = TuneReport {
        config: args.config.clone(),
        objective: args.objective.name().to_owned(),
        budget: plan.budget,
        seed: args.seed,
        max_overshoot_pct: args.max_overshoot,
        robust: plan.robust,
        rows: results.rows,
        tuned_configs: results.tuned_configs,
        candidates_per_second: results.evaluations as f64 / elapsed.max(1e-9),
        verdict,
    };
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print!("{}", render(&report, &args.out));
    }
    Ok(())
}

/// `cfg` with the gains `g`.
fn with_law(cfg: &Config, g: ControlLawConfig) -> Config {
    let mut c = *cfg;
    c.controller.law = g;
    c
}

/// The rows of one law: its reference gains, tuned on the nominal plant and,
/// with --robust, on the sampled plants; writes tuned-LAW.toml (and
/// tuned-LAW-nominal.toml with --robust).
fn tune_law(
    args: &TuneArgs,
    cfg: &Config,
    plan: &Plan,
    law: Law,
    results: &mut Results,
) -> Result<()> {
    let chain = plan.chain.as_ref();
    // Table 1's gains are the paper's arm's; a URDF arm has only its own.
    let reference = match (law == plan.own, law, chain) {
        (true, _, _) => Some((cfg.controller.law, "config")),
        (false, Law::Npd, None) => Some((TABLE_1_NPD, "Table 1")),
        (false, Law::Pd, None) => Some((TABLE_1_PD, "Table 1")),
        (false, _, Some(_)) => None,
    };
    let settings = TuneSettings {
        law,
        objective: plan.objective,
        constraints: plan.constraints,
        budget: plan.budget,
        seed: args.seed,
    };
    let tuned = with_bar(
        &format!("tuning {}", law.name().to_uppercase()),
        plan.budget,
        |p| tune(cfg, chain, &settings, p),
    )?;
    results.evaluations += tuned.evaluations;
    let row = |from: &'static str, evaluation: Evaluation| {
        let (robustness, out_of_sample) =
            robustness_of(args, plan, &with_law(cfg, evaluation.gains));
        Row {
            controller: law.name(),
            gains_from: from,
            evaluation,
            robustness,
            out_of_sample,
        }
    };
    if let Some((gains, from)) = reference {
        let e = evaluate(cfg, chain, gains, plan.objective, &plan.constraints);
        results.rows.push(row(from, e));
    }
    results.rows.push(row("tuned", tuned.best.clone()));
    let chosen = match plan.robust {
        Some(r) => {
            let robust = tune_robust(cfg, &settings, r)?;
            results.evaluations += robust.evaluations * r.samples as u64;
            results.rows.push(row("robust", robust.best.clone()));
            write_robust(args, plan.budget, law, r, &tuned, &robust, results)?;
            robust.best.gains
        }
        None => {
            results.tuned_configs.push(write_tuned(
                args,
                &format!("tuned-{}.toml", law.name()),
                "",
                plan.budget,
                &tuned.best.gains,
            )?);
            tuned.best.gains
        }
    };
    results.trajectories.push((
        law,
        simulate_arm(&with_law(cfg, chosen), plan.chain.clone())?,
    ));
    Ok(())
}

/// With --robust: tuned-LAW-nominal.toml holds the nominal gains,
/// tuned-LAW.toml the robust ones.
fn write_robust(
    args: &TuneArgs,
    budget: usize,
    law: Law,
    r: RobustInfo,
    nominal: &Tuned,
    robust: &Tuned,
    results: &mut Results,
) -> Result<()> {
    results.tuned_configs.push(write_tuned(
        args,
        &format!("tuned-{}-nominal.toml", law.name()),
        "nominal plant, ",
        budget,
        &nominal.best.gains,
    )?);
    let how = format!(
        "robust: {} over {} plants ±{} %, plant seeds {}.., ",
        match r.aggregate {
            Aggregate::Worst => "worst case".to_owned(),
            Aggregate::Quantile(q) => format!("quantile {q}"),
        },
        r.samples,
        r.uncertainty_pct,
        r.seed
    );
    results.tuned_configs.push(write_tuned(
        args,
        &format!("tuned-{}.toml", law.name()),
        &how,
        r.budget,
        &robust.best.gains,
    )?);
    Ok(())
}

/// `settings.law` tuned for the aggregate over the --robust plants.
fn tune_robust(cfg: &Config, settings: &TuneSettings, r: RobustInfo) -> Result<Tuned> {
    let plants = sample_plants(cfg, r.uncertainty_pct, r.samples, r.seed);
    let settings = TuneSettings {
        budget: r.budget,
        ..*settings
    };
    let label = format!(
        "robust {} ({} plants)",
        settings.law.name().to_uppercase(),
        r.samples
    );
    Ok(with_bar(&label, r.budget, |p| {
        tune_on(cfg, &plants, r.aggregate, &settings, p)
    })?)
}

/// `run`'s figures over perturbed plants: in sample, the plants tuned on
/// (or those of --uncertainty); out of sample, fresh ones. Both through the
/// scalar simulator of `npd sim`.
fn robustness_of(
    args: &TuneArgs,
    plan: &Plan,
    run: &Config,
) -> (Option<Robustness>, Option<Robustness>) {
    let tol = args.max_overshoot;
    match plan.robust {
        Some(r) => (
            Some(robustness(run, r.uncertainty_pct, r.samples, r.seed, tol)),
            Some(robustness(
                run,
                r.uncertainty_pct,
                r.test_samples,
                r.test_seed,
                tol,
            )),
        ),
        None => (
            args.uncertainty
                .map(|p| robustness(run, p, args.samples.unwrap_or(200), args.seed, tol)),
            None,
        ),
    }
}

/// tuned-position.png: the step responses of the tuned laws.
fn tuned_figure(trajectories: &[(Law, npd_model::Trajectory)], out: &Path) -> Result<()> {
    let names: Vec<String> = trajectories
        .iter()
        .map(|(l, _)| format!("tuned {}", l.name().to_uppercase()))
        .collect();
    let runs: Vec<Run<'_>> = trajectories
        .iter()
        .zip(&names)
        .map(|((_, t), n)| Run::of(n, t))
        .collect();
    step_response_figure("Step responses of the tuned NPD and PD controllers", &runs)
        .save(out, "tuned-position")?;
    Ok(())
}

/// Runs `f` with a progress bar of `len` candidates on stderr.
fn with_bar<T>(label: &str, len: usize, f: impl FnOnce(&(dyn Fn() + Sync)) -> T) -> T {
    let bar = super::progress_bar(label, len, "candidates {per_sec}");
    let progress = || bar.inc(1);
    let out = f(&progress);
    bar.finish_and_clear();
    out
}

fn verdict(rows: &[Row], robust: bool) -> String {
    if robust {
        return robust_verdict(rows);
    }
    let tuned = |c: &str| {
        rows.iter()
            .find(|r| r.controller == c && r.gains_from == "tuned")
    };
    match (
        tuned("npd").and_then(|r| later_settling(&r.evaluation.joints)),
        tuned("pd").and_then(|r| later_settling(&r.evaluation.joints)),
    ) {
        (Some(n), Some(p)) => {
            let dof = tuned("npd").map_or(2, |r| r.evaluation.joints.len());
            let joints = if dof == 2 {
                "both joints".to_owned()
            } else {
                format!("all {dof} joints")
            };
            let (fast, slow, a, b) = if n <= p {
                ("NPD", "PD", n, p)
            } else {
                ("PD", "NPD", p, n)
            };
            format!(
                "each tuned under the same constraints, {fast} settles {joints} in {a:.3} s and {slow} in {b:.3} s: {fast} is faster by {:.0} %",
                100.0 * (b - a) / b
            )
        }
        _ => "one of the tuned controllers does not settle within the run".into(),
    }
}

fn robust_verdict(rows: &[Row]) -> String {
    let out = |c: &str| {
        rows.iter()
            .find(|r| r.controller == c && r.gains_from == "robust")
            .and_then(|r| r.out_of_sample.as_ref())
    };
    let (Some(n), Some(p)) = (out("npd"), out("pd")) else {
        return "no robust rows".into();
    };
    let one = |name: &str, b: &Robustness| {
        format!(
            "{name} settles both joints in a median {} s (p90 {} s), does not settle on {} and violates a constraint on {}",
            opt_s(b.settling_both_median_s),
            opt_s(b.settling_both_p90_s),
            b.unsettled_plants,
            b.violating_plants
        )
    };
    format!(
        "robust-tuned, on {} fresh plants (±{} %, out of sample): {}; {}",
        n.samples,
        n.uncertainty_pct,
        one("NPD", n),
        one("PD", p)
    )
}

fn robustness_line(name: &str, from: &str, b: &Robustness) -> String {
    format!(
        "{:<5}{:<9} ±{}% x {}: both joints settled median {} / p90 {} / worst {} s; unsettled plants {}, violating {}; per joint: settling median {} / worst {} s, not settled {:?}; overshoot worst {:.2} / {:.2} %; |final error| worst {:.1e} / {:.1e} rad; diverged {}\n",
        name,
        from,
        b.uncertainty_pct,
        b.samples,
        opt_s(b.settling_both_median_s),
        opt_s(b.settling_both_p90_s),
        opt_s(b.settling_both_worst_s),
        b.unsettled_plants,
        b.violating_plants,
        b.settling_median_s.map(opt_s).join(", "),
        b.settling_worst_s.map(opt_s).join(", "),
        b.not_settled,
        b.overshoot_worst_pct[0],
        b.overshoot_worst_pct[1],
        b.final_error_worst_rad[0],
        b.final_error_worst_rad[1],
        b.diverged
    )
}

fn render(r: &TuneReport, out: &Path) -> String {
    let mut o = format!(
        "npd tune: objective {}, overshoot <= {} %, no saturation; {:.0} simulations/s\n\n",
        r.objective, r.max_overshoot_pct, r.candidates_per_second
    );
    o += &gains_table(&r.rows);
    if r.rows.iter().any(|x| x.robustness.is_some()) {
        o += &match r.robust {
            Some(x) => format!(
                "\nin sample: the {} plants tuned on (seeds {}..), controller keeps its nominal model:\n",
                x.samples, x.seed
            ),
            None => {
                "\nrobustness over perturbed plants (controller keeps its nominal model):\n".into()
            }
        };
        for row in &r.rows {
            if let Some(b) = &row.robustness {
                o += &robustness_line(&row.controller.to_uppercase(), row.gains_from, b);
            }
        }
    }
    if let Some(x) = r.robust {
        o += &format!(
            "\nout of sample: {} fresh plants (seeds {}..):\n",
            x.test_samples, x.test_seed
        );
        for row in &r.rows {
            if let Some(b) = &row.out_of_sample {
                o += &robustness_line(&row.controller.to_uppercase(), row.gains_from, b);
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

/// Each row's gains and its figures on the nominal plant: one line per row
/// for the paper's two joints, one line per joint under each row's gains
/// for a longer arm.
fn gains_table(rows: &[Row]) -> String {
    if rows.iter().any(|r| r.evaluation.joints.len() > 2) {
        return rows.iter().map(joint_table).collect();
    }
    let mut o = String::new();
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
    for row in rows {
        let e = &row.evaluation;
        let j =
            |f: &dyn Fn(usize) -> String| (0..e.joints.len()).map(f).collect::<Vec<_>>().join(", ");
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
    o
}

/// One row's gains, then its figures joint by joint.
fn joint_table(row: &Row) -> String {
    let e = &row.evaluation;
    let mut o = format!(
        "{:<5}{:<9}{}{}\n",
        row.controller.to_uppercase(),
        row.gains_from,
        gains_text(&e.gains),
        if e.feasible {
            String::new()
        } else {
            format!("\n     infeasible: {}", e.violations.join(", "))
        }
    );
    o += &format!(
        "     {:>5}{:>14}{:>15}{:>21}{:>17}{:>11}\n",
        "joint",
        "settling [s]",
        "overshoot [%]",
        "|final error| [rad]",
        "max |tau| [N m]",
        "saturated"
    );
    for (j, m) in e.joints.iter().enumerate() {
        o += &format!(
            "     {:>5}{:>14}{:>15.2}{:>21.1e}{:>17.0}{:>11}\n",
            j + 1,
            opt_s(m.settling_time_s),
            m.overshoot_pct,
            m.final_error_rad.abs(),
            m.max_abs_torque_cmd_nm,
            m.saturated_steps
        );
    }
    o + "\n"
}
