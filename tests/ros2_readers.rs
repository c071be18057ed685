//! Logs of format 3 (ROS 2 conventions: `cdr` messages, `ros2msg`
//! schemas, profile `ros2`; a step one `/npd/step` message) read by two
//! ROS 2 readers that share no code with npd-rt: PyPI's `rosbags` and
//! `mcap-ros2-support` (python/tests/ros2_read.py, in the environment of
//! python/setup-venv.sh). Each `/npd/step` they read is taken apart here
//! into the records `npd export` prints (its state, torque and timing,
//! each where its arrays are not empty), so that the checks below read
//! formats 3 and 2 alike.
//!
//! For a lockstep run, a realtime run, a log rebuilt by `npd recover` and
//! the format's example written by mcap-ros2-support's own writer
//! (python/tests/make_ros2_fixture.py), both readers must give every
//! `/npd/*` message with the fields of `npd export` (floats bit for bit),
//! `/joint_states` must be the states with their applied torques,
//! `/robot_description` the arm's URDF, `/rosout` one line per event, and
//! the counts those of `npd info --json`.

mod common;

use std::collections::{BTreeMap, BTreeSet, HashMap, VecDeque};
use std::path::{Path, PathBuf};
use std::process::Command;

use common::*;
use serde_json::Value;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The topics of format 3 and their types (the spec's table).
const TOPICS: [(&str, &str); 6] = [
    ("/npd/step", "npd_msgs/msg/Step"),
    ("/npd/events", "npd_msgs/msg/Event"),
    ("/joint_states", "sensor_msgs/msg/JointState"),
    ("/robot_description", "std_msgs/msg/String"),
    ("/rosout", "rcl_interfaces/msg/Log"),
    ("/tf", "tf2_msgs/msg/TFMessage"),
];

/// The topics of format 2 a step is taken apart into ([`split_steps`]), and
/// the step's topics of a log of format 2.
const STEP_TOPICS: [(&str, &str); 3] = [
    ("/npd/state", "npd_msgs/msg/State"),
    ("/npd/torque", "npd_msgs/msg/Torque"),
    ("/npd/timing", "npd_msgs/msg/StepTiming"),
];

/// The fields of each record of a step, in `npd_msgs/msg/Step`.
const STATE_FIELDS: [&str; 5] = ["seq", "t", "q", "dq", "q_target"];
const TORQUE_FIELDS: [&str; 10] = [
    "seq",
    "t",
    "tau_cmd",
    "tau",
    "tau_max",
    "kp",
    "kd",
    "e",
    "has_command",
    "command_seq",
];
const TIMING_FIELDS: [&str; 10] = [
    "seq",
    "t",
    "wake_late_ns",
    "round_trip_ns",
    "compute_ns",
    "physics_ns",
    "state_latency_ns",
    "deadline_miss",
    "torque_rejected",
    "safe_action",
];

/// The topics `npd export` prints.
const NPD_TOPICS: [&str; 4] = ["/npd/state", "/npd/torque", "/npd/timing", "/npd/events"];

/// Failures of one log, each naming the log, the topic, the index and the field.
struct Failures {
    log: String,
    lines: Vec<String>,
}

impl Failures {
    fn new(log: &str) -> Failures {
        Failures {
            log: log.to_owned(),
            lines: Vec::new(),
        }
    }

    fn add(&mut self, what: String) {
        self.lines.push(format!("{}: {what}", self.log));
    }

    fn check(&mut self, ok: bool, what: impl FnOnce() -> String) {
        if !ok {
            self.add(what());
        }
    }

    fn assert_none(self) {
        let n = self.lines.len();
        let shown: Vec<&str> = self.lines.iter().take(40).map(String::as_str).collect();
        assert!(
            n == 0,
            "{n} failures{}:\n{}",
            if n > 40 { " (the first 40)" } else { "" },
            shown.join("\n")
        );
    }
}

// --- the readers' and npd's views of a log ---------------------------------

/// What one Python reader read: topic → (schema, count), topic →
/// messages and their log times. rosbags reads in log-time order,
/// mcap_ros2 in file order (npd export's).
struct Reading {
    reader: String,
    topics: serde_json::Map<String, Value>,
    messages: BTreeMap<String, Vec<Value>>,
    log_times: BTreeMap<String, Vec<u64>>,
}

impl Reading {
    fn of(&self, topic: &str) -> &[Value] {
        self.messages.get(topic).map(Vec::as_slice).unwrap_or(&[])
    }

    fn times(&self, topic: &str) -> &[u64] {
        self.log_times.get(topic).map(Vec::as_slice).unwrap_or(&[])
    }
}

/// Takes each `/npd/step` message apart into the records of format 2's
/// topics, at the step's log time: its state where `q` is not empty, its
/// torque and timing where `tau_cmd` is not. The fields are picked by
/// name, as the readers decoded them from the file's schema.
fn split_steps(r: &mut Reading) {
    let steps = r.of("/npd/step").to_vec();
    let times = r.times("/npd/step").to_vec();
    let pick = |m: &Value, fields: &[&str]| -> Value {
        Value::Object(
            fields
                .iter()
                .map(|f| ((*f).to_owned(), m[*f].clone()))
                .collect(),
        )
    };
    let non_empty = |m: &Value, f: &str| m[f].as_array().is_some_and(|a| !a.is_empty());
    for (m, t) in steps.iter().zip(times) {
        let parts = [
            (STEP_TOPICS[0].0, non_empty(m, "q"), &STATE_FIELDS[..]),
            (
                STEP_TOPICS[1].0,
                non_empty(m, "tau_cmd"),
                &TORQUE_FIELDS[..],
            ),
            (
                STEP_TOPICS[2].0,
                non_empty(m, "tau_cmd"),
                &TIMING_FIELDS[..],
            ),
        ];
        for (topic, present, fields) in parts {
            if present {
                r.messages
                    .entry(topic.to_owned())
                    .or_default()
                    .push(pick(m, fields));
                r.log_times.entry(topic.to_owned()).or_default().push(t);
            }
        }
    }
}

/// `items` (in file order, logged at `times`) in log-time order, as
/// rosbags reads them: a stable sort, ties in file order.
fn in_log_time_order<T: Clone>(items: &[T], times: &[u64]) -> Vec<T> {
    let mut idx: Vec<usize> = (0..items.len()).collect();
    idx.sort_by_key(|&i| times.get(i).copied().unwrap_or(u64::MAX));
    idx.into_iter().map(|i| items[i].clone()).collect()
}

fn python() -> PathBuf {
    python_venv_bin().join("python3")
}

/// python/tests/ros2_read.py on `log`: the rosbags reading, then the
/// mcap_ros2 one.
fn ros2_read(log: &Path) -> Vec<Reading> {
    let o = Command::new(python())
        .arg(root().join("python/tests/ros2_read.py"))
        .arg(log)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "ros2_read.py {} failed ({}): {}",
        log.display(),
        o.status,
        stderr(&o)
    );
    let readings: Vec<Reading> = stdout(&o)
        .lines()
        .map(|l| {
            let v: Value = serde_json::from_str(l)
                .unwrap_or_else(|e| panic!("ros2_read.py {}: {e}: {l:.200}", log.display()));
            let messages: BTreeMap<String, Vec<Value>> = v["messages"]
                .as_object()
                .unwrap()
                .iter()
                .map(|(k, m)| (k.clone(), m.as_array().unwrap().clone()))
                .collect();
            let log_times: BTreeMap<String, Vec<u64>> = v["log_times"]
                .as_object()
                .unwrap()
                .iter()
                .map(|(k, t)| {
                    let t = t.as_array().unwrap().iter();
                    (k.clone(), t.map(|x| x.as_u64().unwrap()).collect())
                })
                .collect();
            let mut r = Reading {
                reader: v["reader"].as_str().unwrap().to_owned(),
                topics: v["topics"].as_object().unwrap().clone(),
                messages,
                log_times,
            };
            split_steps(&mut r);
            r
        })
        .collect();
    let names: Vec<&str> = readings.iter().map(|r| r.reader.as_str()).collect();
    assert_eq!(names, ["rosbags", "mcap_ros2"], "{}", log.display());
    readings
}

