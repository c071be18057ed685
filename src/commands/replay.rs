//! `npd replay FILE.mcap --publish | --verify | --resim`: feed a log to other
//! processes, or prove that the recorded controller and plant still do what
//! they did.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use nalgebra::Vector2;
use npd_common::Config;
use npd_controller::Controller;
use npd_ipc::StopSignal;
use npd_ipc::rt::{mono_ns, sleep_until, wall_ns};
use npd_ipc::services::{self, LoopServices, RunId};
use npd_ipc::wire::{JointState, STATE_LAST, Torque};
use npd_plant::Plant;
use npd_recorder::log::RunLog;
use serde::Serialize;

use crate::sim::simulate;

/// Arguments of `npd replay`.
#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("action").required(true).args(["publish", "verify", "resim"])))]
pub struct ReplayArgs {
    /// A log written by `npd run`.
    pub log: PathBuf,
    /// Republish the recorded states and torques over iceoryx2.
    #[arg(long)]
    pub publish: bool,
    /// Re-run the recorded controller on the recorded states and compare its torques bit for bit.
    #[arg(long)]
    pub verify: bool,
    /// Re-run the whole closed loop from the recorded config and compare the trajectory.
    #[arg(long)]
    pub resim: bool,
    /// With --verify: re-run this config's controller instead and report how its torques differ.
    #[arg(long, value_name = "CONFIG", requires = "verify")]
    pub controller: Option<PathBuf>,
    /// With --publish: recorded timing scaled by 1/X (2 = twice as fast; 0 = as fast as possible).
    #[arg(long, default_value_t = 1.0, value_name = "X")]
    pub rate: f64,
    /// With --publish: start again at the end, until Ctrl-C.
    #[arg(long = "loop")]
    pub repeat: bool,
    /// With --publish: skip the steps before this simulated time, s.
    #[arg(long, default_value_t = 0.0, value_name = "S")]
    pub start: f64,
    /// With --publish: which topics (state, torque).
    #[arg(long, value_delimiter = ',', default_value = "state,torque", value_parser = ["state", "torque"])]
    pub topics: Vec<String>,
    /// With --publish: the run id whose services receive the messages.
    #[arg(long, default_value = "replay")]
    pub run_id: String,
    /// With --publish: wait this long for a subscriber on each topic, s.
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    pub wait: f64,
    /// With --publish: stay this long after the last message, s. The messages live in the
    /// publisher's shared memory: a consumer stalled when the replay ends reads them only while
    /// it is there.
    #[arg(long, default_value_t = 1.0, value_name = "S")]
    pub linger: f64,
    /// Print the result as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Runs `npd replay`; returns the exit status.
pub fn run(args: &ReplayArgs) -> Result<u8> {
    let (log, cfg) = super::open_log(&args.log)?;
    if let Some(note) = super::recovery_note(&log) {
        eprintln!("npd replay: note: {note}");
    }
    if args.publish {
        publish(args, &log)
    } else if args.verify {
        match &args.controller {
            None => verify(args, &log, &cfg),
            Some(other) => compare_controller(args, &log, other),
        }
    } else {
        resim(args, &log, &cfg)
    }
}

fn bits(v: [f64; 2]) -> [u64; 2] {
    v.map(f64::to_bits)
}

fn state_map(log: &RunLog) -> std::collections::HashMap<u64, &npd_recorder::log::StateRecord> {
    log.states.iter().map(|s| (s.seq, s)).collect()
}

#[derive(Debug, Serialize)]
struct VerifyResult {
    log: PathBuf,
    compared: usize,
    /// Steps that applied an older torque held through a deadline miss
    /// (compared with the state that torque answered).
    held: usize,
    /// Steps under the plant's safe action: no controller torque to compare.
    safe_action: usize,
    agree: bool,
    first_difference: Option<Difference>,
}

#[derive(Debug, Serialize)]
struct Difference {
    seq: u64,
    recorded: [f64; 2],
    recomputed: [f64; 2],
}

/// The command line of the external controller that produced the log, if
/// one did (`npd run --controller-cmd` or `kind = "external"`).
fn external_controller(log: &RunLog) -> Option<&str> {
    log.metadata.get("controller_command").map(String::as_str)
}

fn verify(args: &ReplayArgs, log: &RunLog, cfg: &Config) -> Result<u8> {
    if let Some(cmd) = external_controller(log) {
        eprintln!(
            "npd replay --verify: {}: this run's controller was an external program ({cmd}); npd cannot re-run it. Compare a built-in law with --verify --controller CONFIG, or the plant with --resim",
            args.log.display()
        );
        return Ok(2);
    }
    let controller = Controller::from_config(cfg)?;
    let states = state_map(log);
    let mut compared = 0;
    let mut held = 0;
    let mut safe_action = 0;
    let mut first = None;
    for t in &log.torques {
        // The command applied in step k answers state `command_seq` (k itself
        // unless the torque of k missed its deadline and an older one was held).
        let Some(c) = t.command_seq else {
            safe_action += 1;
            continue;
        };
        if c != t.seq {
            held += 1;
        }
        let Some(s) = states.get(&c) else { continue };
        let out = controller.compute(&Vector2::from(s.q), &Vector2::from(s.dq));
        let recomputed: [f64; 2] = out.tau_cmd.into();
        compared += 1;
        if bits(recomputed) != bits(t.tau_cmd) {
            first = Some(Difference {
                seq: t.seq,
                recorded: t.tau_cmd,
                recomputed,
            });
            break;
        }
    }
    if compared == 0 {
        bail!(
            "{}: no torque in the log answers a recorded state",
            args.log.display()
        );
    }
    let r = VerifyResult {
        log: args.log.clone(),
        compared,
        held,
        safe_action,
        agree: first.is_none(),
        first_difference: first,
    };
    if args.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        match &r.first_difference {
            None => println!(
                "verified: all {} controller torques in the log equal the {} controller's, bit for bit ({} of them held through a deadline miss, compared with the state they answered; {} steps under the safe action had no controller torque)",
                r.compared,
                cfg.controller.law.kind().to_uppercase(),
                r.held,
                r.safe_action
            ),
            Some(d) => println!(
                "MISMATCH at step {}: recorded tau_cmd = [{:e}, {:e}], the controller gives [{:e}, {:e}]",
                d.seq, d.recorded[0], d.recorded[1], d.recomputed[0], d.recomputed[1]
            ),
        }
    }
    Ok(if r.agree { 0 } else { 1 })
}

