//! Constrained gain tuning on the offline simulator, and robustness of a
//! controller over perturbed plants.
//!
//! The paper chose its gains for "the best time response without an
//! overshoot and a minimal steady-state position error … without going into
//! the saturation zone". [`tune`] searches each controller's gains for
//! exactly that, with CMA-ES (the `cmaes` crate; IPOP restarts that double the population) over
//! log-scaled gains, candidates evaluated in parallel (rayon), reproducible
//! from a seed. Pure computation: no I/O.

use std::sync::atomic::{AtomicU64, Ordering};

use cmaes::{CMAESOptions, DVector};
use npd_model::config::ControlLawConfig;
use npd_model::metrics::JointMetrics;
use npd_model::{Config, JointVec};
use npd_robot::{Chain, Workspace};
use rand::{Rng, SeedableRng};
use serde::Serialize;

use npd_sim::batch::{
    Exact, Fast, LANES, Outcome, simulate_chunk, simulate_lanes, simulate_lanes_with,
};
use npd_sim::{SimError, outcome, perturbed, simulate_arm};

use crate::stats;

/// Which controller to tune.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Law {
    /// NPD, eq. (6): a_p, b_p, a_d per joint.
    Npd,
    /// PD, eqs. (9)-(10): k_p, k_d per joint.
    Pd,
}

/// What "best" means among the feasible gains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Objective {
    /// The largest settling time over the joints, final error as tie-breaker.
    Settling,
    /// Σ_j ∫ t |e_j| dt.
    Itae,
    /// Σ_j ∫ |e_j| dt.
    Iae,
}

/// The hard constraints of the search.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Constraints {
    /// Largest overshoot allowed on any joint, % of the step (default 0.5).
    pub max_overshoot_pct: f64,
}

impl Default for Constraints {
    fn default() -> Self {
        Constraints {
            max_overshoot_pct: 0.5,
        }
    }
}

/// Log10 ranges of the gains searched: (name, low, high) per parameter of a joint.
const NPD_RANGES: [(&str, f64, f64); 3] = [("ap", 0.0, 4.0), ("bp", 0.0, 5.0), ("ad", -3.0, 3.0)];
const PD_RANGES: [(&str, f64, f64); 2] = [("kp", 0.0, 5.0), ("kd", -1.0, 4.0)];

impl Law {
    fn ranges(self) -> &'static [(&'static str, f64, f64)] {
        match self {
            Law::Npd => &NPD_RANGES,
            Law::Pd => &PD_RANGES,
        }
    }

    /// Number of searched parameters for an arm of `dof` joints.
    pub fn dimensions(self, dof: usize) -> usize {
        self.ranges().len() * dof
    }

    /// The candidates of the search's first generation for an arm of `dof`
    /// joints (IPOP-CMA-ES's 4 + ⌊3 ln d⌋): the least budget that searches.
    pub fn first_population(self, dof: usize) -> usize {
        4 + (3.0 * (self.dimensions(dof) as f64).ln()).floor() as usize
    }

    /// Gains for an arm of `dof` joints from a point of the unit cube
    /// (clamped into it): parameter p of joint j is `x[p · dof + j]`.
    pub fn gains(self, x: &[f64], epsilon: f64, dof: usize) -> ControlLawConfig {
        let r = self.ranges();
        let g = |p: usize| {
            let (_, lo, hi) = r[p];
            JointVec::from_fn(dof, |j| {
                let u = x[p * dof + j].clamp(0.0, 1.0);
                10f64.powf(lo + u * (hi - lo))
            })
        };
        match self {
            Law::Npd => ControlLawConfig::Npd {
                ap: g(0),
                bp: g(1),
                ad: g(2),
                epsilon,
            },
            Law::Pd => ControlLawConfig::Pd { kp: g(0), kd: g(1) },
        }
    }

    /// The point of the unit cube whose [`Law::gains`] are `gains` (each
    /// coordinate clamped into the cube), or `None` for another law.
    pub fn point(self, gains: &ControlLawConfig) -> Option<Vec<f64>> {
        let params: Vec<JointVec> = match (self, gains) {
            (Law::Npd, ControlLawConfig::Npd { ap, bp, ad, .. }) => vec![*ap, *bp, *ad],
            (Law::Pd, ControlLawConfig::Pd { kp, kd }) => vec![*kp, *kd],
            _ => return None,
        };
        let r = self.ranges();
        Some(
            params
                .iter()
                .zip(r)
                .flat_map(|(v, &(_, lo, hi))| {
                    v.iter()
                        .map(move |g| ((g.log10() - lo) / (hi - lo)).clamp(0.0, 1.0))
                })
                .collect(),
        )
    }

    /// `gains` as this law: themselves, or the other law's twin with the
    /// same k_p and k_d at e = 0 (PD's k_p = a_p, k_d = a_d / ε; NPD's
    /// a_p = k_p, a_d = k_d ε and b_p at the bottom of its range, 1).
    pub fn twin(self, gains: &ControlLawConfig, epsilon: f64) -> ControlLawConfig {
        match (self, *gains) {
            (
                Law::Pd,
                ControlLawConfig::Npd {
                    ap, ad, epsilon, ..
                },
            ) => ControlLawConfig::Pd {
                kp: ap,
                kd: ad.map(|d| d / epsilon),
            },
            (Law::Npd, ControlLawConfig::Pd { kp, kd }) => ControlLawConfig::Npd {
                ap: kp,
                bp: kp.map(|_| 1.0),
                ad: kd.map(|d| d * epsilon),
                epsilon,
            },
            (_, g) => g,
        }
    }

    /// `"npd"` or `"pd"`.
    pub fn name(self) -> &'static str {
        match self {
            Law::Npd => "npd",
            Law::Pd => "pd",
        }
    }
}