/// `npd export LOG`: (topic, record) of every /npd/* message, in file order.
fn export(log: &Path) -> Vec<(String, Value)> {
    let o = run(&["export", log.to_str().unwrap()]);
    assert!(
        o.status.success(),
        "npd export {}: {}",
        log.display(),
        stderr(&o)
    );
    stdout(&o)
        .lines()
        .map(|l| {
            let v: Value = serde_json::from_str(l)
                .unwrap_or_else(|e| panic!("npd export {}: {e}: {l:.200}", log.display()));
            (v["topic"].as_str().unwrap().to_owned(), v["record"].clone())
        })
        .collect()
}

/// `npd info LOG --json`.
fn info(log: &Path) -> Value {
    let o = run(&["info", log.to_str().unwrap(), "--json"]);
    assert!(
        o.status.success(),
        "npd info {}: {}",
        log.display(),
        stderr(&o)
    );
    serde_json::from_str(&stdout(&o)).unwrap()
}

// --- exact comparison ---------------------------------------------------------

/// Numbers equal exactly: integers as integers, floats bit for bit (and a
/// float never equals an integer).
fn same_number(a: &serde_json::Number, b: &serde_json::Number) -> bool {
    if let (Some(x), Some(y)) = (a.as_u64(), b.as_u64()) {
        return x == y;
    }
    if let (Some(x), Some(y)) = (a.as_i64(), b.as_i64()) {
        return x == y;
    }
    a.is_f64() && b.is_f64() && a.as_f64().unwrap().to_bits() == b.as_f64().unwrap().to_bits()
}

