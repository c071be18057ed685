//! The warm-up before step 0 (docs/protocol.md, "Warm-up").

use anyhow::{Result, bail};
use npd_model::JointVec;
use npd_protocol::wire::*;
use npd_realtime::rt::{self, mono_ns};
use npd_realtime::wake::Waiter;

use super::{PlantLoop, WarmUp};

impl PlantLoop {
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
            let _ = scratch.step(&JointVec::zeros(scratch.dof()));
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
