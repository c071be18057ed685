//! The controller process: waits for each state (event-driven or spinning,
//! per the config), computes its [`ControlLaw`] (npd's NPD or PD, or a
//! user's law, see [`crate::control`]), and publishes the torque with the
//! seq of the state it answers. After start-up nothing in
//! [`ControllerLoop::serve`] allocates (if the law does not).

use std::cell::Cell;
use std::path::Path;
use std::time::{Duration, SystemTime};

use crate::args::ProcessArgs;
use anyhow::{Context, Result, bail};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use npd_model::Config;
use npd_model::config::{FaultInjection, InjectedTorque, Mode};
use npd_protocol::names::{self, hist};
use npd_protocol::run_dir::{Process, RunDir};
use npd_protocol::services::{self, LOOP_QUEUE, LoopServices, RunId};
use npd_protocol::wire::*;
use npd_realtime::StopSignal;
use npd_realtime::latency::{Latency, Percentiles};
use npd_realtime::rt::{self, RealtimeRequest, mono_ns};
use npd_realtime::wake::{NoMessage, Waiter, wake_peer};
use serde::{Deserialize, Serialize};

use npd_control::ControlLaw;
use npd_control::Controller;

/// What the controller writes to `DIR/controller-summary.json` at exit.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct ControllerSummary {
    /// States answered.
    pub answered: u64,
    /// States skipped because a newer one was queued.
    pub skipped: u64,
    /// Warm-up states answered before step 0 (not counted in `answered`).
    #[serde(default)]
    pub warm_up_answered: u64,
    /// Why it stopped: `last_step`, `plant_stopped`, `plant_silent`, `signal`.
    pub ended_by: String,
    /// `npd`, `pd`, or the name of a user's law.
    pub law: String,
    /// SCHED_FIFO granted.
    pub fifo: bool,
    /// Refusals of the real-time setup.
    pub realtime_refusals: Vec<String>,
    /// Peak RSS, bytes.
    pub peak_rss_bytes: Option<u64>,
    /// RSS when the loop started, bytes (peak minus this is the growth).
    pub start_rss_bytes: Option<u64>,
    /// CPU time the process used, s.
    pub cpu_seconds: f64,
    /// One-way state latency (plant publish → controller receive), ns.
    pub state_latency: Percentiles,
    /// Control-law compute time, ns.
    pub compute: Percentiles,
}

/// The controller's ports, built once before the loop.
pub struct ControllerLoop<L: ControlLaw = Controller> {
    law: L,
    cfg: Config,
    torque_pub: Publisher<ipc::Service, Torque, ()>,
    state_sub: Subscriber<ipc::Service, JointState, ()>,
    events_sub: Subscriber<ipc::Service, Event, ()>,
    state_ready: Listener<ipc::Service>,
    torque_ready: Notifier<ipc::Service>,
    plant_stopped: Cell<bool>,
    /// One-way state latency, ns.
    pub state_latency: Latency,
    /// Compute time, ns.
    pub compute: Latency,
    /// Counters.
    pub summary: ControllerSummary,
}

/// Outcome of one [`ControllerLoop::serve`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Served {
    /// Answered a state.
    Answered,
    /// Answered a warm-up state (docs/protocol.md, "Warm-up").
    AnsweredWarmUp,
    /// Answered the run's last state.
    AnsweredLast,
    /// No state by the deadline.
    TimedOut,
    /// Stopped by a signal or by the plant's stop event.
    Stopped,
    /// A state of this many joints, not the config's arm's: another arm's
    /// plant (processes started by hand with different configs).
    WrongDof(u32),
}

impl ControllerLoop<Controller> {
    /// The built-in law of `cfg` on every port of run `run` on `node`.
    /// Fails when another process already publishes torques for this run.
    pub fn new(node: &Node<ipc::Service>, run: &RunId, cfg: &Config) -> Result<ControllerLoop> {
        ControllerLoop::with_law(node, run, cfg, Controller::from_config(cfg)?)
    }
}

