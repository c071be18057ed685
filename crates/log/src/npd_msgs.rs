//! npd-rt's own message types, `npd_msgs/msg/*`, in ROS 2's conventions:
//! their `.msg` definitions and their CDR forms, to and from the records
//! of [`crate::records`]. Every field of a record is kept. A field that a
//! record may lack has no optional in `.msg`: `kp`, `kd` and `e` are empty
//! arrays, and `command_seq` comes with `has_command`.
//!
//! Arrays are unbounded (`float64[]`), one element per joint, in the
//! chain's order. Pure; depends on the records and [`crate::ros2`].
//!
//! Format 3 writes a step as one `npd_msgs/msg/Step` ([`StepOut`]); the
//! three types of format 2 (`State`, `Torque`, `StepTiming`) are still read,
//! and still written by the tests that make format-2 logs.

use npd_model::JointVec;
use serde::{Deserialize, Serialize};

use crate::records::{EventRecord, StateRecord, TimingRecord, TorqueRecord};

/// `npd_msgs/msg/Step`'s definition: one message a step (format 3). A
/// part of the step the recorder did not get is left empty, not made up:
/// `q`, `dq` and `q_target` without the state; `tau_cmd`, `tau`, `tau_max`
/// (and zero timings) without the plant's report of the step.
pub const STEP_SCHEMA: &str = "\
# Step k of the loop, whole: the state the plant published (before its torque),
# the torque it applied over the step, and how the step went.
uint64 seq              # step k
float64 t               # simulated time [s]
float64[] q             # joint positions [rad]; empty: the state was not recorded
float64[] dq            # joint velocities [rad/s]; empty likewise
float64[] q_target      # target joint positions q_d [rad]; empty likewise
float64[] tau_cmd       # commanded torque before saturation [N m]; empty: the step's report was not recorded
float64[] tau           # applied torque [N m], in [-tau_max, tau_max]; empty likewise
float64[] tau_max       # saturation limit [N m]; empty likewise
float64[] kp            # proportional gain in force, eq. (3); empty without a controller message
float64[] kd            # derivative gain in force, eq. (4); empty likewise
float64[] e             # position error [rad]; empty likewise
bool has_command        # a controller message was applied (false: none yet, or the safe action)
uint64 command_seq      # seq of the controller message applied (0 when has_command is false)
int64 wake_late_ns      # plant wake-up lateness
uint64 round_trip_ns    # state -> torque round trip seen by the plant
uint64 compute_ns       # controller compute time (its claim)
uint64 physics_ns       # plant physics step
uint64 state_latency_ns # one-way state latency seen by the controller
bool deadline_miss      # the torque missed its deadline
bool torque_rejected    # the plant rejected the torque
bool safe_action        # the plant applied its safe action
";

/// `npd_msgs/msg/State`'s definition (format 2).
pub const STATE_SCHEMA: &str = "\
# A joint state the plant published: step k, before its torque.
uint64 seq          # step k
float64 t           # simulated time [s]
float64[] q         # joint positions [rad]
float64[] dq        # joint velocities [rad/s]
float64[] q_target  # target joint positions q_d [rad]
";

/// `npd_msgs/msg/Torque`'s definition (format 2).
pub const TORQUE_SCHEMA: &str = "\
# The torque of step k: commanded, applied, and the controller's gains.
uint64 seq          # step k
float64 t           # simulated time [s]
float64[] tau_cmd   # commanded torque before saturation [N m]
float64[] tau       # applied torque [N m], in [-tau_max, tau_max]
float64[] tau_max   # saturation limit [N m]
float64[] kp        # proportional gain in force, eq. (3); empty without a controller message
float64[] kd        # derivative gain in force, eq. (4); empty likewise
float64[] e         # position error [rad]; empty likewise
bool has_command    # a controller message was applied (false: none yet, or the safe action)
uint64 command_seq  # seq of the controller message applied (0 when has_command is false)
";

