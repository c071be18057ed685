//! `npd campaign CONFIG [--tasks N] [--seed S] [--out DIR] [--json] ...`:
//! is NPD better than PD beyond the paper's one step? Both controllers are
//! tuned once, for the worst case over a few training tasks, then run on
//! every task nominally and on perturbed plants; the verdict is a paired
//! comparison with its statistics, and two scatter plots.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use npd_model::Config;
use npd_model::config::ControlLawConfig;
use serde::Serialize;

use npd_analysis::campaign::{Comparison, Side, Task, draw_tasks, simulate_runs};
use npd_analysis::tune::{
    Aggregate, Constraints, Law, Objective, TuneSettings, sample_plants, tune_on,
};
use npd_report::scatter::paired_scatter;
use npd_robot::Chain;
use npd_sim::SimError;
use npd_sim::batch::Outcome;

use super::{bad_arg, progress_bar};

/// How the gains of a campaign are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Tuning {
    /// Each controller tuned on each task.
    PerTask,
    /// One set of gains per controller, tuned for the worst case over the
    /// first --train-tasks tasks.
    Once,
}

impl Tuning {
    /// The command-line spelling.
    fn name(self) -> &'static str {
        match self {
            Tuning::PerTask => "per-task",
            Tuning::Once => "once",
        }
    }
}

/// Arguments of `npd campaign`.
#[derive(Debug, clap::Args)]
pub struct CampaignArgs {
    /// Experiment config (TOML): plant, limits, rate, duration; its step is task 0.
    pub config: PathBuf,
    /// Step tasks, the config's own first (default 20, 6 for a URDF arm).
    #[arg(long, value_name = "N")]
    pub tasks: Option<usize>,
    /// Seed of the tasks, the searches, the plants and the bootstrap.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// `per-task`: each controller tuned on each task; `once`: one set of gains per
    /// controller, tuned for the worst case over the first --train-tasks tasks.
    #[arg(long, value_enum, default_value_t = Tuning::PerTask)]
    pub tuning: Tuning,
    /// With --tuning once: the first K tasks are the ones tuned on.
    #[arg(long, default_value_t = 8, value_name = "K")]
    pub train_tasks: usize,
    /// Candidate evaluations per controller and search (default 400 per task, 1500 once;
    /// for a URDF arm 100 and 300).
    #[arg(long, value_name = "N")]
    pub budget: Option<usize>,
    /// Perturbed plants per task for the robustness figures (default 20, 8 for a URDF arm).
    #[arg(long, value_name = "N")]
    pub samples: Option<usize>,
    /// Masses, lengths (a URDF arm: each body's mass and inertia), friction and disturbance off by up to ±P %.
    #[arg(long, default_value_t = 10.0, value_name = "P")]
    pub uncertainty: f64,
    /// Largest overshoot allowed on the training tasks, % of the step.
    #[arg(long, default_value_t = 0.5, value_name = "PCT")]
    pub max_overshoot: f64,
    /// Bootstrap resamples for the confidence interval.
    #[arg(long, default_value_t = 10_000, value_name = "B")]
    pub resamples: usize,
    /// Take NPD's gains from this config (e.g. one written by `npd tune`) instead of tuning them.
    #[arg(long, value_name = "FILE")]
    pub npd_gains: Option<PathBuf>,
    /// Take PD's gains from this config instead of tuning them.
    #[arg(long, value_name = "FILE")]
    pub pd_gains: Option<PathBuf>,
    /// Directory for tasks.csv, the plots and, with --tuning once, the tuned configs.
    #[arg(long, default_value = "out/campaign", value_name = "DIR")]
    pub out: PathBuf,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Clone, Serialize)]
struct TaskRow {
    index: usize,
    task: Task,
    training: bool,
    npd: Side,
    pd: Side,
}

