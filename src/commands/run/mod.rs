//! `npd run CONFIG [--mode realtime|lockstep] [--duration S] [--out DIR] [--json]`:
//! the three-process loop, launched from one config.
//!
//! Starts recorder, controller and plant as separate processes of this
//! binary (`npd recorder|controller|plant`, the same code as the standalone
//! `recorder`, `controller` and `plant` binaries), waits for them, removes
//! the run's shared-memory files, and summarises from what was recorded.

use anyhow::{Context, Result};
use npd_nodes::args::ProcessArgs;
use npd_protocol::services::{self, RunId};
use npd_realtime::StopSignal;

mod args;
mod children;
mod render;
mod summarise;
mod summary;
mod supervise;
mod verdict;

pub use args::{RunArgs, parse_live_rate};
pub use summary::{FaultKinds, Outcome, RunSummary};

use children::OutDirLock;
pub use children::{ExternalController, find_program, group_members, split_command};
use render::render;
use summarise::summarise;
use supervise::Supervisor;
use verdict::{Findings, RunFacts};

/// Runs `npd run`; returns the exit status to use.
pub fn run(args: &RunArgs) -> Result<u8> {
    let (summary, code) = launch(args)?;
    if args.json {
        println!("{}", serde_json::to_string(&summary)?);
    } else {
        print!("{}", render(&summary));
    }
    Ok(code)
}

/// Runs the three processes of one loop and summarises it, printing
/// nothing on stdout; returns the summary and the exit status.
pub fn launch(args: &RunArgs) -> Result<(RunSummary, u8)> {
    let (run_id, pargs) = process_args(args)?;
    refuse_a_run_id_in_use(&run_id)?;
    // Bad input is reported here, before any process starts.
    let (cfg, _) = pargs.settings()?;
    super::create_dir(&args.out)?;
    let _out_lock = OutDirLock::take(&args.out)?;
    let external = ExternalController::from_args(args, &cfg, &run_id)?;
    supervise::clear_run_dir(&args.out);
    let cleaned = services::remove_stale_runs();
    if !cleaned.is_empty() && !args.json {
        eprintln!(
            "npd run: removed the shared memory of {} crashed earlier run(s)",
            cleaned.len()
        );
    }
    let stop = StopSignal::install().context("installing signal handlers")?;
    let mut sup = Supervisor::start(args, &cfg, (run_id.clone(), pargs), external, stop)?;
    let (plant_status, machine) = sup.watch(&cfg)?;
    let status = sup.wind_down(plant_status)?;
    let mut summary = summarise(args, &cfg, &run_id, status, &machine, &sup.controller_dead)?;
    summary.controller_restarts = sup.restarts;
    sup.sampled_pids.dedup();
    summary.controller_sampled_pids = std::mem::take(&mut sup.sampled_pids);
    if let Some(e) = &sup.external {
        summary.fifo[1] = e.fifo.get();
    }
    summary.controller_command = sup.external.take().map(|e| e.command);
    if sup.controller_failed {
        // A dead controller's silence is its own, whatever the machine did.
        summary.watchdog_trips_not_controllers = 0;
        summary.watchdog_trip_causes.clear();
        summary.watchdog_trips_controllers = summary.controller_lost_at.len() as u64;
    }
    let interrupted = sup.stop.raised();
    if sup.stopped_at_start {
        // The plant's and the recorder's signal was the supervisor's own.
        summary.interrupted = false;
    }
    let code = conclude(
        &mut summary,
        std::mem::take(&mut sup.found),
        (interrupted, sup.stopped_at_start),
        status,
    );
    Ok((summary, code))
}

/// A run whose id has live nodes is another run's: joining it would record
/// that run's steps into this run's log (exit 2). Processes are not looked
/// at: `timeout`, `strace` or a script holding `--run-id ID` on its command
/// line is no run.
fn refuse_a_run_id_in_use(run: &RunId) -> Result<()> {
    let nodes = services::alive_nodes(run).unwrap_or(0);
    if nodes > 0 {
        return Err(npd_model::ConfigError::Invalid {
            path: "--run-id".into(),
            field: run.to_string(),
            message: format!(
                "run {run} is in use ({nodes} live iceoryx2 nodes): give another --run-id, or none for a unique one"
            ),
        }
        .into());
    }
    Ok(())
}

/// The run's id and the arguments of its three processes.
fn process_args(args: &RunArgs) -> Result<(RunId, ProcessArgs)> {
    let run_id = match &args.run_id {
        Some(id) => RunId::new(id).map_err(npd_nodes::args::ArgsError::from)?,
        None => RunId::unique(),
    };
    let pargs = ProcessArgs {
        config: args.config.clone(),
        run_id: run_id.to_string(),
        mode: args.mode,
        duration: args.duration,
        wake: args.wake,
        rate: args.rate,
        out: args.out.clone(),
        allow_fault_injection: args.allow_fault_injection,
    };
    Ok((run_id, pargs))
}

/// The outcome, the fault kinds, the FAULT lines and notes of a summarised
/// run; returns its exit status.
fn conclude(
    summary: &mut RunSummary,
    mut found: Findings,
    (interrupted, stopped_at_start): (bool, bool),
    [plant, controller, recorder]: supervise::Statuses,
) -> u8 {
    summary.interrupted |= interrupted;
    found.judge(summary);
    let facts = RunFacts {
        interrupted: summary.interrupted,
        // Stopped before the loop ran (its controller never joined): the
        // plant's clean exit is no run.
        plant_ok: plant.success() && !stopped_at_start,
        unstable: summary.non_finite_at.is_some(),
        recording_complete: summary.recording_complete && recorder.success(),
        controller_fault: summary.watchdog_trips_controllers > 0 || summary.torques_rejected > 0,
        processes_ok: plant.success() && controller.success() && recorder.success(),
        mostly_safe_action: 2 * summary.safe_action_steps > summary.steps_run,
    };
    summary.outcome = facts.outcome();
    summary.fault_kinds = FaultKinds {
        controller: !found.controller.is_empty(),
        recording_incomplete: !facts.recording_complete,
        unstable: facts.unstable,
        plant_failed: !plant.success() && !facts.unstable,
        mostly_safe_action: facts.mostly_safe_action,
    };
    (summary.faults, summary.notes) = found.lines(summary);
    summary.outcome.exit_status()
}
