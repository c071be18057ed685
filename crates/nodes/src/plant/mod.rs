//! The plant process: owns the simulated arm and the clock.
//!
//! Each period k it publishes x_k, wakes the controller, waits for τ_k until
//! the deadline, applies it under a zero-order hold (the same
//! [`npd_plant::Plant::step`] as `npd sim`) and publishes a step report. After
//! start-up [`PlantLoop::step`]'s own code does not allocate; iceoryx2 0.10
//! allocates one small block per published sample, freed when it is sent
//! (three per step; `tests/no_alloc.rs` counts them).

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
use npd_model::config::{Mode, SafeActionKind};
use npd_model::records::{LateWakeup, MissRecord};
use npd_protocol::names::{self, hist};
use npd_protocol::run_dir::{Process, RunDir};
use npd_protocol::services::{self, LOOP_QUEUE, LoopServices, RunId};
use npd_protocol::wire::*;
use npd_realtime::StopSignal;
use npd_realtime::latency::{Latency, Percentiles};
use npd_realtime::rt::{self, RealtimeRequest, mono_ns, wall_ns};
use npd_realtime::wake::wake_peer;
use serde::{Deserialize, Serialize};

use npd_control::GravityModel;
use npd_model::JointVec;
use npd_plant::ArmPlant;

/// What the plant writes to `DIR/plant-summary.json` at exit.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct PlantSummary {
    /// Steps stepped.
    pub steps_run: u64,
    /// Steps the run was configured for.
    pub steps_planned: u64,
    /// Torques that missed their deadline.
    pub deadline_misses: u64,
    /// Torques rejected as non-finite, absurd or of the wrong seq.
    pub torques_rejected: u64,
    /// Of them: a NaN or infinite value.
    #[serde(default)]
    pub rejected_not_finite: u64,
    /// Of them: beyond `absurd_torque_multiple` × the limit.
    #[serde(default)]
    pub rejected_absurd: u64,
    /// Of them: the seq of a state not yet published.
    #[serde(default)]
    pub rejected_future_seq: u64,
    /// Of them: a `dof` that is not the arm's (a controller for another
    /// arm).
    #[serde(default)]
    pub rejected_wrong_dof: u64,
    /// Answers to a state that had already been answered (the controller
    /// sent one answer twice), dropped.
    #[serde(default)]
    pub duplicate_answers: u64,
    /// Step reports no recorder took (it died, or its queue was full).
    pub recorder_drops: u64,
    /// Steps at which the watchdog took the controller for lost.
    pub controller_lost_at: Vec<u64>,
    /// Steps at which closed-loop control resumed after that.
    pub controller_resumed_at: Vec<u64>,
    /// The watchdog held the controller for lost at the last step: it
    /// never answered again (`npd run` then waits less for it to end).
    #[serde(default)]
    pub controller_lost_at_end: bool,
    /// Steps that applied the safe action.
    pub safe_action_steps: u64,
    /// Signal that stopped the run early, if any.
    pub interrupted_by: Option<i32>,
    /// Step at which the state became non-finite, if it did.
    pub non_finite_at: Option<u64>,
    /// `realtime` or `lockstep`.
    pub mode: String,
    /// Wake-up mechanism.
    pub wake: String,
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
    /// Wall time of the loop, s.
    pub loop_seconds: f64,
    /// Wake-up lateness (actual − scheduled) of the steps the plant slept for, ns.
    pub wake_late: Percentiles,
    /// Start lateness of every step, backlog after stalls included, ns.
    pub start_late: Percentiles,
    /// State publication → torque reception, ns.
    pub round_trip: Percentiles,
    /// Physics step, ns.
    pub physics: Percentiles,
    /// Every deadline miss, with what a late answer said of it (for the
    /// miss causes; at most [`MAX_MISS_RECORDS`]).
    pub misses: Vec<MissRecord>,
    /// Misses beyond [`MAX_MISS_RECORDS`], counted but not kept.
    pub misses_not_kept: u64,
    /// Timer wake-ups later than the torque budget (at most
    /// [`MAX_MISS_RECORDS`]), for their causes.
    pub late_wakeups: Vec<LateWakeup>,
    /// Late wake-ups beyond that, counted but not kept.
    pub late_wakeups_not_kept: u64,
    /// The warm-up before step 0 (real time only; `None` when there was none).
    pub warm_up: Option<WarmUp>,
}