/// `npd_msgs/msg/StepTiming`'s definition (format 2).
pub const TIMING_SCHEMA: &str = "\
# How step k went, as the plant measured it.
uint64 seq              # step k
float64 t               # simulated time [s]
int64 wake_late_ns      # plant wake-up lateness
uint64 round_trip_ns    # state -> torque round trip seen by the plant
uint64 compute_ns       # controller compute time (its claim)
uint64 physics_ns       # plant physics step
uint64 state_latency_ns # one-way state latency seen by the controller
bool deadline_miss      # the torque missed its deadline
bool torque_rejected    # the plant rejected the torque
bool safe_action        # the plant applied its safe action
";

/// `npd_msgs/msg/Event`'s definition.
pub const EVENT_SCHEMA: &str = "\
# Something that happened in the run (start, stop, deadline_miss, ...).
uint64 seq      # step the event belongs to
float64 t       # simulated time [s]
string kind     # machine-readable kind
string source   # plant, controller or recorder
string message  # human-readable
";

/// The parts of a step the recorder has: its state, and its torque with
/// its timing (the plant's report of the step). At least one is there, and
/// all are of one step: the same `seq` and `t` (the message has one of each).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepParts<'a> {
    /// The state the plant published at the step's start.
    pub state: Option<&'a StateRecord>,
    /// The torque applied over the step and how the step went.
    pub report: Option<(&'a TorqueRecord, &'a TimingRecord)>,
}

/// A state's fields in `npd_msgs/msg/Step` and `npd_msgs/msg/State`
/// (format 2), in their order: empty for a state not recorded. CDR has no
/// nesting of its own (a struct's fields are written in line), so these
/// parts give the messages their layouts, each written once.
#[derive(Serialize, Default)]
struct StateFields<'a> {
    q: &'a [f64],
    dq: &'a [f64],
    q_target: &'a [f64],
}

impl<'a> StateFields<'a> {
    fn of(s: Option<&'a StateRecord>) -> StateFields<'a> {
        s.map_or_else(StateFields::default, |s| StateFields {
            q: &s.q,
            dq: &s.dq,
            q_target: &s.q_target,
        })
    }
}

/// A torque's fields in `npd_msgs/msg/Step` and `npd_msgs/msg/Torque`
/// (format 2): empty arrays for a torque not recorded, and for the gains
/// and error of a step that applied no controller message.
#[derive(Serialize, Default)]
struct TorqueFields<'a> {
    tau_cmd: &'a [f64],
    tau: &'a [f64],
    tau_max: &'a [f64],
    kp: &'a [f64],
    kd: &'a [f64],
    e: &'a [f64],
    has_command: bool,
    command_seq: u64,
}

fn or_empty(a: &Option<JointVec>) -> &[f64] {
    a.as_ref().map_or(&[], |a| &a[..])
}

impl<'a> TorqueFields<'a> {
    fn of(r: Option<&'a TorqueRecord>) -> TorqueFields<'a> {
        r.map_or_else(TorqueFields::default, |r| TorqueFields {
            tau_cmd: &r.tau_cmd,
            tau: &r.tau,
            tau_max: &r.tau_max,
            kp: or_empty(&r.kp),
            kd: or_empty(&r.kd),
            e: or_empty(&r.e),
            has_command: r.command_seq.is_some(),
            command_seq: r.command_seq.unwrap_or(0),
        })
    }
}

/// The timing fields of `npd_msgs/msg/Step` and `npd_msgs/msg/StepTiming`
/// (format 2), written and read (they hold no arrays); zero for a step
/// whose report was not recorded.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
struct TimingFields {
    wake_late_ns: i64,
    round_trip_ns: u64,
    compute_ns: u64,
    physics_ns: u64,
    state_latency_ns: u64,
    deadline_miss: bool,
    torque_rejected: bool,
    safe_action: bool,
}

impl From<&TimingRecord> for TimingFields {
    fn from(r: &TimingRecord) -> TimingFields {
        TimingFields {
            wake_late_ns: r.wake_late_ns,
            round_trip_ns: r.round_trip_ns,
            compute_ns: r.compute_ns,
            physics_ns: r.physics_ns,
            state_latency_ns: r.state_latency_ns,
            deadline_miss: r.deadline_miss,
            torque_rejected: r.torque_rejected,
            safe_action: r.safe_action,
        }
    }
}

impl TimingFields {
    /// The record of step `seq` at time `t`.
    fn record(self, seq: u64, t: f64) -> TimingRecord {
        TimingRecord {
            seq,
            t,
            wake_late_ns: self.wake_late_ns,
            round_trip_ns: self.round_trip_ns,
            compute_ns: self.compute_ns,
            physics_ns: self.physics_ns,
            state_latency_ns: self.state_latency_ns,
            deadline_miss: self.deadline_miss,
            torque_rejected: self.torque_rejected,
            safe_action: self.safe_action,
        }
    }
}

/// `npd_msgs/msg/Step` as written.
#[derive(Serialize)]
pub struct StepOut<'a> {
    pub(crate) seq: u64,
    pub(crate) t: f64,
    state: StateFields<'a>,
    torque: TorqueFields<'a>,
    timing: TimingFields,
}

