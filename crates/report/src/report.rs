//! Tables, JSON and figures of a run's step-response metrics.
//!
//! `npd sim`, `npd run` and `npd report` all print through here, so a log
//! and a simulation of the same config read the same.

use std::path::Path;

use anyhow::Result;
use npd_model::metrics::{JointMetrics, SETTLING_BAND};
use npd_model::{JointVec, StepScore, Trajectory};
use serde::Serialize;

use crate::plot::{Band, Figure, PALETTE, Series};
use npd_realtime::latency::{Percentiles, read_hlog};

/// One latency line of the summary.
#[derive(Debug, Clone, Serialize)]
pub struct LatencyLine {
    /// Histogram name.
    pub name: String,
    /// Its percentiles, ns.
    #[serde(flatten)]
    pub p: Percentiles,
}

impl LatencyLine {
    /// From an HdrHistogram interval log (a file or an MCAP attachment).
    pub fn from_hlog(name: &str, bytes: &[u8]) -> Option<LatencyLine> {
        let h = read_hlog(bytes).ok()?;
        Some(LatencyLine {
            name: name.into(),
            p: Percentiles::of(&h),
        })
    }
}

fn us(ns: u64) -> String {
    format!("{:.1}", ns as f64 / 1000.0)
}

/// Column titles of a percentile row (µs), with p99.99 when `fine`.
pub fn percentile_header(first: &str, width: usize, fine: bool) -> String {
    let mut o = format!(
        "{first:<width$}{:>10}{:>10}{:>10}{:>10}{:>10}",
        "min", "p50", "p90", "p99", "p99.9"
    );
    if fine {
        o += &format!("{:>10}", "p99.99");
    }
    o + &format!("{:>10}{:>10}", "max", "count")
}

/// One percentile row in µs, matching [`percentile_header`].
pub fn percentile_row(name: &str, width: usize, p: &Percentiles, fine: bool) -> String {
    let mut o = format!(
        "{name:<width$}{:>10}{:>10}{:>10}{:>10}{:>10}",
        us(p.min),
        us(p.p50),
        us(p.p90),
        us(p.p99),
        us(p.p999)
    );
    if fine {
        o += &format!("{:>10}", us(p.p9999));
    }
    o + &format!("{:>10}{:>10}", us(p.max), p.count)
}

/// The latency table of `npd run` and `npd info`, µs; empty histograms are left out.
pub fn latency_table(lines: &[LatencyLine]) -> String {
    let mut o = percentile_header("latency [us]", 26, false) + "\n";
    for l in lines.iter().filter(|l| l.p.count > 0) {
        o += &(percentile_row(&l.name, 26, &l.p, false) + "\n");
    }
    o
}

/// Metrics of one joint as printed by `--json`.
#[derive(Debug, Clone, Serialize)]
pub struct JointReport {
    /// 1-based joint number.
    pub joint: usize,
    /// The metrics.
    #[serde(flatten)]
    pub metrics: JointMetrics,
}

/// The JSON object of `npd sim --json` (and of `npd report --json`).
#[derive(Debug, Clone, Default, Serialize)]
pub struct MetricsReport {
    /// Where the trajectory came from (config or log path).
    pub source: String,
    /// `"npd"` or `"pd"`.
    pub controller: String,
    /// Number of control steps scored.
    pub steps: usize,
    /// Per joint.
    pub joints: Vec<JointReport>,
}

impl MetricsReport {
    /// Scores a trajectory.
    pub fn new(source: &str, controller: &str, traj: &Trajectory) -> MetricsReport {
        MetricsReport {
            source: source.to_owned(),
            controller: controller.to_owned(),
            steps: traj.steps.len(),
            joints: traj
                .metrics()
                .into_iter()
                .enumerate()
                .map(|(j, metrics)| JointReport {
                    joint: j + 1,
                    metrics,
                })
                .collect(),
        }
    }

    /// The report of metrics scored step by step.
    pub fn of_score(source: &str, controller: &str, score: &StepScore) -> MetricsReport {
        MetricsReport {
            source: source.to_owned(),
            controller: controller.to_owned(),
            steps: score.steps() as usize,
            joints: score
                .finish()
                .into_iter()
                .enumerate()
                .map(|(j, metrics)| JointReport {
                    joint: j + 1,
                    metrics,
                })
                .collect(),
        }
    }

