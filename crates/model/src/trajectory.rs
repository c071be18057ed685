//! One record per control step, and the metrics of a whole run.
//!
//! `npd sim` produces these directly; `npd run` and `npd report` rebuild them
//! from the messages of a log. Scoring goes through one function, so every
//! path reports the same figures for the same trajectory.

use serde::{Deserialize, Serialize};

use crate::joints::JointVec;
use crate::metrics::{JointMetrics, JointScore};

/// What happened in control step k (state x_k, torque τ_k held over
/// [t_k, t_k+1]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// Step index, from 0.
    pub k: u64,
    /// Simulated time t_k = k / rate, s.
    pub t: f64,
    /// q(t_k), rad.
    pub q: JointVec,
    /// q̇(t_k), rad/s.
    pub dq: JointVec,
    /// Commanded torque before saturation, N·m.
    pub tau_cmd: JointVec,
    /// Torque applied over the period, after saturation, N·m.
    pub tau: JointVec,
    /// Proportional gain in force.
    pub kp: JointVec,
    /// Derivative gain in force.
    pub kd: JointVec,
    /// Position error q_d − q(t_k), rad.
    pub e: JointVec,
}

/// A whole run, in step order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// The steps.
    pub steps: Vec<StepRecord>,
    /// q_d, rad.
    pub target: JointVec,
    /// Actuator limits, N·m.
    pub torque_limits: JointVec,
    /// Control period, s.
    pub period_s: f64,
}

impl Trajectory {
    /// The step-response metrics of each joint.
    pub fn metrics(&self) -> Vec<JointMetrics> {
        let mut score = StepScore::new(self.target, self.torque_limits, self.period_s);
        for s in &self.steps {
            score.step(s);
        }
        score.finish()
    }

    /// The header of [`Trajectory::write_csv`] for `dof` joints: `k,t_s`,
    /// then each per-joint column for joints 1..=dof
    /// (`q1_rad,q2_rad,dq1_radps,…`).
    pub fn csv_header(dof: usize) -> String {
        let mut h = String::from("k,t_s");
        for column in CSV_COLUMNS {
            for j in 1..=dof {
                let (name, unit) = column.split_once('#').expect("name#unit");
                h.push_str(&format!(",{name}{j}{unit}"));
            }
        }
        h
    }

    /// Writes one CSV line per step (full `f64` precision, round-trippable).
    pub fn write_csv(&self, mut w: impl std::io::Write) -> std::io::Result<()> {
        writeln!(w, "{}", Self::csv_header(self.target.len()))?;
        for s in &self.steps {
            write!(w, "{},{}", s.k, s.t)?;
            for v in [&s.q, &s.dq, &s.tau_cmd, &s.tau, &s.kp, &s.kd, &s.e] {
                for x in v.iter() {
                    write!(w, ",{x}")?;
                }
            }
            writeln!(w)?;
        }
        Ok(())
    }
}

/// The per-joint columns of the CSV, in order, as `name#unit`.
const CSV_COLUMNS: [&str; 7] = [
    "q#_rad",
    "dq#_radps",
    "tau_cmd#_nm",
    "tau#_nm",
    "kp#",
    "kd#",
    "e#_rad",
];

/// The metrics of a run scored step by step, in memory that does not grow
/// with the steps: what [`Trajectory::metrics`] computes, for a trajectory
/// that is never held whole (a log read as it streams by).
#[derive(Debug, Clone)]
pub struct StepScore {
    joints: Vec<JointScore>,
    steps: u64,
}

impl StepScore {
    /// Before the first step, for set point `target`, actuator limits
    /// `torque_limits` (N·m) and control period `period_s`.
    pub fn new(target: JointVec, torque_limits: JointVec, period_s: f64) -> StepScore {
        StepScore {
            joints: (0..target.len())
                .map(|j| JointScore::new(target[j], torque_limits[j], period_s))
                .collect(),
            steps: 0,
        }
    }

    /// The next step, in step order.
    pub fn step(&mut self, s: &StepRecord) {
        for (j, score) in self.joints.iter_mut().enumerate() {
            score.sample(s.t, s.q[j]);
            score.command(s.tau_cmd[j]);
        }
        self.steps += 1;
    }

    /// Steps scored.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The metrics of each joint over the steps so far.
    pub fn finish(&self) -> Vec<JointMetrics> {
        self.joints.iter().map(JointScore::finish).collect()
    }
}