/// Where `a` (`an`'s) and `b` (`bn`'s) differ, as `path: an A, bn B` lines.
fn diff(path: &str, a: &Value, an: &str, b: &Value, bn: &str, out: &mut Vec<String>) {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) if same_number(x, y) => {}
        (Value::Object(x), Value::Object(y)) => {
            let keys: BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            for k in keys {
                match (x.get(k), y.get(k)) {
                    (Some(p), Some(q)) => diff(&format!("{path}.{k}"), p, an, q, bn, out),
                    (p, q) => out.push(format!(
                        "{path}.{k}: {an} {}, {bn} {}",
                        p.map_or("absent".to_owned(), Value::to_string),
                        q.map_or("absent".to_owned(), Value::to_string)
                    )),
                }
            }
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => {
            for (i, (p, q)) in x.iter().zip(y).enumerate() {
                diff(&format!("{path}[{i}]"), p, an, q, bn, out);
            }
        }
        (Value::Number(_), _)
        | (_, Value::Number(_))
        | (Value::Array(_), _)
        | (Value::Object(_), _) => out.push(format!("{path}: {an} {a}, {bn} {b}")),
        _ if a == b => {}
        _ => out.push(format!("{path}: {an} {a}, {bn} {b}")),
    }
}

/// A reader's Torque message as the export's record: `kp`, `kd`, `e`
/// absent when empty, `command_seq` absent when `has_command` is false
/// (it must then be 0), no `has_command`.
fn torque_as_record(m: &Value, path: &str, f: &mut Failures) -> Value {
    let mut r = m.as_object().cloned().unwrap_or_default();
    for k in ["kp", "kd", "e"] {
        if r.get(k)
            .and_then(Value::as_array)
            .is_some_and(Vec::is_empty)
        {
            r.remove(k);
        }
    }
    match r.remove("has_command") {
        Some(Value::Bool(true)) => {}
        Some(Value::Bool(false)) => {
            let seq = r.remove("command_seq");
            f.check(seq.as_ref().and_then(Value::as_u64) == Some(0), || {
                format!("{path}.command_seq: {seq:?} with has_command false, not 0")
            });
        }
        other => f.add(format!("{path}.has_command: {other:?}, not a bool")),
    }
    Value::Object(r)
}

/// Both readers give the spec's topics and types, with counts that match
/// their messages, and the same messages on every topic.
fn check_topics(readings: &[Reading], f: &mut Failures) {
    // A log of format 2 has the step's three topics instead of /npd/step.
    let format2 = !readings[0].topics.contains_key(TOPICS[0].0);
    let topics: Vec<(&str, &str)> = if format2 {
        STEP_TOPICS.iter().chain(&TOPICS[1..]).copied().collect()
    } else {
        TOPICS.to_vec()
    };
    for r in readings {
        let have: BTreeSet<&str> = r.topics.keys().map(String::as_str).collect();
        let want: BTreeSet<&str> = topics.iter().map(|t| t.0).collect();
        f.check(have == want, || {
            format!("{} topics {have:?}, not {want:?}", r.reader)
        });
        for &(topic, schema) in &topics {
            let t = &r.topics.get(topic).cloned().unwrap_or_default();
            f.check(t["schema"] == schema, || {
                format!("{} {topic}: schema {}, not {schema}", r.reader, t["schema"])
            });
            f.check(t["count"] == r.of(topic).len(), || {
                format!(
                    "{} {topic}: count {} but {} messages",
                    r.reader,
                    t["count"],
                    r.of(topic).len()
                )
            });
        }
    }
    // rosbags against mcap_ros2's reading put in log-time order.
    let (a, b) = (&readings[0], &readings[1]);
    for &(topic, _) in &topics {
        let (x, y) = (a.of(topic), in_log_time_order(b.of(topic), b.times(topic)));
        f.check(x.len() == y.len(), || {
            format!(
                "{topic}: {} {} messages, {} {}",
                a.reader,
                x.len(),
                b.reader,
                y.len()
            )
        });
        let mut times = b.times(topic).to_vec();
        times.sort();
        f.check(a.times(topic) == times, || {
            format!(
                "{topic}: {} and {} read other log times",
                a.reader, b.reader
            )
        });
        let mut out = Vec::new();
        for (i, (p, q)) in x.iter().zip(&y).enumerate() {
            diff(
                &format!("{topic}[{i}]"),
                p,
                &a.reader,
                q,
                &b.reader,
                &mut out,
            );
        }
        out.into_iter().take(10).for_each(|l| f.add(l));
        let back = b.times(topic).windows(2).filter(|w| w[1] < w[0]).count();
        if back > 0 {
            // Not the spec's concern, but rosbags' order is then not the file's.
            eprintln!(
                "{}: note: the log time of {topic} goes back {back} times in file order",
                f.log
            );
        }
    }
}