#[derive(Debug, Serialize)]
struct ControllerComparison {
    log: PathBuf,
    controller_config: PathBuf,
    controller: String,
    steps: usize,
    steps_differing: usize,
    max_abs_difference_nm: [f64; 2],
    rms_difference_nm: [f64; 2],
}

fn compare_controller(args: &ReplayArgs, log: &RunLog, other: &std::path::Path) -> Result<u8> {
    let ocfg = super::load_config(other)?;
    super::require_builtin_law(&ocfg, other, "npd replay --verify --controller")?;
    let controller = Controller::from_config(&ocfg)?;
    let states = state_map(log);
    let mut r = ControllerComparison {
        log: args.log.clone(),
        controller_config: other.to_owned(),
        controller: ocfg.controller.law.kind().into(),
        steps: 0,
        steps_differing: 0,
        max_abs_difference_nm: [0.0; 2],
        rms_difference_nm: [0.0; 2],
    };
    let mut sq = [0.0; 2];
    for t in &log.torques {
        let Some(s) = t.command_seq.and_then(|c| states.get(&c)) else {
            continue;
        };
        let out: [f64; 2] = controller
            .compute(&Vector2::from(s.q), &Vector2::from(s.dq))
            .tau_cmd
            .into();
        r.steps += 1;
        if bits(out) != bits(t.tau_cmd) {
            r.steps_differing += 1;
        }
        for j in 0..2 {
            let d = out[j] - t.tau_cmd[j];
            r.max_abs_difference_nm[j] = r.max_abs_difference_nm[j].max(d.abs());
            sq[j] += d * d;
        }
    }
    for j in 0..2 {
        r.rms_difference_nm[j] = (sq[j] / r.steps.max(1) as f64).sqrt();
    }
    if args.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        println!(
            "{} controller of {} on the {} recorded states: {} torques differ from the log",
            r.controller.to_uppercase(),
            other.display(),
            r.steps,
            r.steps_differing
        );
        for j in 0..2 {
            println!(
                "joint {}: max |difference| {:.4} N m, RMS {:.4} N m",
                j + 1,
                r.max_abs_difference_nm[j],
                r.rms_difference_nm[j]
            );
        }
    }
    Ok(0)
}

#[derive(Debug, Serialize)]
struct ResimResult {
    log: PathBuf,
    steps: usize,
    deadline_misses_in_log: usize,
    plant_reproduces_log: bool,
    plant_first_difference: Option<u64>,
    closed_loop_identical: bool,
    closed_loop_first_difference: Option<u64>,
    /// What the log says of the first differing step.
    closed_loop_first_difference_cause: Option<&'static str>,
    max_abs_q_difference_rad: f64,
    /// Why the closed loop was not compared (an external controller ran).
    #[serde(skip_serializing_if = "Option::is_none")]
    closed_loop_not_compared: Option<String>,
}