    /// A fixed-width table, one row per joint.
    pub fn table(&self) -> String {
        let mut s = format!(
            "{} controller, {} steps ({})\n{:<6}{:>14}{:>15}{:>13}{:>19}{:>14}{:>22}{:>11}\n",
            self.controller.to_uppercase(),
            self.steps,
            self.source,
            "joint",
            "settling [s]",
            "overshoot [%]",
            "rise [s]",
            "final error [rad]",
            "IAE [rad s]",
            "max |tau_cmd| [N m]",
            "saturated"
        );
        for j in &self.joints {
            let m = &j.metrics;
            s += &format!(
                "{:<6}{:>14}{:>15.3}{:>13}{:>19.3e}{:>14.4}{:>22.1}{:>11}\n",
                j.joint,
                opt_s(m.settling_time_s),
                m.overshoot_pct,
                opt_s(m.rise_time_s),
                m.final_error_rad,
                m.iae,
                m.max_abs_torque_cmd_nm,
                m.saturated_steps
            );
        }
        s
    }
}

/// A time in s with ms resolution, or "not settled".
pub fn opt_s(t: Option<f64>) -> String {
    t.map_or_else(|| "not settled".to_owned(), |t| format!("{t:.3}"))
}

/// A labelled run for figures that overlay several runs.
pub struct Run<'a> {
    /// Legend prefix, e.g. "NPD".
    pub name: &'a str,
    /// What its figures draw.
    pub curves: Curves,
}

impl<'a> Run<'a> {
    /// The figures' curves of a trajectory held whole.
    pub fn of(name: &'a str, traj: &Trajectory) -> Run<'a> {
        Run {
            name,
            curves: Curves::of(traj),
        }
    }
}

/// Time buckets a [`Decimated`] series keeps at most: at least twice the
/// pixel columns of a figure's plot area, so that its line looks as the
/// full series' would.
pub const PLOT_BUCKETS: usize = 4096;

/// One series decimated online to at most [`PLOT_BUCKETS`] time buckets,
/// each keeping its first, lowest, highest and last point: a spike is never
/// lost, and a run of any length is drawn from at most four points per
/// bucket. A bucket is one control period wide until the run outgrows
/// them; then neighbours merge, doubling the width. A run of up to
/// [`PLOT_BUCKETS`] steps keeps every point. Non-finite points (which a
/// figure does not draw) are left out.
#[derive(Debug, Clone)]
pub struct Decimated {
    t0: Option<f64>,
    width: f64,
    buckets: Vec<Option<Bucket>>,
}

#[derive(Debug, Clone, Copy)]
struct Bucket {
    first: (f64, f64),
    low: (f64, f64),
    high: (f64, f64),
    last: (f64, f64),
}

impl Bucket {
    fn merge(a: Option<Bucket>, b: Option<Bucket>) -> Option<Bucket> {
        match (a, b) {
            (Some(a), Some(b)) => Some(Bucket {
                first: a.first,
                low: if b.low.1 < a.low.1 { b.low } else { a.low },
                high: if b.high.1 > a.high.1 { b.high } else { a.high },
                last: b.last,
            }),
            (a, None) => a,
            (None, b) => b,
        }
    }
}

impl Decimated {
    /// An empty series whose first buckets are `period_s` wide.
    pub fn new(period_s: f64) -> Decimated {
        Decimated {
            t0: None,
            width: if period_s.is_finite() && period_s > 0.0 {
                period_s
            } else {
                1e-3
            },
            buckets: Vec::new(),
        }
    }

    /// The point (t, y), in time order.
    pub fn push(&mut self, t: f64, y: f64) {
        if !(t.is_finite() && y.is_finite()) {
            return;
        }
        let t0 = *self.t0.get_or_insert(t);
        let mut i = ((t - t0) / self.width).floor().max(0.0);
        while i >= PLOT_BUCKETS as f64 {
            let merged: Vec<Option<Bucket>> = self
                .buckets
                .chunks(2)
                .map(|p| Bucket::merge(p[0], p.get(1).copied().flatten()))
                .collect();
            self.buckets = merged;
            self.width *= 2.0;
            i = ((t - t0) / self.width).floor().max(0.0);
        }
        let i = i as usize;
        if self.buckets.len() <= i {
            self.buckets.resize(i + 1, None);
        }
        let p = (t, y);
        let b = self.buckets[i].get_or_insert(Bucket {
            first: p,
            low: p,
            high: p,
            last: p,
        });
        if y < b.low.1 {
            b.low = p;
        }
        if y > b.high.1 {
            b.high = p;
        }
        b.last = p;
    }

