//! What a run's facts say about it: its outcome (and so the exit status),
//! its `FAULT:` lines, and its plain notes. Pure: no process, no file.
//!
//! A `FAULT:` line is printed only for a fault: the controller's (a watchdog
//! trip with a miss of its own, a rejected torque, a controller process that
//! failed), an incomplete recording, a non-finite state, or a plant that
//! failed. One line per kind, so a controller-fault run has exactly one. A
//! watchdog trip that was the machine's is a plain line with its causes.

use super::summary::{Outcome, RunSummary};

/// The facts that decide a run's outcome.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RunFacts {
    /// A signal stopped the run.
    pub interrupted: bool,
    /// The plant exited 0.
    pub plant_ok: bool,
    /// The state became non-finite.
    pub unstable: bool,
    /// Every step run is in the log and the recorder exited 0.
    pub recording_complete: bool,
    /// A watchdog trip of the controller's own, or a rejected torque.
    pub controller_fault: bool,
    /// Plant, controller and recorder all exited 0.
    pub processes_ok: bool,
    /// More than half of the steps run applied the safe action.
    pub mostly_safe_action: bool,
}

impl RunFacts {
    /// The outcome, in order of precedence: a signal, a plant that failed,
    /// an unstable state, an incomplete log, the controller's fault.
    pub fn outcome(&self) -> Outcome {
        if self.interrupted {
            Outcome::Interrupted
        } else if self.unstable {
            Outcome::Unstable
        } else if !self.plant_ok {
            // The plant died or never started: nothing else is meaningful.
            Outcome::Failed
        } else if !self.recording_complete {
            Outcome::RecordingIncomplete
        } else if self.controller_fault {
            Outcome::ControllerFault
        } else if self.processes_ok && !self.mostly_safe_action {
            Outcome::Ok
        } else {
            Outcome::Failed
        }
    }
}

/// What the supervisor saw while the run went on, sorted by whose it is.
#[derive(Debug, Clone, Default)]
pub struct Findings {
    /// The controller's faults (its process failed, and so on).
    pub controller: Vec<String>,
    /// Why the recording is incomplete.
    pub recording: Vec<String>,
    /// The plant's failure.
    pub plant: Vec<String>,
    /// Plain notes, not faults.
    pub notes: Vec<String>,
}

impl Findings {
    /// Adds what the run's summary says: the watchdog's trips (the
    /// controller's, or a plain line when the machine's), rejected torques,
    /// steps missing from the log.
    pub fn judge(&mut self, s: &RunSummary) {
        if s.interrupted {
            self.notes.push(format!(
                "interrupted by a signal after {} of the {} steps planned",
                s.steps_run, s.steps_planned
            ));
        }
        let trips = s.controller_lost_at.len() as u64;
        if s.watchdog_trips_controllers > 0 {
            self.controller.push(format!(
                "the plant's watchdog took the controller for lost {trips} time(s) (first at step {}), {} of them on misses of its own; closed-loop control resumed {} time(s); the safe action ran for {} steps",
                s.controller_lost_at[0],
                s.watchdog_trips_controllers,
                s.controller_resumed_at.len(),
                s.safe_action_steps
            ));
        }
        if s.watchdog_trips_not_controllers > 0 {
            let causes: Vec<String> = s
                .watchdog_trip_causes
                .iter()
                .map(|(c, n)| format!("{c} {n}"))
                .collect();
            let held = if s.watchdog_trips_controllers == 0 {
                format!(
                    "; the safe action held the arm for {} steps",
                    s.safe_action_steps
                )
            } else {
                String::new()
            };
            self.notes.push(format!(
                "watchdog: {} trip(s) on misses that were not the controller's ({}){held}; not a controller fault (DIR/misses.json)",
                s.watchdog_trips_not_controllers,
                causes.join(", ")
            ));
        }
        if s.torques_rejected > 0 {
            self.controller.push(format!(
                "{} torques rejected by the plant (non-finite, absurd, or answering a state not yet published)",
                s.torques_rejected
            ));
        }
        if let Some(note) = behind_schedule(s) {
            self.notes.push(note);
        }
        if !s.recording_complete {
            self.recording.push(if s.recorded_steps < s.steps_run {
                format!(
                    "the log holds {} of the {} steps run",
                    s.recorded_steps, s.steps_run
                )
            } else {
                format!(
                    "the recorder missed {} step report(s)",
                    s.recorder_report_gaps.max(1)
                )
            });
        }
    }