/// Why step `k` of the log need not equal `npd sim`, from its timing record.
fn difference_cause(log: &RunLog, k: u64) -> &'static str {
    match log.timings.iter().find(|t| t.seq == k) {
        Some(t) if t.safe_action => {
            "applied the plant's safe action (a torque was rejected or the controller was lost)"
        }
        Some(t) if t.deadline_miss => "missed its deadline: the plant held an older torque",
        Some(_) => {
            "applied the controller's answer to its own state: the controller differs from npd sim's"
        }
        None => "has no timing record",
    }
}

fn resim(args: &ReplayArgs, log: &RunLog, cfg: &Config) -> Result<u8> {
    let recorded = log.trajectory(cfg);
    // An external controller cannot be re-run: only the plant is checked.
    let external = external_controller(log)
        .map(|c| format!("the controller was an external program ({c}), which npd cannot re-run"));
    let sim = match external {
        Some(_) => npd_common::Trajectory {
            steps: Vec::new(),
            ..recorded.clone()
        },
        None => simulate(cfg).context("re-simulating the recorded config")?,
    };
    let misses = log.timings.iter().filter(|t| t.deadline_miss).count();
    // Open loop: the plant fed the recorded commands must give the recorded states.
    let mut plant = Plant::from_config(cfg);
    let mut plant_diff = None;
    for s in &recorded.steps {
        if bits(plant.q().into()) != bits(s.q) || bits(plant.dq().into()) != bits(s.dq) {
            plant_diff = Some(s.k);
            break;
        }
        plant.step(&Vector2::from(s.tau_cmd));
    }
    // Closed loop: `npd sim` of the same config.
    let mut loop_diff = None;
    let mut max_dq = 0.0_f64;
    for (a, b) in recorded.steps.iter().zip(&sim.steps) {
        if loop_diff.is_none() && (bits(a.q) != bits(b.q) || bits(a.tau_cmd) != bits(b.tau_cmd)) {
            loop_diff = Some(a.k);
        }
        for j in 0..2 {
            max_dq = max_dq.max((a.q[j] - b.q[j]).abs());
        }
    }
    if recorded.steps.len() != sim.steps.len() && loop_diff.is_none() && external.is_none() {
        loop_diff = Some(recorded.steps.len().min(sim.steps.len()) as u64);
    }
    let loop_compared = external.is_none();
    let r = ResimResult {
        log: args.log.clone(),
        steps: recorded.steps.len(),
        deadline_misses_in_log: misses,
        plant_reproduces_log: plant_diff.is_none(),
        plant_first_difference: plant_diff,
        closed_loop_identical: loop_diff.is_none() && external.is_none(),
        closed_loop_first_difference: loop_diff,
        closed_loop_first_difference_cause: loop_diff.map(|k| difference_cause(log, k)),
        max_abs_q_difference_rad: max_dq,
        closed_loop_not_compared: external,
    };
    if args.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        match r.plant_first_difference {
            None => println!(
                "plant: the recorded commands, re-integrated, give the recorded states bit for bit ({} steps)",
                r.steps
            ),
            Some(k) => println!("plant: the re-integrated state differs from the log at step {k}"),
        }
        match r.closed_loop_first_difference {
            None if r.closed_loop_not_compared.is_some() => println!(
                "closed loop: not compared: {}",
                r.closed_loop_not_compared.as_deref().unwrap_or_default()
            ),
            None => {
                println!("closed loop: npd sim of the recorded config equals the log bit for bit")
            }
            Some(k) => println!(
                "closed loop: npd sim differs from the log from step {k} on (max |q - q_sim| {:.3e} rad): step {k} {}; the log has {} deadline misses",
                r.max_abs_q_difference_rad,
                r.closed_loop_first_difference_cause.unwrap_or("differs"),
                r.deadline_misses_in_log
            ),
        }
    }
    Ok(
        if r.plant_reproduces_log && (r.closed_loop_identical || !loop_compared) {
            0
        } else {
            1
        },
    )
}

