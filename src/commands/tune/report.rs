//! The report `npd tune` prints or gives as JSON: its rows, the robust
//! settings as run, and how gains are written.

use std::path::PathBuf;

use npd_analysis::tune::{Aggregate, Evaluation, Robustness};
use npd_model::JointVec;
use npd_model::config::ControlLawConfig;
use serde::Serialize;

#[derive(Debug, Serialize)]
pub(super) struct Row {
    pub(super) controller: &'static str,
    /// "config" or "Table 1", "tuned" (nominal plant), "robust".
    pub(super) gains_from: &'static str,
    /// On the nominal plant.
    pub(super) evaluation: Evaluation,
    /// Over the perturbed plants of --uncertainty; with --robust, the plants tuned on (in sample).
    pub(super) robustness: Option<Robustness>,
    /// With --robust: over the fresh plants of --test-seed (out of sample).
    pub(super) out_of_sample: Option<Robustness>,
}

/// The robust search as run.
#[derive(Debug, Clone, Copy, Serialize)]
pub(super) struct RobustInfo {
    pub(super) uncertainty_pct: f64,
    pub(super) samples: usize,
    pub(super) seed: u64,
    pub(super) aggregate: Aggregate,
    pub(super) test_samples: usize,
    pub(super) test_seed: u64,
    pub(super) budget: usize,
}

#[derive(Debug, Serialize)]
pub(super) struct TuneReport {
    pub(super) config: PathBuf,
    pub(super) objective: String,
    pub(super) budget: usize,
    pub(super) seed: u64,
    pub(super) max_overshoot_pct: f64,
    pub(super) robust: Option<RobustInfo>,
    pub(super) rows: Vec<Row>,
    pub(super) tuned_configs: Vec<PathBuf>,
    pub(super) candidates_per_second: f64,
    pub(super) verdict: Option<String>,
}

pub(super) fn gains_text(g: &ControlLawConfig) -> String {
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