#[derive(Debug, Serialize)]
struct CampaignReport {
    config: PathBuf,
    seed: u64,
    tasks: usize,
    train_tasks: usize,
    budget: usize,
    uncertainty_pct: f64,
    samples: usize,
    /// Times of unsettled runs are counted as the run length.
    censored_at_s: f64,
    /// `per-task` or `once`.
    tuning: Tuning,
    /// Where each controller's gains come from (NPD, PD); the gains are in the rows.
    gains_from: Vec<String>,
    /// Gains shared by every task (once or given), NPD and PD.
    shared_gains: [Option<ControlLawConfig>; 2],
    nominal: Comparison,
    /// With --tuning once: the tasks not tuned on.
    nominal_held_out: Option<Comparison>,
    robust_p90: Comparison,
    /// Σ_j IAE_j on the nominal plant ("faster" reads "lower").
    nominal_iae: Comparison,
    npd_violating_tasks: usize,
    pd_violating_tasks: usize,
    rows: Vec<TaskRow>,
    files: Vec<PathBuf>,
    wall_time_s: f64,
    verdict: String,
}

fn validate(args: &CampaignArgs) -> Result<()> {
    super::check_counts(&[
        ("--tasks", args.tasks.unwrap_or(1)),
        ("--train-tasks", args.train_tasks),
        ("--budget", args.budget.unwrap_or(1)),
        ("--samples", args.samples.unwrap_or(1)),
        ("--resamples", args.resamples),
    ])?;
    super::check_uncertainty(args.uncertainty)?;
    super::check_max_overshoot(args.max_overshoot)
}

/// The campaign's size: tasks, perturbed plants per task and candidates
/// per search, the command line's or the defaults (smaller for a URDF arm,
/// each of whose runs is a scalar ABA simulation, not a batched lane).
#[derive(Clone, Copy)]
struct Sizes {
    tasks: usize,
    samples: usize,
    budget: usize,
}

impl Sizes {
    fn new(args: &CampaignArgs, urdf: bool) -> Sizes {
        let budget = match (args.tuning, urdf) {
            (Tuning::PerTask, false) => 400,
            (Tuning::Once, false) => 1500,
            (Tuning::PerTask, true) => 100,
            (Tuning::Once, true) => 300,
        };
        Sizes {
            tasks: args.tasks.unwrap_or(if urdf { 6 } else { 20 }),
            samples: args.samples.unwrap_or(if urdf { 8 } else { 20 }),
            budget: args.budget.unwrap_or(budget),
        }
    }
}

/// Runs `npd campaign`.
pub fn run(args: &CampaignArgs) -> Result<()> {
    let cfg = super::load_config(&args.config)?;
    let chain = npd_model::config::robot_chain(&args.config)?;
    validate(args)?;
    let size = Sizes::new(args, chain.is_some());
    let started = Instant::now();
    let laws = [npd_analysis::tune::Law::Npd, npd_analysis::tune::Law::Pd];
    super::check_search_budget(size.budget, &laws, cfg.initial_q.len())?;
    super::create_dir(&args.out)?;
    let chain = chain.as_ref();
    let tasks = draw_tasks(&cfg, chain, size.tasks, args.seed);
    if tasks.len() < size.tasks {
        anyhow::bail!(
            "only {} of {} tasks could be drawn within the joints' limits around the config's start",
            tasks.len(),
            size.tasks
        );
    }
    let budget = size.budget;
    let chosen = choose_gains(args, &cfg, chain, &tasks, budget)?;
    let outcomes = evaluate(args, size.samples, &cfg, chain, &tasks, &chosen.per_task);
    let rows = task_rows(args, size.samples, &tasks, &chosen.per_task, &outcomes);
    let cens = cfg.loop_.duration_s;
    let figures = Figures::new(args, &rows, cens);
    let mut files = chosen.files;
    files.extend(write_outputs(
        args,
        &rows,
        &figures.nominal_pairs,
        &figures.robust_pairs,
    )?);
    let gains = &chosen.per_task;
    let report = CampaignReport {
        config: args.config.clone(),
        seed: args.seed,
        tasks: tasks.len(),
        train_tasks: args.train_tasks.min(tasks.len()),
        budget,
        uncertainty_pct: args.uncertainty,
        samples: size.samples,
        censored_at_s: cens,
        tuning: args.tuning,
        shared_gains: [0, 1].map(|l| {
            let g = gains[0][l];
            gains.iter().all(|t| t[l] == g).then_some(g).flatten()
        }),
        gains_from: chosen.from,
        verdict: verdict_text(&figures.nominal, &figures.robust_p90, &figures.nominal_iae),
        nominal_iae: figures.nominal_iae,
        npd_violating_tasks: rows.iter().filter(|r| r.npd.violates).count(),
        pd_violating_tasks: rows.iter().filter(|r| r.pd.violates).count(),
        nominal: figures.nominal,
        nominal_held_out: figures.nominal_held_out,
        robust_p90: figures.robust_p90,
        rows,
        files,
        wall_time_s: started.elapsed().as_secs_f64(),
    };
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print!("{}", render(&report));
    }
    Ok(())
}

