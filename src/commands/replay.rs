//! `npd replay FILE.mcap --publish | --verify | --resim`: feed a log to other
//! processes, or prove that the recorded controller and plant still do what
//! they did.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use npd_control::Controller;
use npd_log::format::meta;
use npd_log::join::{SeqJoin, StepJoin};
use npd_log::read::{LogOverview, LogReader, Message};
use npd_log::records::{StateRecord, TorqueRecord};
use npd_model::JointVec;
use npd_model::StepRecord;
use npd_plant::ArmPlant;
use npd_protocol::services::{self, LoopServices, RunId};
use npd_protocol::wire::{JointState, STATE_LAST, Torque};
use npd_realtime::StopSignal;
use npd_realtime::rt::{mono_ns, sleep_until, wall_ns};
use serde::Serialize;

use super::LogConsumer;
use npd_sim::ClosedLoop;

/// A topic `npd replay --publish` can publish.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Topic {
    /// The plant's joint states.
    State,
    /// The controller's torques.
    Torque,
}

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
    #[arg(long, default_value_t = 1.0, value_name = "X", value_parser = non_negative)]
    pub rate: f64,
    /// With --publish: start again at the end, until Ctrl-C.
    #[arg(long = "loop")]
    pub repeat: bool,
    /// With --publish: skip the steps before this simulated time, s.
    #[arg(long, default_value_t = 0.0, value_name = "S", value_parser = non_negative)]
    pub start: f64,
    /// With --publish: which topics (state, torque).
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "state,torque"
    )]
    pub topics: Vec<Topic>,
    /// With --publish: the run id whose services receive the messages.
    #[arg(long, default_value = "replay", value_parser = run_id)]
    pub run_id: String,
    /// With --publish: wait this long for a subscriber on each topic, s.
    #[arg(long, default_value_t = 10.0, value_name = "S", value_parser = seconds)]
    pub wait: f64,
    /// With --publish: stay this long after the last message, s. The messages live in the
    /// publisher's shared memory: a consumer stalled when the replay ends reads them only while
    /// it is there.
    #[arg(long, default_value_t = 1.0, value_name = "S", value_parser = seconds)]
    pub linger: f64,
    /// Print the result as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Runs `npd replay`; returns the exit status.
pub fn run(args: &ReplayArgs) -> Result<u8> {
    if args.publish {
        publish(args)
    } else if args.verify {
        match &args.controller {
            None => verify(args),
            Some(other) => compare_controller(args, other),
        }
    } else {
        resim(args)
    }
}

fn note_recovery(log: &LogOverview) {
    if let Some(note) = super::recovery_note(log) {
        eprintln!("npd replay: note: {note}");
    }
}

/// True when `a` and `b` hold the same numbers, bit for bit.
fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// Each `/torque` of a log (in file order) with the `/joint_state` its
/// command answered (`command_seq`), as the log streams by.
#[derive(Default)]
struct Answered {
    join: SeqJoin<TorqueRecord, StateRecord>,
}

impl Answered {
    fn push(&mut self, m: &Message, out: &mut impl FnMut(TorqueRecord, Option<StateRecord>)) {
        match m {
            Message::Torque(t) => self.join.drive(t.command_seq, *t, out),
            Message::State { record, .. } => self.join.look_up(record.seq, *record, out),
            _ => {}
        }
    }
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
    recorded: JointVec,
    recomputed: JointVec,
}

/// The command line of the external controller that produced the log, if
/// one did (`npd run --controller-cmd` or `kind = "external"`).
fn external_controller(log: &LogOverview) -> Option<&str> {
    log.metadata
        .get(meta::CONTROLLER_COMMAND)
        .map(String::as_str)
}

/// `--verify` as the log streams by: each controller torque recomputed
/// from the state it answered, up to the first that differs.
struct Verify {
    controller: Controller,
    answered: Answered,
    compared: usize,
    held: usize,
    safe_action: usize,
    first: Option<Difference>,
}

impl Verify {
    fn take(&mut self, t: TorqueRecord, s: Option<StateRecord>) {
        if self.first.is_some() {
            return;
        }
        // The command applied in step k answers state `command_seq` (k itself
        // unless the torque of k missed its deadline and an older one was held).
        let Some(c) = t.command_seq else {
            self.safe_action += 1;
            return;
        };
        if c != t.seq {
            self.held += 1;
        }
        let Some(s) = s else { return };
        let recomputed = self.controller.compute(&s.q, &s.dq).tau_cmd;
        self.compared += 1;
        if !same_bits(&recomputed, &t.tau_cmd) {
            self.first = Some(Difference {
                seq: t.seq,
                recorded: t.tau_cmd,
                recomputed,
            });
        }
    }
}

