//! `npd replay --verify [--controller CONFIG]`: the recorded controller (or
//! another config's) re-run on the recorded states, torque by torque.

use std::path::PathBuf;

use anyhow::{Result, bail};
use npd_control::Controller;
use npd_log::join::SeqJoin;
use npd_log::read::Message;
use npd_log::records::{StateRecord, TorqueRecord};
use npd_model::JointVec;
use serde::Serialize;

use crate::commands::LogConsumer;

use super::args::ReplayArgs;
use super::shared::*;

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

pub(super) fn verify(args: &ReplayArgs) -> Result<u8> {
    let (log, cfg, v) = crate::commands::scan_log(&args.log, |o, cfg| {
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

pub(super) fn compare_controller(args: &ReplayArgs, other: &std::path::Path) -> Result<u8> {
    let (log, _, c) = crate::commands::scan_log(&args.log, |_, cfg| {
        let ocfg = crate::commands::load_config(other)?;
        crate::commands::require_builtin_law(&ocfg, other, "npd replay --verify --controller")?;
        crate::commands::require_same_joints((cfg, "the log's"), &ocfg, other, "--controller")?;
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