impl<'a> From<StepParts<'a>> for StepOut<'a> {
    fn from(p: StepParts<'a>) -> StepOut<'a> {
        let (seq, t) = match (p.state, p.report) {
            (Some(s), _) => (s.seq, s.t),
            (None, Some((r, _))) => (r.seq, r.t),
            (None, None) => (0, 0.0),
        };
        StepOut {
            seq,
            t,
            state: StateFields::of(p.state),
            torque: TorqueFields::of(p.report.map(|(r, _)| r)),
            timing: p.report.map(|(_, m)| m.into()).unwrap_or_default(),
        }
    }
}

/// `npd_msgs/msg/State` as written (format 2).
#[derive(Serialize)]
pub struct StateOut<'a> {
    seq: u64,
    t: f64,
    state: StateFields<'a>,
}

impl<'a> From<&'a StateRecord> for StateOut<'a> {
    fn from(r: &'a StateRecord) -> StateOut<'a> {
        StateOut {
            seq: r.seq,
            t: r.t,
            state: StateFields::of(Some(r)),
        }
    }
}

/// `npd_msgs/msg/Torque` as written (format 2).
#[derive(Serialize)]
pub struct TorqueOut<'a> {
    seq: u64,
    t: f64,
    torque: TorqueFields<'a>,
}

impl<'a> From<&'a TorqueRecord> for TorqueOut<'a> {
    fn from(r: &'a TorqueRecord) -> TorqueOut<'a> {
        TorqueOut {
            seq: r.seq,
            t: r.t,
            torque: TorqueFields::of(Some(r)),
        }
    }
}

/// `npd_msgs/msg/StepTiming` (format 2; written and read: it has no arrays).
#[derive(Serialize, Deserialize)]
pub struct TimingMsg {
    seq: u64,
    t: f64,
    timing: TimingFields,
}

impl From<&TimingRecord> for TimingMsg {
    fn from(r: &TimingRecord) -> TimingMsg {
        TimingMsg {
            seq: r.seq,
            t: r.t,
            timing: r.into(),
        }
    }
}

impl From<TimingMsg> for TimingRecord {
    fn from(m: TimingMsg) -> TimingRecord {
        m.timing.record(m.seq, m.t)
    }
}

/// `npd_msgs/msg/Event` as written.
#[derive(Serialize)]
pub struct EventOut<'a> {
    seq: u64,
    t: f64,
    kind: &'a str,
    source: &'a str,
    message: &'a str,
}

impl<'a> From<&'a EventRecord> for EventOut<'a> {
    fn from(r: &'a EventRecord) -> EventOut<'a> {
        EventOut {
            seq: r.seq,
            t: r.t,
            kind: &r.kind,
            source: &r.source,
            message: &r.message,
        }
    }
}

/// An array of the log as one of the records' (one value per joint).
fn joints(field: &str, v: Vec<f64>) -> Result<JointVec, String> {
    JointVec::try_from_slice(&v).map_err(|e| format!("{field}: {e}"))
}

