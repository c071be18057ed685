//! One step of the plant: x_k out, τ_k in (or a miss), the physics, the
//! step report. Nothing here waits on a peer beyond the torque budget.

use npd_model::JointVec;
use npd_model::config::Mode;
use npd_model::records::{LateAnswer, MissRecord};
use npd_protocol::wire::*;
use npd_realtime::rt::mono_ns;
use npd_realtime::wake::{NoMessage, Waiter};

use super::{MAX_TRIP_RECORDS, PlantLoop, StepEnd};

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

/// What a step found, for its report.
#[derive(Debug, Clone, Copy, Default)]
struct StepFacts {
    flags: u32,
    /// The step gets the safe action.
    safe: bool,
    round_trip_ns: u64,
    state_latency_ns: u64,
    compute_ns: u64,
}

impl PlantLoop {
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
        let (q, dq) = (self.plant.q(), self.plant.dq());
        let (published, a) = self.exchange(k, last, torque_budget_ns, stop);
        let mut f = StepFacts::default();
        match a.answer {
            Some((t, received)) => self.accept(k, &t, published.0, received, &mut f),
            // A signal ended the wait: not the controller's miss. A
            // future seq is a rejection, handled below, not a miss.
            None if a.stopped || a.future_seq => {}
            None => self.record_miss(k, published.0, wake_late_ns, &a, &mut f),
        }
        if a.future_seq {
            self.reject_future_seq(k, &mut f);
        }
        f.safe |= self.lost;
        let (tau_cmd, command_seq) = self.command(&q, &dq, &mut f);
        self.apply(
            k,
            last,
            (tau_cmd, command_seq),
            wake_late_ns,
            published.1,
            f,
        );
        if !self.plant.state_is_finite() {
            self.summary.non_finite_at = Some(k + 1);
            self.event(EventKind::StateNonFinite, k + 1, (k + 1) as i64, 0);
            return StepEnd::NonFinite;
        }
        if a.stopped {
            return StepEnd::Stopped;
        }
        StepEnd::Continue
    }

    /// Takes what came before x_k, publishes x_k and waits for its answer
    /// until the budget is spent; returns the publication's CLOCK_MONOTONIC
    /// and CLOCK_REALTIME (ns) and what came.
    fn exchange(
        &mut self,
        k: u64,
        last: bool,
        torque_budget_ns: u64,
        stop: &dyn Fn() -> bool,
    ) -> ((u64, u64), Awaited) {
        let t = self.cfg.loop_.time_of_step(k);
        let state_flags = if last { STATE_LAST } else { 0 };
        // What came while the plant slept was sent before x_k: late answers
        // (or duplicates), not answers to x_k.
        self.answered_mask &= !(1 << (k % 64));
        let early = self.take_answers(k, None, &|| false);
        let published = self.publish_state(k, t, state_flags);
        let torque_deadline_ns = published.0.saturating_add(torque_budget_ns);
        let a = if early.future_seq {
            early
        } else {
            let mut a = self.take_answers(k, Some(torque_deadline_ns), stop);
            a.wrong_answers += early.wrong_answers;
            a
        };
        if a.answer.is_some() {
            self.answered_mask |= 1 << (k % 64);
        }
        (published, a)
    }

    /// The answer to x_k came in time: its timings, and the torque held or
    /// rejected.
    fn accept(&mut self, k: u64, t: &Torque, published: u64, received: u64, f: &mut StepFacts) {
        f.round_trip_ns = received.saturating_sub(published);
        self.round_trip.record(f.round_trip_ns);
        // Timestamps are only believed when they fall inside the round trip.
        if (published..=received).contains(&t.state_received_mono_ns) {
            f.state_latency_ns = t.state_received_mono_ns - published;
        }
        if t.compute_ns <= f.round_trip_ns {
            f.compute_ns = t.compute_ns;
        }
        match self.check_torque(t) {
            Ok(()) => {
                self.held = *t;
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
                    REJECT_WRONG_DOF => self.summary.rejected_wrong_dof += 1,
                    _ => self.summary.rejected_absurd += 1,
                }
                f.flags |= STEP_TORQUE_REJECTED;
                f.safe = true;
                self.event(EventKind::TorqueRejected, k, k as i64, reason);
            }
        }
    }

    /// No answer to x_k in time: a miss, kept with its evidence, and the
    /// watchdog counting towards a lost controller.
    fn record_miss(
        &mut self,
        k: u64,
        published: u64,
        wake_late_ns: i64,
        a: &Awaited,
        f: &mut StepFacts,
    ) {
        self.summary.deadline_misses += 1;
        let record = MissRecord {
            step: k,
            publish_mono_ns: published,
            plant_late_ns: wake_late_ns,
            answer: None,
            wrong_answers: a.wrong_answers,
            earlier_answers: a.earlier_answers,
        };
        if self.summary.misses.len() < self.summary.misses.capacity() {
            self.summary.misses.push(record);
        } else {
            self.summary.misses_not_kept += 1;
        }
        f.flags |= STEP_DEADLINE_MISS;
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
        } else if !self.lost && !a.stopped {
            self.event(EventKind::DeadlineMiss, k, k as i64, 0);
        }
    }

    /// A torque with the seq of a state not yet published: rejected, and
    /// this step gets the safe action.
    fn reject_future_seq(&mut self, k: u64, f: &mut StepFacts) {
        self.summary.torques_rejected += 1;
        self.summary.rejected_future_seq += 1;
        f.flags |= STEP_TORQUE_REJECTED;
        if !f.safe {
            self.event(EventKind::TorqueRejected, k, k as i64, REJECT_FUTURE_SEQ);
        }
        f.safe = true;
    }

    /// The torque this step applies and the seq it answered (`u64::MAX`
    /// for none): the last good torque is held through a miss; a rejected
    /// torque or a lost controller gets the safe action instead.
    fn command(&mut self, q: &[f64], dq: &[f64], f: &mut StepFacts) -> (JointVec, u64) {
        if f.safe {
            f.flags |= STEP_SAFE_ACTION;
            self.summary.safe_action_steps += 1;
            (self.safe_torque(q, dq), u64::MAX)
        } else if self.held_valid {
            (self.held.tau_cmd(), self.held.seq)
        } else {
            (JointVec::zeros(q.len()), u64::MAX)
        }
    }

    /// Steps the physics under `command` and publishes the step report.
    fn apply(
        &mut self,
        k: u64,
        last: bool,
        (tau_cmd, command_seq): (JointVec, u64),
        wake_late_ns: i64,
        publish_wall_ns: u64,
        mut f: StepFacts,
    ) {
        let p0 = mono_ns();
        let outcome = self.plant.step(&tau_cmd);
        let physics_ns = mono_ns().saturating_sub(p0);
        self.physics.record(physics_ns);
        f.flags |= outcome.saturated << STEP_SATURATED_SHIFT;
        if last {
            f.flags |= STEP_LAST;
        }
        self.summary.steps_run += 1;
        let report = StepReport {
            seq: k,
            tau_cmd: tau_cmd.padded(),
            tau: outcome.tau.padded(),
            command_seq,
            wake_late_ns,
            round_trip_ns: f.round_trip_ns,
            physics_ns,
            compute_ns: f.compute_ns,
            state_latency_ns: f.state_latency_ns,
            misses_total: self.summary.deadline_misses,
            step_wall_ns: publish_wall_ns,
            flags: f.flags,
            dof: tau_cmd.len() as u32,
        };
        if self.step_pub.send_copy(report).map_or(true, |n| n == 0) {
            // The recorder is the step reports' subscriber: it is gone or full.
            self.summary.recorder_drops += 1;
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
        if t.dof as usize != self.plant.dof() {
            return Err(REJECT_WRONG_DOF);
        }
        let limits = &self.cfg.robot.torque_limits_nm;
        for (j, &x) in t.tau_cmd().iter().enumerate() {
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