impl LogConsumer for Option<Verify> {
    fn message(&mut self, m: &Message) {
        if let Some(v) = self {
            let mut answered = std::mem::take(&mut v.answered);
            answered.push(m, &mut |t, s| v.take(t, s));
            v.answered = answered;
        }
    }

    fn end(&mut self) {
        if let Some(v) = self {
            let mut answered = std::mem::take(&mut v.answered);
            answered.join.finish(&mut |t, s| v.take(t, s));
            v.answered = answered;
        }
    }
}

fn verify(args: &ReplayArgs) -> Result<u8> {
    let (log, cfg, v) = super::scan_log(&args.log, |o, cfg| {
        Ok(match external_controller(o) {
            Some(_) => None,
            None => Some(Verify {
                controller: Controller::for_arm(cfg, o.chain(&args.log)?)?,
                answered: Answered::default(),
                compared: 0,
                held: 0,
                safe_action: 0,
                first: None,
            }),
        })
    })?;
    note_recovery(&log);
    let Some(v) = v else {
        eprintln!(
            "npd replay --verify: {}: this run's controller was an external program ({}); npd cannot re-run it. Compare a built-in law with --verify --controller CONFIG, or the plant with --resim",
            args.log.display(),
            external_controller(&log).unwrap_or_default()
        );
        return Ok(2);
    };
    if v.compared == 0 {
        bail!(
            "{}: no torque in the log answers a recorded state",
            args.log.display()
        );
    }
    let r = VerifyResult {
        log: args.log.clone(),
        compared: v.compared,
        held: v.held,
        safe_action: v.safe_action,
        agree: v.first.is_none(),
        first_difference: v.first,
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
    max_abs_difference_nm: Vec<f64>,
    rms_difference_nm: Vec<f64>,
}

/// `--verify --controller` as the log streams by.
struct Compare {
    controller: Controller,
    answered: Answered,
    r: ControllerComparison,
    sq: Vec<f64>,
}

impl Compare {
    fn take(&mut self, t: TorqueRecord, s: Option<StateRecord>) {
        let Some(s) = s else { return };
        let out = self.controller.compute(&s.q, &s.dq).tau_cmd;
        let r = &mut self.r;
        r.steps += 1;
        if !same_bits(&out, &t.tau_cmd) {
            r.steps_differing += 1;
        }
        let n = out.len();
        r.max_abs_difference_nm.resize(n, 0.0);
        self.sq.resize(n, 0.0);
        for j in 0..n {
            let d = out[j] - t.tau_cmd[j];
            r.max_abs_difference_nm[j] = r.max_abs_difference_nm[j].max(d.abs());
            self.sq[j] += d * d;
        }
    }
}

impl LogConsumer for Compare {
    fn message(&mut self, m: &Message) {
        let mut answered = std::mem::take(&mut self.answered);
        answered.push(m, &mut |t, s| self.take(t, s));
        self.answered = answered;
    }

    fn end(&mut self) {
        let mut answered = std::mem::take(&mut self.answered);
        answered.join.finish(&mut |t, s| self.take(t, s));
        self.answered = answered;
    }
}

fn compare_controller(args: &ReplayArgs, other: &std::path::Path) -> Result<u8> {
    let (log, _, c) = super::scan_log(&args.log, |_, cfg| {
        let ocfg = super::load_config(other)?;
        super::require_builtin_law(&ocfg, other, "npd replay --verify --controller")?;
        super::require_same_joints((cfg, "the log's"), &ocfg, other, "--controller")?;
        Ok(Compare {
            controller: Controller::for_arm(&ocfg, npd_model::config::robot_chain(other)?)?,
            answered: Answered::default(),
            r: ControllerComparison {
                log: args.log.clone(),
                controller_config: other.to_owned(),
                controller: ocfg.controller.law.kind().into(),
                steps: 0,
                steps_differing: 0,
                max_abs_difference_nm: Vec::new(),
                rms_difference_nm: Vec::new(),
            },
            sq: Vec::new(),
        })
    })?;
    note_recovery(&log);
    let Compare { mut r, sq, .. } = c;
    r.rms_difference_nm = sq
        .iter()
        .map(|s| (s / r.steps.max(1) as f64).sqrt())
        .collect();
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
        for j in 0..r.rms_difference_nm.len() {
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
    /// `null` when the closed loop was not compared.
    closed_loop_identical: Option<bool>,
    closed_loop_first_difference: Option<u64>,
    /// What the log says of the first differing step.
    closed_loop_first_difference_cause: Option<&'static str>,
    /// `null` when the closed loop was not compared.
    max_abs_q_difference_rad: Option<f64>,
    /// Steps compared: every step of a whole log, or those before the log
    /// ends early (unfinished) or misses a step.
    steps_compared: usize,
    /// The step from which the log holds nothing to compare, if it ends
    /// early or misses one.
    #[serde(skip_serializing_if = "Option::is_none")]
    not_compared_from: Option<u64>,
    /// Why the closed loop was not compared (an external controller ran).
    #[serde(skip_serializing_if = "Option::is_none")]
    closed_loop_not_compared: Option<String>,
}

/// Why step `k` of the log need not equal `npd sim`, from its first timing
/// record (found in a second pass over the log).
fn difference_cause(path: &std::path::Path, k: u64) -> Result<&'static str> {
    let mut r = LogReader::open(path)?;
    let mut timing = None;
    while let Some(m) = r.next_message()? {
        if let Message::Timing(t) = m
            && t.seq == k
        {
            timing = Some(t);
            break;
        }
    }
    Ok(match timing {
        Some(t) if t.safe_action => {
            "applied the plant's safe action (a torque was rejected or the controller was lost)"
        }
        Some(t) if t.deadline_miss => "missed its deadline: the plant held an older torque",
        Some(_) => {
            "applied the controller's answer to its own state: the controller differs from npd sim's"
        }
        None => "has no timing record",
    })
}

/// `--resim` as the log streams by: the plant re-integrating the recorded
/// commands, and `npd sim` of the recorded config stepping beside the log.
struct Resim {
    join: StepJoin,
    steps: usize,
    plant: ArmPlant,
    plant_diff: Option<u64>,
    /// `None` for an external controller (not re-run).
    sim: Option<ClosedLoop>,
    sim_steps: usize,
    sim_error: Option<npd_sim::SimError>,
    loop_diff: Option<u64>,
    max_dq: f64,
    /// The first step missing from the log: neither the plant nor the
    /// closed loop can be followed past it, so the comparison stops there.
    gap_at: Option<u64>,
}

impl Resim {
    fn take(&mut self, a: StepRecord) {
        if self.gap_at.is_some() {
            return;
        }
        if a.k != self.steps as u64 {
            self.gap_at = Some(self.steps as u64);
            return;
        }
        self.steps += 1;
        // Open loop: the plant fed the recorded commands must give the recorded states.
        if self.plant_diff.is_none() {
            let p = &mut self.plant;
            if !same_bits(&p.q(), &a.q) || !same_bits(&p.dq(), &a.dq) {
                self.plant_diff = Some(a.k);
            } else {
                p.step(&a.tau_cmd);
            }
        }
        // Closed loop: `npd sim` of the same config, step for step.
        if let Some(b) = self.next_sim() {
            if self.loop_diff.is_none()
                && (!same_bits(&a.q, &b.q) || !same_bits(&a.tau_cmd, &b.tau_cmd))
            {
                self.loop_diff = Some(a.k);
            }
            for j in 0..a.q.len().min(b.q.len()) {
                self.max_dq = self.max_dq.max((a.q[j] - b.q[j]).abs());
            }
        }
    }

    fn next_sim(&mut self) -> Option<StepRecord> {
        match self.sim.as_mut()?.next()? {
            Ok(b) => {
                self.sim_steps += 1;
                Some(b)
            }
            Err(e) => {
                self.sim_error = Some(e);
                None
            }
        }
    }
}

impl LogConsumer for Resim {
    fn message(&mut self, m: &Message) {
        let mut join = std::mem::take(&mut self.join);
        join.push(m, &mut |a| self.take(a));
        self.join = join;
    }

    fn end(&mut self) {
        let mut join = std::mem::take(&mut self.join);
        join.finish(&mut |a| self.take(a));
        self.join = join;
        // The simulation's steps beyond the log's: it must not diverge there either.
        while self.next_sim().is_some() {}
    }
}

fn resim(args: &ReplayArgs) -> Result<u8> {
    let (log, _, r) = super::scan_log(&args.log, |o, cfg| {
        let chain = o.chain(&args.log)?;
        Ok(Resim {
            join: StepJoin::default(),
            steps: 0,
            plant: ArmPlant::of_config(cfg, chain.clone()),
            plant_diff: None,
            sim: match external_controller(o) {
                Some(_) => None,
                None => {
                    Some(ClosedLoop::new(cfg, chain).context("re-simulating the recorded config")?)
                }
            },
            sim_steps: 0,
            sim_error: None,
            loop_diff: None,
            max_dq: 0.0,
            gap_at: None,
        })
    })?;
    note_recovery(&log);
    if let Some(e) = r.sim_error {
        return Err(anyhow::Error::new(e).context("re-simulating the recorded config"));
    }
    // An external controller cannot be re-run: only the plant is checked.
    let external = external_controller(&log)
        .map(|c| format!("the controller was an external program ({c}), which npd cannot re-run"));
    let mut loop_diff = r.loop_diff;
    // A log that ends early (unfinished, rebuilt, or with a gap) is
    // compared over the steps it holds; a finished one must hold them all.
    let whole = log.finished && r.gap_at.is_none();
    let ends_early = r.steps < r.sim_steps && !whole;
    if r.steps != r.sim_steps && loop_diff.is_none() && external.is_none() && !ends_early {
        loop_diff = Some(r.steps.min(r.sim_steps) as u64);
    }
    let compared_until = (ends_early || r.gap_at.is_some()).then_some(r.steps as u64);
    let (plant_diff, max_dq) = (r.plant_diff, r.max_dq);
    let cause = match loop_diff {
        Some(k) => Some(difference_cause(&args.log, k)?),
        None => None,
    };
    let loop_compared = external.is_none();
    let r = ResimResult {
        log: args.log.clone(),
        steps: r.steps,
        deadline_misses_in_log: log.deadline_misses as usize,
        plant_reproduces_log: plant_diff.is_none(),
        plant_first_difference: plant_diff,
        closed_loop_identical: loop_compared.then_some(loop_diff.is_none()),
        closed_loop_first_difference: loop_diff,
        closed_loop_first_difference_cause: cause,
        max_abs_q_difference_rad: loop_compared.then_some(max_dq),
        steps_compared: r.steps,
        not_compared_from: compared_until,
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
            None => println!(
                "closed loop: npd sim of the recorded config equals the log bit for bit{}",
                r.not_compared_from.map_or(String::new(), |k| format!(
                    " over its first {k} steps (the log holds no step {k}: it ends early or misses steps)"
                ))
            ),
            Some(k) => println!(
                "closed loop: npd sim differs from the log from step {k} on (max |q - q_sim| {:.3e} rad): step {k} {}; the log has {} deadline misses",
                r.max_abs_q_difference_rad.unwrap_or(0.0),
                r.closed_loop_first_difference_cause.unwrap_or("differs"),
                r.deadline_misses_in_log
            ),
        }
    }
    Ok(
        if r.plant_reproduces_log && r.closed_loop_identical != Some(false) {
            0
        } else {
            1
        },
    )
}

