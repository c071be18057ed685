//! The summary of a run, made from what its processes wrote: the plant's
//! and controller's summaries, the log, the histograms, and the causes of
//! the misses from the machine samples.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::ExitStatus;

use anyhow::{Context, Result, bail};
use npd_analysis::causes::{self, MissCause, MissRecord};
use npd_nodes::controller::ControllerSummary;
use npd_nodes::plant::PlantSummary;
use npd_nodes::recorder::RecorderSummary;
use npd_protocol::RunId;
use npd_protocol::run_dir::{Process, RunDir};
use npd_report::report::{LatencyLine, MetricsReport};

use super::args::RunArgs;
use super::summary::{FaultKinds, Outcome, RunSummary};

pub fn summarise(
    args: &RunArgs,
    cfg: &npd_model::Config,
    run_id: &RunId,
    status: [ExitStatus; 3],
    machine: &npd_analysis::machine::SampleFile,
    controller_dead: &[(u64, u64)],
) -> Result<RunSummary> {
    let plant_summary: Option<PlantSummary> =
        read_json(&RunDir::new(&args.out).summary(Process::Plant));
    let plant_wrote_summary = plant_summary.is_some();
    let plant = plant_summary.unwrap_or_default();
    let Explanation {
        miss_causes,
        wakeup_causes,
        watchdog_trips_not_controllers,
        watchdog_trip_causes,
    } = explain_misses(args, cfg, &plant, machine, controller_dead)?;
    let controller: ControllerSummary =
        read_json(&RunDir::new(&args.out).summary(Process::Controller)).unwrap_or_default();
    let recorder: Option<RecorderSummary> =
        read_json(&RunDir::new(&args.out).summary(Process::Recorder));
    let mcap = RunDir::new(&args.out).log();
    if !mcap.exists() {
        bail!("the recorder wrote no log ({} is missing)", mcap.display());
    }
    let (log, steps) = crate::commands::stream_steps(&mcap, cfg)?;
    let metrics = MetricsReport::of_score(
        &mcap.display().to_string(),
        cfg.controller.law.kind(),
        &steps.score,
    );
    let latency = npd_protocol::names::hist::ALL
        .iter()
        .filter_map(|name| {
            let bytes = std::fs::read(RunDir::new(&args.out).hlog(name)).ok()?;
            LatencyLine::from_hlog(name, &bytes)
        })
        .collect();
    let (rss, growth) = rss_of(&plant, &controller, recorder.as_ref());
    Ok(RunSummary {
        run_id: run_id.to_string(),
        mode: cfg.runtime.mode.name().into(),
        mcap,
        // A plant that died wrote no summary: it ran at least the steps
        // its log holds (it said 0 of 5000 steps beside 2408 recorded).
        steps_run: if plant_wrote_summary {
            plant.steps_run
        } else {
            log.states
        },
        steps_planned: cfg.loop_.steps(),
        rate_hz: cfg.loop_.rate_hz,
        deadline_misses: plant.deadline_misses,
        miss_causes,
        late_wakeups: plant.late_wakeups.len() as u64 + plant.late_wakeups_not_kept,
        wakeup_causes,
        watchdog_trips_not_controllers,
        watchdog_trips_controllers: (plant.controller_lost_at.len() as u64)
            .saturating_sub(watchdog_trips_not_controllers),
        watchdog_trip_causes,
        outcome: Outcome::Ok,
        fault_kinds: FaultKinds::default(),
        notes: Vec::new(),
        torques_rejected: plant.torques_rejected,
        rejection_causes: [
            (
                "controller_bad_value".to_owned(),
                plant.rejected_not_finite + plant.rejected_absurd,
            ),
            ("controller_wrong_seq".to_owned(), plant.rejected_future_seq),
        ]
        .into_iter()
        .collect(),
        duplicate_answers: plant.duplicate_answers,
        recorded_steps: log.states,
        recorder_gaps: gaps(recorder.as_ref(), true),
        recorder_report_gaps: gaps(recorder.as_ref(), false),
        interrupted: plant.interrupted_by.is_some(),
        steps_per_second: if plant.loop_seconds > 0.0 {
            plant.steps_run as f64 / plant.loop_seconds
        } else {
            0.0
        },
        peak_rss_bytes: rss,
        rss_growth_bytes: growth,
        fifo: [plant.fifo, controller.fifo],
        metrics,
        latency,
        process_status: status.map(|s| s.code()),
        controller_lost_at: plant.controller_lost_at.clone(),
        controller_resumed_at: plant.controller_resumed_at.clone(),
        safe_action_steps: plant.safe_action_steps,
        controller_restarts: 0,
        controller_sampled_pids: Vec::new(),
        non_finite_at: plant.non_finite_at,
        recording_complete: log.states >= plant.steps_run
            && log.timings >= plant.steps_run
            && plant.recorder_drops == 0
            && recorder.as_ref().is_some_and(|r| r.gaps.is_empty()),
        faults: Vec::new(),
        controller_command: None,
    })
}