/// Every /npd/* message of each reader has the fields of the export's
/// record: mcap_ros2's in file order, the export's; rosbags' in log-time
/// order (the export's records sorted by mcap_ros2's log times).
fn check_against_export(readings: &[Reading], export: &[(String, Value)], f: &mut Failures) {
    let file_order = &readings[1];
    let mut by_topic: BTreeMap<&str, Vec<&Value>> = BTreeMap::new();
    for (topic, record) in export {
        f.check(NPD_TOPICS.contains(&topic.as_str()), || {
            format!("npd export printed topic {topic}")
        });
        by_topic.entry(topic.as_str()).or_default().push(record);
    }
    for r in readings {
        for topic in NPD_TOPICS {
            let mut want = by_topic.get(topic).cloned().unwrap_or_default();
            if r.reader == "rosbags" {
                want = in_log_time_order(&want, file_order.times(topic));
            }
            let have = r.of(topic);
            f.check(have.len() == want.len(), || {
                format!(
                    "{topic}: {} {} messages, npd export {}",
                    r.reader,
                    have.len(),
                    want.len()
                )
            });
            let mut out = Vec::new();
            for (i, (m, rec)) in have.iter().zip(&want).enumerate() {
                let path = format!("{topic}[{i}]");
                let m = if topic == "/npd/torque" {
                    torque_as_record(m, &format!("{} {path}", r.reader), f)
                } else {
                    m.clone()
                };
                diff(&path, &m, &r.reader, rec, "npd export", &mut out);
            }
            out.into_iter().take(10).for_each(|l| f.add(l));
        }
    }
}

// --- the ROS 2 topics against npd's -----------------------------------------------

/// The bits of a float array, or None when it is not one.
fn bits(v: &Value) -> Option<Vec<u64>> {
    v.as_array()?
        .iter()
        .map(|x| x.as_f64().filter(|_| x.is_f64()).map(f64::to_bits))
        .collect()
}

/// /joint_states: each message is an unused /npd/state's (q, dq) with the
/// tau of that step's /npd/torque; one per 10 ms of log time with a step
/// that has both (a recovered log may end between a step's torque and its
/// joint state: one fewer).
fn check_joint_states(r: &Reading, arm: &Arm, recovered: bool, f: &mut Failures) {
    let who = &r.reader;
    let mut states: HashMap<(Vec<u64>, Vec<u64>), VecDeque<u64>> = HashMap::new();
    for (i, s) in r.of("/npd/state").iter().enumerate() {
        match (s["seq"].as_u64(), bits(&s["q"]), bits(&s["dq"])) {
            (Some(seq), Some(q), Some(dq)) => {
                states.entry((q, dq)).or_default().push_back(seq);
            }
            _ => f.add(format!(
                "{who} /npd/state[{i}]: seq, q or dq not numbers: {s}"
            )),
        }
    }
    let taus: HashMap<u64, Option<Vec<u64>>> = r
        .of("/npd/torque")
        .iter()
        .filter_map(|t| Some((t["seq"].as_u64()?, bits(&t["tau"]))))
        .collect();
    let js = r.of("/joint_states");
    let mut last_stamp = (i64::MIN, 0u64);
    for (i, m) in js.iter().enumerate() {
        let path = format!("{who} /joint_states[{i}]");
        f.check(m["name"] == serde_json::json!(arm.names), || {
            format!("{path}.name: {}, not {:?}", m["name"], arm.names)
        });
        f.check(m["header"]["frame_id"] == "", || {
            format!(
                "{path}.header.frame_id: {}, not \"\"",
                m["header"]["frame_id"]
            )
        });
        let st = &m["header"]["stamp"];
        let stamp = (
            st["sec"].as_i64().unwrap_or(i64::MIN),
            st["nanosec"].as_u64().unwrap_or(0),
        );
        // mcap_ros2 reads in file order, the order the steps were written.
        f.check(r.reader != "mcap_ros2" || stamp >= last_stamp, || {
            format!("{path}.header.stamp: {st} is before the previous message's")
        });
        last_stamp = stamp;
        let (Some(pos), Some(vel), Some(eff)) = (
            bits(&m["position"]),
            bits(&m["velocity"]),
            bits(&m["effort"]),
        ) else {
            f.add(format!(
                "{path}: position, velocity or effort not float arrays: {m}"
            ));
            continue;
        };
        let Some(seqs) = states.get_mut(&(pos, vel)) else {
            f.add(format!(
                "{path}.position/velocity: {}, {}: no unpaired /npd/state has this q, dq",
                m["position"], m["velocity"]
            ));
            continue;
        };
        let tau_is_effort = |s: &u64| taus.get(s).is_some_and(|t| t.as_ref() == Some(&eff));
        match seqs.iter().position(tau_is_effort) {
            Some(j) => {
                seqs.remove(j);
            }
            None => f.add(format!(
                "{path}.effort: {}: not the tau of seq {seqs:?} (the states with this q, dq)",
                m["effort"]
            )),
        }
    }
    // One per 10 ms slot of log time (100 Hz) of the states that have
    // both halves.
    let mut slots = BTreeSet::new();
    for (s, t) in r.of("/npd/state").iter().zip(r.times("/npd/state")) {
        if s["seq"].as_u64().is_some_and(|q| taus.contains_key(&q)) {
            slots.insert(t / 10_000_000);
        }
    }
    let both = slots.len();
    let ok = js.len() == both || (recovered && js.len() + 1 == both);
    f.check(ok, || {
        let n = js.len();
        format!(
            "{who} /joint_states: {n} messages, {both} steps with a /npd/state and a /npd/torque"
        )
    });
}

