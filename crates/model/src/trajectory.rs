//! One record per control step, and the metrics of a whole run.
//!
//! `npd sim` produces these directly; `npd run` and `npd report` rebuild them
//! from the messages of a log. Scoring goes through one function, so every
//! path reports the same figures for the same trajectory.

use serde::{Deserialize, Serialize};

use crate::config::JOINTS;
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
    pub q: [f64; JOINTS],
    /// q̇(t_k), rad/s.
    pub dq: [f64; JOINTS],
    /// Commanded torque before saturation, N·m.
    pub tau_cmd: [f64; JOINTS],
    /// Torque applied over the period, after saturation, N·m.
    pub tau: [f64; JOINTS],
    /// Proportional gain in force.
    pub kp: [f64; JOINTS],
    /// Derivative gain in force.
    pub kd: [f64; JOINTS],
    /// Position error q_d − q(t_k), rad.
    pub e: [f64; JOINTS],
}

/// A whole run, in step order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// The steps.
    pub steps: Vec<StepRecord>,
    /// q_d, rad.
    pub target: [f64; JOINTS],
    /// Actuator limits, N·m.
    pub torque_limits: [f64; JOINTS],
    /// Control period, s.
    pub period_s: f64,
}

impl Trajectory {
    /// The step-response metrics of each joint.
    pub fn metrics(&self) -> [JointMetrics; JOINTS] {
        let mut score = StepScore::new(self.target, self.torque_limits, self.period_s);
        for s in &self.steps {
            score.step(s);
        }
        score.finish()
    }

    /// The header of [`Trajectory::write_csv`].
    pub const CSV_HEADER: &'static str = "k,t_s,q1_rad,q2_rad,dq1_radps,dq2_radps,tau_cmd1_nm,tau_cmd2_nm,tau1_nm,tau2_nm,kp1,kp2,kd1,kd2,e1_rad,e2_rad";

    /// Writes one CSV line per step (full `f64` precision, round-trippable).
    pub fn write_csv(&self, mut w: impl std::io::Write) -> std::io::Result<()> {
        writeln!(w, "{}", Self::CSV_HEADER)?;
        for s in &self.steps {
            writeln!(
                w,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                s.k,
                s.t,
                s.q[0],
                s.q[1],
                s.dq[0],
                s.dq[1],
                s.tau_cmd[0],
                s.tau_cmd[1],
                s.tau[0],
                s.tau[1],
                s.kp[0],
                s.kp[1],
                s.kd[0],
                s.kd[1],
                s.e[0],
                s.e[1]
            )?;
        }
        Ok(())
    }
}

/// The metrics of a run scored step by step, in memory that does not grow
/// with the steps: what [`Trajectory::metrics`] computes, for a trajectory
/// that is never held whole (a log read as it streams by).
#[derive(Debug, Clone, Copy)]
pub struct StepScore {
    joints: [JointScore; JOINTS],
    steps: u64,
}

impl StepScore {
    /// Before the first step, for set point `target`, actuator limits
    /// `torque_limits` (N·m) and control period `period_s`.
    pub fn new(target: [f64; JOINTS], torque_limits: [f64; JOINTS], period_s: f64) -> StepScore {
        StepScore {
            joints: std::array::from_fn(|j| JointScore::new(target[j], torque_limits[j], period_s)),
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
    pub fn finish(&self) -> [JointMetrics; JOINTS] {
        std::array::from_fn(|j| self.joints[j].finish())
    }
}
