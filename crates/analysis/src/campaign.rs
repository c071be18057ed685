//! A campaign of step tasks over the arm's workspace, and the statistics of
//! a paired comparison of two controllers on them.
//!
//! The paper compares NPD and PD on one step (q = 0 → q_d = [1, 1.5] rad).
//! [`draw_tasks`] draws further start and target poses over the workspace
//! (the paper's step is task 0); [`crate::stats`] turns per-task settling
//! times into a verdict. Pure computation: no I/O, no clock; randomness only
//! from explicit seeds.

use npd_model::config::ControlLawConfig;
use npd_model::metrics::JointMetrics;
use npd_model::{Config, JOINTS, JointVec};
use npd_robot::Chain;
use npd_sim::SimError;
use npd_sim::batch::Outcome;
use rand::{Rng, SeedableRng};
use serde::Serialize;

use crate::stats::{self, Wilcoxon};
use crate::tune::{check_holdable, later_settling, violates};

/// Joint ranges the tasks are drawn from, rad: joint 1 from below the
/// horizontal to near the vertical, joint 2 folded either way. The paper's
/// step (0 → 1 and 0 → 1.5) lies inside.
pub const WORKSPACE: [(f64, f64); JOINTS] = [(-0.5, 1.5), (-1.5, 2.0)];

/// Smallest and largest step per joint, rad: a smaller step makes the 2 %
/// band narrower than the arm's steady-state error; a larger one is not
/// what a set-point controller is for.
pub const STEP_RANGE: (f64, f64) = (0.2, 1.8);

/// A URDF arm's tasks: each joint's start and target within this much of
/// the config's start (and within the URDF's limits), rad, so that the
/// moves stay near the pose the config was written for.
pub const URDF_REACH: f64 = 0.6;

/// A URDF arm's smallest and largest step per joint, rad.
pub const URDF_STEP_RANGE: (f64, f64) = (0.1, 1.2);

/// Draws of a pose pair per task wanted before [`draw_tasks`] gives up.
const DRAWS_PER_TASK: usize = 10_000;

/// One step task: from rest at `start` to `target`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Task {
    /// q(0), rad.
    pub start: JointVec,
    /// q_d, rad.
    pub target: JointVec,
}

impl Task {
    /// `cfg` with this task's start (at rest) and target.
    pub fn apply(&self, cfg: &Config) -> Config {
        let mut c = *cfg;
        c.initial_q = self.start;
        c.initial_dq = JointVec::zeros(self.start.len());
        c.target_q = self.target;
        c
    }
}

/// Where one arm's tasks are drawn: per joint, the range of start and
/// target, and the range of the step.
fn workspace(cfg: &Config, chain: Option<&Chain>) -> (Vec<(f64, f64)>, (f64, f64)) {
    match chain {
        None => (WORKSPACE.to_vec(), STEP_RANGE),
        Some(chain) => {
            let ranges = chain
                .joints
                .iter()
                .zip(cfg.initial_q.iter())
                .map(|(j, &q0)| {
                    let l = &j.limits;
                    // A joint without limits (lower ≥ upper) is bounded by the reach alone.
                    let (lo, hi) = if l.lower < l.upper {
                        (l.lower, l.upper)
                    } else {
                        (f64::NEG_INFINITY, f64::INFINITY)
                    };
                    (lo.max(q0 - URDF_REACH), hi.min(q0 + URDF_REACH))
                })
                .collect();
            (ranges, URDF_STEP_RANGE)
        }
    }
}

/// `n` tasks: the config's own step first, then start and target drawn
/// uniformly over [`WORKSPACE`] (a URDF arm, `chain`: within
/// [`URDF_REACH`] of the config's start, inside its limits) with every
/// joint's step within [`STEP_RANGE`] ([`URDF_STEP_RANGE`]) and the target
/// holdable within the torque limits. Fewer than `n` when the ranges hardly
/// allow such steps.
pub fn draw_tasks(cfg: &Config, chain: Option<&Chain>, n: usize, seed: u64) -> Vec<Task> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let (ranges, steps) = workspace(cfg, chain);
    let dof = ranges.len();
    let mut tasks = vec![Task {
        start: cfg.initial_q,
        target: cfg.target_q,
    }];
    // A start outside a joint's limits leaves it no range to draw from.
    if ranges
        .iter()
        .any(|(lo, hi)| lo.partial_cmp(hi) != Some(std::cmp::Ordering::Less))
    {
        return tasks;
    }
    let mut draws = 0;
    while tasks.len() < n && draws < DRAWS_PER_TASK * n {
        draws += 1;
        let pose = |rng: &mut rand::rngs::StdRng| {
            JointVec::from_fn(dof, |j| rng.gen_range(ranges[j].0..ranges[j].1))
        };
        let t = Task {
            start: pose(&mut rng),
            target: pose(&mut rng),
        };
        let steps_ok = (0..dof).all(|j| {
            let d = (t.target[j] - t.start[j]).abs();
            (steps.0..=steps.1).contains(&d)
        });
        if steps_ok && check_holdable(&t.apply(cfg), chain).is_ok() {
            tasks.push(t);
        }
    }
    tasks.truncate(n);
    tasks
}