    /// The points kept, in time order.
    pub fn points(&self) -> Vec<(f64, f64)> {
        let mut out = Vec::new();
        for b in self.buckets.iter().flatten() {
            let mut four = [b.first, b.low, b.high, b.last];
            four.sort_by(|x, y| x.0.total_cmp(&y.0));
            for p in four {
                if out.last().is_none_or(|l: &(f64, f64)| l.0 != p.0) {
                    out.push(p);
                }
            }
        }
        out
    }
}

/// What the figures of one run draw, built step by step (from a log as it
/// streams by, or from a trajectory held whole): decimated series of each
/// joint's q, e, commanded and applied torque and gains, and the run's
/// first state, end time, target and limits.
#[derive(Debug, Clone)]
pub struct Curves {
    q: Vec<Decimated>,
    e: Vec<Decimated>,
    tau_cmd: Vec<Decimated>,
    tau: Vec<Decimated>,
    kp: Vec<Decimated>,
    kd: Vec<Decimated>,
    q0: Option<JointVec>,
    t_end: Option<f64>,
    target: JointVec,
    torque_limits: JointVec,
}

impl Curves {
    /// Before the first step of a run with this target, these limits and
    /// this control period.
    pub fn new(target: JointVec, torque_limits: JointVec, period_s: f64) -> Curves {
        let d = || vec![Decimated::new(period_s); target.len()];
        Curves {
            q: d(),
            e: d(),
            tau_cmd: d(),
            tau: d(),
            kp: d(),
            kd: d(),
            q0: None,
            t_end: None,
            target,
            torque_limits,
        }
    }

    /// The curves of a trajectory held whole.
    pub fn of(traj: &Trajectory) -> Curves {
        let mut c = Curves::new(traj.target, traj.torque_limits, traj.period_s);
        for s in &traj.steps {
            c.step(s);
        }
        c
    }

    /// The next step, in step order.
    pub fn step(&mut self, s: &npd_model::StepRecord) {
        self.q0.get_or_insert(s.q);
        self.t_end = Some(s.t);
        for j in 0..self.dof() {
            self.q[j].push(s.t, s.q[j]);
            self.e[j].push(s.t, s.e[j]);
            self.tau_cmd[j].push(s.t, s.tau_cmd[j]);
            self.tau[j].push(s.t, s.tau[j]);
            self.kp[j].push(s.t, s.kp[j]);
            self.kd[j].push(s.t, s.kd[j]);
        }
    }

    /// Joints of the run.
    pub fn dof(&self) -> usize {
        self.target.len()
    }

    fn t_end(&self) -> f64 {
        self.t_end.unwrap_or(1.0)
    }