impl<L: ControlLaw> ControllerLoop<L> {
    /// `law` on every port of run `run` on `node`. Fails when another
    /// process already publishes torques for this run.
    pub fn with_law(
        node: &Node<ipc::Service>,
        run: &RunId,
        cfg: &Config,
        law: L,
    ) -> Result<ControllerLoop<L>> {
        let s = LoopServices::open(node, run)?;
        // Wake-ups first: the plant starts once it counts the torque
        // publisher and the state subscriber (docs/protocol.md).
        let state_ready = s
            .state_ready
            .listener_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("state_ready listener: {e:?}"))?;
        let torque_ready = s
            .torque_ready
            .notifier_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("torque_ready notifier: {e:?}"))?;
        // In lockstep the recorder may lag; wait for it like the plant does.
        let patience = match cfg.runtime.mode {
            Mode::Lockstep => Duration::from_millis(cfg.runtime.liveness_timeout_ms),
            Mode::Realtime => Duration::ZERO,
        };
        let torque_pub = services::publisher(&s.torque, patience).with_context(|| {
            format!("another controller already publishes torques for run {run}")
        })?;
        let state_sub = services::subscriber(&s.state, LOOP_QUEUE)?;
        let events_sub = services::subscriber(&s.events, 256)?;
        let name = law.name().to_owned();
        Ok(ControllerLoop {
            law,
            cfg: *cfg,
            torque_pub,
            state_sub,
            events_sub,
            state_ready,
            torque_ready,
            plant_stopped: Cell::new(false),
            state_latency: Latency::new(hist::CONTROLLER_STATE_LATENCY),
            compute: Latency::new(hist::CONTROLLER_COMPUTE),
            summary: ControllerSummary {
                law: name,
                ..ControllerSummary::default()
            },
        })
    }

    /// True once the plant announced the end of the run.
    pub fn plant_stopped(&self) -> bool {
        while let Ok(Some(e)) = self.events_sub.receive() {
            if e.source == SOURCE_PLANT && e.kind == EventKind::Stop as u32 {
                self.plant_stopped.set(true);
            }
        }
        self.plant_stopped.get()
    }

    /// Waits for the next state until `deadline_ns` and answers the newest one.
    pub fn serve(&mut self, deadline_ns: u64, stop: &dyn Fn() -> bool) -> Served {
        // Drain the events queue every step, so it never fills however the
        // controller waits.
        if self.plant_stopped() {
            return Served::Stopped;
        }
        let waiter = Waiter::new(&self.state_sub, &self.state_ready, self.cfg.runtime.wake);
        let stop_or_plant = || stop() || self.plant_stopped();
        let mut state = match waiter.wait_until(deadline_ns, &stop_or_plant) {
            Ok(s) => s,
            Err(NoMessage::TimedOut) => return Served::TimedOut,
            Err(NoMessage::Stopped) => return Served::Stopped,
        };
        // Answer the freshest state; older ones are stale.
        let mut skipped = 0;
        while let Some(newer) = waiter.try_take() {
            // A skipped warm-up state is not a skipped step of the run.
            skipped += u64::from(state.flags & STATE_WARMUP == 0);
            state = newer;
        }
        if state.dof as usize != self.cfg.target_q.len() {
            return Served::WrongDof(state.dof);
        }
        let received = mono_ns();
        if state.flags & STATE_WARMUP != 0 {
            self.answer_warm_up(&state, received);
            return Served::AnsweredWarmUp;
        }
        self.state_latency
            .record(received.saturating_sub(state.publish_mono_ns));
        let c0 = mono_ns();
        let out = self.law.compute(state.t, &state.q(), &state.dq());
        let compute_ns = mono_ns().saturating_sub(c0);
        self.compute.record(compute_ns);
        self.summary.skipped += skipped;
        let mut torque = Torque {
            state_received_mono_ns: received,
            compute_ns,
            skipped_states: self.summary.skipped,
            ..Torque::answer(state.seq, &out.tau_cmd, &out.kp, &out.kd, &out.e)
        };
        let copies = match self.cfg.fault_injection {
            Some(f) if (f.at_step..f.at_step.saturating_add(f.steps)).contains(&state.seq) => {
                misbehave(&f, &mut torque, self.cfg.robot.torque_limits_nm[0])
            }
            _ => 1,
        };
        if torque.publish_mono_ns == 0 {
            torque.publish_mono_ns = mono_ns();
        }
        for _ in 0..copies {
            let _ = self.torque_pub.send_copy(torque);
        }
        if copies > 0 {
            wake_peer(&self.torque_ready, self.cfg.runtime.wake);
        }
        self.summary.answered += 1;
        if state.flags & STATE_LAST != 0 {
            Served::AnsweredLast
        } else {
            Served::Answered
        }
    }
}

impl<L: ControlLaw> ControllerLoop<L> {
    /// Answers a warm-up state with its seq and zero torque through the same
    /// ports as the run's answers, without calling the law: a law with state
    /// of its own (an integrator) sees only the run's states, and the
    /// histograms hold only the run's steps.
    fn answer_warm_up(&mut self, state: &JointState, received: u64) {
        let _ = self.torque_pub.send_copy(Torque {
            seq: state.seq,
            state_received_mono_ns: received,
            publish_mono_ns: mono_ns(),
            ..Torque::default()
        });
        wake_peer(&self.torque_ready, self.cfg.runtime.wake);
        self.summary.warm_up_answered += 1;
    }
}

/// What `[fault_injection]` makes of an answer (tests only): corrupts
/// `t` or delays it, and returns how many copies of it to send.
fn misbehave(f: &FaultInjection, t: &mut Torque, limit: f64) -> usize {
    let delay = Duration::from_micros(f.delay_us);
    match f.torque {
        InjectedTorque::Nan => t.tau_cmd[0] = f64::NAN,
        InjectedTorque::Inf => t.tau_cmd[1] = f64::INFINITY,
        InjectedTorque::Absurd => t.tau_cmd[0] = 1e6 * limit,
        InjectedTorque::FutureSeq => t.seq += 1,
        InjectedTorque::StaleSeq => t.seq = t.seq.saturating_sub(1),
        InjectedTorque::Duplicate => return 16,
        InjectedTorque::Sleep => std::thread::sleep(delay),
        InjectedTorque::Busy => {
            let until = mono_ns() + f.delay_us * 1000;
            while mono_ns() < until {
                std::hint::spin_loop();
            }
        }
        InjectedTorque::Lie => {
            std::thread::sleep(delay);
            let now = mono_ns();
            t.state_received_mono_ns = now;
            t.publish_mono_ns = now;
            t.compute_ns = 0;
        }
        InjectedTorque::Silent => return 0,
    }
    1
}