/// The outcomes of `runs`, in order: the paper's arm's on the batched
/// simulator (exact trigonometry, `npd sim`'s bits), a URDF arm's
/// (`chain`) on the scalar one, in parallel.
pub fn simulate_runs(runs: &[Config], chain: Option<&Chain>) -> Vec<Result<Outcome, SimError>> {
    use rayon::prelude::*;
    match chain {
        None => npd_sim::batch::simulate_many::<npd_sim::batch::Exact>(runs),
        Some(chain) => runs
            .par_iter()
            .map(|c| npd_sim::outcome(c, Some(chain.clone())))
            .collect(),
    }
}

/// One controller on one task: its nominal run and its runs on perturbed plants.
#[derive(Debug, Clone, Serialize)]
pub struct Side {
    /// The gains run (`None`: the search found none meeting the constraints).
    pub gains: Option<ControlLawConfig>,
    /// Nominal plant: the later joint's settling time (`None`: not settled).
    pub settling_s: Option<f64>,
    /// Nominal plant: per joint metrics.
    pub joints: Vec<JointMetrics>,
    /// Nominal plant: overshoot beyond the tolerance or a saturated step.
    pub violates: bool,
    /// Perturbed plants: 90th percentile (nearest rank) of the later
    /// joint's settling time (`None`: more than 10 % do not settle).
    pub p90_settling_s: Option<f64>,
    /// Perturbed plants on which a joint does not settle.
    pub unsettled_plants: usize,
    /// Perturbed plants violating a constraint (or diverging).
    pub violating_plants: usize,
}

impl Side {
    /// From the outcomes of one controller on one task, the nominal plant
    /// first; `gains` `None` when there were none to run (then the outcomes
    /// are placeholders and the side counts as not settled and violating
    /// everywhere). Overshoot beyond `max_overshoot_pct` is a violation.
    pub fn new(
        outcomes: &[Result<Outcome, SimError>],
        gains: Option<ControlLawConfig>,
        max_overshoot_pct: f64,
    ) -> Side {
        let plants = &outcomes[1..];
        if gains.is_none() {
            return Side {
                gains,
                settling_s: None,
                joints: Vec::new(),
                violates: true,
                p90_settling_s: None,
                unsettled_plants: plants.len(),
                violating_plants: plants.len(),
            };
        }
        let nominal = outcomes[0].as_ref().ok();
        let both = stats::sorted(
            &plants
                .iter()
                .map(|r| {
                    r.as_ref()
                        .ok()
                        .and_then(|x| later_settling(&x.joints))
                        .unwrap_or(f64::INFINITY)
                })
                .collect::<Vec<_>>(),
        );
        Side {
            gains,
            settling_s: nominal.and_then(|n| later_settling(&n.joints)),
            violates: nominal.is_none_or(|n| violates(&n.joints, max_overshoot_pct)),
            joints: nominal.map(|n| n.joints.to_vec()).unwrap_or_default(),
            p90_settling_s: stats::nearest_rank(&both, 0.9).filter(|x| x.is_finite()),
            unsettled_plants: both.iter().filter(|x| x.is_infinite()).count(),
            violating_plants: plants
                .iter()
                .filter(|r| match r {
                    Ok(x) => violates(&x.joints, max_overshoot_pct),
                    Err(_) => true,
                })
                .count(),
        }
    }

    /// Σ_j IAE_j on the nominal plant (∞ without a nominal run).
    pub fn iae(&self) -> f64 {
        if self.joints.is_empty() {
            f64::INFINITY
        } else {
            self.joints.iter().map(|j| j.iae).sum()
        }
    }
}