/// The gains of each controller on each task, where they come from, and the
/// tuned configs written.
struct Chosen {
    /// Per task: NPD's and PD's gains (`None`: no feasible gains found).
    per_task: Vec<[Option<ControlLawConfig>; 2]>,
    /// NPD's and PD's source, in words.
    from: Vec<String>,
    files: Vec<PathBuf>,
}

/// Takes each controller's gains from --npd-gains / --pd-gains, or tunes
/// them on each task or once on the training tasks.
fn choose_gains(
    args: &CampaignArgs,
    cfg: &Config,
    chain: Option<&Chain>,
    tasks: &[Task],
    budget: usize,
) -> Result<Chosen> {
    let mut chosen = Chosen {
        per_task: vec![[None, None]; tasks.len()],
        from: Vec::new(),
        files: Vec::new(),
    };
    for (l, (law, given)) in [(Law::Npd, &args.npd_gains), (Law::Pd, &args.pd_gains)]
        .into_iter()
        .enumerate()
    {
        let settings = TuneSettings {
            law,
            objective: Objective::Settling,
            constraints: Constraints {
                max_overshoot_pct: args.max_overshoot,
            },
            budget,
            seed: args.seed,
        };
        let shared = match (given, args.tuning) {
            (Some(path), _) => {
                chosen.from.push(path.display().to_string());
                Some(given_gains(cfg, path, law)?)
            }
            (None, Tuning::PerTask) => {
                chosen.from.push("tuned on each task".into());
                for (i, g) in tune_per_task(cfg, chain, tasks, &settings)
                    .into_iter()
                    .enumerate()
                {
                    chosen.per_task[i][l] = g;
                }
                None
            }
            (None, Tuning::Once) => {
                let train = &tasks[..args.train_tasks.min(tasks.len())];
                chosen
                    .from
                    .push(format!("tuned once on tasks 0-{}", train.len() - 1));
                let (g, file) = tune_once(args, cfg, chain, train, &settings)?;
                chosen.files.push(file);
                Some(g)
            }
        };
        if let Some(g) = shared {
            chosen.per_task.iter_mut().for_each(|t| t[l] = Some(g));
        }
    }
    Ok(chosen)
}

/// The gains of `path`'s config, which must be `law`'s, for `cfg`'s arm.
fn given_gains(cfg: &Config, path: &Path, law: Law) -> Result<ControlLawConfig> {
    let given = super::load_config(path)?;
    let option = format!("--{}-gains", law.name());
    super::require_same_joints((cfg, "the campaign's"), &given, path, &option)?;
    let g = given.controller.law;
    if g.kind() != law.name() {
        return Err(bad_arg(
            &format!("--{}-gains", law.name()),
            format!(
                "{} holds {} gains, not {}",
                path.display(),
                g.kind(),
                law.name()
            ),
        ));
    }
    Ok(g)
}

/// `settings.law` tuned on each task on its own (seed + task index); a task
/// on which nothing feasible is found counts as not settled and violating
/// for that controller (`None`).
fn tune_per_task(
    cfg: &Config,
    chain: Option<&Chain>,
    tasks: &[Task],
    settings: &TuneSettings,
) -> Vec<Option<ControlLawConfig>> {
    let name = settings.law.name().to_uppercase();
    let b = progress_bar(
        &format!("tuning {name} on each of {} tasks", tasks.len()),
        settings.budget * tasks.len(),
        "candidates",
    );
    let gains = tasks
        .iter()
        .enumerate()
        .map(|(i, t)| {
            let s = TuneSettings {
                seed: settings.seed.wrapping_add(i as u64),
                ..*settings
            };
            let task = t.apply(cfg);
            tune_on(&task, chain, &[task], Aggregate::Worst, &s, &|| b.inc(1))
                .ok()
                .map(|x| x.best.gains)
        })
        .collect();
    b.finish_and_clear();
    gains
}

