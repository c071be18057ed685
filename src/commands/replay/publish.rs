//! `npd replay --publish`: the recorded states and torques, republished
//! into a run's services at the recorded timing.

use std::time::Duration;

use anyhow::{Context, Result, bail};
use npd_log::join::SeqJoin;
use npd_log::read::{LogReader, Message};
use npd_log::records::{StateRecord, TorqueRecord};
use npd_model::JointVec;
use npd_protocol::services::{self, LoopServices, RunId};
use npd_protocol::wire::{JointState, STATE_LAST, Torque};
use npd_realtime::StopSignal;
use npd_realtime::rt::{mono_ns, sleep_until, wall_ns};

use crate::commands::LogConsumer;

use super::args::{ReplayArgs, Topic};
use super::shared::*;

/// Counts the states `--publish` sends: from the first at or after
/// `--start` to the end.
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

pub(super) fn publish(args: &ReplayArgs) -> Result<u8> {
    // A first pass checks the whole log (as every other action does before
    // it acts) and counts what will be sent.
    let (log, _, from) = crate::commands::scan_log(&args.log, |_, _| {
        Ok(FromStart {
            start: args.start,
            count: 0,
        })
    })?;
    note_recovery(&log);
    if from.count == 0 {
        return Err(crate::commands::bad_arg(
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
