//! `npd bench --compare A.json B.json`: two saved results (two machines,
//! kernels, settings or versions) figure by figure. Each difference is the
//! ratio B/A with a bootstrap interval that resamples A's rounds and B's
//! rounds independently (the two are separate experiments); it is
//! significant when the interval excludes 1.
//!
//! What two runs can and cannot say: the interval covers how much each
//! run's rounds scatter, not how far the machine drifted between the runs
//! (a neighbour started compiling, the host got busier), and on a shared
//! VM that drift is usually larger than any change. So only a *within-run
//! ratio* (loop / baseline, live / plain: two conditions of the same
//! rounds, the drift common to both cancelled) is given a verdict of
//! better or worse; every absolute figure that moved is reported as "a
//! change or the machine's drift, which two runs cannot tell apart", and
//! `--vs` is the way to measure both conditions in the same rounds.

use std::path::Path;

use anyhow::Result;
use npd_model::ConfigError;
use serde::Serialize;

use super::figures::Figure;
use super::results::BenchReport;
use super::rounds::Sets;
use super::verdict::significant;
use npd_analysis::stats::{self, Interval};

/// One figure of both results.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// What the figure is, e.g. `timer_wake_late p99 [us]`.
    pub figure: String,
    /// The figure in A.
    pub a: Option<Interval>,
    /// The figure in B.
    pub b: Option<Interval>,
    /// B / A with its interval.
    pub b_over_a: Interval,
    /// The interval of B / A excludes 1.
    pub significant: bool,
    /// The figure is a ratio of two conditions of the same rounds, so drift
    /// of the machine between the runs cancels in it; an absolute figure's
    /// B / A cannot separate a change from that drift.
    pub within_run: bool,
    /// "better" or "worse", when significant.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub direction: Option<&'static str>,
    /// In words.
    pub verdict: String,
}

/// The comparison `--compare` prints.
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    /// File A.
    pub a: String,
    /// File B.
    pub b: String,
    /// The figures both have.
    pub figures: Vec<Row>,
}

/// Reads a saved bench result, failing with one line (exit status 2) when
/// the file is not one.
pub fn load(path: &Path) -> Result<(BenchReport, Sets)> {
    let bad = |message: String| ConfigError::Parse {
        path: path.to_owned(),
        message,
    };
    let bytes = std::fs::read(path).map_err(|e| bad(format!("cannot read: {e}")))?;
    let r: BenchReport = serde_json::from_slice(&bytes)
        .map_err(|e| bad(format!("not an npd bench result with rounds ({e})")))?;
    let sets = Sets::from_data(&r.rounds_data, r.rounds as usize)
        .map_err(|e| bad(format!("damaged rounds of an npd bench result: {e}")))?;
    Ok((r, sets))
}

fn wakes(r: &BenchReport) -> Vec<String> {
    r.mechanisms.iter().map(|m| m.wake.clone()).collect()
}

/// Higher is better only for throughput.
fn better(f: &Figure, b_over_a: f64) -> &'static str {
    let higher_is_better = matches!(f, Figure::Rate { .. });
    if (b_over_a > 1.0) == higher_is_better {
        "better"
    } else {
        "worse"
    }
}

fn verdict(d: &Interval, direction: Option<&str>, within_run: bool) -> String {
    let [lo, hi] = d.ci95;
    match direction {
        None => format!(
            "no significant difference ({:.2}, 95 % CI {lo:.2}-{hi:.2})",
            d.estimate
        ),
        Some(dir) if within_run => {
            format!("B {:.2}x A (95 % CI {lo:.2}-{hi:.2}): {dir}", d.estimate)
        }
        Some(dir) => format!(
            "B {:.2}x A (95 % CI {lo:.2}-{hi:.2}): {dir}, or the machine drifted between the runs; two separate runs cannot separate a change from drift (measure both in the same rounds with --vs)",
            d.estimate
        ),
    }
}

/// Compares two loaded results.
pub fn compare(a: &(BenchReport, Sets), b: &(BenchReport, Sets), names: [&str; 2]) -> Comparison {
    let (ra, sa) = a;
    let (rb, sb) = b;
    let fb = sb.figures(&wakes(rb));
    let seed = ra.seed ^ rb.seed.rotate_left(32);
    let figures = sa
        .figures(&wakes(ra))
        .into_iter()
        .filter(|f| fb.contains(f))
        .filter_map(|f| {
            let d = stats::bootstrap_two(sa.rounds, sb.rounds, seed, |wa, wb| {
                let x = sa.eval(&f, wa)?;
                (x > 0.0).then_some(sb.eval(&f, wb)? / x)
            })?;
            let significant = significant(&d);
            let within_run = f.is_ratio();
            let direction = significant.then(|| better(&f, d.estimate));
            Some(Row {
                figure: f.label(),
                a: sa.interval(&f, ra.seed),
                b: sb.interval(&f, rb.seed),
                verdict: verdict(&d, direction, within_run),
                b_over_a: d,
                significant,
                within_run,
                direction,
            })
        })
        .collect();
    Comparison {
        a: names[0].to_owned(),
        b: names[1].to_owned(),
        figures,
    }
}

fn fmt(i: &Option<Interval>, us: bool) -> String {
    let s = if us { 1e-3 } else { 1.0 };
    i.map_or_else(
        || "-".into(),
        |i| {
            let d = if i.estimate * s >= 1000.0 { 0 } else { 2 };
            format!(
                "{:.d$} [{:.d$}, {:.d$}]",
                i.estimate * s,
                i.ci95[0] * s,
                i.ci95[1] * s
            )
        },
    )
}

/// The table of a comparison.
pub fn render(c: &Comparison) -> String {
    let mut o = format!(
        "A: {}\nB: {}\nestimate [95 % CI]; B/A significant when its interval excludes 1; within-run ratios marked *\n\n{:<58}{:>28}{:>28}{:>24}  verdict\n",
        c.a, c.b, "figure", "A", "B", "B/A"
    );
    for r in &c.figures {
        let us = r.figure.ends_with("[us]");
        let name = format!("{}{}", if r.within_run { "* " } else { "" }, r.figure);
        o += &format!(
            "{:<58}{:>28}{:>28}{:>24}  {}\n",
            name,
            fmt(&r.a, us),
            fmt(&r.b, us),
            fmt(&Some(r.b_over_a), false),
            match (r.direction, r.within_run) {
                (None, _) => "-".to_owned(),
                (Some(d), true) => d.to_owned(),
                (Some(d), false) => format!("{d}, or drift"),
            }
        );
    }
    let count = |within: bool| {
        let rows = c.figures.iter().filter(|r| r.within_run == within);
        (rows.clone().filter(|r| r.significant).count(), rows.count())
    };
    let (n, m) = count(true);
    let (k, j) = count(false);
    o += &format!(
        "\n* within-run ratios (the machine's drift between the runs cancels in them): {n} of {m} differ significantly\n\
         absolute figures: {k} of {j} moved beyond their runs' own scatter, by a change or by the machine's drift\n\
         between the runs: two separate runs cannot separate a change from drift (measure both with --vs)\n"
    );
    o
}

/// Runs `npd bench --compare A B`.
pub fn run(a: &Path, b: &Path, json: bool) -> Result<()> {
    let la = load(a)?;
    let lb = load(b)?;
    let c = compare(
        &la,
        &lb,
        [&a.display().to_string(), &b.display().to_string()],
    );
    if json {
        println!("{}", serde_json::to_string(&c)?);
    } else {
        print!("{}", render(&c));
    }
    Ok(())
}