fn publish(args: &ReplayArgs, log: &RunLog) -> Result<u8> {
    if !(args.rate.is_finite() && args.rate >= 0.0) {
        bail!("--rate must be 0 or a positive number, got {}", args.rate);
    }
    if !(args.linger.is_finite() && args.linger >= 0.0) {
        bail!(
            "--linger must be 0 or a positive number of s, got {}",
            args.linger
        );
    }
    let run = RunId::new(&args.run_id)?;
    npd_ipc::quiet_iceoryx();
    let stop = StopSignal::install().context("installing signal handlers")?;
    let result = publish_into(args, log, &run, &stop);
    services::leave_run(&run);
    result
}

fn publish_into(args: &ReplayArgs, log: &RunLog, run: &RunId, stop: &StopSignal) -> Result<u8> {
    let node = services::create_node(run, "replay")?;
    let s = LoopServices::open(&node, run)?;
    let want_state = args.topics.iter().any(|t| t == "state");
    let want_torque = args.topics.iter().any(|t| t == "torque");
    // A consumer that keeps up gets every message: publishers wait for room.
    let patience = Duration::from_secs(1);
    let state_pub = want_state
        .then(|| services::publisher(&s.state, patience))
        .transpose()
        .context("another process already publishes states for this run id")?;
    let torque_pub = want_torque
        .then(|| services::publisher(&s.torque, patience))
        .transpose()
        .context("another process already publishes torques for this run id")?;
    let notifier = s
        .state_ready
        .notifier_builder()
        .create()
        .map_err(|e| anyhow::anyhow!("state_ready notifier: {e:?}"))?;

    let deadline = mono_ns() + (args.wait * 1e9) as u64;
    loop {
        let ready = (!want_state || services::subscribers_of(&s.state) > 0)
            && (!want_torque || services::subscribers_of(&s.torque) > 0);
        if ready {
            break;
        }
        if stop.raised() {
            return Ok(crate::commands::run::EXIT_INTERRUPTED);
        }
        if mono_ns() > deadline {
            bail!(
                "no subscriber on npd/{run}/{} within {} s",
                if want_state { "state" } else { "torque" },
                args.wait
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    }

    let torques: std::collections::HashMap<u64, &npd_recorder::log::TorqueRecord> =
        log.torques.iter().map(|t| (t.seq, t)).collect();
    let first = log
        .states
        .iter()
        .position(|s| s.t >= args.start)
        .unwrap_or(log.states.len());
    let steps = &log.states[first..];
    let times = &log.state_log_times[first..];
    let bar = indicatif::ProgressBar::new(steps.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} steps {elapsed_precise} {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut sent = 0u64;
    'outer: loop {
        let t0 = mono_ns();
        let base = times.first().copied().unwrap_or(0);
        for (i, st) in steps.iter().enumerate() {
            if stop.raised() {
                break 'outer;
            }
            if args.rate > 0.0 {
                let offset = (times[i].saturating_sub(base) as f64 / args.rate) as u64;
                sleep_until(t0 + offset, || stop.raised());
            }
            let last = i + 1 == steps.len() && !args.repeat;
            if let Some(p) = &state_pub {
                p.send_copy(JointState {
                    seq: st.seq,
                    t: st.t,
                    q: st.q,
                    dq: st.dq,
                    publish_mono_ns: mono_ns(),
                    publish_wall_ns: wall_ns(),
                    flags: if last { STATE_LAST } else { 0 },
                    _pad: 0,
                })
                .map_err(|e| anyhow::anyhow!("publishing a state: {e:?}"))?;
                let _ = notifier.notify();
            }
            if let (Some(p), Some(t)) = (&torque_pub, torques.get(&st.seq)) {
                p.send_copy(Torque {
                    seq: t.seq,
                    tau_cmd: t.tau_cmd,
                    kp: t.kp.unwrap_or_default(),
                    kd: t.kd.unwrap_or_default(),
                    e: t.e.unwrap_or_default(),
                    publish_mono_ns: mono_ns(),
                    ..Torque::default()
                })
                .map_err(|e| anyhow::anyhow!("publishing a torque: {e:?}"))?;
            }
            sent += 1;
            bar.inc(1);
        }
        if !args.repeat {
            break;
        }
        bar.reset();
    }
    bar.finish_and_clear();
    // A consumer that was stalled at the end still finds the messages: they
    // are gone with this process's shared memory.
    sleep_until(mono_ns() + (args.linger * 1e9) as u64, || stop.raised());
    if args.json {
        println!(
            "{}",
            serde_json::json!({ "published_steps": sent, "run_id": run.to_string() })
        );
    } else {
        println!(
            "published {sent} steps to npd/{run}/{{{}}}",
            args.topics.join(",")
        );
    }
    Ok(if stop.raised() {
        crate::commands::run::EXIT_INTERRUPTED
    } else {
        0
    })
}
