//! The JSON records of the loop's topics (`/joint_state`, `/torque`,
//! `/timing`, `/events`), part of the log format: the same serde structs
//! write and read, so a log round-trips exactly (f64 printed
//! shortest-round-trip and parsed exactly). Their JSON schemas are in
//! [`crate::format`]; a field added here must be added there.
//!
//! Depends on nothing else in the crate: no writer, no reader.

use npd_model::JointVec;
use serde::{Deserialize, Serialize};

/// `/joint_state`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StateRecord {
    /// Step k.
    pub seq: u64,
    /// Simulated time, s.
    pub t: f64,
    /// q, rad.
    pub q: JointVec,
    /// q̇, rad/s.
    pub dq: JointVec,
    /// The target q_d, rad (constant; here so that a viewer plots q against it).
    #[serde(default)]
    pub q_target: JointVec,
}

/// `/torque`. The fields that only a controller message gives are left out
/// (not `null`) in steps that applied none: viewers take one JSON type per field.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TorqueRecord {
    /// Step k.
    pub seq: u64,
    /// Simulated time of step k, s.
    #[serde(default)]
    pub t: f64,
    /// Command applied in step k, before saturation, N·m.
    pub tau_cmd: JointVec,
    /// Torque applied after saturation, N·m.
    pub tau: JointVec,
    /// The saturation limit τ_max (applied torques lie in ±τ_max), N·m.
    #[serde(default)]
    pub tau_max: JointVec,
    /// Proportional gain in force, k_p(e) of eq. (3) (absent when no
    /// controller message was applied).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kp: Option<JointVec>,
    /// Derivative gain in force, k_d(e) of eq. (4).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kd: Option<JointVec>,
    /// Position error, rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub e: Option<JointVec>,
    /// Seq of the controller message applied (absent: none yet, or the safe action).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub command_seq: Option<u64>,
}

/// `/timing`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TimingRecord {
    /// Step k.
    pub seq: u64,
    /// Simulated time of step k, s.
    #[serde(default)]
    pub t: f64,
    /// Plant wake-up lateness, ns.
    pub wake_late_ns: i64,
    /// State → torque round trip seen by the plant, ns.
    pub round_trip_ns: u64,
    /// Controller compute time, ns.
    pub compute_ns: u64,
    /// Plant physics step, ns.
    pub physics_ns: u64,
    /// One-way state latency seen by the controller, ns.
    pub state_latency_ns: u64,
    /// The torque missed its deadline.
    pub deadline_miss: bool,
    /// The torque was rejected by the plant.
    pub torque_rejected: bool,
    /// The plant applied its safe action (controller lost or torque rejected).
    #[serde(default)]
    pub safe_action: bool,
}

/// `/events`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EventRecord {
    /// Step the event belongs to.
    pub seq: u64,
    /// Simulated time of that step, s.
    #[serde(default)]
    pub t: f64,
    /// Machine-readable kind (`start`, `stop`, `deadline_miss`, …).
    pub kind: String,
    /// `plant`, `controller` or `recorder`.
    pub source: String,
    /// Human-readable.
    pub message: String,
}