/// Runs the controller process with the config's built-in law until the run
/// ends or the plant goes silent.
pub fn run(args: &ProcessArgs) -> Result<ControllerSummary> {
    run_with(args, |cfg, chain| Ok(Controller::for_arm(cfg, chain)?))
}

/// Runs the controller process with the law `make` builds from the run's
/// config and, for a URDF arm, its chain (`None` for the paper's arm),
/// until the run ends or the plant goes silent.
pub fn run_with<L: ControlLaw>(
    args: &ProcessArgs,
    make: impl FnOnce(&Config, Option<npd_robot::Chain>) -> Result<L>,
) -> Result<ControllerSummary> {
    crate::shell::run_process(args, |cfg, run, stop_signal| {
        let chain = npd_model::config::robot_chain(&args.config)?;
        let law = make(&cfg, chain)?;
        run_loop(args, cfg, run, stop_signal, law)
    })
}

fn run_loop<L: ControlLaw>(
    args: &ProcessArgs,
    cfg: Config,
    run: &RunId,
    stop_signal: &StopSignal,
    law: L,
) -> Result<ControllerSummary> {
    let node = services::create_node(run, names::node::CONTROLLER)?;
    let mut lp = ControllerLoop::with_law(&node, run, &cfg, law)?;
    if cfg.runtime.mode == Mode::Realtime {
        let grant = rt::setup_realtime(&RealtimeRequest {
            fifo_priority: cfg.runtime.fifo_priority,
            cpu: cfg.runtime.controller_cpu,
            lock_memory: cfg.runtime.lock_memory,
            cpu_latency_zero: cfg.runtime.cpu_latency_zero,
        });
        for r in &grant.refusals {
            eprintln!("controller: {r}");
        }
        lp.summary.fifo = grant.fifo;
        lp.summary.realtime_refusals = grant.refusals;
    }
    let started = SystemTime::now();
    let stop = || stop_signal.raised();
    let mut first = true;
    let rss_baseline_at = (cfg.loop_.rate_hz as u64)
        .min(cfg.loop_.steps().saturating_sub(1))
        .max(1);
    let ended_by = loop {
        let wait_ms = if first {
            cfg.runtime.startup_timeout_ms
        } else {
            cfg.runtime.liveness_timeout_ms
        };
        match lp.serve(mono_ns() + wait_ms * 1_000_000, &stop) {
            Served::AnsweredWarmUp => first = false,
            Served::Answered => {
                first = false;
                if lp.summary.answered == rss_baseline_at {
                    // Once, after a second of running: the RSS growth baseline.
                    lp.summary.start_rss_bytes = rt::rss_bytes();
                }
            }
            Served::AnsweredLast => break "last_step",
            Served::Stopped if stop() => break "signal",
            Served::Stopped => break "plant_stopped",
            Served::TimedOut if first => {
                bail!("no state from the plant of run {run} within {wait_ms} ms")
            }
            // Silent but alive: slow (waiting on a slow recorder in
            // lockstep) or stopped, not gone.
            Served::TimedOut if services::node_alive(run, names::node::PLANT) => {}
            Served::TimedOut => break "plant_silent",
            Served::WrongDof(dof) => {
                return Err(crate::shell::other_arm(
                    &args.config,
                    dof,
                    cfg.target_q.len(),
                ));
            }
        }
    };
    if ended_by == "plant_silent" {
        eprintln!(
            "controller: no state for {} ms and the plant's node is gone; stopping",
            cfg.runtime.liveness_timeout_ms
        );
    }
    lp.summary.ended_by = ended_by.into();
    lp.summary.peak_rss_bytes = rt::peak_rss_bytes(lp.summary.start_rss_bytes);
    lp.summary.cpu_seconds = rt::cpu_seconds();
    lp.summary.state_latency = lp.state_latency.percentiles();
    lp.summary.compute = lp.compute.percentiles();
    write_outputs(&args.out, &lp, started)?;
    Ok(lp.summary)
}

fn write_outputs<L: ControlLaw>(
    dir: &Path,
    lp: &ControllerLoop<L>,
    started: SystemTime,
) -> Result<()> {
    let run = RunDir::new(dir);
    let length = started.elapsed().unwrap_or_default();
    for h in [&lp.state_latency, &lp.compute] {
        h.write_files(&run.latency(), started, length)
            .with_context(|| {
                format!(
                    "writing {} histograms to {}",
                    h.name,
                    run.latency().display()
                )
            })?;
    }
    let path = run.summary(Process::Controller);
    std::fs::write(&path, serde_json::to_vec_pretty(&lp.summary)?)
        .with_context(|| format!("writing {}", path.display()))
}