/// Counts the states `--publish` sends: from the first at or after
/// `--start` to the end.
/// A number ≥ 0 (`--rate`, `--start`).
fn non_negative(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err(format!("{s} is not a number ≥ 0")),
    }
}

/// A wait of 0 to 86400 s (`--wait`, `--linger`).
fn seconds(s: &str) -> Result<f64, String> {
    match non_negative(s) {
        Ok(v) if v <= 86_400.0 => Ok(v),
        _ => Err(format!("{s} is not a number of seconds from 0 to 86400")),
    }
}

/// A run id iceoryx2 can name services with.
fn run_id(s: &str) -> Result<String, String> {
    RunId::new(s)
        .map(|_| s.to_owned())
        .map_err(|e| e.to_string())
}

struct FromStart {
    start: f64,
    count: u64,
}

impl LogConsumer for FromStart {
    fn message(&mut self, m: &Message) {
        if let Message::State { record, .. } = m
            && (self.count > 0 || record.t >= self.start)
        {
            self.count += 1;
        }
    }
}

fn publish(args: &ReplayArgs) -> Result<u8> {
    // A first pass checks the whole log (as every other action does before
    // it acts) and counts what will be sent.
    let (log, _, from) = super::scan_log(&args.log, |_, _| {
        Ok(FromStart {
            start: args.start,
            count: 0,
        })
    })?;
    note_recovery(&log);
    if from.count == 0 {
        return Err(super::bad_arg(
            "--start",
            format!(
                "{} s is after the log's last step: nothing to publish",
                args.start
            ),
        ));
    }
    let run = RunId::new(&args.run_id)?;
    npd_nodes::shell::quiet_iceoryx();
    let stop = StopSignal::install().context("installing signal handlers")?;
    let result = publish_into(args, from.count, &run, &stop);
    services::leave_run(&run);
    result
}