/// Writes `DIR/misses.json` as it serialises (no copy of it in memory).
fn write_misses(path: &Path, explained: &[causes::Explained]) -> Result<()> {
    use std::io::Write;
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    serde_json::to_writer_pretty(&mut w, explained)?;
    w.flush()?;
    Ok(())
}

/// Watchdog trips whose misses (the `watchdog_periods` consecutive ones
/// that tripped it) are all causes other than the controller's, and the
/// causes of those misses counted by name.
fn machine_trips(
    lost_at: &[u64],
    misses: &[MissRecord],
    cause: &[MissCause],
    w: u32,
) -> (u64, std::collections::BTreeMap<String, u64>) {
    let mut causes = std::collections::BTreeMap::new();
    let mut trips = 0;
    for &k in lost_at {
        let first = k.saturating_sub(u64::from(w) - 1);
        let trip: Vec<MissCause> = misses
            .iter()
            .zip(cause)
            .filter(|(m, _)| (first..=k).contains(&m.step))
            .map(|(_, c)| *c)
            .collect();
        if trip.len() as u64 == k - first + 1 && trip.iter().all(|c| !c.is_controllers()) {
            trips += 1;
            for c in trip {
                *causes.entry(c.name().to_owned()).or_insert(0) += 1;
            }
        }
    }
    (trips, causes)
}

/// The causes of the run's misses, late wake-ups and watchdog trips.
struct Explanation {
    miss_causes: BTreeMap<String, u64>,
    wakeup_causes: BTreeMap<String, u64>,
    watchdog_trips_not_controllers: u64,
    watchdog_trip_causes: BTreeMap<String, u64>,
}

/// Gives every miss and late wake-up its cause from the machine samples
/// around it, writes `misses.json`, and counts the causes.
fn explain_misses(
    args: &RunArgs,
    cfg: &npd_model::Config,
    plant: &PlantSummary,
    machine: &npd_analysis::machine::SampleFile,
    controller_dead: &[(u64, u64)],
) -> Result<Explanation> {
    let timing = causes::Timing {
        period_ns: (1e9 / cfg.loop_.rate_hz) as u64,
        budget_ns: (cfg.runtime.torque_deadline_fraction * 1e9 / cfg.loop_.rate_hz) as u64,
        steal_resolution_ns: 10_000_000,
        last_step: plant.steps_run.saturating_sub(1),
    };
    // Only the samples around the misses and late wake-ups, read in one
    // pass: the run's samples stay on disk whatever its length.
    let machine = causes::evidence(
        machine.samples(),
        &causes::windows(&plant.misses, &plant.late_wakeups, timing),
    );
    let machine = &machine[..];
    let mut explained = causes::explain(&plant.misses, machine, timing);
    causes::dead_controller(&mut explained, controller_dead, timing);
    let lockstep = cfg.runtime.mode == npd_model::config::Mode::Lockstep;
    if lockstep {
        causes::lockstep(&mut explained, timing);
    }
    let miss_cause: Vec<MissCause> = explained.iter().map(|e| e.cause).collect();
    // Every miss with its cause and evidence, for a user who doubts a verdict.
    let misses_json = RunDir::new(&args.out).misses();
    write_misses(&misses_json, &explained)
        .with_context(|| format!("writing {}", misses_json.display()))?;
    let mut miss_causes = causes::count(&miss_cause);
    if plant.misses_not_kept > 0 {
        miss_causes.insert("not_recorded".into(), plant.misses_not_kept);
    }
    let mut wakeup_causes = causes::count_wakeups(&causes::classify_wakeups(
        &plant.late_wakeups,
        machine,
        timing,
    ));
    if plant.late_wakeups_not_kept > 0 {
        wakeup_causes.insert("not_recorded".into(), plant.late_wakeups_not_kept);
    }
    let (watchdog_trips_not_controllers, watchdog_trip_causes) = machine_trips(
        &plant.controller_lost_at,
        &plant.misses,
        &miss_cause,
        if lockstep {
            1
        } else {
            cfg.runtime.watchdog_periods
        },
    );
    Ok(Explanation {
        miss_causes,
        wakeup_causes,
        watchdog_trips_not_controllers,
        watchdog_trip_causes,
    })
}