/// The paired comparison of one figure over the tasks.
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    /// What is compared.
    pub figure: &'static str,
    /// Tasks compared.
    pub tasks: usize,
    /// Tasks on which NPD's figure is lower.
    pub npd_faster: usize,
    /// Tasks on which PD's figure is lower.
    pub pd_faster: usize,
    /// Tasks with equal figures.
    pub ties: usize,
    /// Median over the tasks of NPD's / PD's figure.
    pub median_ratio: f64,
    /// 95 % percentile-bootstrap interval of that median.
    pub ratio_ci95: (f64, f64),
    /// Wilcoxon signed-rank test of PD − NPD.
    pub wilcoxon: Wilcoxon,
}

impl Comparison {
    /// Compares the (NPD, PD) `pairs`, the interval from `resamples`
    /// bootstrap resamples seeded `seed`.
    pub fn new(figure: &'static str, pairs: &[(f64, f64)], resamples: usize, seed: u64) -> Self {
        // Equal figures are a ratio of 1, also when both are ∞ (neither
        // law found gains: an IAE of ∞ each) or 0, whose quotient is NaN.
        let ratios: Vec<f64> = pairs
            .iter()
            .map(|(n, p)| if n == p { 1.0 } else { n / p })
            .collect();
        let diffs: Vec<f64> = pairs.iter().map(|(n, p)| p - n).collect();
        Comparison {
            figure,
            tasks: pairs.len(),
            npd_faster: pairs.iter().filter(|(n, p)| n < p).count(),
            pd_faster: pairs.iter().filter(|(n, p)| p < n).count(),
            ties: pairs.iter().filter(|(n, p)| n == p).count(),
            median_ratio: stats::median(&ratios),
            ratio_ci95: stats::bootstrap_median_ci(&ratios, resamples, 0.95, seed),
            wilcoxon: stats::wilcoxon_signed_rank(&diffs),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_urdf_arm_whose_start_is_outside_a_joints_limits_gets_only_its_own_task() {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/ur5-npd.toml");
        let cfg = Config::load(&path).unwrap();
        let mut chain = npd_model::config::robot_chain(&path).unwrap().unwrap();
        let tasks = draw_tasks(&cfg, Some(&chain), 5, 1);
        assert_eq!(tasks.len(), 5);
        // Joint 2 limited to [1, 2] rad, its start -1.2 rad: no range left.
        chain.joints[1].limits.lower = 1.0;
        chain.joints[1].limits.upper = 2.0;
        let tasks = draw_tasks(&cfg, Some(&chain), 5, 1);
        assert_eq!(tasks.len(), 1, "{tasks:?}");
    }

    #[test]
    fn equal_figures_are_a_ratio_of_one_even_when_both_are_infinite() {
        let pairs = [
            (f64::INFINITY, f64::INFINITY),
            (1.0, 2.0),
            (3.0, 3.0),
            (4.0, 2.0),
        ];
        let c = Comparison::new("iae", &pairs, 500, 1);
        assert_eq!((c.npd_faster, c.pd_faster, c.ties), (1, 1, 2));
        // Ratios 1, 0.5, 1, 2: median of the middle two, 1.
        assert_eq!(c.median_ratio, 1.0);
        let (lo, hi) = c.ratio_ci95;
        assert!(
            lo.is_finite() && hi.is_finite() && lo <= 1.0 && 1.0 <= hi,
            "{lo} {hi}"
        );
    }

    #[test]
    fn tasks_start_with_the_configs_step_and_respect_the_workspace() {
        let cfg = Config::load(
            &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/paper-npd.toml"),
        )
        .unwrap();
        let tasks = draw_tasks(&cfg, None, 30, 5);
        assert_eq!(tasks.len(), 30);
        assert_eq!(*tasks[0].start, [0.0, 0.0]);
        assert_eq!(*tasks[0].target, [1.0, 1.5]);
        for t in &tasks[1..] {
            for j in 0..JOINTS {
                let d = (t.target[j] - t.start[j]).abs();
                assert!((0.2..=1.8).contains(&d), "{t:?}");
                for q in [t.start[j], t.target[j]] {
                    assert!(q >= WORKSPACE[j].0 && q < WORKSPACE[j].1, "{t:?}");
                }
            }
        }
        assert_eq!(draw_tasks(&cfg, None, 30, 5), tasks, "seeded");
        assert_ne!(draw_tasks(&cfg, None, 30, 6), tasks);
    }
}