/// /tf: one message with each /joint_states, at its stamp, world → link1
/// → link2, each joint a turn by its position about −y (the URDF's axis):
/// the quaternion (0, −sin(q/2), 0, cos(q/2)), computed here. In a torn
/// log (`torn`) the last /joint_states may have lost its /tf: the two are
/// written one after the other, a chunk can close between them, and
/// recovery keeps only complete chunks (seen once in CI: 97 and 98).
fn check_tf(r: &Reading, arm: &Arm, torn: bool, f: &mut Failures) {
    let who = &r.reader;
    let (tf, js) = (r.of("/tf"), r.of("/joint_states"));
    let paired = tf.len() == js.len() || (torn && tf.len() + 1 == js.len());
    f.check(paired, || {
        format!(
            "{who} /tf: {} messages, /joint_states {}",
            tf.len(),
            js.len()
        )
    });
    for (i, (t, j)) in tf.iter().zip(js).enumerate() {
        let path = format!("{who} /tf[{i}]");
        let list = t["transforms"].as_array().cloned().unwrap_or_default();
        let frames: BTreeSet<(String, String)> = list
            .iter()
            .map(|x| {
                let name = |v: &Value| v.as_str().unwrap_or("").to_owned();
                (name(&x["header"]["frame_id"]), name(&x["child_frame_id"]))
            })
            .collect();
        f.check(
            frames == arm.frames && list.len() == arm.frames.len(),
            || format!("{path}: frames {frames:?}, not {:?}", arm.frames),
        );
        if !arm.paper {
            // A URDF arm's poses are checked against its forward kinematics
            // in crates/robot/tests/frames.rs; here, each is a rotation.
            for (k, x) in list.iter().enumerate() {
                let r = &x["transform"]["rotation"];
                let n: f64 = ["x", "y", "z", "w"]
                    .iter()
                    .map(|c| r[c].as_f64().unwrap_or(f64::NAN).powi(2))
                    .sum();
                f.check((n - 1.0).abs() < 1e-12, || {
                    format!("{path}.transforms[{k}].rotation: {r}, not a unit quaternion")
                });
                f.check(x["header"]["stamp"] == j["header"]["stamp"], || {
                    format!("{path}.transforms[{k}].header.stamp: not the /joint_states stamp")
                });
            }
            continue;
        }
        for (k, x) in list.iter().enumerate() {
            f.check(x["header"]["stamp"] == j["header"]["stamp"], || {
                format!(
                    "{path}.transforms[{k}].header.stamp: {}, not the /joint_states stamp {}",
                    x["header"]["stamp"], j["header"]["stamp"]
                )
            });
            let q = j["position"][k].as_f64().unwrap_or(f64::NAN);
            let y = x["transform"]["rotation"]["y"].as_f64().unwrap_or(f64::NAN);
            let w = x["transform"]["rotation"]["w"].as_f64().unwrap_or(f64::NAN);
            let ok = (y + (q / 2.0).sin()).abs() < 1e-15 && (w - (q / 2.0).cos()).abs() < 1e-15;
            f.check(ok, || {
                format!(
                    "{path}.transforms[{k}].rotation: y {y}, w {w}, not a turn by q = {q} about -y"
                )
            });
        }
    }
}

/// The root tag and the joint names of an XML text, read by Python's
/// xml.etree (the standard library's parser).
fn xml_joints(text: &str) -> Result<(String, Vec<String>), String> {
    use std::io::Write;
    let mut child = Command::new(python())
        .args([
            "-c",
            "import sys, json, xml.etree.ElementTree as E\n\
             r = E.fromstring(sys.stdin.buffer.read())\n\
             print(json.dumps([r.tag, [j.get('name') for j in r.iter('joint')]]))",
        ])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    child
        .stdin
        .take()
        .unwrap()
        .write_all(text.as_bytes())
        .unwrap();
    let o = child.wait_with_output().unwrap();
    if !o.status.success() {
        return Err(stderr(&o).lines().last().unwrap_or("").to_owned());
    }
    let (tag, joints): (String, Vec<String>) = serde_json::from_slice(&o.stdout).unwrap();
    Ok((tag, joints))
}

