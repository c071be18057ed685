//! The text of `npd bench`: the merged distributions, each mechanism's
//! ratios with their intervals and verdicts, the lockstep rates, and the
//! causes of the loop's deadline misses.

use std::collections::BTreeMap;
use std::path::Path;

use super::judged::Judged;
use super::results::BenchReport;
use npd_report::report::{percentile_header, percentile_row};

fn est(j: &Option<Judged>, d: usize) -> String {
    j.as_ref().map_or_else(
        || "-".into(),
        |j| format!("{:.d$} [{:.d$}, {:.d$}]", j.estimate, j.ci95[0], j.ci95[1]),
    )
}

fn causes(c: &BTreeMap<String, u64>) -> String {
    if c.values().all(|&v| v == 0) {
        return "none".into();
    }
    c.iter()
        .filter(|(_, v)| **v > 0)
        .map(|(k, v)| format!("{k} {v}"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn yes(ok: bool) -> &'static str {
    if ok { "met" } else { "NOT met" }
}

/// The heads of the four ratio columns.
const RATIO_HEADS: [&str; 4] = [
    "wake late p50",
    "wake late p99",
    "round trip p50",
    "round trip p99",
];

/// A row of the ratio tables, without its line end: the mechanism and four
/// cells.
fn ratios_row(wake: &str, cells: [String; 4]) -> String {
    let [a, b, c, d] = cells;
    format!("{wake:<17}{a:>22}{b:>22}{c:>22}{d:>22}")
}

/// The table `npd bench` prints.
pub fn render(r: &BenchReport, out: &Path) -> String {
    let mut o = distributions(r);
    o += &ratios(r);
    o += &live(r);
    o += &verdicts(r);
    if let Some(vs) = &r.vs {
        o += "\n";
        o += &super::vs::render(vs);
    }
    o += &miss_causes(r);
    o += &limits(r);
    o += &targets(r);
    o += &format!(
        "\nmethod: docs/bench.md\nfiles: {0}/bench.json, {0}/hgrm/*.hgrm, {0}/percentiles.png, runs in {0}/loop-*/round-*/ and {0}/lockstep-*/round-*/\n",
        out.display()
    );
    o
}

/// The heading and the merged distributions, with their misses.
fn distributions(r: &BenchReport) -> String {
    let mut o = format!(
        "npd bench on {}: {} Hz, {} s per measurement in {} interleaved rounds (seed {}), load {}, SCHED_FIFO {}\ncontroller in the loop runs: {}\n\n{}{:>7}\n",
        r.machine,
        r.rate_hz,
        r.duration_s,
        r.rounds,
        r.seed,
        r.load,
        r.fifo,
        r.controller,
        percentile_header("latency [us], all rounds merged", 40, true),
        "miss"
    );
    for m in &r.measurements {
        o += &format!(
            "{}{:>7}\n",
            percentile_row(&m.name, 40, &m.p, true),
            m.deadline_misses
        );
    }
    o
}

/// Each mechanism's loop / baseline ratios, its lockstep rate and CPU use.
fn ratios(r: &BenchReport) -> String {
    let mut o = String::new();
    let f = |x: Option<f64>| x.map_or_else(|| "-".into(), |v| format!("{v:.1}"));
    o += "\nloop / baseline, estimate [95 % CI] over rounds\n";
    o += &ratios_row("wake", RATIO_HEADS.map(String::from));
    o += "\n";
    for m in &r.mechanisms {
        o += &ratios_row(
            &m.wake,
            [
                &m.wake_late_p50_ratio,
                &m.wake_late_p99_ratio,
                &m.round_trip_p50_ratio,
                &m.round_trip_p99_ratio,
            ]
            .map(|j| est(j, 2)),
        );
        o += "\n";
    }
    o += &format!(
        "\n{:<17}{:>28}{:>14}{:>14}\n",
        "wake", "lockstep [steps/s]", "IPC CPU [%]", "loop CPU [%]"
    );
    for m in &r.mechanisms {
        o += &format!(
            "{:<17}{:>28}{:>14}{:>14}\n",
            m.wake,
            est(&m.lockstep_steps_per_second, 0),
            f(m.ipc_cpu_pct),
            f(m.loop_cpu_pct),
        );
    }
    o
}

/// With `--live`: the loop with a viewer over the loop without.
fn live(r: &BenchReport) -> String {
    let mut o = String::new();
    if r.mechanisms.iter().any(|m| m.live.is_some()) {
        o += "\nloop --live / loop, estimate [95 % CI] over rounds (a viewer subscribed to every topic)\n";
        o += &ratios_row("wake", RATIO_HEADS.map(String::from));
        o += &format!("{:>16}{:>12}\n", "misses live/not", "messages");
        for m in &r.mechanisms {
            if let Some(l) = &m.live {
                o += &ratios_row(
                    &m.wake,
                    [
                        &l.wake_late_p50_ratio,
                        &l.wake_late_p99_ratio,
                        &l.round_trip_p50_ratio,
                        &l.round_trip_p99_ratio,
                    ]
                    .map(|j| est(j, 2)),
                );
                o += &format!(
                    "{:>16}{:>12}\n",
                    format!("{}/{}", l.deadline_misses, l.plain_deadline_misses),
                    l.viewer_messages,
                );
            }
        }
    }
    o
}

/// Every ratio's verdict in words.
fn verdicts(r: &BenchReport) -> String {
    let mut o = String::new();
    o += "\nverdicts (an interval containing 1: no measurable difference)\n";
    for m in &r.mechanisms {
        for (name, j) in [
            ("wake late p50", &m.wake_late_p50_ratio),
            ("wake late p99", &m.wake_late_p99_ratio),
            ("round trip p50", &m.round_trip_p50_ratio),
            ("round trip p99", &m.round_trip_p99_ratio),
        ] {
            if let Some(j) = j {
                o += &format!("  {:<17}{:<16}{}\n", m.wake, name, j.verdict);
            }
        }
        if let Some(l) = &m.live {
            for (name, j) in [
                ("live: wake p99", &l.wake_late_p99_ratio),
                ("live: rtt p99", &l.round_trip_p99_ratio),
            ] {
                if let Some(j) = j {
                    o += &format!("  {:<17}{:<16}{}\n", m.wake, name, j.verdict);
                }
            }
        }
    }
    o
}

/// The causes of the deadline misses, per mechanism.
fn miss_causes(r: &BenchReport) -> String {
    let mut o = String::new();
    o += "\ncauses of the deadline misses, all rounds\n";
    for m in &r.mechanisms {
        o += &format!("  {:<17}realtime: {}", m.wake, causes(&m.miss_causes));
        o += &format!("; IPC baseline: {}", causes(&m.ipc_miss_causes));
        if m.lockstep_miss_causes.values().any(|&v| v > 0) {
            o += &format!("; lockstep: {}", causes(&m.lockstep_miss_causes));
        }
        o += "\n";
    }
    o
}

/// Where the limits are: the loop against its parts.
fn limits(r: &BenchReport) -> String {
    let mut o = String::new();
    o += "\nwhere the limits are (medians; compute and physics p50 / p99.9)\n";
    let j = |x: &Option<Judged>| x.as_ref().map_or_else(|| "-".into(), |j| j.verdict.clone());
    let pair =
        |x: Option<[f64; 2]>| x.map_or_else(|| "-".into(), |[a, b]| format!("{a:.1} / {b:.1} us"));
    for m in &r.mechanisms {
        let l = &m.limits;
        o += &format!(
            "  {:<17}wake-up over timer: {}\n  {:<17}round trip over 2 one-way hops + compute: {}\n  {:<17}compute {}, physics {}\n",
            m.wake,
            j(&l.wake_late_p50_over_timer_us),
            "",
            j(&l.round_trip_p50_over_hops_and_compute_us),
            "",
            pair(l.compute_us),
            pair(l.physics_us),
        );
        if let (Some(s), Some(f)) = (l.lockstep_us_per_step, l.lockstep_reference_us_per_step) {
            o += &format!(
                "  {:<17}lockstep {s:.1} us/step; beside the paced loop's IPC round trip + physics {f:.1} us\n",
                ""
            );
        }
    }
    o
}

/// The targets of issue 11, met or not.
fn targets(r: &BenchReport) -> String {
    let mut o = String::new();
    o += "\ntargets (issue 11, checked here, not in tests)\n";
    for m in &r.mechanisms {
        if let Some(x) = &m.wake_late_p99_ratio {
            o += &format!(
                "  {:<17}wake late p99 ratio <= 1.25: {}\n",
                m.wake,
                yes(x.estimate <= 1.25)
            );
        }
        if let Some(x) = &m.round_trip_p50_ratio {
            o += &format!(
                "  {:<17}round trip p50 ratio <= 1.5: {}\n",
                m.wake,
                yes(x.estimate <= 1.5)
            );
        }
        if m.wake == "spin" {
            if let Some(x) = &m.limits.round_trip_p50_over_hops_and_compute_us {
                o += &format!(
                    "  {:<17}round trip p50 within 2 us of 2 hops + compute: {}\n",
                    m.wake,
                    yes(x.estimate <= 2.0)
                );
            }
            if let Some(x) = &m.lockstep_steps_per_second {
                o += &format!(
                    "  {:<17}lockstep >= 200,000 steps/s: {}\n",
                    m.wake,
                    yes(x.estimate >= 200_000.0)
                );
            }
        }
    }
    o
}
