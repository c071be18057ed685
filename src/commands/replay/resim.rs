//! `npd replay --resim`: the plant re-integrating the recorded commands,
//! and `npd sim` of the recorded config stepping beside the log.

use std::path::PathBuf;

use anyhow::{Context, Result};
use npd_log::join::StepJoin;
use npd_log::read::{LogReader, Message};
use npd_model::StepRecord;
use npd_plant::ArmPlant;
use serde::Serialize;

use crate::commands::LogConsumer;
use npd_sim::ClosedLoop;

use super::args::ReplayArgs;
use super::shared::*;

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
    /// Steps compared: every step the log holds (all of a whole log),
    /// but for the last step of an interrupted run.
    steps_compared: usize,
    /// The step from which the log holds nothing to compare, if it ends
    /// early.
    #[serde(skip_serializing_if = "Option::is_none")]
    not_compared_from: Option<u64>,
    /// Steps missing within the log (a stalled recorder's gap): the plant
    /// takes up again from the state after each gap, `npd sim` steps on.
    steps_missing: u64,
    /// The first of them.
    #[serde(skip_serializing_if = "Option::is_none")]
    first_missing_step: Option<u64>,
    /// The runs of steps they make.
    gaps: u64,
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
    /// The step after the last one taken: steps taken and steps missing.
    steps: usize,
    /// Steps taken from the log.
    taken: usize,
    plant: ArmPlant,
    plant_diff: Option<u64>,
    /// `None` for an external controller (not re-run).
    sim: Option<ClosedLoop>,
    sim_steps: usize,
    sim_error: Option<npd_sim::SimError>,
    loop_diff: Option<u64>,
    max_dq: f64,
    /// Steps missing before the last one taken, the first of them, and
    /// the runs they make.
    missing: u64,
    first_missing: Option<u64>,
    runs: u64,
    /// Runs of steps missing: each `recorder_gap` event's first step.
    gaps: Vec<u64>,
    /// The steps the plant ran, from its `stop` event.
    ran: Option<u64>,
}