    fn q0(&self, j: usize) -> f64 {
        self.q0.map_or(0.0, |q| q[j])
    }
}

/// Joint positions over time with targets and 2 % bands (the paper's Figs. 4 and 6).
pub fn step_response_figure(title: &str, runs: &[Run<'_>]) -> Figure {
    let mut fig = Figure {
        title: title.to_owned(),
        x_label: "time t [s]".into(),
        y_label: "joint position q [rad]".into(),
        ..Figure::default()
    };
    // A colour per curve while the palette lasts; beyond it (two laws on a
    // six-joint arm), a colour per joint and each run after the first dashed.
    let curves: usize = runs.iter().map(|r| r.curves.dof()).sum();
    let by_joint = curves > PALETTE.len();
    let mut color = 0;
    for (r, run) in runs.iter().enumerate() {
        for j in 0..run.curves.dof() {
            fig.series.push(Series {
                label: format!("{} q{}", run.name, j + 1),
                points: run.curves.q[j].points(),
                color: PALETTE[if by_joint { j } else { color } % PALETTE.len()],
                dashed: by_joint && r > 0,
            });
            color += 1;
        }
    }
    if let Some(first) = runs.first() {
        let t_end = first.curves.t_end();
        for j in 0..first.curves.dof() {
            let target = first.curves.target[j];
            let q0 = first.curves.q0(j);
            let band = SETTLING_BAND * (target - q0).abs();
            fig.series.push(Series {
                label: format!("target q_d{}", j + 1),
                points: vec![(0.0, target), (t_end, target)],
                color: RGBGray::BLACK,
                dashed: true,
            });
            fig.bands.push(Band {
                lo: target - band,
                hi: target + band,
                color: PALETTE[j % PALETTE.len()],
            });
        }
    }
    fig
}

/// Position errors over time with the ±2 % bands (the paper's Figs. 5 and 7).
pub fn error_figure(title: &str, runs: &[Run<'_>]) -> Figure {
    let mut fig = Figure {
        title: title.to_owned(),
        x_label: "time t [s]".into(),
        y_label: "position error e = q_d - q [rad]".into(),
        ..Figure::default()
    };
    let mut color = 0;
    for run in runs {
        for j in 0..run.curves.dof() {
            fig.series.push(Series {
                label: format!("{} e{}", run.name, j + 1),
                points: run.curves.e[j].points(),
                color: PALETTE[color % PALETTE.len()],
                dashed: false,
            });
            color += 1;
        }
    }
    if let Some(first) = runs.first() {
        for j in 0..first.curves.dof() {
            let q0 = first.curves.q0(j);
            let band = SETTLING_BAND * (first.curves.target[j] - q0).abs();
            fig.bands.push(Band {
                lo: -band,
                hi: band,
                color: PALETTE[j % PALETTE.len()],
            });
        }
    }
    fig
}

/// Commanded and applied torques with the actuator limits.
pub fn torque_figure(title: &str, runs: &[Run<'_>]) -> Figure {
    let mut fig = Figure {
        title: title.to_owned(),
        x_label: "time t [s]".into(),
        y_label: "torque [N m]".into(),
        ..Figure::default()
    };
    let mut color = 0;
    for run in runs {
        for j in 0..run.curves.dof() {
            let c = PALETTE[color % PALETTE.len()];
            fig.series.push(Series {
                label: format!("{} tau_cmd{} commanded", run.name, j + 1),
                points: run.curves.tau_cmd[j].points(),
                color: c,
                dashed: true,
            });
            fig.series.push(Series {
                label: format!("{} tau{} applied", run.name, j + 1),
                points: run.curves.tau[j].points(),
                color: c,
                dashed: false,
            });
            color += 1;
        }
    }
    if let Some(first) = runs.first() {
        let t_end = first.curves.t_end();
        for j in 0..first.curves.dof() {
            let lim = first.curves.torque_limits[j];
            for (sign, label) in [
                (1.0, format!("limit joint {}", j + 1)),
                (-1.0, String::new()),
            ] {
                fig.series.push(Series {
                    label,
                    points: vec![(0.0, sign * lim), (t_end, sign * lim)],
                    color: RGBGray::BLACK,
                    dashed: true,
                });
            }
        }
    }
    fig
}

/// Grey shades for reference lines.
struct RGBGray;
impl RGBGray {
    const BLACK: plotters::style::RGBColor = plotters::style::RGBColor(60, 60, 60);
}

/// Writes the step-response, error and torque figures of one run into `dir`
/// as `STEM-position`, `STEM-error`, `STEM-torque` (.png and .svg).
pub fn write_run_figures(dir: &Path, stem: &str, run: Run<'_>) -> Result<()> {
    let name = run.name.to_owned();
    let runs = [run];
    step_response_figure(&format!("Step response, {name} control"), &runs)
        .save(dir, &format!("{stem}-position"))?;
    error_figure(&format!("Position errors, {name} control"), &runs)
        .save(dir, &format!("{stem}-error"))?;
    torque_figure(&format!("Torques, {name} control"), &runs)
        .save(dir, &format!("{stem}-torque"))?;
    Ok(())
}

/// The NPD gains in force over time: k_p(e) (eq. 3) or k_d(e) (eq. 4); constant for PD.
pub fn gains_figure(title: &str, runs: &[Run<'_>], derivative: bool) -> Figure {
    let (label, unit) = if derivative {
        ("kd", "derivative gain k_d(e) [N m s/rad]")
    } else {
        ("kp", "proportional gain k_p(e) [N m/rad]")
    };
    let mut fig = Figure {
        title: title.to_owned(),
        x_label: "time t [s]".into(),
        y_label: unit.into(),
        ..Figure::default()
    };
    let mut color = 0;
    for run in runs {
        for j in 0..run.curves.dof() {
            fig.series.push(Series {
                label: format!("{} {}{}", run.name, label, j + 1),
                points: if derivative {
                    run.curves.kd[j].points()
                } else {
                    run.curves.kp[j].points()
                },
                color: PALETTE[color % PALETTE.len()],
                dashed: false,
            });
            color += 1;
        }
    }
    fig
}

/// Latency distributions as HdrHistogram plotters draw them: value against
/// 1/(1 − percentile), both on log scales.
pub fn latency_figure(title: &str, hists: &[(String, hdrhistogram::Histogram<u64>)]) -> Figure {
    let mut fig = Figure {
        title: title.to_owned(),
        x_label: "percentile, as 1/(1-p): 10 = p90, 100 = p99, 1000 = p99.9".into(),
        y_label: "latency [us]".into(),
        log_axes: true,
        ..Figure::default()
    };
    for (i, (label, h)) in hists.iter().enumerate() {
        let points = h
            .iter_quantiles(5)
            .filter(|v| v.quantile_iterated_to() < 1.0)
            .map(|v| {
                (
                    1.0 / (1.0 - v.quantile_iterated_to()),
                    (v.value_iterated_to() as f64 / 1000.0).max(0.001),
                )
            })
            .collect();
        fig.series.push(Series {
            label: label.clone(),
            points,
            color: PALETTE[i % PALETTE.len()],
            dashed: false,
        });
    }
    fig
}