/// `settings.law` tuned once for the worst case over the `train` tasks; the
/// gains and the config written with them.
fn tune_once(
    args: &CampaignArgs,
    cfg: &Config,
    chain: Option<&Chain>,
    train: &[Task],
    settings: &TuneSettings,
) -> Result<(ControlLawConfig, PathBuf)> {
    let law = settings.law;
    let name = law.name().to_uppercase();
    let train_cfgs: Vec<Config> = train.iter().map(|t| t.apply(cfg)).collect();
    let b = progress_bar(
        &format!("tuning {name} on {} tasks", train.len()),
        settings.budget,
        "candidates",
    );
    let tuned = tune_on(cfg, chain, &train_cfgs, Aggregate::Worst, settings, &|| {
        b.inc(1)
    });
    b.finish_and_clear();
    let tuned = tuned
        .with_context(|| format!("tuning {name} once for the {} training tasks", train.len()))?;
    let file = super::write_config_with(
        &args.config,
        &args.out.join(format!("campaign-{}.toml", law.name())),
        &format!(
            "# Gains tuned by `npd campaign` from {} for the worst case over its first {} tasks (seed {}, budget {}, overshoot <= {} %, no saturation).\n\n",
            args.config.display(),
            train.len(),
            args.seed,
            settings.budget,
            args.max_overshoot
        ),
        &tuned.best.gains,
    )?;
    Ok((tuned.best.gains, file))
}

/// Every run of the evaluation, simulated: per task and controller the
/// nominal plant and `samples` perturbed ones (the same plants for both
/// controllers), in that order.
fn evaluate(
    args: &CampaignArgs,
    samples: usize,
    cfg: &Config,
    chain: Option<&Chain>,
    tasks: &[Task],
    gains: &[[Option<ControlLawConfig>; 2]],
) -> Vec<Result<Outcome, SimError>> {
    let per = 1 + samples;
    let mut runs = Vec::with_capacity(tasks.len() * 2 * per);
    for (i, t) in tasks.iter().enumerate() {
        let base = t.apply(cfg);
        let seed = args
            .seed
            .wrapping_add(1_000_000)
            .wrapping_add((i * samples) as u64);
        let plants = sample_plants(&base, args.uncertainty, samples, seed);
        for g in gains[i] {
            for c in std::iter::once(&base).chain(&plants) {
                let mut c = *c;
                // Without gains the runs are placeholders (see `Side::new`).
                c.controller.law = g.unwrap_or(c.controller.law);
                runs.push(c);
            }
        }
    }
    let b = progress_bar("evaluating", tasks.len(), "tasks");
    let mut outcomes = Vec::with_capacity(runs.len());
    for chunk in runs.chunks(2 * per) {
        outcomes.extend(simulate_runs(chunk, chain));
        b.inc(1);
    }
    b.finish_and_clear();
    outcomes
}

/// One row per task from the outcomes of [`evaluate`].
fn task_rows(
    args: &CampaignArgs,
    samples: usize,
    tasks: &[Task],
    gains: &[[Option<ControlLawConfig>; 2]],
    outcomes: &[Result<Outcome, SimError>],
) -> Vec<TaskRow> {
    let per = 1 + samples;
    let tol = args.max_overshoot;
    tasks
        .iter()
        .enumerate()
        .map(|(i, t)| {
            let o = &outcomes[i * 2 * per..(i + 1) * 2 * per];
            TaskRow {
                index: i,
                task: *t,
                training: args.tuning == Tuning::PerTask || i < args.train_tasks,
                npd: Side::new(&o[..per], gains[i][0], tol),
                pd: Side::new(&o[per..], gains[i][1], tol),
            }
        })
        .collect()
}