/// A candidate's score.
#[derive(Debug, Clone, Serialize)]
pub struct Evaluation {
    /// The gains.
    pub gains: ControlLawConfig,
    /// Per joint; empty when the simulation diverged.
    pub joints: Vec<JointMetrics>,
    /// Satisfies every constraint.
    pub feasible: bool,
    /// What is violated, in words.
    pub violations: Vec<String>,
    /// The objective (lower is better; constraint violations add 100 × the penalty).
    pub cost: f64,
    /// Sum over the violated constraints of 1 + how far each is violated.
    pub penalty: f64,
}

/// Simulates `cfg` with `gains` and scores the run; `chain` is the config's
/// URDF arm (`None` for the paper's).
pub fn evaluate(
    cfg: &Config,
    chain: Option<&Chain>,
    gains: ControlLawConfig,
    objective: Objective,
    c: &Constraints,
) -> Evaluation {
    let mut run = *cfg;
    run.controller.law = gains;
    let result = match chain {
        None => {
            let [result] = simulate_lanes(&[run]);
            result
        }
        Some(chain) => outcome(&run, Some(chain.clone())),
    };
    score(cfg, gains, result, objective, c)
}

/// Scores one simulated run of `cfg` with `gains` (metrics from
/// [`crate::batch`], the same as `npd sim`'s).
pub fn score(
    cfg: &Config,
    gains: ControlLawConfig,
    outcome: Result<Outcome, SimError>,
    objective: Objective,
    c: &Constraints,
) -> Evaluation {
    let Ok(outcome) = outcome else {
        return Evaluation {
            gains,
            joints: Vec::new(),
            feasible: false,
            violations: vec!["the state became non-finite".into()],
            cost: 1e9,
            penalty: 1e7,
        };
    };
    let m = &outcome.joints;
    let duration = cfg.loop_.duration_s;
    let steps = cfg.loop_.steps() as f64;
    let mut violations = Vec::new();
    let mut penalty = 0.0;
    for (j, jm) in m.iter().enumerate() {
        // A NaN overshoot counts as a violation.
        let within = jm.overshoot_pct <= c.max_overshoot_pct;
        if !within {
            violations.push(format!(
                "joint {} overshoots {:.2} %",
                j + 1,
                jm.overshoot_pct
            ));
            penalty += 1.0 + jm.overshoot_pct / 100.0;
        }
        if jm.saturated_steps > 0 {
            violations.push(format!(
                "joint {} saturates in {} steps",
                j + 1,
                jm.saturated_steps
            ));
            penalty += 1.0 + jm.saturated_steps as f64 / steps;
        }
    }
    let amp = |j: usize| (cfg.target_q[j] - cfg.initial_q[j]).abs().max(1e-9);
    let base = match objective {
        Objective::Settling => {
            let worst = m
                .iter()
                .enumerate()
                .map(|(j, jm)| {
                    jm.settling_time_s
                        .unwrap_or(duration + jm.final_error_rad.abs() / amp(j))
                })
                .fold(0.0, f64::max);
            let tie: f64 = m
                .iter()
                .enumerate()
                .map(|(j, jm)| jm.final_error_rad.abs() / amp(j))
                .sum();
            worst + 1e-3 * tie
        }
        Objective::Iae => m.iter().map(|jm| jm.iae).sum(),
        Objective::Itae => outcome.itae,
    };
    Evaluation {
        gains,
        joints: m.to_vec(),
        feasible: violations.is_empty(),
        violations,
        cost: base + 100.0 * penalty,
        penalty,
    }
}