/// Peak RSS of each process, and its growth from the start of the loop.
fn rss_of(
    plant: &PlantSummary,
    controller: &ControllerSummary,
    recorder: Option<&RecorderSummary>,
) -> (BTreeMap<String, u64>, BTreeMap<String, u64>) {
    let mut growth = BTreeMap::new();
    for (name, peak, start) in [
        ("plant", plant.peak_rss_bytes, plant.start_rss_bytes),
        (
            "controller",
            controller.peak_rss_bytes,
            controller.start_rss_bytes,
        ),
        (
            "recorder",
            recorder.and_then(|r| r.peak_rss_bytes),
            recorder.and_then(|r| r.start_rss_bytes),
        ),
    ] {
        if let (Some(p), Some(s)) = (peak, start) {
            growth.insert(name.to_string(), p.saturating_sub(s));
        }
    }
    let mut rss = BTreeMap::new();
    if let Some(b) = plant.peak_rss_bytes {
        rss.insert("plant".into(), b);
    }
    if let Some(b) = controller.peak_rss_bytes {
        rss.insert("controller".into(), b);
    }
    if let Some(b) = recorder.and_then(|r| r.peak_rss_bytes) {
        rss.insert("recorder".into(), b);
    }
    (rss, growth)
}

/// How a child ended, in words.
pub fn describe(s: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (s.code(), s.signal()) {
        (Some(0), _) => "exited".into(),
        (Some(c), _) => format!("failed with status {c}"),
        (None, Some(sig)) => format!("was killed by signal {sig}"),
        _ => "ended".into(),
    }
}

pub(super) fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Option<T> {
    serde_json::from_slice(&std::fs::read(path).ok()?).ok()
}

/// Seqs the recorder missed: of states (steps missing from the log) or of
/// the other streams (step reports). A stall loses both for the same steps,
/// so they are not added.
fn gaps(recorder: Option<&npd_nodes::recorder::RecorderSummary>, states: bool) -> u64 {
    let of_states = |g: &&npd_nodes::recorder::GapOwned| {
        (g.topic == npd_nodes::recorder::STATE_STREAM) == states
    };
    recorder.map_or(0, |r| {
        r.gaps.iter().filter(of_states).map(|g| g.count).sum()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn misses(steps: std::ops::Range<u64>) -> Vec<MissRecord> {
        steps
            .map(|step| MissRecord {
                step,
                publish_mono_ns: step * 1_000_000,
                plant_late_ns: 0,
                answer: None,
                wrong_answers: 0,
                earlier_answers: 0,
            })
            .collect()
    }

    #[test]
    fn a_trip_is_the_machines_only_when_none_of_its_misses_is_the_controllers() {
        // Two trips with W = 3: at step 12 (misses 10-12) and at 22 (20-22).
        let m: Vec<MissRecord> = misses(10..13).into_iter().chain(misses(20..23)).collect();
        let machine = [
            MissCause::Machine,
            MissCause::Preempted,
            MissCause::StateLate,
        ];
        let mut c: Vec<MissCause> = machine.iter().chain(&machine).copied().collect();
        assert_eq!(machine_trips(&[12, 22], &m, &c, 3).0, 2);
        // One silent miss in the second trip makes it the controller's.
        c[4] = MissCause::ControllerSilent;
        assert_eq!(machine_trips(&[12, 22], &m, &c, 3).0, 1);
        // A miss before the W that tripped it does not count.
        assert_eq!(machine_trips(&[12], &m, &c, 2).0, 1);
        // A trip whose misses were not all kept is not exonerated.
        assert_eq!(machine_trips(&[30], &m, &c, 3).0, 0);
    }
}