/// The paired comparisons of the campaign, and the pairs plotted.
struct Figures {
    nominal: Comparison,
    nominal_held_out: Option<Comparison>,
    robust_p90: Comparison,
    nominal_iae: Comparison,
    nominal_pairs: Vec<(f64, f64)>,
    robust_pairs: Vec<(f64, f64)>,
}

impl Figures {
    /// Times of unsettled runs count as `cens`, the run length.
    fn new(args: &CampaignArgs, rows: &[TaskRow], cens: f64) -> Figures {
        let pair = |r: &TaskRow, f: &dyn Fn(&Side) -> Option<f64>| {
            (f(&r.npd).unwrap_or(cens), f(&r.pd).unwrap_or(cens))
        };
        let nominal_pairs: Vec<(f64, f64)> =
            rows.iter().map(|r| pair(r, &|s| s.settling_s)).collect();
        let held_out: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| !r.training)
            .map(|r| pair(r, &|s| s.settling_s))
            .collect();
        let robust_pairs: Vec<(f64, f64)> = rows
            .iter()
            .map(|r| pair(r, &|s| s.p90_settling_s))
            .collect();
        let iae_pairs: Vec<(f64, f64)> = rows.iter().map(|r| (r.npd.iae(), r.pd.iae())).collect();
        let compare = |figure, pairs: &[(f64, f64)]| {
            Comparison::new(figure, pairs, args.resamples, args.seed)
        };
        Figures {
            nominal: compare("nominal settling time", &nominal_pairs),
            nominal_held_out: (args.tuning == Tuning::Once)
                .then(|| compare("nominal settling time, held-out tasks", &held_out)),
            robust_p90: compare("p90 settling time over perturbed plants", &robust_pairs),
            nominal_iae: compare("nominal IAE (sum of joints)", &iae_pairs),
            nominal_pairs,
            robust_pairs,
        }
    }
}

fn verdict_text(n: &Comparison, r: &Comparison, iae: &Comparison) -> String {
    let who = |c: &Comparison, what: &str| {
        let side = if c.median_ratio < 1.0 {
            "NPD"
        } else if c.median_ratio > 1.0 {
            "PD"
        } else {
            "neither"
        };
        let sig = if c.wilcoxon.p_two_sided < 0.05 {
            "significant at 5 %"
        } else {
            "not significant at 5 %"
        };
        format!("{side} {what} ({sig})")
    };
    format!(
        "NPD settles faster on {} of {} tasks, PD on {}, {} ties; median NPD/PD settling ratio {:.3} (95 % CI {:.3}-{:.3}), Wilcoxon p = {:.2e}: {}. On perturbed plants (p90): NPD faster on {}, PD on {}, median ratio {:.3} ({:.3}-{:.3}), p = {:.2e}: {}. IAE: NPD lower on {}, median ratio {:.3} ({:.3}-{:.3}), p = {:.2e}: {}.",
        n.npd_faster,
        n.tasks,
        n.pd_faster,
        n.ties,
        n.median_ratio,
        n.ratio_ci95.0,
        n.ratio_ci95.1,
        n.wilcoxon.p_two_sided,
        who(n, "is faster"),
        r.npd_faster,
        r.pd_faster,
        r.median_ratio,
        r.ratio_ci95.0,
        r.ratio_ci95.1,
        r.wilcoxon.p_two_sided,
        who(r, "is faster"),
        iae.npd_faster,
        iae.median_ratio,
        iae.ratio_ci95.0,
        iae.ratio_ci95.1,
        iae.wilcoxon.p_two_sided,
        who(iae, "has the lower IAE"),
    )
}