/// How a candidate's scores over several plants (or tasks) become one cost.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum Aggregate {
    /// The largest objective over the set (worst case).
    Worst,
    /// This quantile (0-1) of the objective over the set.
    Quantile(f64),
}

/// A candidate scored over a set of plants or tasks.
#[derive(Debug, Clone, Serialize)]
pub struct SetEvaluation {
    /// The gains.
    pub gains: ControlLawConfig,
    /// Aggregated objective plus the penalties (lower is better).
    pub cost: f64,
    /// Every member of the set meets every constraint.
    pub feasible: bool,
    /// Members violating a constraint.
    pub violating: usize,
    /// What the first violating member violates, with its index.
    pub violations: Vec<String>,
}

/// Scores `gains` on every config of `set` (simulated batched for the
/// paper's arm, one by one on `chain` for a URDF arm) and
/// aggregates: the chosen aggregate of the per-member objectives, plus 100 ×
/// (the largest plus the mean penalty), so that a violation on any member
/// makes the candidate worse than every feasible one.
pub fn evaluate_set(
    set: &[Config],
    chain: Option<&Chain>,
    gains: ControlLawConfig,
    objective: Objective,
    c: &Constraints,
    aggregate: Aggregate,
) -> SetEvaluation {
    set_cost(set, chain, gains, objective, c, aggregate, false)
}

fn set_cost(
    set: &[Config],
    chain: Option<&Chain>,
    gains: ControlLawConfig,
    objective: Objective,
    c: &Constraints,
    aggregate: Aggregate,
    exact: bool,
) -> SetEvaluation {
    let runs: Vec<Config> = set
        .iter()
        .map(|cfg| {
            let mut r = *cfg;
            r.controller.law = gains;
            r
        })
        .collect();
    let outcomes = match (chain, exact, runs.as_slice()) {
        // A URDF arm: the scalar path, exact (the search is parallel over
        // candidates already).
        (Some(chain), _, _) => runs
            .iter()
            .map(|r| outcome(r, Some(chain.clone())))
            .collect(),
        (None, true, [one]) => simulate_lanes(&[*one]).to_vec(),
        (None, true, _) => runs
            .chunks(LANES)
            .flat_map(simulate_chunk::<Exact>)
            .collect(),
        (None, false, _) => simulate_chunks(&runs),
    };
    let evals: Vec<Evaluation> = set
        .iter()
        .zip(outcomes)
        .map(|(cfg, o)| score(cfg, gains, o, objective, c))
        .collect();
    let mut base: Vec<f64> = evals.iter().map(|e| e.cost - 100.0 * e.penalty).collect();
    base.sort_by(f64::total_cmp);
    let agg = match aggregate {
        Aggregate::Worst => base.last().copied().unwrap_or(f64::NAN),
        Aggregate::Quantile(q) => stats::quantile(&base, q),
    };
    let max_pen = evals.iter().map(|e| e.penalty).fold(0.0, f64::max);
    let mean_pen = evals.iter().map(|e| e.penalty).sum::<f64>() / evals.len().max(1) as f64;
    let violating = evals.iter().filter(|e| !e.feasible).count();
    let violations = evals
        .iter()
        .enumerate()
        .find(|(_, e)| !e.feasible)
        .map(|(i, e)| vec![format!("member {i}: {}", e.violations.join(", "))])
        .unwrap_or_default();
    SetEvaluation {
        gains,
        // One member: its own cost, exactly as `evaluate` scores it.
        cost: if let [one] = evals.as_slice() {
            one.cost
        } else {
            agg + 100.0 * (max_pen + mean_pen)
        },
        feasible: violating == 0,
        violating,
        violations,
    }
}

