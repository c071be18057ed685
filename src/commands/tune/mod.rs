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

use npd_analysis::tune::{
    Aggregate, Constraints, Evaluation, Law, Objective, Robustness, TuneSettings, Tuned, evaluate,
    robustness, sample_plants, tune, tune_on,
};
use npd_report::report::{Run, step_response_figure};
use npd_robot::Chain;
use npd_sim::simulate_arm;

use super::bad_arg;

mod render;
mod report;
use render::{render, verdict};
use report::{RobustInfo, Row, TuneReport};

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
    /// arm; with --robust, 1500 per search, 300 for a URDF arm, each
    /// candidate simulated on every sampled plant).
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
    /// Evaluate over random plants with masses, lengths (a URDF arm: each body's mass and inertia), friction and disturbance off by up to ±P % (default 10 with --robust).
    #[arg(long, value_name = "P")]
    pub uncertainty: Option<f64>,
    /// Plants for --uncertainty (default 200); with --robust, the plants tuned on (default 16, 8 for a URDF arm).
    #[arg(long, value_name = "N")]
    pub samples: Option<usize>,
    /// Also tune for the worst case (or --quantile) over --samples perturbed plants, the constraints required on each.
    #[arg(long)]
    pub robust: bool,
    /// With --robust: minimise this quantile (0.5-1) of the objective over the plants instead of the worst case.
    #[arg(long, value_name = "Q")]
    pub quantile: Option<f64>,
    /// With --robust: fresh plants for the out-of-sample figures (default 200, 40 for a URDF arm).
    #[arg(long, value_name = "N")]
    pub test_samples: Option<usize>,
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

/// The defaults of `--robust`: each candidate runs on every sampled plant,
/// so a URDF arm's (a scalar ABA run each) are smaller.
#[derive(Clone, Copy)]
struct RobustDefaults {
    budget: usize,
    samples: usize,
    test_samples: usize,
}
const ROBUST: RobustDefaults = RobustDefaults {
    budget: 1_500,
    samples: 16,
    test_samples: 200,
};
const URDF_ROBUST: RobustDefaults = RobustDefaults {
    budget: 300,
    samples: 8,
    test_samples: 40,
};

impl Plan {
    fn new(args: &TuneArgs, cfg: &Config, chain: Option<Chain>) -> Plan {
        let urdf = chain.is_some();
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
            robust: args.robust.then(|| {
                let d = if urdf { URDF_ROBUST } else { ROBUST };
                RobustInfo {
                    uncertainty_pct: args.uncertainty.unwrap_or(10.0),
                    samples: args.samples.unwrap_or(d.samples),
                    seed: args.seed,
                    aggregate: args.quantile.map_or(Aggregate::Worst, Aggregate::Quantile),
                    test_samples: args.test_samples.unwrap_or(d.test_samples),
                    test_seed: args.test_seed.unwrap_or(args.seed.wrapping_add(1_000_000)),
                    budget: args.budget.unwrap_or(d.budget),
                }
            }),
        }
    }
}

fn validate(args: &TuneArgs) -> Result<()> {
    super::check_max_overshoot(args.max_overshoot)?;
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
    for (flag, given) in [
        ("--quantile", args.quantile.is_some()),
        ("--test-samples", args.test_samples.is_some()),
        ("--test-seed", args.test_seed.is_some()),
    ] {
        if given && !args.robust {
            return Err(bad_arg(flag, "needs --robust".into()));
        }
    }
    super::check_counts(&[
        ("--budget", args.budget.unwrap_or(1)),
        ("--samples", args.samples.unwrap_or(1)),
        ("--test-samples", args.test_samples.unwrap_or(1)),
    ])
}

/// `--budget` against the searches the plan runs.
fn check_budget(plan: &Plan, dof: usize) -> Result<()> {
    let budget = plan.robust.as_ref().map_or(plan.budget, |r| r.budget);
    super::check_search_budget(budget, &plan.laws, dof)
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
    validate(args)?;
    let plan = Plan::new(args, &cfg, chain);
    check_budget(&plan, cfg.initial_q.len())?;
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
            // A URDF arm's search starts at its config's gains: the robust
            // one starts at the nominal tuned ones instead.
            let from = match chain {
                Some(_) => with_law(cfg, tuned.best.gains),
                None => *cfg,
            };
            let robust = tune_robust(&from, chain, &settings, r)?;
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
fn tune_robust(
    cfg: &Config,
    chain: Option<&Chain>,
    settings: &TuneSettings,
    r: RobustInfo,
) -> Result<Tuned> {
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
        tune_on(cfg, chain, &plants, r.aggregate, &settings, p)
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
    let chain = plan.chain.as_ref();
    match plan.robust {
        Some(r) => (
            Some(robustness(
                run,
                chain,
                r.uncertainty_pct,
                r.samples,
                r.seed,
                tol,
            )),
            Some(robustness(
                run,
                chain,
                r.uncertainty_pct,
                r.test_samples,
                r.test_seed,
                tol,
            )),
        ),
        None => (
            args.uncertainty.map(|p| {
                let n = args.samples.unwrap_or(200);
                robustness(run, chain, p, n, args.seed, tol)
            }),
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