fn render(r: &CampaignReport) -> String {
    let gains = |g: &ControlLawConfig| match g {
        ControlLawConfig::Npd { ap, bp, ad, .. } => {
            format!("ap={ap:.4?} bp={bp:.4?} ad={ad:.4?}")
        }
        ControlLawConfig::Pd { kp, kd } => format!("kp={kp:.4?} kd={kd:.4?}"),
        // --npd-gains / --pd-gains refuse any other kind.
        ControlLawConfig::External => "an external program".into(),
    };
    let mut o = format!(
        "npd campaign: {} tasks (seed {}), tuning {} (budget {} per search), {} perturbed plants per task (±{} %); unsettled times counted as {} s\n",
        r.tasks,
        r.seed,
        r.tuning.name(),
        r.budget,
        r.samples,
        r.uncertainty_pct,
        r.censored_at_s
    );
    for (l, name) in ["NPD", "PD "].iter().enumerate() {
        o += &format!(
            "{name} {} ({})\n",
            r.shared_gains[l]
                .as_ref()
                .map_or("gains per task in tasks.csv / --json".into(), gains),
            r.gains_from[l]
        );
    }
    o += "\n";
    o += &format!(
        "{:<42}{:>7}{:>12}{:>11}{:>6}{:>14}{:>20}{:>12}\n",
        "", "tasks", "NPD faster", "PD faster", "ties", "median ratio", "95 % CI", "Wilcoxon p"
    );
    for c in [
        Some(&r.nominal),
        r.nominal_held_out.as_ref(),
        Some(&r.robust_p90),
        Some(&r.nominal_iae),
    ]
    .into_iter()
    .flatten()
    {
        o += &format!(
            "{:<42}{:>7}{:>12}{:>11}{:>6}{:>14.3}{:>20}{:>12.2e}\n",
            c.figure,
            c.tasks,
            c.npd_faster,
            c.pd_faster,
            c.ties,
            c.median_ratio,
            format!("{:.3}-{:.3}", c.ratio_ci95.0, c.ratio_ci95.1),
            c.wilcoxon.p_two_sided
        );
    }
    o += &format!(
        "\nconstraints broken on the nominal plant (overshoot > tolerance or saturation): NPD on {} tasks, PD on {}\n",
        r.npd_violating_tasks, r.pd_violating_tasks
    );
    o += &format!("\nverdict: {}\n", r.verdict);
    o += &format!(
        "\nwrote {} ({:.1} s)\n",
        r.files
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
        r.wall_time_s
    );
    o
}

fn write_outputs(
    args: &CampaignArgs,
    rows: &[TaskRow],
    nominal: &[(f64, f64)],
    robust: &[(f64, f64)],
) -> Result<Vec<PathBuf>> {
    let csv = args.out.join("tasks.csv");
    let opt = |x: Option<f64>| x.map_or_else(String::new, |v| v.to_string());
    let dof = rows.first().map_or(0, |r| r.task.start.len());
    let joints = |what: &str| -> String { (1..=dof).map(|j| format!("q{j}_{what},")).collect() };
    let mut text = format!(
        "task,training,{}{}npd_settling_s,pd_settling_s,npd_violates,pd_violates,npd_p90_settling_s,pd_p90_settling_s,npd_unsettled_plants,pd_unsettled_plants,npd_violating_plants,pd_violating_plants\n",
        joints("start"),
        joints("target")
    );
    for r in rows {
        let values = |q: &[f64]| -> String { q.iter().map(|x| format!("{x},")).collect() };
        text += &format!(
            "{},{},{}{}{},{},{},{},{},{},{},{},{},{}\n",
            r.index,
            r.training,
            values(&r.task.start),
            values(&r.task.target),
            opt(r.npd.settling_s),
            opt(r.pd.settling_s),
            r.npd.violates,
            r.pd.violates,
            opt(r.npd.p90_settling_s),
            opt(r.pd.p90_settling_s),
            r.npd.unsettled_plants,
            r.pd.unsettled_plants,
            r.npd.violating_plants,
            r.pd.violating_plants
        );
    }
    std::fs::write(&csv, text).with_context(|| format!("writing {}", csv.display()))?;
    let mut files = vec![csv];
    // Task 0 (the config's step) is marked apart.
    let train = 1.min(rows.len());
    files.extend(paired_scatter(
        &args.out,
        "campaign-settling",
        "Settling time per task, nominal plant (below the diagonal: NPD faster)",
        "PD settling time [s]",
        "NPD settling time [s]",
        nominal,
        train,
    )?);
    files.extend(paired_scatter(
        &args.out,
        "campaign-robustness",
        "90th-percentile settling time over perturbed plants, per task",
        "PD p90 settling time [s]",
        "NPD p90 settling time [s]",
        robust,
        train,
    )?);
    Ok(files)
}