impl Resim {
    fn take(&mut self, a: StepRecord) {
        if a.k < self.steps as u64 {
            return;
        }
        if a.k > self.steps as u64 {
            self.skip_to(&a);
        }
        self.steps += 1;
        self.taken += 1;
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

    /// Past a gap before `a`: the plant put where the log has it (the
    /// state it had: the re-integration stays bit for bit), and `npd sim`
    /// stepped through the missing steps.
    fn skip_to(&mut self, a: &StepRecord) {
        self.first_missing.get_or_insert(self.steps as u64);
        self.runs += 1;
        self.missing += a.k - self.steps as u64;
        if self.plant_diff.is_none() {
            self.plant.set_state(&a.q, &a.dq);
        }
        while (self.steps as u64) < a.k {
            self.steps += 1;
            if self.next_sim().is_none() {
                break;
            }
        }
        self.steps = a.k as usize;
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
        if let Message::Event(e) = m {
            match (e.kind.as_str(), e.source.as_str()) {
                ("recorder_gap", _) => self.gaps.push(e.seq),
                // The plant's `stop` is logged at the step after its last.
                ("stop", "plant") => self.ran = Some(e.seq),
                _ => {}
            }
        }
        let mut join = std::mem::take(&mut self.join);
        join.push(m, &mut |a| self.take(a));
        self.join = join;
    }

    fn end(&mut self) {
        let mut join = std::mem::take(&mut self.join);
        join.finish(&mut |a| self.take(a));
        self.join = join;
        // Steps lost at the very end have no later step to show the gap:
        // the recorder's event says where it began, the plant's `stop`
        // how many steps ran.
        let at = self.steps as u64;
        if let Some(ran) = self.ran.filter(|&n| n > at && self.gaps.contains(&at)) {
            self.first_missing.get_or_insert(at);
            self.runs += 1;
            self.missing += ran - at;
            while (self.steps as u64) < ran && self.next_sim().is_some() {
                self.steps += 1;
            }
            self.steps = ran as usize;
        }
        // Whether the simulation has a step beyond the log's: one is enough
        // to tell that the log is shorter (simulating the rest of an
        // interrupted 600 s run took 48 s of a test).
        let _ = self.next_sim();
    }
}

pub(super) fn resim(args: &ReplayArgs) -> Result<u8> {
    let (log, _, r) = crate::commands::scan_log(&args.log, |o, cfg| {
        let chain = o.chain(&args.log)?;
        Ok(Resim {
            join: StepJoin::default(),
            steps: 0,
            taken: 0,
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
            missing: 0,
            first_missing: None,
            runs: 0,
            gaps: Vec::new(),
            ran: None,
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
    // A log that ends early (unfinished, rebuilt, interrupted by a signal)
    // is compared over the steps it holds; any other must hold them all.
    let interrupted = log.events.get("interrupted").is_some_and(|n| *n > 0);
    let whole = log.finished && !interrupted;
    let ends_early = r.steps < r.sim_steps && !whole;
    if r.steps != r.sim_steps && loop_diff.is_none() && external.is_none() && !ends_early {
        loop_diff = Some(r.steps.min(r.sim_steps) as u64);
    }
    // The step a signal cut short may apply an older torque (the plant's
    // wait for its answer ended): an interrupted log's last step is left
    // out of the comparison.
    let last = (r.steps as u64).saturating_sub(1);
    let cut_short = interrupted && loop_diff == Some(last);
    if cut_short {
        loop_diff = None;
    }
    let steps_compared = r.taken - usize::from(cut_short);
    let compared_until =
        (ends_early || cut_short).then_some(if cut_short { last } else { r.steps as u64 });
    let (missing, first_missing, runs) = (r.missing, r.first_missing, r.runs);
    let (plant_diff, max_dq) = (r.plant_diff, r.max_dq);
    let cause = match loop_diff {
        Some(k) => Some(difference_cause(&args.log, k)?),
        None => None,
    };
    let loop_compared = external.is_none();
    let r = ResimResult {
        log: args.log.clone(),
        steps: r.taken,
        deadline_misses_in_log: log.deadline_misses as usize,
        plant_reproduces_log: plant_diff.is_none(),
        plant_first_difference: plant_diff,
        closed_loop_identical: loop_compared.then_some(loop_diff.is_none()),
        closed_loop_first_difference: loop_diff,
        closed_loop_first_difference_cause: cause,
        max_abs_q_difference_rad: loop_compared.then_some(max_dq),
        steps_compared,
        not_compared_from: compared_until,
        steps_missing: missing,
        first_missing_step: first_missing,
        gaps: runs,
        closed_loop_not_compared: external,
    };
    if args.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        match r.plant_first_difference {
            None => println!(
                "plant: the recorded commands, re-integrated, give the recorded states bit for bit ({} steps{})",
                r.steps,
                gaps(&r)
            ),
            Some(k) => println!("plant: the re-integrated state differs from the log at step {k}"),
        }
        match r.closed_loop_first_difference {
            None if r.closed_loop_not_compared.is_some() => println!(
                "closed loop: not compared: {}",
                r.closed_loop_not_compared.as_deref().unwrap_or_default()
            ),
            None => println!(
                "closed loop: npd sim of the recorded config equals the log bit for bit{}{}",
                r.not_compared_from.map_or(String::new(), |k| format!(
                    " up to step {k} (the log holds no step {k} or later: it ends early)"
                )),
                gaps(&r)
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

/// ", past the 1408 steps missing from step 300", or nothing.
fn gaps(r: &ResimResult) -> String {
    match (r.first_missing_step, r.gaps) {
        (None, _) => String::new(),
        (Some(k), 1) => format!(", past the {} steps missing from step {k}", r.steps_missing),
        (Some(k), n) => format!(
            ", past {} steps missing in {n} gaps, the first at step {k}",
            r.steps_missing
        ),
    }
}