/// /robot_description: one URDF with a <robot> root and joints joint1,
/// joint2, logged first. /rosout: one line per event, at a ROS 2 level.
fn check_description_and_rosout(r: &Reading, arm: &Arm, f: &mut Failures) {
    let who = &r.reader;
    let d = r.of("/robot_description");
    f.check(d.len() == 1, || {
        format!("{who} /robot_description: {} messages, not 1", d.len())
    });
    if let Some(m) = d.first() {
        match m["data"].as_str().map(xml_joints) {
            None => f.add(format!("{who} /robot_description[0].data: not a string")),
            Some(Err(e)) => f.add(format!("{who} /robot_description[0].data: not XML: {e}")),
            Some(Ok((tag, joints))) => {
                f.check(tag == "robot", || {
                    format!("{who} /robot_description[0].data: root <{tag}>, not <robot>")
                });
                for j in &arm.names {
                    f.check(joints.iter().any(|n| n == j), || {
                        format!(
                            "{who} /robot_description[0].data: no joint {j} (joints {joints:?})"
                        )
                    });
                }
            }
        }
    }
    // "once, first message": logged no later than any other message.
    let first_other = r
        .log_times
        .iter()
        .filter(|(t, _)| t.as_str() != "/robot_description")
        .flat_map(|(t, v)| v.iter().map(move |&x| (x, t.as_str())))
        .min();
    if let (Some(&t0), Some((x, t))) = (r.times("/robot_description").first(), first_other) {
        f.check(t0 <= x, || {
            format!("{who} /robot_description[0]: logged at {t0} ns, after {t} at {x} ns")
        });
    }
    let (lines, events) = (r.of("/rosout"), r.of("/npd/events"));
    f.check(lines.len() == events.len(), || {
        format!(
            "{who} /rosout: {} messages, /npd/events {}",
            lines.len(),
            events.len()
        )
    });
    for (i, l) in lines.iter().enumerate() {
        let level = l["level"].as_u64();
        f.check(matches!(level, Some(20 | 30 | 40 | 50)), || {
            format!(
                "{who} /rosout[{i}].level: {}, not 20, 30, 40 or 50",
                l["level"]
            )
        });
    }
}

/// The counts of `npd info --json` against what a reader read.
fn check_info(r: &Reading, info: &Value, finished: bool, f: &mut Failures) {
    let who = &r.reader;
    let states = r.of("/npd/state");
    f.check(info["steps_recorded"] == states.len(), || {
        format!(
            "npd info steps_recorded {}, {who} /npd/state {}",
            info["steps_recorded"],
            states.len()
        )
    });
    let timing = r.of("/npd/timing");
    for (key, field) in [
        ("deadline_misses", "deadline_miss"),
        ("torques_rejected", "torque_rejected"),
    ] {
        let n = timing
            .iter()
            .filter(|t| t[field].as_bool() == Some(true))
            .count();
        f.check(info[key] == n, || {
            format!(
                "npd info {key} {}, {who} /npd/timing with {field} true: {n}",
                info[key]
            )
        });
    }
    let mut kinds: BTreeMap<String, u64> = BTreeMap::new();
    for e in r.of("/npd/events") {
        *kinds
            .entry(e["kind"].as_str().unwrap_or("?").to_owned())
            .or_default() += 1;
    }
    f.check(info["events"] == serde_json::json!(kinds), || {
        format!(
            "npd info events {}, {who} /npd/events by kind {kinds:?}",
            info["events"]
        )
    });
    // Gaps in the state seqs, as npd's reader counts them.
    let (mut next, mut gaps) = (0u64, Vec::new());
    for s in states {
        let seq = s["seq"].as_u64().unwrap_or(0);
        if seq > next {
            gaps.push(serde_json::json!([next, seq - next]));
        }
        next = next.max(seq + 1);
    }
    if r.reader == "mcap_ros2" {
        // (file order; rosbags' log-time order may differ in where a gap starts)
        f.check(info["missing"].as_array() == Some(&gaps), || {
            format!(
                "npd info missing {}, {who} /npd/state seq gaps {gaps:?}",
                info["missing"]
            )
        });
    }
    let topics = info["topics"].as_object().cloned().unwrap_or_default();
    let (have, want): (BTreeSet<&String>, BTreeSet<&String>) =
        (topics.keys().collect(), r.topics.keys().collect());
    f.check(have == want, || {
        format!("npd info topics {have:?}, {who} read {want:?}")
    });
    for (t, v) in &topics {
        f.check(v["count"] == r.of(t).len(), || {
            format!(
                "npd info topics.{t}.count {}, {who} {}",
                v["count"],
                r.of(t).len()
            )
        });
    }
    f.check(info["finished"] == finished, || {
        format!("npd info finished {}, not {finished}", info["finished"])
    });
}

