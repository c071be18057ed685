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
use npd_model::metrics::JointMetrics;
use plotters::prelude::*;
use serde::Serialize;

use npd_analysis::campaign::{
    Task, Wilcoxon, bootstrap_median_ci, draw_tasks, median, wilcoxon_signed_rank,
};
use npd_analysis::tune::{
    Aggregate, Constraints, Law, Objective, TuneSettings, sample_plants, tune_on,
};
use npd_sim::batch::{Exact, simulate_many};

/// Arguments of `npd campaign`.
#[derive(Debug, clap::Args)]
pub struct CampaignArgs {
    /// Experiment config (TOML): plant, limits, rate, duration; its step is task 0.
    pub config: PathBuf,
    /// Step tasks, the config's own first.
    #[arg(long, default_value_t = 20, value_name = "N")]
    pub tasks: usize,
    /// Seed of the tasks, the searches, the plants and the bootstrap.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// `per-task`: each controller tuned on each task; `once`: one set of gains per
    /// controller, tuned for the worst case over the first --train-tasks tasks.
    #[arg(long, default_value = "per-task", value_parser = ["per-task", "once"])]
    pub tuning: String,
    /// With --tuning once: the first K tasks are the ones tuned on.
    #[arg(long, default_value_t = 8, value_name = "K")]
    pub train_tasks: usize,
    /// Candidate evaluations per controller and search (default 400 per task, 1500 once).
    #[arg(long, value_name = "N")]
    pub budget: Option<usize>,
    /// Perturbed plants per task for the robustness figures.
    #[arg(long, default_value_t = 20, value_name = "N")]
    pub samples: usize,
    /// Masses, lengths, friction and disturbance off by up to ±P %.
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
    /// Directory for tasks.csv, the tuned configs and the plots.
    #[arg(long, default_value = "out/campaign", value_name = "DIR")]
    pub out: PathBuf,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// One controller on one task.
#[derive(Debug, Clone, Serialize)]
struct Side {
    /// The gains run (`None`: the search found none meeting the constraints).
    gains: Option<ControlLawConfig>,
    /// Nominal plant: the later joint's settling time (`None`: not settled).
    settling_s: Option<f64>,
    /// Nominal plant: per joint metrics.
    joints: Vec<JointMetrics>,
    /// Nominal plant: overshoot beyond the tolerance or a saturated step.
    violates: bool,
    /// Perturbed plants: 90th percentile (nearest rank) of the later
    /// joint's settling time (`None`: more than 10 % do not settle).
    p90_settling_s: Option<f64>,
    /// Perturbed plants on which a joint does not settle.
    unsettled_plants: usize,
    /// Perturbed plants violating a constraint (or diverging).
    violating_plants: usize,
}

#[derive(Debug, Clone, Serialize)]
struct TaskRow {
    index: usize,
    task: Task,
    training: bool,
    npd: Side,
    pd: Side,
}

/// The paired comparison of one figure over the tasks.
#[derive(Debug, Clone, Serialize)]
struct Comparison {
    /// What is compared.
    figure: &'static str,
    tasks: usize,
    npd_faster: usize,
    pd_faster: usize,
    ties: usize,
    /// Median over the tasks of NPD's / PD's time.
    median_ratio: f64,
    /// 95 % percentile-bootstrap interval of that median.
    ratio_ci95: (f64, f64),
    /// Wilcoxon signed-rank test of PD − NPD.
    wilcoxon: Wilcoxon,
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
    tuning: String,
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
    use super::tune::bad_arg;
    for (flag, n) in [
        ("--tasks", args.tasks),
        ("--train-tasks", args.train_tasks),
        ("--budget", args.budget.unwrap_or(1)),
        ("--samples", args.samples),
        ("--resamples", args.resamples),
    ] {
        if n == 0 {
            return Err(bad_arg(flag, "must be at least 1, got 0".into()));
        }
    }
    if !(args.uncertainty.is_finite() && (0.0..100.0).contains(&args.uncertainty)) {
        return Err(bad_arg(
            "--uncertainty",
            format!("must be between 0 and 100 %, got {}", args.uncertainty),
        ));
    }
    if !(args.max_overshoot.is_finite() && args.max_overshoot >= 0.0) {
        return Err(bad_arg(
            "--max-overshoot",
            format!("must be a non-negative number, got {}", args.max_overshoot),
        ));
    }
    Ok(())
}

fn bar(label: &str, len: usize, unit: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{label} {{bar:40}} {{pos}}/{{len}} {unit} {{eta}}"
        ))
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar
}

fn later_settling(m: &[JointMetrics]) -> Option<f64> {
    m.iter()
        .map(|j| j.settling_time_s)
        .try_fold(0.0_f64, |acc, s| s.map(|s| acc.max(s)))
}