/// Simulates the configs in batches of [`LANES`] on the calling thread (the
/// tuner already evaluates candidates in parallel), with the fast
/// trigonometry; reported figures are recomputed exactly.
fn simulate_chunks(cfgs: &[Config]) -> Vec<Result<Outcome, SimError>> {
    if let [one] = cfgs {
        return simulate_lanes_with::<Fast, 1>(&[*one]).to_vec();
    }
    cfgs.chunks(LANES)
        .flat_map(simulate_chunk::<Fast>)
        .collect()
}

/// Settings of a search.
#[derive(Debug, Clone, Copy)]
pub struct TuneSettings {
    /// Controller.
    pub law: Law,
    /// Objective.
    pub objective: Objective,
    /// Constraints.
    pub constraints: Constraints,
    /// Candidate evaluations in all.
    pub budget: usize,
    /// Seed of the search.
    pub seed: u64,
}

/// Why no gains came out.
#[derive(Debug, Clone, thiserror::Error)]
pub enum TuneError {
    /// The arm cannot even be held at the target within the torque limits.
    #[error(
        "no gains can meet the constraints: holding joint {joint} at the target takes {needed:.1} N m against gravity and disturbance, but its limit is {limit:.1} N m"
    )]
    CannotHold {
        /// 1-based joint.
        joint: usize,
        /// Static torque needed.
        needed: f64,
        /// Its limit.
        limit: f64,
    },
    /// The search found nothing feasible.
    #[error(
        "no feasible gains found in {evaluations} evaluations; the best candidate still violates: {violations}"
    )]
    Infeasible {
        /// Evaluations spent.
        evaluations: usize,
        /// What the best candidate violates.
        violations: String,
    },
}

/// The outcome of a search.
#[derive(Debug, Clone, Serialize)]
pub struct Tuned {
    /// The best gains found and their score on the nominal config.
    pub best: Evaluation,
    /// Their score on the set they were tuned on.
    pub on_set: SetEvaluation,
    /// Candidates evaluated.
    pub evaluations: u64,
}

/// Fails early when the torque limits cannot hold the arm at the target
/// (then no gains can avoid saturation): G(q_d) of eq. (1) and the
/// disturbance, by the closed form or by RNEA on the plant's `chain`.
pub fn check_holdable(cfg: &Config, chain: Option<&Chain>) -> Result<(), TuneError> {
    let q = cfg.target_q;
    let needed: Vec<f64> = match chain {
        None => {
            let model = npd_plant::PlantModel::new(&cfg.robot);
            let q = nalgebra::Vector2::from(q.pair());
            (model.arm.gravity(&q) + model.disturbance(&q))
                .iter()
                .copied()
                .collect()
        }
        Some(chain) => {
            // The plant's bodies, heavier or lighter by `mass_scale`.
            let plant = chain.clone().with_mass_scale(&cfg.robot.mass_scale);
            let g = plant
                .gravity_torques(&mut Workspace::new(&plant), &q)
                .to_vec();
            let d = cfg.robot.disturbance_amplitude_nm;
            // The serial plant's disturbance: d_j cos q_j (npd_plant::serial).
            (0..q.len()).map(|j| g[j] + d[j] * q[j].cos()).collect()
        }
    };
    for j in 0..q.len() {
        let limit = cfg.robot.torque_limits_nm[j];
        // Coulomb friction can help hold a joint at rest, so it is not added.
        if needed[j].abs() > limit {
            return Err(TuneError::CannotHold {
                joint: j + 1,
                needed: needed[j].abs(),
                limit,
            });
        }
    }
    Ok(())
}