mod step;
mod warm_up;

/// What the warm-up before step 0 saw (docs/protocol.md, "Warm-up").
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct WarmUp {
    /// Warm-up states published, one per period.
    pub sent: u64,
    /// Of them, answered with their own seq within the torque budget.
    pub answered: u64,
    /// Answers in time asked for, the last `watchdog_periods` in a row (`[runtime] warmup_answers`).
    pub needed: u32,
    /// From the first warm-up state to the end of the warm-up, ns.
    pub duration_ns: u64,
}

/// Watchdog trips and resumptions the plant keeps the steps of.
pub const MAX_TRIP_RECORDS: usize = 4096;

/// Misses the plant keeps records of (allocated before the loop).
pub const MAX_MISS_RECORDS: usize = 20_000;

/// The plant's ports and state, built once before the loop.
pub struct PlantLoop {
    plant: ArmPlant,
    cfg: Config,
    state_pub: Publisher<ipc::Service, JointState, ()>,
    step_pub: Publisher<ipc::Service, StepReport, ()>,
    event_pub: Publisher<ipc::Service, Event, ()>,
    torque_sub: Subscriber<ipc::Service, Torque, ()>,
    state_ready: Notifier<ipc::Service>,
    torque_ready: Listener<ipc::Service>,
    services: LoopServices,
    /// The recorder's subscriber ports: the only ones a lockstep plant
    /// waits for when their queue is full.
    recorder_ports: services::WaitFor,
    held: Torque,
    held_valid: bool,
    /// Bit k % 64: step k (of the last 64) has been answered, in time or late.
    answered_mask: u64,
    consecutive_misses: u32,
    lost: bool,
    /// The plant's model of G(q), for the `hold` safe action.
    gravity_model: GravityModel,
    /// Histograms.
    pub wake_late: Latency,
    /// Histograms.
    pub start_late: Latency,
    /// Histograms.
    pub round_trip: Latency,
    /// Histograms.
    pub physics: Latency,
    /// Counters.
    pub summary: PlantSummary,
}

/// The ports of the plant's peers, counted once.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct PeerCounts {
    torque_publishers: usize,
    state_subscribers: usize,
    step_subscribers: usize,
    /// The step reports' subscriber also subscribes to `/events`.
    recorder_events: bool,
}

impl PeerCounts {
    fn satisfied(&self, need_recorder: bool) -> bool {
        let states = 1 + usize::from(need_recorder);
        self.torque_publishers >= 1
            && self.state_subscribers >= states
            && (!need_recorder || (self.step_subscribers >= 1 && self.recorder_events))
    }

    fn missing(&self, need_recorder: bool) -> String {
        let mut o = format!(
            "{} torque publisher(s) (the controller's; 1 needed), {} state subscriber(s) ({} needed: the controller{})",
            self.torque_publishers,
            self.state_subscribers,
            1 + usize::from(need_recorder),
            if need_recorder {
                " and the recorder"
            } else {
                ""
            }
        );
        if need_recorder {
            o += &format!(
                ", {} step-report subscriber(s) (the recorder's; 1 needed){}",
                self.step_subscribers,
                if self.step_subscribers >= 1 && !self.recorder_events {
                    ", and the recorder has not yet subscribed to /events"
                } else {
                    ""
                }
            );
        }
        o
    }
}

/// How a step ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepEnd {
    /// Go on.
    Continue,
    /// A signal asked to stop before this step's state went out.
    Stopped,
    /// The state went non-finite.
    NonFinite,
}