fn violates(m: &[JointMetrics], tol: f64) -> bool {
    m.iter().any(|j| {
        // A NaN overshoot counts as a violation.
        let within = j.overshoot_pct <= tol;
        !within || j.saturated_steps > 0
    })
}

fn compare(figure: &'static str, pairs: &[(f64, f64)], resamples: usize, seed: u64) -> Comparison {
    let ratios: Vec<f64> = pairs.iter().map(|(n, p)| n / p).collect();
    let diffs: Vec<f64> = pairs.iter().map(|(n, p)| p - n).collect();
    Comparison {
        figure,
        tasks: pairs.len(),
        npd_faster: pairs.iter().filter(|(n, p)| n < p).count(),
        pd_faster: pairs.iter().filter(|(n, p)| p < n).count(),
        ties: pairs.iter().filter(|(n, p)| n == p).count(),
        median_ratio: median(&ratios),
        ratio_ci95: bootstrap_median_ci(&ratios, resamples, 0.95, seed),
        wilcoxon: wilcoxon_signed_rank(&diffs),
    }
}

/// Runs `npd campaign`.
pub fn run(args: &CampaignArgs) -> Result<()> {
    let cfg = super::load_config(&args.config)?;
    validate(args)?;
    let started = Instant::now();
    super::create_dir(&args.out)?;
    let tasks = draw_tasks(&cfg, args.tasks, args.seed);
    let train: Vec<Config> = tasks
        .iter()
        .take(args.train_tasks)
        .map(|t| t.apply(&cfg))
        .collect();
    let constraints = Constraints {
        max_overshoot_pct: args.max_overshoot,
    };
    let per_task = args.tuning == "per-task";
    let budget = args.budget.unwrap_or(if per_task { 400 } else { 1500 });
    let mut files = Vec::new();
    let mut gains_from = Vec::new();
    // The gains of each controller on each task.
    let mut gains: Vec<[Option<ControlLawConfig>; 2]> = vec![[None, None]; tasks.len()];
    for (l, (law, given)) in [(Law::Npd, &args.npd_gains), (Law::Pd, &args.pd_gains)]
        .into_iter()
        .enumerate()
    {
        let settings = TuneSettings {
            law,
            objective: Objective::Settling,
            constraints,
            budget,
            seed: args.seed,
        };
        let name = law.name().to_uppercase();
        if let Some(path) = given {
            let g = super::load_config(path)?.controller.law;
            if g.kind() != law.name() {
                return Err(super::tune::bad_arg(
                    &format!("--{}-gains", law.name()),
                    format!(
                        "{} holds {} gains, not {}",
                        path.display(),
                        g.kind(),
                        law.name()
                    ),
                ));
            }
            gains.iter_mut().for_each(|t| t[l] = Some(g));
            gains_from.push(path.display().to_string());
        } else if per_task {
            gains_from.push("tuned on each task".into());
            let b = bar(
                &format!("tuning {name} on each of {} tasks", tasks.len()),
                budget * tasks.len(),
                "candidates",
            );
            for (i, t) in tasks.iter().enumerate() {
                let s = TuneSettings {
                    seed: args.seed.wrapping_add(i as u64),
                    ..settings
                };
                // A task on which nothing feasible is found counts as not
                // settled and violating for that controller.
                let task = t.apply(&cfg);
                gains[i][l] = tune_on(&task, &[task], Aggregate::Worst, &s, &|| b.inc(1))
                    .ok()
                    .map(|x| x.best.gains);
            }
            b.finish_and_clear();
        } else {
            gains_from.push(format!("tuned once on tasks 0-{}", train.len() - 1));
            let b = bar(
                &format!("tuning {name} on {} tasks", train.len()),
                budget,
                "candidates",
            );
            let tuned = tune_on(&cfg, &train, Aggregate::Worst, &settings, &|| b.inc(1));
            b.finish_and_clear();
            let tuned = tuned.with_context(|| {
                format!("tuning {name} once for the {} training tasks", train.len())
            })?;
            files.push(super::tune::write_config_with(
                &args.config,
                &args.out.join(format!("campaign-{}.toml", law.name())),
                &format!(
                    "# Gains tuned by `npd campaign` from {} for the worst case over its first {} tasks (seed {}, budget {}, overshoot <= {} %, no saturation).\n\n",
                    args.config.display(),
                    train.len(),
                    args.seed,
                    budget,
                    args.max_overshoot
                ),
                &tuned.best.gains,
            )?);
            gains.iter_mut().for_each(|t| t[l] = Some(tuned.best.gains));
        }
    }

    // Every run of the evaluation: per task and controller the nominal plant
    // and `samples` perturbed ones (the same plants for both controllers).
    let per = 1 + args.samples;
    let mut runs = Vec::with_capacity(tasks.len() * 2 * per);
    for (i, t) in tasks.iter().enumerate() {
        let base = t.apply(&cfg);
        let seed = args
            .seed
            .wrapping_add(1_000_000)
            .wrapping_add((i * args.samples) as u64);
        let plants = sample_plants(&base, args.uncertainty, args.samples, seed);
        for g in gains[i] {
            for c in std::iter::once(&base).chain(&plants) {
                let mut c = *c;
                // Without gains the runs are placeholders, replaced below.
                c.controller.law = g.unwrap_or(c.controller.law);
                runs.push(c);
            }
        }
    }
    let b = bar("evaluating", tasks.len(), "tasks");
    let mut outcomes = Vec::with_capacity(runs.len());
    for chunk in runs.chunks(2 * per) {
        outcomes.extend(simulate_many::<Exact>(chunk));
        b.inc(1);
    }
    b.finish_and_clear();
    let tol = args.max_overshoot;
    let side = |o: &[Result<npd_sim::batch::Outcome, npd_sim::SimError>],
                gains: Option<ControlLawConfig>|
     -> Side {
        if gains.is_none() {
            return Side {
                gains,
                settling_s: None,
                joints: Vec::new(),
                violates: true,
                p90_settling_s: None,
                unsettled_plants: o.len() - 1,
                violating_plants: o.len() - 1,
            };
        }
        let nominal = o[0].as_ref().ok();
        let joints = nominal.map(|n| n.joints.to_vec()).unwrap_or_default();
        let mut both: Vec<f64> = o[1..]
            .iter()
            .map(|r| {
                r.as_ref()
                    .ok()
                    .and_then(|x| later_settling(&x.joints))
                    .unwrap_or(f64::INFINITY)
            })
            .collect();
        both.sort_by(f64::total_cmp);
        let rank = ((0.9 * both.len() as f64).ceil() as usize).clamp(1, both.len()) - 1;
        Side {
            gains,
            settling_s: nominal.and_then(|n| later_settling(&n.joints)),
            violates: nominal.is_none_or(|n| violates(&n.joints, tol)),
            joints,
            p90_settling_s: both.get(rank).copied().filter(|x| x.is_finite()),
            unsettled_plants: both.iter().filter(|x| x.is_infinite()).count(),
            violating_plants: o[1..]
                .iter()
                .filter(|r| {
                    r.as_ref().is_err() || r.as_ref().is_ok_and(|x| violates(&x.joints, tol))
                })
                .count(),
        }
    };
    let rows: Vec<TaskRow> = tasks
        .iter()
        .enumerate()
        .map(|(i, t)| {
            let o = &outcomes[i * 2 * per..(i + 1) * 2 * per];
            TaskRow {
                index: i,
                task: *t,
                training: per_task || i < args.train_tasks,
                npd: side(&o[..per], gains[i][0]),
                pd: side(&o[per..], gains[i][1]),
            }
        })
        .collect();
    let cens = cfg.loop_.duration_s;
    let pair = |r: &TaskRow, f: &dyn Fn(&Side) -> Option<f64>| {
        (f(&r.npd).unwrap_or(cens), f(&r.pd).unwrap_or(cens))
    };
    let nominal_pairs: Vec<(f64, f64)> = rows.iter().map(|r| pair(r, &|s| s.settling_s)).collect();
    let held_out: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| !r.training)
        .map(|r| pair(r, &|s| s.settling_s))
        .collect();
    let robust_pairs: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| pair(r, &|s| s.p90_settling_s))
        .collect();
    let nominal = compare(
        "nominal settling time",
        &nominal_pairs,
        args.resamples,
        args.seed,
    );
    let nominal_held_out = (!per_task).then(|| {
        compare(
            "nominal settling time, held-out tasks",
            &held_out,
            args.resamples,
            args.seed,
        )
    });
    let iae = |s: &Side| -> f64 {
        if s.joints.is_empty() {
            f64::INFINITY
        } else {
            s.joints.iter().map(|j| j.iae).sum()
        }
    };
    let iae_pairs: Vec<(f64, f64)> = rows.iter().map(|r| (iae(&r.npd), iae(&r.pd))).collect();
    let nominal_iae = compare(
        "nominal IAE (sum of joints)",
        &iae_pairs,
        args.resamples,
        args.seed,
    );
    let robust_p90 = compare(
        "p90 settling time over perturbed plants",
        &robust_pairs,
        args.resamples,
        args.seed,
    );
    files.extend(write_outputs(args, &rows, &nominal_pairs, &robust_pairs)?);
    let verdict = verdict_text(&nominal, &robust_p90, &nominal_iae);
    let report = CampaignReport {
        config: args.config.clone(),
        seed: args.seed,
        tasks: tasks.len(),
        train_tasks: train.len(),
        budget,
        uncertainty_pct: args.uncertainty,
        samples: args.samples,
        censored_at_s: cens,
        tuning: args.tuning.clone(),
        shared_gains: [0, 1].map(|l| {
            let g = gains[0][l];
            gains.iter().all(|t| t[l] == g).then_some(g).flatten()
        }),
        gains_from,
        nominal_iae,
        npd_violating_tasks: rows.iter().filter(|r| r.npd.violates).count(),
        pd_violating_tasks: rows.iter().filter(|r| r.pd.violates).count(),
        nominal,
        nominal_held_out,
        robust_p90,
        rows,
        files,
        wall_time_s: started.elapsed().as_secs_f64(),
        verdict,
    };
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print!("{}", render(&report));
    }
    Ok(())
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
        r.tasks, r.seed, r.tuning, r.budget, r.samples, r.uncertainty_pct, r.censored_at_s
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
    let mut text = String::from(
        "task,training,q1_start,q2_start,q1_target,q2_target,npd_settling_s,pd_settling_s,npd_violates,pd_violates,npd_p90_settling_s,pd_p90_settling_s,npd_unsettled_plants,pd_unsettled_plants,npd_violating_plants,pd_violating_plants\n",
    );
    for r in rows {
        text += &format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            r.index,
            r.training,
            r.task.start[0],
            r.task.start[1],
            r.task.target[0],
            r.task.target[1],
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
    files.extend(scatter(
        &args.out,
        "campaign-settling",
        "Settling time per task, nominal plant (below the diagonal: NPD faster)",
        "PD settling time [s]",
        "NPD settling time [s]",
        nominal,
        train,
    )?);
    files.extend(scatter(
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

/// A scatter of (PD, NPD) pairs with the diagonal, the first `train`
/// tasks marked apart, as PNG and SVG.
fn scatter(
    dir: &Path,
    stem: &str,
    title: &str,
    x_label: &str,
    y_label: &str,
    pairs: &[(f64, f64)],
    train: usize,
) -> Result<[PathBuf; 2]> {
    static FONTS: std::sync::Once = std::sync::Once::new();
    FONTS.call_once(|| {
        // The embedded font is valid; a failure here would only lose text.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
    let hi = pairs
        .iter()
        .flat_map(|(n, p)| [*n, *p])
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max)
        * 1.05;
    let hi = if hi > 0.0 { hi } else { 1.0 };
    fn draw<DB: DrawingBackend>(
        root: DrawingArea<DB, plotters::coord::Shift>,
        title: &str,
        x_label: &str,
        y_label: &str,
        pairs: &[(f64, f64)],
        train: usize,
        hi: f64,
    ) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("{e:?}");
        root.fill(&WHITE).map_err(err)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..hi, 0.0..hi)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .label_style(("sans-serif", 15))
            .draw()
            .map_err(err)?;
        chart
            .draw_series(DashedLineSeries::new(
                [(0.0, 0.0), (hi, hi)],
                8,
                5,
                BLACK.stroke_width(1),
            ))
            .map_err(err)?
            .label("equal")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
        let blue = RGBColor(31, 119, 180);
        let red = RGBColor(214, 39, 40);
        chart
            .draw_series(
                pairs
                    .iter()
                    .skip(train)
                    .map(|&(n, p)| Circle::new((p, n), 4, blue.filled())),
            )
            .map_err(err)?
            .label("task")
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, blue.filled()));
        chart
            .draw_series(
                pairs
                    .iter()
                    .take(train)
                    .map(|&(n, p)| TriangleMarker::new((p, n), 6, red.filled())),
            )
            .map_err(err)?
            .label("task 0: the config's own step")
            .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 6, red.filled()));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(err)?;
        root.present().map_err(err)?;
        Ok(())
    }
    let png = dir.join(format!("{stem}.png"));
    let svg = dir.join(format!("{stem}.svg"));
    draw(
        BitMapBackend::new(&png, (800, 760)).into_drawing_area(),
        title,
        x_label,
        y_label,
        pairs,
        train,
        hi,
    )
    .with_context(|| format!("drawing {}", png.display()))?;
    draw(
        SVGBackend::new(&svg, (800, 760)).into_drawing_area(),
        title,
        x_label,
        y_label,
        pairs,
        train,
        hi,
    )
    .with_context(|| format!("drawing {}", svg.display()))?;
    Ok([png, svg])
}