/// Searches `settings.law`'s gains for `cfg`. `progress` is called once per
/// evaluated candidate (from several threads).
/// `chain` is the config's URDF arm (`None` for the paper's), whose
/// candidates run on the scalar simulator.
pub fn tune(
    cfg: &Config,
    chain: Option<&Chain>,
    settings: &TuneSettings,
    progress: &(dyn Fn() + Sync),
) -> Result<Tuned, TuneError> {
    // Exact trigonometry: the search sees what `npd sim` computes, bit for
    // bit, so its path (and the gains) are those of the scalar simulator.
    search(
        cfg,
        chain,
        std::slice::from_ref(cfg),
        Aggregate::Worst,
        settings,
        progress,
        true,
    )
}

/// Searches `settings.law`'s gains that do best on the whole `set` (plants
/// or tasks; each member must be holdable), the members' objectives combined
/// by `aggregate` and the constraints required on every member
/// ([`evaluate_set`]). `cfg` gives ε and is the config `Tuned::best` is
/// scored on.
/// Candidates are simulated with the fast trigonometry of [`Fast`] (metrics
/// within 1e-9 of `npd sim`); the reported `Tuned::best` is exact. The
/// paper's arm's candidates run on the batched simulator; a URDF arm's
/// (`chain`, the config's arm) one by one on the scalar one.
pub fn tune_on(
    cfg: &Config,
    chain: Option<&Chain>,
    set: &[Config],
    aggregate: Aggregate,
    settings: &TuneSettings,
    progress: &(dyn Fn() + Sync),
) -> Result<Tuned, TuneError> {
    search(cfg, chain, set, aggregate, settings, progress, false)
}