/// What a log of one arm must hold: its joint names in /joint_states
/// order, and the (parent, child) frames of each /tf.
struct Arm {
    names: Vec<String>,
    frames: BTreeSet<(String, String)>,
    /// The paper's two links, whose turns about −y are checked here.
    paper: bool,
}

impl Arm {
    fn paper() -> Arm {
        let pair = |a: &str, b: &str| (a.to_owned(), b.to_owned());
        Arm {
            names: vec!["joint1".into(), "joint2".into()],
            frames: [pair("world", "link1"), pair("link1", "link2")].into(),
            paper: true,
        }
    }

    /// configs/panda-npd.toml: seven arm joints (a hand count of the
    /// file; the fingers are fixed), and a frame for world → panda_link0
    /// and for every <joint> of the URDF, as Python's XML parser reads it.
    fn panda() -> Arm {
        let urdf = std::fs::read_to_string(config("robots/panda.urdf")).unwrap();
        let o = Command::new(python())
            .args([
                "-c",
                "import sys, json, xml.etree.ElementTree as E\n\
                 r = E.fromstring(sys.argv[1])\n\
                 print(json.dumps([[j.find('parent').get('link'), j.find('child').get('link')] for j in r.iter('joint')]))",
                &urdf,
            ])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        let pairs: Vec<(String, String)> = serde_json::from_slice(&o.stdout).unwrap();
        let mut frames: BTreeSet<(String, String)> = pairs.into_iter().collect();
        frames.insert(("world".into(), "panda_link0".into()));
        Arm {
            names: (1..=7).map(|i| format!("panda_joint{i}")).collect(),
            frames,
            paper: false,
        }
    }

    fn of(config_name: &str) -> Arm {
        if config_name.starts_with("panda") {
            Arm::panda()
        } else {
            Arm::paper()
        }
    }
}

/// Every check of this file on one log (of the paper's arm).
fn check_log(name: &str, log: &Path, finished: bool) -> Vec<(String, Value)> {
    check_arm_log(name, log, &Arm::paper(), finished)
}

/// Every check of this file on one log of `arm`.
fn check_arm_log(name: &str, log: &Path, arm: &Arm, finished: bool) -> Vec<(String, Value)> {
    let mut f = Failures::new(name);
    let readings = ros2_read(log);
    let exported = export(log);
    let info = info(log);
    check_topics(&readings, &mut f);
    check_against_export(&readings, &exported, &mut f);
    for r in &readings {
        check_joint_states(r, arm, !finished, &mut f);
        check_tf(r, arm, !finished, &mut f);
        check_description_and_rosout(r, arm, &mut f);
        check_info(r, &info, finished, &mut f);
    }
    f.assert_none();
    exported
}

// --- the logs ---------------------------------------------------------------------

/// `npd run CONFIG --run-id ID --out DIR --json EXTRA…` (one loop of this
/// file at a time), which must exit 0; returns DIR/run.mcap.
fn npd_run_log(
    config: &Path,
    run_id: &str,
    out: &Path,
    extra: &[&str],
    env: &[(&str, &str)],
) -> PathBuf {
    let _one = one_realtime_run_at_a_time();
    let o = npd()
        .envs(env.iter().copied())
        .args([
            "run",
            config.to_str().unwrap(),
            "--run-id",
            run_id,
            "--json",
            "--out",
        ])
        .arg(out)
        .args(extra)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "npd run {run_id}: {}", stderr(&o));
    assert_run_left_nothing(run_id);
    out.join("run.mcap")
}

#[test]
fn a_lockstep_log_reads_the_same_in_rosbags_mcap_ros2_and_npd() {
    let dir = tempfile::tempdir().unwrap();
    let run_id = format!("ros2ls{}", std::process::id());
    let log = npd_run_log(
        &config("paper-npd.toml"),
        &run_id,
        dir.path(),
        &["--mode", "lockstep", "--duration", "0.5"],
        &[],
    );
    let exported = check_log("lockstep run.mcap", &log, true);
    assert!(exported.iter().filter(|(t, _)| t == "/npd/state").count() >= 400);
}

#[test]
fn a_realtime_log_reads_the_same_in_rosbags_mcap_ros2_and_npd() {
    let dir = tempfile::tempdir().unwrap();
    let run_id = format!("ros2rt{}", std::process::id());
    // A large watchdog: a stall of the VM must not end the run.
    let cfg = config_with_runtime(dir.path(), "paper-pd.toml", "watchdog_periods = 1000000");
    let out = dir.path().join("out");
    let log = npd_run_log(&cfg, &run_id, &out, &["--duration", "0.5"], &[]);
    let exported = check_log("realtime run.mcap", &log, true);
    assert!(exported.iter().any(|(t, _)| t == "/npd/state"));
}