/// `v` with as many values as `q`, the message's first array.
fn joints_like(q: &JointVec, field: &str, v: Vec<f64>) -> Result<JointVec, String> {
    if v.len() != q.len() {
        return Err(format!(
            "{field} has {} elements, the message's first array {}",
            v.len(),
            q.len()
        ));
    }
    joints(field, v)
}

/// An array that may be empty (no controller message).
fn maybe_joints(field: &str, v: Vec<f64>) -> Result<Option<JointVec>, String> {
    if v.is_empty() {
        Ok(None)
    } else {
        joints(field, v).map(Some)
    }
}

/// [`StateFields`] as read.
#[derive(Deserialize)]
struct StateFieldsIn {
    q: Vec<f64>,
    dq: Vec<f64>,
    q_target: Vec<f64>,
}

impl StateFieldsIn {
    /// The record of step `seq` at time `t`.
    fn record(self, seq: u64, t: f64) -> Result<StateRecord, String> {
        let q = joints("q", self.q)?;
        Ok(StateRecord {
            seq,
            t,
            dq: joints_like(&q, "dq", self.dq)?,
            q_target: joints_like(&q, "q_target", self.q_target)?,
            q,
        })
    }
}

/// [`TorqueFields`] as read.
#[derive(Deserialize)]
struct TorqueFieldsIn {
    tau_cmd: Vec<f64>,
    tau: Vec<f64>,
    tau_max: Vec<f64>,
    kp: Vec<f64>,
    kd: Vec<f64>,
    e: Vec<f64>,
    has_command: bool,
    command_seq: u64,
}

impl TorqueFieldsIn {
    /// The record of step `seq` at time `t`.
    fn record(self, seq: u64, t: f64) -> Result<TorqueRecord, String> {
        let tau_cmd = joints("tau_cmd", self.tau_cmd)?;
        Ok(TorqueRecord {
            seq,
            t,
            tau: joints_like(&tau_cmd, "tau", self.tau)?,
            tau_max: joints_like(&tau_cmd, "tau_max", self.tau_max)?,
            tau_cmd,
            kp: maybe_joints("kp", self.kp)?,
            kd: maybe_joints("kd", self.kd)?,
            e: maybe_joints("e", self.e)?,
            command_seq: self.has_command.then_some(self.command_seq),
        })
    }
}

/// `npd_msgs/msg/Step` as read.
#[derive(Deserialize)]
pub struct StepIn {
    seq: u64,
    t: f64,
    state: StateFieldsIn,
    torque: TorqueFieldsIn,
    timing: TimingFields,
}

/// A step's records as read: its state and its torque with its timing,
/// each when it was recorded.
pub type StepRecords = (Option<StateRecord>, Option<(TorqueRecord, TimingRecord)>);

impl TryFrom<StepIn> for StepRecords {
    type Error = String;
    fn try_from(m: StepIn) -> Result<StepRecords, String> {
        let (seq, t) = (m.seq, m.t);
        let state = if m.state.q.is_empty() {
            None
        } else {
            Some(m.state.record(seq, t)?)
        };
        if m.torque.tau_cmd.is_empty() {
            return Ok((state, None));
        }
        let report = (m.torque.record(seq, t)?, m.timing.record(seq, t));
        Ok((state, Some(report)))
    }
}

/// `npd_msgs/msg/State` as read (format 2).
#[derive(Deserialize)]
pub struct StateIn {
    seq: u64,
    t: f64,
    state: StateFieldsIn,
}

impl TryFrom<StateIn> for StateRecord {
    type Error = String;
    fn try_from(m: StateIn) -> Result<StateRecord, String> {
        m.state.record(m.seq, m.t)
    }
}

/// `npd_msgs/msg/Torque` as read (format 2).
#[derive(Deserialize)]
pub struct TorqueIn {
    seq: u64,
    t: f64,
    torque: TorqueFieldsIn,
}