fn search(
    cfg: &Config,
    chain: Option<&Chain>,
    set: &[Config],
    aggregate: Aggregate,
    settings: &TuneSettings,
    progress: &(dyn Fn() + Sync),
    exact: bool,
) -> Result<Tuned, TuneError> {
    check_holdable(cfg, chain)?;
    for member in set {
        check_holdable(member, chain)?;
    }
    let dof = cfg.target_q.len();
    let epsilon = match cfg.controller.law {
        ControlLawConfig::Npd { epsilon, .. } => epsilon,
        ControlLawConfig::Pd { .. } | ControlLawConfig::External => 0.001,
    };
    let law = settings.law;
    let evals = AtomicU64::new(0);
    let objective = |x: &DVector<f64>| {
        evals.fetch_add(1, Ordering::Relaxed);
        progress();
        let e = set_cost(
            set,
            chain,
            law.gains(x.as_slice(), epsilon, dof),
            settings.objective,
            &settings.constraints,
            aggregate,
            exact,
        );
        // Leaving the unit cube costs, so the search stays in range.
        let outside: f64 = x.iter().map(|v| (v - v.clamp(0.0, 1.0)).abs()).sum();
        e.cost + 10.0 * outside
    };
    // IPOP-CMA-ES: restart from a fresh random mean with twice the
    // population until the budget is spent. Each run gets the whole
    // generations that fit in the remaining budget (the crate stops after
    // the generation that reaches its limit), so the total never exceeds it,
    // and the result depends on the seed only (candidates of a generation
    // are evaluated in parallel, in any order).
    let mut rng = rand::rngs::StdRng::seed_from_u64(settings.seed);
    let dims = law.dimensions(dof);
    let mut population = law.first_population(dof);
    let mut best: Option<cmaes::Individual> = None;
    // A URDF arm has no Table 1 to start from: its first run starts at the
    // config's own gains, or at their twin for the other law, the same
    // k_p and k_d at e = 0, so that both laws start alike (in 3 × n
    // dimensions a random start seldom finds a feasible corner). The
    // paper's searches start at random, as always.
    let mut start = chain.and_then(|_| law.point(&law.twin(&cfg.controller.law, epsilon)));
    loop {
        let spent = evals.load(Ordering::Relaxed) as usize;
        if spent + population > settings.budget {
            break;
        }
        let random: Vec<f64> = (0..dims).map(|_| rng.gen_range(0.2..0.8)).collect();
        // A start at the config's gains searches near them first.
        let (mean, sigma) = match start.take() {
            Some(x) => (x, 0.1),
            None => (random, 0.25),
        };
        let mut cma = CMAESOptions::new(mean, sigma)
            .population_size(population)
            .max_function_evals((settings.budget - spent) / population * population)
            .seed(rng.r#gen())
            .build(&objective)
            .expect("the options are valid for any dimension");
        let run = cma.run_parallel();
        if let Some(b) = run.overall_best
            && best.as_ref().is_none_or(|x| b.value < x.value)
        {
            best = Some(b);
        }
        population *= 2;
    }
    let best = best
        .map(|b| b.point)
        .unwrap_or_else(|| DVector::from_element(dims, 0.5));
    let gains = law.gains(best.as_slice(), epsilon, dof);
    let on_set = evaluate_set(
        set,
        chain,
        gains,
        settings.objective,
        &settings.constraints,
        aggregate,
    );
    let best = evaluate(cfg, chain, gains, settings.objective, &settings.constraints);
    if !on_set.feasible {
        return Err(TuneError::Infeasible {
            evaluations: evals.load(Ordering::Relaxed) as usize,
            violations: if set.len() > 1 {
                format!(
                    "{} of the {} plants or tasks, {}",
                    on_set.violating,
                    set.len(),
                    on_set.violations.join(", ")
                )
            } else {
                best.violations.join(", ")
            },
        });
    }
    Ok(Tuned {
        best,
        on_set,
        evaluations: evals.load(Ordering::Relaxed),
    })
}

/// Distribution of a controller's metrics over perturbed plants.
#[derive(Debug, Clone, Serialize)]
pub struct Robustness {
    /// ± this many % on masses, lengths, friction and disturbance.
    pub uncertainty_pct: f64,
    /// Plants simulated.
    pub samples: usize,
    /// Per joint: median (nearest rank, as every order statistic here) and
    /// worst settling time (`None` = not settled), s.
    pub settling_median_s: Vec<Option<f64>>,
    /// Worst settling time per joint.
    pub settling_worst_s: Vec<Option<f64>>,
    /// Plants on which a joint did not settle.
    pub not_settled: Vec<usize>,
    /// Median and worst overshoot, %.
    pub overshoot_median_pct: Vec<f64>,
    /// Worst overshoot.
    pub overshoot_worst_pct: Vec<f64>,
    /// Median and worst |final error|, rad.
    pub final_error_median_rad: Vec<f64>,
    /// Worst |final error|.
    pub final_error_worst_rad: Vec<f64>,
    /// Plants on which the state went non-finite.
    pub diverged: usize,
    /// Plants on which some joint did not settle within the run.
    pub unsettled_plants: usize,
    /// Plants violating a constraint: overshoot beyond the tolerance on a
    /// joint, a saturated step, or a non-finite state.
    pub violating_plants: usize,
    /// Median over the plants of the settling time of both joints (the
    /// later one); `None` when the median plant does not settle.
    pub settling_both_median_s: Option<f64>,
    /// 90th percentile (nearest rank) of the same over the plants.
    pub settling_both_p90_s: Option<f64>,
    /// Largest over the plants (`None` when one does not settle).
    pub settling_both_worst_s: Option<f64>,
}

/// The `samples` perturbed plants of [`robustness`] with this seed: plant i
/// is [`perturbed`] with an RNG seeded `seed + i`.
pub fn sample_plants(cfg: &Config, uncertainty_pct: f64, samples: usize, seed: u64) -> Vec<Config> {
    let p = uncertainty_pct / 100.0;
    (0..samples)
        .map(|i| {
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed.wrapping_add(i as u64));
            perturbed(cfg, p, &mut rng)
        })
        .collect()
}

/// The later joint's settling time (`None` when a joint does not settle).
pub fn later_settling(m: &[JointMetrics]) -> Option<f64> {
    m.iter()
        .map(|j| j.settling_time_s)
        .try_fold(0.0_f64, |acc, s| s.map(|s| acc.max(s)))
}

