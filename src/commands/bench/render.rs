//! The text of `npd bench`: the merged distributions, each mechanism's
//! ratios with their intervals and verdicts, the lockstep rates, and the
//! causes of the loop's deadline misses.

use std::collections::BTreeMap;
use std::path::Path;

use super::{BenchReport, Judged};
use crate::report::{percentile_header, percentile_row};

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

/// The table `npd bench` prints.
pub fn render(r: &BenchReport, out: &Path) -> String {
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
    let f = |x: Option<f64>| x.map_or_else(|| "-".into(), |v| format!("{v:.1}"));
    o += &format!(
        "\nloop / baseline, estimate [95 % CI] over rounds\n{:<17}{:>22}{:>22}{:>22}{:>22}\n",
        "wake", "wake late p50", "wake late p99", "round trip p50", "round trip p99"
    );
    for m in &r.mechanisms {
        o += &format!(
            "{:<17}{:>22}{:>22}{:>22}{:>22}\n",
            m.wake,
            est(&m.wake_late_p50_ratio, 2),
            est(&m.wake_late_p99_ratio, 2),
            est(&m.round_trip_p50_ratio, 2),
            est(&m.round_trip_p99_ratio, 2),
        );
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
    }
    o += "\ncauses of the loop's deadline misses, all rounds\n";
    for m in &r.mechanisms {
        o += &format!("  {:<17}realtime: {}", m.wake, causes(&m.miss_causes));
        if m.lockstep_miss_causes.values().any(|&v| v > 0) {
            o += &format!("; lockstep: {}", causes(&m.lockstep_miss_causes));
        }
        o += "\n";
    }
    o += &format!(
        "\ntargets: wake p99 ratio <= 1.25, round trip p50 ratio <= 1.5 (docs/bench.md)\nfiles: {0}/bench.json, {0}/hgrm/*.hgrm, {0}/percentiles.png, runs in {0}/loop-*/round-*/ and {0}/lockstep-*/round-*/\n",
        out.display()
    );
    o
}