impl TryFrom<TorqueIn> for TorqueRecord {
    type Error = String;
    fn try_from(m: TorqueIn) -> Result<TorqueRecord, String> {
        m.torque.record(m.seq, m.t)
    }
}

/// `npd_msgs/msg/Event` as read.
#[derive(Deserialize)]
pub struct EventIn {
    seq: u64,
    t: f64,
    kind: String,
    source: String,
    message: String,
}

impl From<EventIn> for EventRecord {
    fn from(m: EventIn) -> EventRecord {
        EventRecord {
            seq: m.seq,
            t: m.t,
            kind: m.kind,
            source: m.source,
            message: m.message,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros2::{decode, encode};

    fn torque(command: bool) -> TorqueRecord {
        TorqueRecord {
            seq: 7,
            t: 0.007,
            tau_cmd: [1.5, -300.25].into(),
            tau: [1.5, -150.0].into(),
            tau_max: [150.0, 15.0].into(),
            kp: command.then_some([30.0, 0.1].into()),
            kd: command.then_some([2.0, 0.3].into()),
            e: command.then_some([1e-300, -0.0].into()),
            command_seq: command.then_some(6),
        }
    }

    #[test]
    fn every_record_round_trips_bit_for_bit() {
        let mut buf = Vec::new();
        for r in [torque(true), torque(false)] {
            encode(&mut buf, &TorqueOut::from(&r)).unwrap();
            let back = TorqueRecord::try_from(decode::<TorqueIn>(&buf).unwrap()).unwrap();
            assert_eq!(back, r);
            assert_eq!(back.e.map(|e| e[1].to_bits()), r.e.map(|e| e[1].to_bits()));
        }
        let s = StateRecord {
            seq: u64::MAX,
            t: f64::MIN_POSITIVE,
            q: [f64::NAN, 1.0].into(),
            dq: [f64::INFINITY, -2.5].into(),
            q_target: [0.785, 1.57].into(),
        };
        encode(&mut buf, &StateOut::from(&s)).unwrap();
        let back = StateRecord::try_from(decode::<StateIn>(&buf).unwrap()).unwrap();
        assert_eq!(back.q[0].to_bits(), s.q[0].to_bits());
        assert_eq!((back.seq, back.q[1], back.dq), (s.seq, s.q[1], s.dq));
        let ev = EventRecord {
            seq: 3,
            t: 0.003,
            kind: "deadline_miss".into(),
            source: "plant".into(),
            message: "late by 1.2 ms: ü".into(),
        };
        encode(&mut buf, &EventOut::from(&ev)).unwrap();
        assert_eq!(EventRecord::from(decode::<EventIn>(&buf).unwrap()), ev);
    }

    #[test]
    fn a_state_of_seven_joints_reads_and_a_torn_one_is_refused_with_the_field() {
        let mut buf = Vec::new();
        let state = |q: &'static [f64], dq: &'static [f64]| StateOut {
            seq: 0,
            t: 0.0,
            state: StateFields {
                q,
                dq,
                q_target: &[1.0; 7],
            },
        };
        let seven = state(&[0.5; 7], &[0.0; 7]);
        encode(&mut buf, &seven).unwrap();
        let s = StateRecord::try_from(decode::<StateIn>(&buf).unwrap()).unwrap();
        assert_eq!(&*s.q, &[0.5; 7]);
        buf.clear();
        let torn = state(&[0.5; 7], &[0.0; 6]);
        encode(&mut buf, &torn).unwrap();
        let e = StateRecord::try_from(decode::<StateIn>(&buf).unwrap()).unwrap_err();
        assert_eq!(e, "dq has 6 elements, the message's first array 7");
        buf.clear();
        let long = state(&[0.0; 17], &[0.0; 7]);
        encode(&mut buf, &long).unwrap();
        let e = StateRecord::try_from(decode::<StateIn>(&buf).unwrap()).unwrap_err();
        assert_eq!(e, "q: 17 joints, more than the 16 npd-rt takes");
    }
}