impl PlantLoop {
    /// Opens every port of run `run` on `node`, for the arm of `cfg` (of
    /// `chain`, [`npd_model::config::robot_chain`], for a URDF arm).
    pub fn new(
        node: &Node<ipc::Service>,
        run: &RunId,
        cfg: &Config,
        chain: Option<npd_robot::Chain>,
    ) -> Result<PlantLoop> {
        let services = LoopServices::open(node, run)?;
        let patience = match cfg.runtime.mode {
            // In lockstep the plant may wait for a slow recorder; in real time never.
            Mode::Lockstep => Duration::from_millis(cfg.runtime.liveness_timeout_ms),
            Mode::Realtime => Duration::ZERO,
        };
        let recorder_ports = services::WaitFor::default();
        let state_pub = services::publisher_waiting_for(
            &services.state,
            patience,
            recorder_ports.clone(),
        )
        .with_context(|| {
            format!(
                "creating the state publisher of run {run} (is another plant running with this id?)"
            )
        })?;
        let step_pub =
            services::publisher_waiting_for(&services.step, patience, recorder_ports.clone())?;
        let event_pub =
            services::publisher_waiting_for(&services.events, patience, recorder_ports.clone())?;
        let torque_sub = services::subscriber(&services.torque, LOOP_QUEUE)?;
        let state_ready = services
            .state_ready
            .notifier_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("state_ready notifier: {e:?}"))?;
        let torque_ready = services
            .torque_ready
            .listener_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("torque_ready listener: {e:?}"))?;
        let gravity_model = GravityModel::of_config(&cfg.controller.gravity_model, chain.clone())?;
        Ok(PlantLoop {
            plant: ArmPlant::of_config(cfg, chain),
            cfg: *cfg,
            state_pub,
            step_pub,
            event_pub,
            torque_sub,
            state_ready,
            torque_ready,
            services,
            recorder_ports,
            held: Torque {
                seq: u64::MAX,
                ..Torque::default()
            },
            held_valid: false,
            answered_mask: 0,
            consecutive_misses: 0,
            lost: false,
            gravity_model,
            wake_late: Latency::new(hist::PLANT_WAKE_LATE),
            start_late: Latency::new(hist::PLANT_START_LATE),
            round_trip: Latency::new(hist::PLANT_ROUND_TRIP),
            physics: Latency::new(hist::PLANT_PHYSICS),
            summary: PlantSummary {
                misses: Vec::with_capacity((cfg.loop_.steps() as usize).min(MAX_MISS_RECORDS)),
                late_wakeups: Vec::with_capacity(
                    (cfg.loop_.steps() as usize).min(MAX_MISS_RECORDS),
                ),
                // Allocated here, so that the step itself does not allocate.
                controller_lost_at: Vec::with_capacity(MAX_TRIP_RECORDS),
                controller_resumed_at: Vec::with_capacity(MAX_TRIP_RECORDS),
                steps_planned: cfg.loop_.steps(),
                mode: cfg.runtime.mode.name().into(),
                wake: cfg.runtime.wake.name().into(),
                ..PlantSummary::default()
            },
        })
    }

    /// True once the controller and (if asked) the recorder are connected.
    ///
    /// Protocol v1 (docs/protocol.md) asks of a controller only a torque
    /// publisher and a state subscriber; its wake-up ports are not counted
    /// (a controller that polls needs none) and `/events` is optional. The
    /// recorder counts as connected once one node subscribes to both the
    /// step reports and `/events` (it opens `/events` last), so the run's
    /// start event is logged.
    pub fn peers_connected(&self, need_recorder: bool) -> bool {
        self.peers().satisfied(need_recorder)
    }

    /// Learns the recorder's subscriber ports (call once its peers are
    /// connected): in lockstep the plant waits for a slow recorder, but for
    /// no one else (a hung controller's full queue must not hold it up).
    pub fn learn_recorder_ports(&self, run: &RunId) {
        let s = &self.services;
        let mut ports = services::subscriber_ports_of_node(run, &s.state, names::node::RECORDER);
        ports.extend(services::subscriber_ports_of_node(
            run,
            &s.step,
            names::node::RECORDER,
        ));
        ports.extend(services::subscriber_ports_of_node(
            run,
            &s.events,
            names::node::RECORDER,
        ));
        let _ = self.recorder_ports.set(ports);
    }

    /// What is still missing at start-up, in words, from the same counts
    /// that [`PlantLoop::peers_connected`] judges.
    pub fn missing_peers(&self, need_recorder: bool) -> String {
        self.peers().missing(need_recorder)
    }

    fn peers(&self) -> PeerCounts {
        let s = &self.services;
        let step_nodes = services::subscriber_nodes_of(&s.step);
        let event_nodes = services::subscriber_nodes_of(&s.events);
        PeerCounts {
            torque_publishers: services::publishers_of(&s.torque),
            state_subscribers: services::subscribers_of(&s.state),
            step_subscribers: step_nodes.len(),
            recorder_events: step_nodes.iter().any(|n| event_nodes.contains(n)),
        }
    }

    /// Publishes an event (outside the hot path, or on rare paths only).
    pub fn event(&self, kind: EventKind, seq: u64, a: i64, b: i64) {
        let _ = self.event_pub.send_copy(Event {
            kind: kind as u32,
            source: SOURCE_PLANT,
            seq,
            wall_ns: wall_ns(),
            a,
            b,
        });
    }

    /// True while the watchdog holds the controller for lost.
    pub fn controller_lost(&self) -> bool {
        self.lost
    }

    /// The safe action of `[runtime] safe_action` for state (q, q̇).
    fn safe_torque(&mut self, q: &[f64], dq: &[f64]) -> JointVec {
        match self.cfg.runtime.safe_action {
            SafeActionKind::Hold => {
                let mut tau = self.gravity_model.gravity(q);
                for (j, t) in tau.iter_mut().enumerate() {
                    *t -= self.cfg.runtime.safe_damping[j] * dq[j];
                }
                tau
            }
            SafeActionKind::Zero => JointVec::zeros(q.len()),
        }
    }

    /// Publishes the plant's current state with `seq`, `t` and `flags`, and
    /// wakes the controller; returns the publication's CLOCK_MONOTONIC and
    /// CLOCK_REALTIME, ns.
    fn publish_state(&self, seq: u64, t: f64, flags: u32) -> (u64, u64) {
        let publish_mono_ns = mono_ns();
        let publish_wall_ns = wall_ns();
        // Lost states are found by the recorder from the seqs; a dead
        // controller's full queue must not count as a recorder drop.
        let _ = self.state_pub.send_copy(JointState {
            seq,
            t,
            q: self.plant.q().padded(),
            dq: self.plant.dq().padded(),
            publish_mono_ns,
            publish_wall_ns,
            flags,
            dof: self.plant.dof() as u32,
        });
        wake_peer(&self.state_ready, self.cfg.runtime.wake);
        (publish_mono_ns, publish_wall_ns)
    }
}