fn publish_into(args: &ReplayArgs, steps: u64, run: &RunId, stop: &StopSignal) -> Result<u8> {
    let node = services::create_node(run, "replay")?;
    let s = LoopServices::open(&node, run)?;
    let want_state = args.topics.contains(&Topic::State);
    let want_torque = args.topics.contains(&Topic::Torque);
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
            return Ok(npd_protocol::names::exit::INTERRUPTED);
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

    // One recorded step: its state (flagged the last when `last`) and, if
    // it has one, its torque.
    let send = |st: &StateRecord, torque: Option<&TorqueRecord>, last: bool| -> Result<()> {
        if let Some(p) = &state_pub {
            p.send_copy(JointState {
                seq: st.seq,
                t: st.t,
                q: st.q.padded(),
                dq: st.dq.padded(),
                publish_mono_ns: mono_ns(),
                publish_wall_ns: wall_ns(),
                flags: if last { STATE_LAST } else { 0 },
                dof: st.q.len() as u32,
            })
            .map_err(|e| anyhow::anyhow!("publishing a state: {e:?}"))?;
            let _ = notifier.notify();
        }
        if let (Some(p), Some(t)) = (&torque_pub, torque) {
            let none = JointVec::zeros(t.tau_cmd.len());
            p.send_copy(Torque {
                publish_mono_ns: mono_ns(),
                ..Torque::answer(
                    t.seq,
                    &t.tau_cmd,
                    &t.kp.unwrap_or(none),
                    &t.kd.unwrap_or(none),
                    &t.e.unwrap_or(none),
                )
            })
            .map_err(|e| anyhow::anyhow!("publishing a torque: {e:?}"))?;
        }
        Ok(())
    };
    let bar = indicatif::ProgressBar::new(steps);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} steps {elapsed_precise} {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut sent = 0u64;
    loop {
        if publish_pass(args, steps, stop, &send, &bar, &mut sent)? || !args.repeat {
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
            args.topics
                .iter()
                .map(|t| npd_nodes::args::value_name(*t))
                .collect::<Vec<_>>()
                .join(",")
        );
    }
    Ok(if stop.raised() {
        npd_protocol::names::exit::INTERRUPTED
    } else {
        0
    })
}