    /// The `FAULT:` lines (one per kind) and the plain notes.
    pub fn lines(self, s: &RunSummary) -> (Vec<String>, Vec<String>) {
        let mut faults = Vec::new();
        // The controller's line says it when it was the controller's doing.
        if s.fault_kinds.mostly_safe_action && self.controller.is_empty() {
            faults.push(format!(
                "the arm spent {} of the {} steps under the safe action: the run did not control it",
                s.safe_action_steps, s.steps_run
            ));
        }
        if let Some(k) = s.non_finite_at {
            faults.push(format!(
                "unstable: the state became non-finite at step {k}, and the plant stopped the run"
            ));
        } else if !self.plant.is_empty() {
            faults.push(self.plant.join("; "));
        }
        if !self.controller.is_empty() {
            faults.push(format!("controller: {}", self.controller.join("; ")));
        }
        if !self.recording.is_empty() {
            faults.push(format!(
                "recording incomplete: {}",
                self.recording.join("; ")
            ));
        }
        (faults, self.notes)
    }
}

/// A realtime run that fell behind its rate because its steps were slow:
/// the plant's physics and the round trip take half a period or more at
/// the median, and the loop ran 2 % or more below its rate. Every step then
/// starts later than the last, no answer need be late, and no deadline is
/// missed (a stall of the machine alone is told by its misses instead).
fn behind_schedule(s: &RunSummary) -> Option<String> {
    let p50 = |name: &str| {
        let line = s.latency.iter().find(|l| l.name == name);
        line.map_or(0.0, |l| l.p.p50 as f64)
    };
    let physics = p50(npd_protocol::names::hist::PLANT_PHYSICS);
    let round_trip = p50(npd_protocol::names::hist::PLANT_ROUND_TRIP);
    let period_ns = 1e9 / s.rate_hz;
    let slow = physics + round_trip >= 0.5 * period_ns;
    let behind = s.steps_per_second < 0.98 * s.rate_hz;
    (s.mode == "realtime" && s.steps_run > 0 && slow && behind).then(|| {
        format!(
            "the loop ran at {:.0} steps/s, not {:.0}: the plant's physics ({:.0} µs a step at the median) and the round trip ({:.0} µs) fill its {:.0} µs period, so each step started later than the last; a lower rate_hz, or fewer [loop] integrator_substeps where the arm's damping allows, would keep it",
            s.steps_per_second,
            s.rate_hz,
            physics / 1e3,
            round_trip / 1e3,
            period_ns / 1e3
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clean() -> RunFacts {
        RunFacts {
            plant_ok: true,
            recording_complete: true,
            processes_ok: true,
            ..RunFacts::default()
        }
    }

    /// A run whose watchdog tripped twice at steps 10 and 40.
    fn tripped(controllers: u64) -> RunSummary {
        RunSummary {
            steps_run: 100,
            recorded_steps: 100,
            recording_complete: true,
            controller_lost_at: vec![10, 40],
            controller_resumed_at: vec![12, 42],
            safe_action_steps: 4,
            watchdog_trips_controllers: controllers,
            watchdog_trips_not_controllers: 2 - controllers,
            watchdog_trip_causes: [("machine".to_owned(), 3), ("preempted".to_owned(), 3)]
                .into_iter()
                .take(if controllers == 2 { 0 } else { 2 })
                .collect(),
            ..RunSummary::default()
        }
    }

    fn judged(s: &RunSummary) -> (Vec<String>, Vec<String>) {
        let mut f = Findings::default();
        f.judge(s);
        f.lines(s)
    }

    /// A run at 1 kHz that reached `steps_per_second`, its physics and
    /// round trip taking `physics_us` and 100 µs at the median.
    fn physics_of(physics_us: u64, steps_per_second: f64, mode: &str) -> RunSummary {
        let line = |name: &str, us: u64| npd_report::report::LatencyLine {
            name: name.into(),
            p: npd_realtime::latency::Percentiles {
                count: 100,
                p50: us * 1000,
                ..Default::default()
            },
        };
        RunSummary {
            mode: mode.into(),
            steps_run: 100,
            recorded_steps: 100,
            recording_complete: true,
            rate_hz: 1000.0,
            steps_per_second,
            latency: vec![
                line(npd_protocol::names::hist::PLANT_PHYSICS, physics_us),
                line(npd_protocol::names::hist::PLANT_ROUND_TRIP, 100),
            ],
            ..RunSummary::default()
        }
    }

    #[test]
    fn a_loop_its_slow_steps_kept_below_its_rate_is_said_and_not_blamed_on_anyone() {
        // TIAGo's arm at 100 substeps: 793 µs of physics, 956 steps/s.
        let (faults, notes) = judged(&physics_of(793, 956.0, "realtime"));
        assert!(faults.is_empty(), "{faults:?}");
        assert_eq!(notes.len(), 1, "{notes:?}");
        let says = "the loop ran at 956 steps/s, not 1000: the plant's physics (793 µs a step at the median) and the round trip (100 µs) fill its 1000 µs period";
        assert!(notes[0].starts_with(says), "{notes:?}");
        // At its rate, fast steps (a stall cost the rate), or lockstep: nothing.
        let none = Vec::<String>::new();
        assert_eq!(judged(&physics_of(793, 995.0, "realtime")).1, none);
        assert_eq!(judged(&physics_of(50, 900.0, "realtime")).1, none);
        assert_eq!(judged(&physics_of(1355, 700.0, "lockstep")).1, none);
    }

    #[test]
    fn the_machines_trips_are_a_plain_line_with_their_causes_not_a_fault() {
        let (faults, notes) = judged(&tripped(0));
        assert!(faults.is_empty(), "{faults:?}");
        assert_eq!(notes.len(), 1, "{notes:?}");
        assert!(
            notes[0].contains("2 trip(s)")
                && notes[0].contains("machine 3, preempted 3")
                && notes[0].contains("4 steps"),
            "{notes:?}"
        );
    }

    #[test]
    fn a_controller_fault_is_one_line_however_many_things_the_controller_did() {
        let mut s = tripped(1);
        s.torques_rejected = 5;
        let mut f = Findings::default();
        f.controller
            .push("the controller failed with status 7 during the run".into());
        f.judge(&s);
        let (faults, notes) = f.lines(&s);
        assert_eq!(faults.len(), 1, "{faults:?}");
        assert!(faults[0].starts_with("controller: "), "{faults:?}");
        for part in ["status 7", "1 of them", "5 torques rejected"] {
            assert!(faults[0].contains(part), "{part}: {faults:?}");
        }
        // The trip that was the machine's is still said, plainly.
        assert_eq!(notes.len(), 1, "{notes:?}");
    }

    #[test]
    fn an_unstable_run_says_so_once_not_as_a_plant_failure() {
        let s = RunSummary {
            non_finite_at: Some(77),
            recording_complete: true,
            ..RunSummary::default()
        };
        let mut f = Findings::default();
        f.plant.push("the plant failed with status 1".into());
        let (faults, _) = f.lines(&s);
        assert_eq!(faults.len(), 1, "{faults:?}");
        assert!(faults[0].contains("non-finite at step 77"), "{faults:?}");
    }

    #[test]
    fn each_fact_gives_its_exit_status_in_order_of_precedence() {
        assert_eq!(clean().outcome().exit_status(), 0);
        let with = |f: fn(&mut RunFacts)| {
            let mut r = clean();
            f(&mut r);
            r.outcome().exit_status()
        };
        assert_eq!(with(|r| r.controller_fault = true), 3);
        assert_eq!(with(|r| r.processes_ok = false), 1);
        assert_eq!(with(|r| r.mostly_safe_action = true), 1);
        assert_eq!(
            with(|r| {
                r.mostly_safe_action = true;
                r.controller_fault = true
            }),
            3
        );
        assert_eq!(
            with(|r| {
                r.controller_fault = true;
                r.recording_complete = false
            }),
            4
        );
        assert_eq!(
            with(|r| {
                r.recording_complete = false;
                r.unstable = true;
                r.plant_ok = false
            }),
            5
        );
        assert_eq!(
            with(|r| {
                r.plant_ok = false;
                r.controller_fault = true
            }),
            1
        );
        assert_eq!(
            with(|r| {
                r.interrupted = true;
                r.unstable = true
            }),
            130
        );
    }
}
