//! The plant process: owns the simulated arm and the clock.
//!
//! Each period k it publishes x_k, wakes the controller, waits for τ_k until
//! the deadline, applies it under a zero-order hold (the same
//! [`crate::Plant::step`] as `npd sim`) and publishes a step report. After
//! start-up nothing in [`PlantLoop::step`] allocates.

use std::path::Path;
use std::time::{Duration, SystemTime};

use anyhow::{Context, Result, bail};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use nalgebra::Vector2;
use npd_common::Config;
use npd_common::causes::{LateAnswer, LateWakeup, MissRecord};
use npd_common::config::{Mode, SafeActionKind};
use npd_ipc::StopSignal;
use npd_ipc::args::ProcessArgs;
use npd_ipc::latency::{Latency, Percentiles};
use npd_ipc::rt::{self, RealtimeRequest, mono_ns, wall_ns};
use npd_ipc::services::{self, LOOP_QUEUE, LoopServices, RunId};
use npd_ipc::wake::{NoMessage, Waiter, wake_peer};
use npd_ipc::wire::*;
use serde::{Deserialize, Serialize};

use crate::Plant;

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
    plant: Plant,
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
    gravity_model: crate::Arm,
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

/// What [`PlantLoop::take_answers`] took.
#[derive(Debug, Clone, Copy, Default)]
struct Awaited {
    /// The answer to x_k and when it came (CLOCK_MONOTONIC, ns).
    answer: Option<(Torque, u64)>,
    /// A signal ended the wait.
    stopped: bool,
    /// A torque with the seq of a state not yet published came.
    future_seq: bool,
    /// Duplicates and seqs from the future that came meanwhile.
    wrong_answers: u32,
    /// Late answers to earlier states that came after x_k went out.
    earlier_answers: u32,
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
    /// Opens every port of run `run` on `node`.
    pub fn new(node: &Node<ipc::Service>, run: &RunId, cfg: &Config) -> Result<PlantLoop> {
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
        Ok(PlantLoop {
            plant: Plant::from_config(cfg),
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
            gravity_model: crate::Arm::new(&cfg.controller.gravity_model),
            wake_late: Latency::new("plant_wake_late"),
            start_late: Latency::new("plant_start_late"),
            round_trip: Latency::new("plant_round_trip"),
            physics: Latency::new("plant_physics"),
            summary: PlantSummary {
                misses: Vec::with_capacity((cfg.loop_.steps() as usize).min(MAX_MISS_RECORDS)),
                late_wakeups: Vec::with_capacity(
                    (cfg.loop_.steps() as usize).min(MAX_MISS_RECORDS),
                ),
                // Allocated here, so that the step never allocates.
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
        let mut ports = services::subscriber_ports_of_node(run, &s.state, "recorder");
        ports.extend(services::subscriber_ports_of_node(run, &s.step, "recorder"));
        ports.extend(services::subscriber_ports_of_node(
            run, &s.events, "recorder",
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
    fn safe_torque(&self, q: &Vector2<f64>, dq: &Vector2<f64>) -> Vector2<f64> {
        match self.cfg.runtime.safe_action {
            SafeActionKind::Hold => {
                let damping = Vector2::from(self.cfg.runtime.safe_damping);
                self.gravity_model.gravity(q) - damping.component_mul(dq)
            }
            SafeActionKind::Zero => Vector2::zeros(),
        }
    }

    /// Runs step k: publish x_k, wait up to `torque_budget_ns` after the
    /// publication for τ_k, apply, step the physics, report (the wake-up
    /// lateness was measured by the caller). The budget runs from the
    /// actual publication, so a plant that is late after a stall of the
    /// machine does not blame the controller for it.
    pub fn step(
        &mut self,
        k: u64,
        last: bool,
        wake_late_ns: i64,
        torque_budget_ns: u64,
        stop: &dyn Fn() -> bool,
    ) -> StepEnd {
        let q = self.plant.q();
        let dq = self.plant.dq();
        let t = self.cfg.loop_.time_of_step(k);
        let state_flags = if last { STATE_LAST } else { 0 };
        // What came while the plant slept was sent before x_k: late answers
        // (or duplicates), not answers to x_k.
        self.answered_mask &= !(1 << (k % 64));
        let early = self.take_answers(k, None, &|| false);
        let (publish_mono_ns, publish_wall_ns) = self.publish_state(k, t, state_flags);
        let mut flags = 0;
        let torque_deadline_ns = publish_mono_ns.saturating_add(torque_budget_ns);
        let Awaited {
            answer,
            stopped,
            future_seq,
            wrong_answers,
            earlier_answers,
        } = if early.future_seq {
            early
        } else {
            let mut a = self.take_answers(k, Some(torque_deadline_ns), stop);
            a.wrong_answers += early.wrong_answers;
            a
        };
        if answer.is_some() {
            self.answered_mask |= 1 << (k % 64);
        }

        let mut round_trip_ns = 0;
        let mut state_latency_ns = 0;
        let mut compute_ns = 0;
        let mut safe = false;
        match answer {
            Some((t, received)) => {
                round_trip_ns = received.saturating_sub(publish_mono_ns);
                self.round_trip.record(round_trip_ns);
                // Timestamps are only believed when they fall inside the round trip.
                if (publish_mono_ns..=received).contains(&t.state_received_mono_ns) {
                    state_latency_ns = t.state_received_mono_ns - publish_mono_ns;
                }
                if t.compute_ns <= round_trip_ns {
                    compute_ns = t.compute_ns;
                }
                match self.check_torque(&t) {
                    Ok(()) => {
                        self.held = t;
                        self.held_valid = true;
                        self.consecutive_misses = 0;
                        if self.lost {
                            self.lost = false;
                            if self.summary.controller_resumed_at.len() < MAX_TRIP_RECORDS {
                                self.summary.controller_resumed_at.push(k);
                            }
                            self.event(EventKind::ControllerResumed, k, k as i64, 0);
                        }
                    }
                    Err(reason) => {
                        self.summary.torques_rejected += 1;
                        match reason {
                            REJECT_NOT_FINITE => self.summary.rejected_not_finite += 1,
                            _ => self.summary.rejected_absurd += 1,
                        }
                        flags |= STEP_TORQUE_REJECTED;
                        safe = true;
                        self.event(EventKind::TorqueRejected, k, k as i64, reason);
                    }
                }
            }
            // A signal ended the wait: not the controller's miss. A
            // future seq is a rejection, handled below, not a miss.
            None if stopped || future_seq => {}
            None => {
                self.summary.deadline_misses += 1;
                let record = MissRecord {
                    step: k,
                    publish_mono_ns,
                    plant_late_ns: wake_late_ns,
                    answer: None,
                    wrong_answers,
                    earlier_answers,
                };
                if self.summary.misses.len() < self.summary.misses.capacity() {
                    self.summary.misses.push(record);
                } else {
                    self.summary.misses_not_kept += 1;
                }
                flags |= STEP_DEADLINE_MISS;
                self.consecutive_misses += 1;
                // In lockstep a miss is a whole liveness timeout of silence,
                // not a late period: the controller is lost at once (else a
                // dead one would cost a liveness timeout per step).
                let lost_after = match self.cfg.runtime.mode {
                    Mode::Lockstep => 1,
                    Mode::Realtime => self.cfg.runtime.watchdog_periods,
                };
                if !self.lost && self.consecutive_misses >= lost_after {
                    self.lost = true;
                    if self.summary.controller_lost_at.len() < MAX_TRIP_RECORDS {
                        self.summary.controller_lost_at.push(k);
                    }
                    self.event(
                        EventKind::ControllerLost,
                        k,
                        k as i64,
                        i64::from(self.consecutive_misses),
                    );
                } else if !self.lost && !stopped {
                    self.event(EventKind::DeadlineMiss, k, k as i64, 0);
                }
            }
        }
        if future_seq {
            self.summary.torques_rejected += 1;
            self.summary.rejected_future_seq += 1;
            flags |= STEP_TORQUE_REJECTED;
            if !safe {
                self.event(EventKind::TorqueRejected, k, k as i64, REJECT_FUTURE_SEQ);
            }
            safe = true;
        }
        safe |= self.lost;

        // The last good torque is held through a miss; a rejected torque or a
        // lost controller gets the safe action instead.
        let (tau_cmd, command_seq) = if safe {
            flags |= STEP_SAFE_ACTION;
            self.summary.safe_action_steps += 1;
            (self.safe_torque(&q, &dq), u64::MAX)
        } else if self.held_valid {
            (Vector2::from(self.held.tau_cmd), self.held.seq)
        } else {
            (Vector2::zeros(), u64::MAX)
        };
        let p0 = mono_ns();
        let outcome = self.plant.step(&tau_cmd);
        let physics_ns = mono_ns().saturating_sub(p0);
        self.physics.record(physics_ns);
        for (j, s) in outcome.saturated.iter().enumerate() {
            if *s {
                flags |= 1 << (STEP_SATURATED_SHIFT + j as u32);
            }
        }
        if last {
            flags |= STEP_LAST;
        }
        self.summary.steps_run += 1;
        let report = StepReport {
            seq: k,
            tau_cmd: tau_cmd.into(),
            tau: outcome.tau_applied.into(),
            command_seq,
            wake_late_ns,
            round_trip_ns,
            physics_ns,
            compute_ns,
            state_latency_ns,
            misses_total: self.summary.deadline_misses,
            step_wall_ns: publish_wall_ns,
            flags,
            _pad: 0,
        };
        if self.step_pub.send_copy(report).map_or(true, |n| n == 0) {
            // The recorder is the step reports' subscriber: it is gone or full.
            self.summary.recorder_drops += 1;
        }
        if !self.plant.state_is_finite() {
            self.summary.non_finite_at = Some(k + 1);
            self.event(EventKind::StateNonFinite, k + 1, (k + 1) as i64, 0);
            return StepEnd::NonFinite;
        }
        if stopped {
            return StepEnd::Stopped;
        }
        StepEnd::Continue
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
            q: self.plant.q().into(),
            dq: self.plant.dq().into(),
            publish_mono_ns,
            publish_wall_ns,
            flags,
            _pad: 0,
        });
        wake_peer(&self.state_ready, self.cfg.runtime.wake);
        (publish_mono_ns, publish_wall_ns)
    }

    /// Exchanges warm-up states with the controller before step 0, one per
    /// period from `first_period_ns` on, until it has answered
    /// `[runtime] warmup_answers` of them within `budget_ns` of their
    /// publication, the last `watchdog_periods` in a row (docs/protocol.md,
    /// "Warm-up"). Each warm-up state
    /// carries x_0; the physics step runs on a copy of the arm whose result
    /// is thrown away, so the run's trajectory is that of `npd sim`. Returns
    /// the start of the first period after the warm-up (step 0's), or
    /// `None` when `stop()` ended it.
    pub fn warm_up(
        &mut self,
        first_period_ns: u64,
        budget_ns: u64,
        stop: &dyn Fn() -> bool,
    ) -> Result<Option<u64>> {
        let need = self.cfg.runtime.warmup_answers;
        let period = (1e9 / self.cfg.loop_.rate_hz) as u64;
        let timeout_ns = self.cfg.runtime.startup_timeout_ms * 1_000_000;
        let mut scratch = self.plant.clone();
        let mut w = WarmUp {
            needed: need,
            ..WarmUp::default()
        };
        // Answers in time in all, and the last ones in a row: enough that
        // step 0 does not start on a streak that would trip the watchdog.
        let streak = self.cfg.runtime.watchdog_periods.min(need);
        let (mut next, mut in_a_row) = (first_period_ns, 0);
        while w.answered < u64::from(need) || in_a_row < streak {
            rt::sleep_until(next, stop);
            if stop() {
                return Ok(None);
            }
            if mono_ns().saturating_sub(first_period_ns) > timeout_ns {
                bail!("{}", warm_up_failure(&w, streak, budget_ns, timeout_ns));
            }
            let seq = WARMUP_SEQ_BASE + w.sent;
            let (published, _) = self.publish_state(seq, 0.0, STATE_WARMUP);
            w.sent += 1;
            if self.warm_answer(seq, published.saturating_add(budget_ns), stop) {
                w.answered += 1;
                in_a_row += 1;
            } else {
                in_a_row = 0;
            }
            scratch.clone_from(&self.plant);
            let _ = scratch.step(&Vector2::zeros());
            // The step report's loan, written and dropped unsent: its pages
            // are touched before step 0, and the recorder sees nothing.
            if let Ok(sample) = self.step_pub.loan_uninit() {
                drop(sample.write_payload(StepReport::default()));
            }
            // After a stall, the next period on the grid that is still ahead.
            next += period;
            let now = mono_ns();
            if next <= now {
                next += (now - next) / period * period + period;
            }
        }
        w.duration_ns = mono_ns().saturating_sub(first_period_ns);
        self.summary.warm_up = Some(w);
        self.event(EventKind::WarmUp, 0, w.answered as i64, w.sent as i64);
        Ok(Some(next))
    }

    /// Waits until `deadline_ns` for the answer to warm-up state `seq`;
    /// answers to earlier warm-up states (and anything else) are dropped.
    fn warm_answer(&self, seq: u64, deadline_ns: u64, stop: &dyn Fn() -> bool) -> bool {
        let waiter = Waiter::new(&self.torque_sub, &self.torque_ready, self.cfg.runtime.wake);
        loop {
            match waiter.wait_until(deadline_ns, stop) {
                Ok(t) if t.seq == seq => return true,
                Ok(_) => continue,
                Err(_) => return false,
            }
        }
    }

    /// Takes the torques queued for step k: with `deadline_ns`, waits until
    /// the answer to x_k, a seq from the future, the deadline or `stop()`;
    /// without, only what is already queued (before x_k is out: anything
    /// there is for an earlier state, or from the future). Late answers to
    /// earlier states are kept as evidence of their misses; an answer to a
    /// state already answered is a duplicate, counted in the run and in
    /// `wrong_answers`, the controller's own evidence against it.
    fn take_answers(
        &mut self,
        k: u64,
        deadline_ns: Option<u64>,
        stop: &dyn Fn() -> bool,
    ) -> Awaited {
        let waiter = Waiter::new(&self.torque_sub, &self.torque_ready, self.cfg.runtime.wake);
        let mut out = Awaited::default();
        loop {
            let next = match deadline_ns {
                Some(d) => waiter.wait_until(d, stop),
                None => waiter.try_take().ok_or(NoMessage::TimedOut),
            };
            match next {
                Ok(t) if t.seq == k && deadline_ns.is_some() => {
                    out.answer = Some((t, mono_ns()));
                    return out;
                }
                // A late answer to a warm-up state: not an answer to anything
                // of the run.
                Ok(t) if is_warmup_seq(t.seq) => {}
                Ok(t)
                    if t.seq < k
                        && k - t.seq < 64
                        && self.answered_mask & (1 << (t.seq % 64)) != 0 =>
                {
                    self.summary.duplicate_answers += 1;
                    out.wrong_answers += 1;
                }
                Ok(t) if t.seq < k => {
                    // An answer that missed its deadline: keep what its
                    // timestamps say, for the miss's cause.
                    late_answer(&mut self.summary.misses, &t, mono_ns());
                    if k - t.seq < 64 {
                        self.answered_mask |= 1 << (t.seq % 64);
                    }
                    if deadline_ns.is_some() {
                        out.earlier_answers += 1;
                    }
                }
                Ok(_) => {
                    // A seq from the future is not an answer to anything we
                    // sent: the controller is confused. This step gets the
                    // safe action at once (waiting on would only make a
                    // lockstep controller wait for a state that never comes).
                    out.future_seq = true;
                    out.wrong_answers += 1;
                    return out;
                }
                Err(NoMessage::TimedOut) => return out,
                Err(NoMessage::Stopped) => {
                    out.stopped = true;
                    return out;
                }
            }
        }
    }

    /// The plant trusts nothing it receives.
    fn check_torque(&self, t: &Torque) -> Result<(), i64> {
        let limits = self.plant.model().torque_limits;
        for j in 0..JOINTS {
            let x = t.tau_cmd[j];
            if !x.is_finite() {
                return Err(REJECT_NOT_FINITE);
            }
            if x.abs() > self.cfg.runtime.absurd_torque_multiple * limits[j] {
                return Err(REJECT_ABSURD);
            }
        }
        Ok(())
    }
}

/// The one line `npd run` prints when the controller never warmed up.
fn warm_up_failure(w: &WarmUp, streak: u32, budget_ns: u64, timeout_ns: u64) -> String {
    format!(
        "the controller answered {} of {} warm-up states within the torque budget of {} µs (needed: {}, the last {streak} in a row) within the start-up timeout of {} ms ([runtime] warmup_answers, startup_timeout_ms; docs/protocol.md, \"Warm-up\")",
        w.answered,
        w.sent,
        budget_ns / 1000,
        w.needed,
        timeout_ns / 1_000_000
    )
}

/// Attaches a late answer to the record of the miss it answers (one of
/// the last few: older answers are not looked for).
fn late_answer(misses: &mut [MissRecord], t: &Torque, received: u64) {
    // Every later state that missed went out while the controller was still
    // busy with this one: a backlog of its own (the plant's clock says so).
    for m in misses.iter_mut().rev().take(64) {
        if m.step > t.seq {
            m.earlier_answers += 1;
        }
    }
    let Some(m) = misses.iter_mut().rev().take(64).find(|m| m.step == t.seq) else {
        return;
    };
    if m.answer.is_some() {
        return;
    }
    let publish = m.publish_mono_ns;
    m.answer = Some(LateAnswer {
        state_latency_ns: (publish..=received)
            .contains(&t.state_received_mono_ns)
            .then(|| t.state_received_mono_ns - publish),
        compute_ns: t.compute_ns,
        round_trip_ns: received.saturating_sub(publish),
        answer_published_ns: (publish..=received)
            .contains(&t.publish_mono_ns)
            .then(|| t.publish_mono_ns - publish),
    });
}

/// Runs the plant process to the end of the run.
pub fn run(args: &ProcessArgs) -> Result<PlantSummary> {
    npd_ipc::run_process(args, |cfg, run, stop_signal| {
        run_loop(args, cfg, run, stop_signal)
    })
}

fn run_loop(
    args: &ProcessArgs,
    cfg: Config,
    run: &RunId,
    stop_signal: &StopSignal,
) -> Result<PlantSummary> {
    let node = services::create_node(run, "plant")?;
    let mut lp = PlantLoop::new(&node, run, &cfg)?;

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
    if let Some(sig) = lp.summary.interrupted_by {
        lp.event(
            EventKind::Interrupted,
            lp.summary.steps_run,
            i64::from(sig),
            0,
        );
    }
    lp.summary.loop_seconds = (mono_ns().saturating_sub(t0)) as f64 / 1e9;
    lp.summary.peak_rss_bytes = rt::peak_rss_bytes();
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
    let lat = dir.join("latency");
    let length = Duration::from_secs_f64(lp.summary.loop_seconds.max(0.0));
    for h in [&lp.wake_late, &lp.start_late, &lp.round_trip, &lp.physics] {
        h.write_files(&lat, started, length)
            .with_context(|| format!("writing {} histograms to {}", h.name, lat.display()))?;
    }
    let path = dir.join("plant-summary.json");
    std::fs::write(&path, serde_json::to_vec_pretty(&lp.summary)?)
        .with_context(|| format!("writing {}", path.display()))
}