/// Does a run break a constraint: overshoot beyond `max_overshoot_pct` on a
/// joint (a NaN overshoot counts) or a saturated step?
pub fn violates(m: &[JointMetrics], max_overshoot_pct: f64) -> bool {
    m.iter().any(|j| {
        let within = j.overshoot_pct <= max_overshoot_pct;
        !within || j.saturated_steps > 0
    })
}

/// Evaluates `cfg`'s controller over `samples` perturbed plants (in
/// parallel, seeded; the plants of [`sample_plants`]); overshoot beyond
/// `max_overshoot_pct` counts as a violation. `chain` is the config's URDF
/// arm (`None` for the paper's).
pub fn robustness(
    cfg: &Config,
    chain: Option<&Chain>,
    uncertainty_pct: f64,
    samples: usize,
    seed: u64,
    max_overshoot_pct: f64,
) -> Robustness {
    use rayon::prelude::*;
    // The scalar simulator of `npd sim`, independent of the batched path the
    // tuner optimises with.
    let runs: Vec<Option<Vec<JointMetrics>>> = sample_plants(cfg, uncertainty_pct, samples, seed)
        .into_par_iter()
        .map(|c| simulate_arm(&c, chain.cloned()).ok().map(|t| t.metrics()))
        .collect();
    let ok: Vec<&Vec<JointMetrics>> = runs.iter().flatten().collect();
    let dof = cfg.target_q.len();
    // Every median, p90 and worst value is a nearest rank: a plant's own
    // figure, and defined when some plants do not settle (∞).
    let rank = |v: &[f64], q: f64| stats::nearest_rank(v, q);
    let per = |f: &dyn Fn(&JointMetrics) -> f64| -> (Vec<f64>, Vec<f64>) {
        let med = (0..dof)
            .map(|j| {
                let v = stats::sorted(&ok.iter().map(|m| f(&m[j])).collect::<Vec<_>>());
                rank(&v, 0.5).unwrap_or(f64::NAN)
            })
            .collect();
        let worst = (0..dof)
            .map(|j| ok.iter().map(|m| f(&m[j])).fold(f64::NAN, f64::max))
            .collect();
        (med, worst)
    };
    let (om, ow) = per(&|m| m.overshoot_pct);
    let (em, ew) = per(&|m| m.final_error_rad.abs());
    let fin = |x: Option<f64>| x.filter(|x| x.is_finite());
    let settle = |j: usize| -> (Option<f64>, Option<f64>, usize) {
        let ns = ok.iter().filter(|m| m[j].settling_time_s.is_none()).count();
        // Not settled counts as worse than any settling time.
        let v = stats::sorted(
            &ok.iter()
                .map(|m| m[j].settling_time_s.unwrap_or(f64::INFINITY))
                .collect::<Vec<_>>(),
        );
        (fin(rank(&v, 0.5)), fin(rank(&v, 1.0)), ns)
    };
    let s: Vec<(Option<f64>, Option<f64>, usize)> = (0..dof).map(settle).collect();
    let both = stats::sorted(
        &ok.iter()
            .map(|m| later_settling(m).unwrap_or(f64::INFINITY))
            .collect::<Vec<_>>(),
    );
    let violating = runs
        .iter()
        .filter(|r| r.as_ref().is_none_or(|m| violates(m, max_overshoot_pct)))
        .count();
    Robustness {
        unsettled_plants: both.iter().filter(|x| !x.is_finite()).count(),
        violating_plants: violating,
        settling_both_median_s: fin(rank(&both, 0.5)),
        settling_both_p90_s: fin(rank(&both, 0.9)),
        settling_both_worst_s: fin(rank(&both, 1.0)),
        uncertainty_pct,
        samples,
        settling_median_s: s.iter().map(|x| x.0).collect(),
        settling_worst_s: s.iter().map(|x| x.1).collect(),
        not_settled: s.iter().map(|x| x.2).collect(),
        overshoot_median_pct: om,
        overshoot_worst_pct: ow,
        final_error_median_rad: em,
        final_error_worst_rad: ew,
        diverged: runs.iter().filter(|r| r.is_none()).count(),
    }
}

#[cfg(test)]
mod tests;