/// Runs the plant process to the end of the run.
pub fn run(args: &ProcessArgs) -> Result<PlantSummary> {
    crate::shell::run_process(args, |cfg, run, stop_signal| {
        run_loop(args, cfg, run, stop_signal)
    })
}

fn run_loop(
    args: &ProcessArgs,
    cfg: Config,
    run: &RunId,
    stop_signal: &StopSignal,
) -> Result<PlantSummary> {
    let node = services::create_node(run, names::node::PLANT)?;
    let chain = npd_model::config::robot_chain(&args.config)?;
    let mut lp = PlantLoop::new(&node, run, &cfg, chain)?;

    let startup = mono_ns() + cfg.runtime.startup_timeout_ms * 1_000_000;
    while !lp.peers_connected(true) {
        if stop_signal.raised() {
            return Ok(lp.summary);
        }
        if mono_ns() > startup {
            bail!(
                "within {} ms of start, run {run} had {}",
                cfg.runtime.startup_timeout_ms,
                lp.missing_peers(true)
            );
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    lp.learn_recorder_ports(run);
    // For `npd run`: a controller that ends from now on had joined.
    let _ = std::fs::write(RunDir::new(&args.out).peers_joined(), b"");

    let realtime = cfg.runtime.mode == Mode::Realtime;
    if realtime {
        let grant = rt::setup_realtime(&RealtimeRequest {
            fifo_priority: cfg.runtime.fifo_priority,
            cpu: cfg.runtime.plant_cpu,
            lock_memory: cfg.runtime.lock_memory,
            cpu_latency_zero: cfg.runtime.cpu_latency_zero,
        });
        for r in &grant.refusals {
            eprintln!("plant: {r}");
        }
        if !grant.refusals.is_empty() {
            lp.event(
                EventKind::RealtimeRefused,
                0,
                grant.refusals.len() as i64,
                i64::from(grant.fifo),
            );
        }
        lp.summary.fifo = grant.fifo;
        lp.summary.realtime_refusals = grant.refusals;
    }

    let steps = cfg.loop_.steps();
    let rate = cfg.loop_.rate_hz;
    let deadline_offset = (cfg.runtime.torque_deadline_fraction * 1e9 / rate) as u64;
    let liveness_ns = cfg.runtime.liveness_timeout_ms * 1_000_000;
    let stop = || stop_signal.raised();
    // In real time the first period starts 2 ms from now, leaving the peers
    // time to block; after a warm-up, step 0 takes the period that follows it.
    let mut t0 = mono_ns() + if realtime { 2_000_000 } else { 0 };
    if realtime && cfg.runtime.warmup_answers > 0 {
        // Stopped by a signal: the loop below stops at once and says so.
        if let Some(next) = lp.warm_up(t0, deadline_offset, &stop)? {
            t0 = next;
        }
    }
    lp.event(EventKind::Start, 0, steps as i64, i64::from(!realtime));
    let rss_baseline_step = (rate as u64).min(steps.saturating_sub(1));
    let started = SystemTime::now();

    for k in 0..steps {
        let (wake_late, torque_budget) = if realtime {
            let scheduled = t0 + (k as f64 * 1e9 / rate) as u64;
            // A step whose time has already come is backlog after a stall,
            // not a timer wake-up: it counts in the start lateness only
            // (cyclictest likewise skips the periods it slept through).
            let sleeps = mono_ns() < scheduled;
            rt::sleep_until(scheduled, stop);
            if stop() {
                // Woken by the signal, before its time: no wake-up to count.
                break;
            }
            let late = mono_ns().saturating_sub(scheduled);
            if sleeps {
                lp.wake_late.record(late);
                if late >= deadline_offset {
                    let s = &mut lp.summary;
                    if s.late_wakeups.len() < s.late_wakeups.capacity() {
                        s.late_wakeups.push(LateWakeup {
                            step: k,
                            scheduled_mono_ns: scheduled,
                            late_ns: late,
                        });
                    } else {
                        s.late_wakeups_not_kept += 1;
                    }
                }
            }
            lp.start_late.record(late);
            (late as i64, deadline_offset)
        } else if lp.controller_lost() {
            // Lockstep without a controller: give a restarted one a moment
            // to answer, but do not wait a whole liveness timeout per step.
            (0, 1_000_000)
        } else {
            (0, liveness_ns)
        };
        if stop() {
            break;
        }
        match lp.step(k, k + 1 == steps, wake_late, torque_budget, &stop) {
            StepEnd::Continue => {}
            StepEnd::Stopped | StepEnd::NonFinite => break,
        }
        if k == rss_baseline_step {
            // One read of /proc after a second of running, once every
            // segment is mapped: the baseline of the RSS growth.
            lp.summary.start_rss_bytes = rt::rss_bytes();
        }
    }
    lp.summary.interrupted_by = stop_signal.signal();
    lp.summary.controller_lost_at_end = lp.controller_lost();
    if let Some(sig) = lp.summary.interrupted_by {
        lp.event(
            EventKind::Interrupted,
            lp.summary.steps_run,
            i64::from(sig),
            0,
        );
    }
    lp.summary.loop_seconds = (mono_ns().saturating_sub(t0)) as f64 / 1e9;
    lp.summary.peak_rss_bytes = rt::peak_rss_bytes(lp.summary.start_rss_bytes);
    lp.summary.cpu_seconds = rt::cpu_seconds();
    lp.summary.wake_late = lp.wake_late.percentiles();
    lp.summary.start_late = lp.start_late.percentiles();
    lp.summary.round_trip = lp.round_trip.percentiles();
    lp.summary.physics = lp.physics.percentiles();
    write_outputs(&args.out, &lp, started)?;
    lp.event(
        EventKind::Stop,
        lp.summary.steps_run,
        lp.summary.steps_run as i64,
        lp.summary.deadline_misses as i64,
    );
    if let Some(k) = lp.summary.non_finite_at {
        bail!(
            "the state became non-finite at step {k}: the closed loop is unstable with these gains at this rate"
        );
    }
    Ok(lp.summary)
}

fn write_outputs(dir: &Path, lp: &PlantLoop, started: SystemTime) -> Result<()> {
    let run = RunDir::new(dir);
    let length = Duration::from_secs_f64(lp.summary.loop_seconds.max(0.0));
    for h in [&lp.wake_late, &lp.start_late, &lp.round_trip, &lp.physics] {
        h.write_files(&run.latency(), started, length)
            .with_context(|| {
                format!(
                    "writing {} histograms to {}",
                    h.name,
                    run.latency().display()
                )
            })?;
    }
    let path = run.summary(Process::Plant);
    std::fs::write(&path, serde_json::to_vec_pretty(&lp.summary)?)
        .with_context(|| format!("writing {}", path.display()))
}