#[test]
fn a_panda_lockstep_log_reads_the_same_in_rosbags_mcap_ros2_and_npd() {
    // Seven joints named by the URDF, its /tf of every joint.
    let dir = tempfile::tempdir().unwrap();
    let run_id = format!("ros2panda{}", std::process::id());
    let log = npd_run_log(
        &config("panda-npd.toml"),
        &run_id,
        dir.path(),
        &["--mode", "lockstep", "--duration", "0.3"],
        &[],
    );
    let exported = check_arm_log("panda run.mcap", &log, &Arm::panda(), true);
    assert!(exported.iter().filter(|(t, _)| t == "/npd/state").count() >= 250);
}

#[test]
fn a_recovered_log_reads_the_same_in_rosbags_mcap_ros2_and_npd() {
    recovered_log_reads_the_same("paper-npd.toml", "ros2rec");
}

#[test]
fn a_recovered_panda_log_reads_the_same_in_rosbags_mcap_ros2_and_npd() {
    recovered_log_reads_the_same("panda-npd.toml", "ros2recpanda");
}

/// A lockstep log of `config_name` torn before its last chunk, rebuilt by
/// `npd recover`: both readers read it, and it is the start of the full log.
fn recovered_log_reads_the_same(config_name: &str, prefix: &str) {
    let dir = tempfile::tempdir().unwrap();
    let run_id = format!("{prefix}{}", std::process::id());
    // Small chunks, so that the torn file keeps several.
    let log = npd_run_log(
        &config(config_name),
        &run_id,
        dir.path(),
        &["--mode", "lockstep", "--duration", "1.0"],
        &[("NPD_LOG_CHUNK_BYTES", "16384")],
    );
    let bytes = std::fs::read(&log).unwrap();
    let chunks = mcap::Summary::read(&bytes)
        .unwrap()
        .unwrap()
        .chunk_indexes
        .len();
    assert!(chunks >= 4, "{chunks} chunks");
    let torn = dir.path().join("torn.mcap");
    std::fs::write(&torn, tear(&bytes, chunks - 1)).unwrap();
    let recovered = dir.path().join("recovered.mcap");
    let o = run(&[
        "recover",
        torn.to_str().unwrap(),
        "-o",
        recovered.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "npd recover: {}", stderr(&o));
    let info = info(&recovered);
    assert!(
        info["recovery"]
            .as_str()
            .is_some_and(|r| r.contains("rebuilt by npd recover")),
        "{info}"
    );
    let exported = check_arm_log("recovered.mcap", &recovered, &Arm::of(config_name), false);
    // The recovered log is the start of the full one, in the same order.
    let full = export(&log);
    assert!(!exported.is_empty() && exported.len() < full.len());
    let mut out = Vec::new();
    for (i, ((t, r), (ft, fr))) in exported.iter().zip(&full).enumerate() {
        if t != ft {
            out.push(format!(
                "line {i}: topic {t} in recovered.mcap, {ft} in run.mcap"
            ));
        }
        diff(
            &format!("{t}[line {i}]"),
            r,
            "recovered.mcap",
            fr,
            "run.mcap",
            &mut out,
        );
    }
    assert!(out.is_empty(), "{}", out[..out.len().min(20)].join("\n"));
}

#[test]
fn the_formats_example_written_by_mcap_ros2_reads_in_npd_as_it_was_written() {
    // python/tests/make_ros2_fixture.py writes the spec's example with
    // mcap-ros2-support's writer, in format 3 (with a step missing its
    // report and one missing its state) and 2, and prints what `npd export`
    // must print.
    for format in ["3", "2"] {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("fixture.mcap");
        let o = Command::new(python())
            .arg(root().join("python/tests/make_ros2_fixture.py"))
            .arg(&log)
            .args(["--format", format])
            .output()
            .unwrap();
        assert!(o.status.success(), "make_ros2_fixture.py: {}", stderr(&o));
        let want: Vec<Value> = stdout(&o)
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        let exported = check_log("fixture.mcap", &log, true);
        let out = export_differences(&exported, &want);
        assert!(
            out.is_empty(),
            "fixture.mcap of format {format}:\n{}",
            out.join("\n")
        );
    }
}

/// Where `npd export`'s lines differ from the fixture's.
fn export_differences(exported: &[(String, Value)], want: &[Value]) -> Vec<String> {
    let mut out = Vec::new();
    if exported.len() != want.len() {
        out.push(format!(
            "{} lines, the fixture wrote {}",
            exported.len(),
            want.len()
        ));
    }
    for (i, ((t, r), w)) in exported.iter().zip(want).enumerate() {
        if w["topic"] != t.as_str() {
            out.push(format!(
                "line {i}: topic {t}, the fixture wrote {}",
                w["topic"]
            ));
        }
        diff(
            &format!("{t}[line {i}]"),
            r,
            "npd export",
            &w["record"],
            "the fixture",
            &mut out,
        );
    }
    out
}