/// One pass of `--publish` over the log, streamed again from its start: the
/// states from `--start` on, each with the torque of its step, at the
/// recorded timing. Returns whether it was stopped by a signal.
fn publish_pass(
    args: &ReplayArgs,
    steps: u64,
    stop: &StopSignal,
    send: &impl Fn(&StateRecord, Option<&TorqueRecord>, bool) -> Result<()>,
    bar: &indicatif::ProgressBar,
    sent: &mut u64,
) -> Result<bool> {
    let t0 = mono_ns();
    let mut base = None;
    let mut i = 0u64;
    let mut reader = LogReader::open(&args.log)?;
    let mut join: SeqJoin<(StateRecord, u64), TorqueRecord> = SeqJoin::default();
    let mut ready = std::collections::VecDeque::new();
    let mut started = false;
    loop {
        let m = reader.next_message()?;
        let mut push = |a, b| ready.push_back((a, b));
        match &m {
            Some(Message::State {
                log_time_ns,
                record,
            }) => {
                started |= record.t >= args.start;
                if started {
                    join.drive(Some(record.seq), (*record, *log_time_ns), &mut push);
                }
            }
            Some(Message::Torque(t)) if started => join.look_up(t.seq, *t, &mut push),
            Some(_) => {}
            None => join.finish(&mut push),
        }
        while let Some(((st, log_time), torque)) = ready.pop_front() {
            if stop.raised() {
                return Ok(true);
            }
            let base = *base.get_or_insert(log_time);
            if args.rate > 0.0 {
                let offset = (log_time.saturating_sub(base) as f64 / args.rate) as u64;
                sleep_until(t0 + offset, || stop.raised());
            }
            let last = i + 1 == steps && !args.repeat;
            i += 1;
            send(&st, torque.as_ref(), last)?;
            *sent += 1;
            bar.inc(1);
        }
        if m.is_none() {
            return Ok(false);
        }
    }
}
