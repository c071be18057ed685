//! Logs read the way Foxglove and Lichtblick read them: the timeline from the
//! summary's chunk indexes, each channel's `ros2msg` schema with every
//! nested type it names, and every message decoded by it with no byte left
//! over (the tests' own CDR reader, `common::cdr`). The 3D view is checked
//! through the URDF on `/robot_description`, read with the urdf-rs crate,
//! and forward kinematics written out here.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use common::cdr::Schema;
use common::*;
use serde_json::Value;

/// The profile in the header record of an MCAP file (written out from the
/// spec: magic, opcode 0x01, u64 length, then the profile as a u32-prefixed
/// string).
fn profile(bytes: &[u8]) -> String {
    assert_eq!(bytes[8], 0x01, "the header record comes first");
    let n = u32::from_le_bytes(bytes[17..21].try_into().unwrap()) as usize;
    String::from_utf8(bytes[21..21 + n].to_vec()).unwrap()
}

struct Msg {
    topic: String,
    log_time: u64,
    publish_time: u64,
    body: Value,
}

/// Reads a finished log as a viewer does: the summary first, then each
/// chunk through its index; checks what the indexes claim against the
/// messages. Returns the messages in log-time order per chunk.
fn read_like_a_viewer(path: &Path) -> (Vec<Msg>, BTreeMap<String, String>) {
    let bytes = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a finished log has a summary");
    assert!(!summary.chunk_indexes.is_empty());
    let stats = summary.stats.as_ref().expect("statistics");
    assert_eq!(profile(&bytes), "ros2", "rosbag2's profile");
    let mut schemas = BTreeMap::new();
    for ch in summary.channels.values() {
        let schema = ch.schema.as_ref().expect("every channel has a schema");
        assert_eq!(schema.encoding, "ros2msg", "{}", ch.topic);
        assert_eq!(ch.message_encoding, "cdr", "{}", ch.topic);
        assert!(
            ch.metadata.contains_key("offered_qos_profiles"),
            "{}: rosbag2 writes the QoS of each topic",
            ch.topic
        );
        schemas.insert(
            ch.id,
            Schema::parse(std::str::from_utf8(&schema.data).unwrap()),
        );
    }
    let mut msgs = Vec::new();
    let (mut first, mut last) = (u64::MAX, 0);
    for idx in &summary.chunk_indexes {
        let mut n = 0;
        let (mut lo, mut hi) = (u64::MAX, 0);
        for m in summary.stream_chunk(&bytes, idx).unwrap() {
            let m = m.unwrap();
            n += 1;
            lo = lo.min(m.log_time);
            hi = hi.max(m.log_time);
            // Panics on a type the schema does not define, or bytes left.
            let body = schemas[&m.channel.id].decode(&m.data);
            msgs.push(Msg {
                topic: m.channel.topic.clone(),
                log_time: m.log_time,
                publish_time: m.publish_time,
                body,
            });
        }
        assert!(n > 0, "a chunk without messages: {idx:?}");
        assert_eq!(
            (idx.message_start_time, idx.message_end_time),
            (lo, hi),
            "the chunk index claims other times than its messages have"
        );
        first = first.min(lo);
        last = last.max(hi);
    }
    assert_eq!(
        (stats.message_start_time, stats.message_end_time),
        (first, last)
    );
    assert_eq!(stats.message_count as usize, msgs.len());
    // The viewers refuse a timeline from 1970 to now ("too far apart").
    assert!(
        first > 1_600_000_000_000_000_000,
        "timeline starts at {first}"
    );
    assert!(
        last - first < 60_000_000_000,
        "timeline spans {} s",
        (last - first) / 1_000_000_000
    );
    let meta = summary.metadata_indexes.first().expect("metadata record");
    let meta = mcap::read::metadata(&bytes, meta).unwrap().metadata;
    (msgs, meta)
}

/// Every message of the loop's topics carries its step and simulated time
/// (the ROS topics carry header stamps instead).
fn assert_seq_and_t(msgs: &[Msg], steps: u64) {
    let mut per_topic = BTreeMap::<&str, u64>::new();
    let npd = ["/npd/step", "/npd/events"];
    for m in msgs.iter().filter(|m| npd.contains(&m.topic.as_str())) {
        let seq = m.body["seq"].as_u64();
        let t = m.body["t"].as_f64();
        assert!(seq.is_some() && t.is_some(), "{}: {}", m.topic, m.body);
        if m.topic != "/npd/events" {
            let seq = seq.unwrap();
            assert!(seq < steps);
            assert_eq!(t.unwrap(), seq as f64 / 1000.0, "{}: {}", m.topic, m.body);
        }
        *per_topic.entry(&m.topic).or_default() += 1;
    }
    assert_eq!(per_topic["/npd/step"], steps, "one /npd/step a step");
    let joint_states = msgs.iter().filter(|m| m.topic == "/joint_states").count();
    assert_eq!(
        joint_states,
        slots_of_10_ms(msgs),
        "one /joint_states in each 10 ms with a state"
    );
}

/// The number of 10 ms slots of log time that hold a `/npd/step`: the
/// `/joint_states` the viewers get, at 100 Hz.
fn slots_of_10_ms(msgs: &[Msg]) -> usize {
    let slots: std::collections::BTreeSet<u64> = msgs
        .iter()
        .filter(|m| m.topic == "/npd/step")
        .map(|m| m.log_time / 10_000_000)
        .collect();
    slots.len()
}

#[test]
fn a_lockstep_log_plays_back_in_simulated_time() {
    let dir = tempfile::tempdir().unwrap();
    let wall = || {
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos() as u64
    };
    let before = wall();
    let (code, v, err) = npd_run(
        &config("paper-npd.toml"),
        dir.path(),
        &["--mode", "lockstep", "--duration", "0.5"],
    );
    assert_eq!(code, 0, "{err}");
    let after = wall();
    let (msgs, meta) = read_like_a_viewer(&dir.path().join("run.mcap"));
    assert_seq_and_t(&msgs, 500);
    let states: Vec<&Msg> = msgs.iter().filter(|m| m.topic == "/npd/step").collect();
    let t0 = states[0].log_time;
    for m in msgs
        .iter()
        .filter(|m| m.body.get("t").is_some() && m.topic != "/npd/events")
    {
        let t = m.body["t"].as_f64().unwrap();
        assert_eq!(m.log_time, t0 + (t * 1e9).round() as u64, "{}", m.body);
    }
    assert_eq!(states.last().unwrap().log_time - t0, 499_000_000);
    // The wall-clock time is kept in the publish time: within the run, and
    // (to the ns) not the simulated log time.
    let differ = msgs.iter().filter(|m| m.publish_time != m.log_time).count();
    assert!(differ > msgs.len() / 2, "{differ} of {}", msgs.len());
    for m in &msgs {
        assert!(
            (before..=after).contains(&m.publish_time),
            "publish time {} outside the run's wall clock {before}..{after}",
            m.publish_time
        );
    }
    // Closed-loop steps carry the controller's gains.
    assert!(msgs.iter().any(|m| m.topic == "/npd/step"
        && m.body["has_command"] == true
        && m.body["kp"].as_array().unwrap().len() == 2));
    assert_eq!(meta["log_time"], "simulated");
    assert_run_left_nothing(v["run_id"].as_str().unwrap());
}

#[test]
fn a_realtime_log_is_on_the_wall_clock_and_reads_like_a_viewer() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_with_runtime(dir.path(), "paper-pd.toml", "watchdog_periods = 1000000");
    let out = dir.path().join("out");
    let (code, v, err) = npd_run(&cfg, &out, &["--duration", "0.5"]);
    assert_eq!(code, 0, "{err}");
    let (msgs, meta) = read_like_a_viewer(&out.join("run.mcap"));
    assert_eq!(meta["log_time"], "wall-clock");
    assert_seq_and_t(&msgs, 500);
    for m in &msgs {
        assert_eq!(m.log_time, m.publish_time, "{}", m.body);
    }
    assert_run_left_nothing(v["run_id"].as_str().unwrap());
}

#[test]
fn a_step_without_a_controller_message_has_empty_gains_and_no_command() {
    use npd_log::npd_msgs::StepParts;
    use npd_log::records::{TimingRecord, TorqueRecord};
    use npd_log::write::{McapLog, Timeline};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("safe.mcap");
    let mut log = McapLog::create(&path, Timeline::Simulated).unwrap();
    log.metadata(BTreeMap::from([("mode".to_owned(), "lockstep".to_owned())]))
        .unwrap();
    // Step 0 under the safe action (no controller message), step 1 closed loop.
    let safe = TorqueRecord {
        seq: 0,
        t: 0.0,
        tau_cmd: [1.0, 2.0].into(),
        tau: [1.0, 2.0].into(),
        tau_max: [600.0, 200.0].into(),
        kp: None,
        kd: None,
        e: None,
        command_seq: None,
    };
    let closed = TorqueRecord {
        seq: 1,
        t: 0.001,
        kp: Some([90.0, 20.0].into()),
        kd: Some([14000.0, 600.0].into()),
        e: Some([0.1, 0.2].into()),
        command_seq: Some(1),
        ..safe
    };
    let timing = |seq: u64| TimingRecord {
        seq,
        t: seq as f64 * 0.001,
        wake_late_ns: 0,
        round_trip_ns: 0,
        compute_ns: 0,
        physics_ns: 0,
        state_latency_ns: 0,
        deadline_miss: false,
        torque_rejected: false,
        safe_action: seq == 0,
    };
    for (wall, r) in [
        (1_700_000_000_000_000_000, &safe),
        (1_700_000_000_000_000_100, &closed),
    ] {
        let parts = StepParts {
            state: None,
            report: Some((r, &timing(r.seq))),
        };
        log.step(wall, parts).unwrap();
    }
    log.finish().unwrap();
    let (msgs, _) = read_like_a_viewer(&path);
    let empty: Vec<Value> = Vec::new();
    for f in ["kp", "kd", "e"] {
        assert_eq!(msgs[0].body[f].as_array().unwrap(), &empty, "{f}");
        assert_eq!(msgs[1].body[f].as_array().unwrap().len(), 2, "{f}");
    }
    assert_eq!(
        (&msgs[0].body["has_command"], &msgs[0].body["command_seq"]),
        (&Value::from(false), &Value::from(0))
    );
    assert_eq!(
        (&msgs[1].body["has_command"], &msgs[1].body["command_seq"]),
        (&Value::from(true), &Value::from(1))
    );
    // And the library reads both back as they were.
    let back = npd_log::run_log::read_log(&path).unwrap();
    assert_eq!(back.torques, vec![safe, closed]);
}

/// A 3×3 rotation and a translation.
#[derive(Clone, Copy)]
struct Frame {
    r: [[f64; 3]; 3],
    p: [f64; 3],
}

fn matmul(a: [[f64; 3]; 3], b: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

fn apply(r: [[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| (0..3).map(|k| r[i][k] * v[k]).sum())
}

/// Rotation by `angle` about the unit `axis` (Rodrigues).
fn axis_angle(axis: [f64; 3], angle: f64) -> [[f64; 3]; 3] {
    let [x, y, z] = axis;
    let (s, c) = angle.sin_cos();
    let t = 1.0 - c;
    [
        [t * x * x + c, t * x * y - s * z, t * x * z + s * y],
        [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
        [t * x * z - s * y, t * y * z + s * x, t * z * z + c],
    ]
}

/// URDF's fixed-axis roll, pitch, yaw: Rz(yaw) Ry(pitch) Rx(roll).
fn rpy(r: [f64; 3]) -> [[f64; 3]; 3] {
    let rz = axis_angle([0.0, 0.0, 1.0], r[2]);
    let ry = axis_angle([0.0, 1.0, 0.0], r[1]);
    let rx = axis_angle([1.0, 0.0, 0.0], r[0]);
    matmul(rz, matmul(ry, rx))
}

/// Where `link` is in the URDF's root frame, its moving joints at the
/// positions named in `q` (a viewer's forward kinematics).
fn link_in_world(robot: &urdf_rs::Robot, link: &str, q: &BTreeMap<String, f64>) -> [f64; 3] {
    let mut chain = Vec::new();
    let mut at = link.to_owned();
    while let Some(j) = robot.joints.iter().find(|j| j.child.link == at) {
        chain.push(j);
        at = j.parent.link.clone();
    }
    assert_eq!(at, "world", "the chain of {link} ends at the root");
    let mut f = Frame {
        r: axis_angle([1.0, 0.0, 0.0], 0.0),
        p: [0.0; 3],
    };
    for j in chain.iter().rev() {
        let d = apply(f.r, *j.origin.xyz);
        f.p = [f.p[0] + d[0], f.p[1] + d[1], f.p[2] + d[2]];
        f.r = matmul(f.r, rpy(*j.origin.rpy));
        if matches!(
            j.joint_type,
            urdf_rs::JointType::Continuous | urdf_rs::JointType::Revolute
        ) {
            let angle = q[&j.name];
            f.r = matmul(f.r, axis_angle(*j.axis.xyz, angle));
        }
    }
    f.p
}

/// The rotation of a unit quaternion (x, y, z, w).
fn quaternion(q: &Value) -> [[f64; 3]; 3] {
    let [x, y, z, w] = ["x", "y", "z", "w"].map(|k| q[k].as_f64().unwrap());
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - z * w),
            2.0 * (x * z + y * w),
        ],
        [
            2.0 * (x * y + z * w),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - x * w),
        ],
        [
            2.0 * (x * z - y * w),
            2.0 * (y * z + x * w),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

/// Where the tip is by a `/tf` message (world → link1 → link2) and the
/// URDF's fixed joint from link2 to the tip, as a viewer composes them.
fn tip_by_tf(tf: &Value, robot: &urdf_rs::Robot) -> [f64; 3] {
    let mut f = Frame {
        r: axis_angle([1.0, 0.0, 0.0], 0.0),
        p: [0.0; 3],
    };
    let mut at = "world".to_owned();
    for t in tf["transforms"].as_array().unwrap() {
        assert_eq!(t["header"]["frame_id"], at.as_str(), "a chain from world");
        let tr = &t["transform"]["translation"];
        let d = apply(f.r, ["x", "y", "z"].map(|k| tr[k].as_f64().unwrap()));
        f.p = [f.p[0] + d[0], f.p[1] + d[1], f.p[2] + d[2]];
        f.r = matmul(f.r, quaternion(&t["transform"]["rotation"]));
        at = t["child_frame_id"].as_str().unwrap().to_owned();
    }
    let fixed = robot.joints.iter().find(|j| j.parent.link == at).unwrap();
    assert_eq!(fixed.child.link, "tip");
    let d = apply(f.r, *fixed.origin.xyz);
    [f.p[0] + d[0], f.p[1] + d[1], f.p[2] + d[2]]
}

/// Forward kinematics of the planar arm, q from the horizontal, in the
/// viewer's z-up world (the arm's plane is x–z).
fn tip(l: [f64; 2], q: [f64; 2]) -> [f64; 3] {
    [
        l[0] * q[0].cos() + l[1] * (q[0] + q[1]).cos(),
        0.0,
        l[0] * q[0].sin() + l[1] * (q[0] + q[1]).sin(),
    ]
}

fn stamp_ns(v: &Value) -> u64 {
    v["sec"].as_u64().unwrap() * 1_000_000_000 + v["nanosec"].as_u64().unwrap()
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn the_arm_in_3d_follows_the_recorded_q_and_events_are_log_lines() {
    let dir = tempfile::tempdir().unwrap();
    let (code, v, err) = npd_run(
        &config("paper-npd.toml"),
        dir.path(),
        &["--mode", "lockstep", "--duration", "0.5"],
    );
    assert_eq!(code, 0, "{err}");
    let (msgs, _) = read_like_a_viewer(&dir.path().join("run.mcap"));
    let cfg = npd_model::Config::load(&config("paper-npd.toml")).unwrap();
    let l = cfg.robot.arm.paper().unwrap().lengths_m;
    // The URDF comes once, first in log time, and parses as a URDF.
    let descriptions: Vec<&Msg> = msgs
        .iter()
        .filter(|m| m.topic == "/robot_description")
        .collect();
    assert_eq!(descriptions.len(), 1);
    let first = msgs.iter().map(|m| m.log_time).min().unwrap();
    assert_eq!(descriptions[0].log_time, first);
    let robot = urdf_rs::read_from_string(descriptions[0].body["data"].as_str().unwrap()).unwrap();
    let states: BTreeMap<u64, &Msg> = msgs
        .iter()
        .filter(|m| m.topic == "/npd/step")
        .map(|m| (m.log_time, m))
        .collect();
    let torques: BTreeMap<u64, &Msg> = msgs
        .iter()
        .filter(|m| m.topic == "/npd/step")
        .map(|m| (m.body["seq"].as_u64().unwrap(), m))
        .collect();
    let tfs: BTreeMap<u64, &Msg> = msgs
        .iter()
        .filter(|m| m.topic == "/tf")
        .map(|m| (m.log_time, m))
        .collect();
    let mut far = 0.0f64;
    let mut n = 0;
    for js in msgs.iter().filter(|m| m.topic == "/joint_states") {
        // Stamped at its state's time, with its values and its step's torque.
        assert_eq!(stamp_ns(&js.body["header"]["stamp"]), js.log_time);
        let s = states[&js.log_time];
        assert_eq!(floats(&js.body["position"]), floats(&s.body["q"]));
        assert_eq!(floats(&js.body["velocity"]), floats(&s.body["dq"]));
        let torque = torques[&s.body["seq"].as_u64().unwrap()];
        assert_eq!(floats(&js.body["effort"]), floats(&torque.body["tau"]));
        let names: Vec<String> = js.body["name"]
            .as_array()
            .unwrap()
            .iter()
            .map(|n| n.as_str().unwrap().to_owned())
            .collect();
        let qv = floats(&js.body["position"]);
        let q: BTreeMap<String, f64> = names.into_iter().zip(qv.iter().copied()).collect();
        let got = link_in_world(&robot, "tip", &q);
        let want = tip(l, [qv[0], qv[1]]);
        for k in 0..3 {
            assert!(
                (got[k] - want[k]).abs() < 1e-12,
                "tip {got:?} vs {want:?} at q {qv:?}"
            );
        }
        // The same by /tf, at the same time (the viewers move links by it).
        let tf = tfs[&js.log_time];
        assert_eq!(
            stamp_ns(&tf.body["transforms"][0]["header"]["stamp"]),
            js.log_time
        );
        let by_tf = tip_by_tf(&tf.body, &robot);
        assert!(
            (0..3).all(|k| (by_tf[k] - want[k]).abs() < 1e-12),
            "tip by /tf {by_tf:?} vs {want:?} at q {qv:?}"
        );
        far = far.max((got[0] - tip(l, [0.0, 0.0])[0]).abs());
        n += 1;
    }
    assert_eq!(n, slots_of_10_ms(&msgs));
    assert_eq!(tfs.len(), n, "one /tf with each /joint_states");
    assert!((50..=51).contains(&n), "{n} in 0.5 s at 100 Hz");
    assert!(far > 0.1, "the arm moved ({far} m)");
    let target = link_in_world(&robot, "target_tip", &BTreeMap::new());
    let want = tip(l, cfg.target_q.pair());
    assert!(
        (0..3).all(|k| (target[k] - want[k]).abs() < 1e-12),
        "{target:?} {want:?}"
    );
    // Every /npd/events record is also a /rosout line at the same time.
    let events: Vec<&Msg> = msgs.iter().filter(|m| m.topic == "/npd/events").collect();
    let logs: Vec<&Msg> = msgs.iter().filter(|m| m.topic == "/rosout").collect();
    assert_eq!(events.len(), logs.len());
    assert!(!events.is_empty());
    for (e, g) in events.iter().zip(&logs) {
        assert_eq!(e.log_time, g.log_time);
        assert_eq!(stamp_ns(&g.body["stamp"]), g.log_time);
        assert!(
            g.body["msg"]
                .as_str()
                .unwrap()
                .starts_with(e.body["kind"].as_str().unwrap())
        );
        assert_eq!(g.body["name"], e.body["source"]);
    }
    assert_run_left_nothing(v["run_id"].as_str().unwrap());
}

#[test]
fn log_levels_a_miss_warns_a_lost_controller_is_an_error() {
    use npd_log::records::EventRecord;
    use npd_log::write::{McapLog, Timeline};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("events.mcap");
    let mut log = McapLog::create(&path, Timeline::WallClock).unwrap();
    log.metadata(BTreeMap::new()).unwrap();
    // rcl_interfaces/msg/Log's levels: 20 info, 30 warn, 40 error, 50 fatal.
    let kinds = [
        ("start", 20),
        ("deadline_miss", 30),
        ("torque_rejected", 30),
        ("controller_lost", 40),
        ("recorder_gap", 40),
        ("controller_resumed", 20),
        ("state_non_finite", 50),
        ("stop", 20),
    ];
    for (i, (kind, _)) in kinds.iter().enumerate() {
        let e = EventRecord {
            seq: i as u64,
            t: i as f64 * 1e-3,
            kind: (*kind).into(),
            source: "plant".into(),
            message: "x".into(),
        };
        log.event(1_700_000_000_000_000_000 + i as u64, &e).unwrap();
    }
    log.finish().unwrap();
    let (msgs, _) = read_like_a_viewer(&path);
    let levels: Vec<(String, u64)> = msgs
        .iter()
        .filter(|m| m.topic == "/rosout")
        .map(|m| {
            let text = m.body["msg"].as_str().unwrap();
            (
                text.split(' ').next().unwrap().to_owned(),
                m.body["level"].as_u64().unwrap(),
            )
        })
        .collect();
    let want: Vec<(String, u64)> = kinds.iter().map(|(k, l)| ((*k).to_owned(), *l)).collect();
    assert_eq!(levels, want);
}

/// Every panel of docs/foxglove-layout.json shows a topic the log has, and
/// every plotted path names a field of that topic's definition.
#[test]
fn the_shipped_layout_shows_topics_and_fields_the_log_has() {
    let layout: Value = serde_json::from_str(
        &std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/foxglove-layout.json"),
        )
        .unwrap(),
    )
    .unwrap();
    let schemas: BTreeMap<&str, Schema> = npd_log::format::TOPICS
        .iter()
        .map(|d| (d.topic, Schema::parse(&(d.schema)())))
        .collect();
    let panels = layout["configById"].as_object().unwrap();
    let mut plotted = 0;
    for (id, panel) in panels {
        for p in panel["paths"].as_array().into_iter().flatten() {
            let path = p["value"].as_str().unwrap();
            let (topic, field) = path.rsplit_once('.').unwrap();
            let field = field.split('[').next().unwrap();
            let schema = schemas
                .get(topic)
                .unwrap_or_else(|| panic!("{id}: no topic {topic}"));
            assert!(
                schema.fields("").iter().any(|f| f == field),
                "{id}: {topic} has no {field}"
            );
            plotted += 1;
        }
        if let Some(t) = panel.get("topicToRender") {
            assert!(schemas.contains_key(t.as_str().unwrap()), "{id}: {t}");
        }
        for t in panel
            .get("topics")
            .and_then(Value::as_object)
            .into_iter()
            .flatten()
        {
            assert!(schemas.contains_key(t.0.as_str()), "{id}: {}", t.0);
        }
    }
    assert!(plotted >= 15, "{plotted} paths");
    // Every panel is placed in the layout tree, and nothing else is.
    fn leaves(v: &Value, out: &mut Vec<String>) {
        match v {
            Value::String(s) => out.push(s.clone()),
            Value::Object(o) => {
                leaves(&o["first"], out);
                leaves(&o["second"], out);
            }
            _ => panic!("{v}"),
        }
    }
    let mut placed = Vec::new();
    leaves(&layout["layout"], &mut placed);
    placed.sort();
    let mut ids: Vec<String> = panels.keys().cloned().collect();
    ids.sort();
    assert_eq!(placed, ids);
}

/// The layout `npd run` writes beside a Panda's log plots each of its
/// seven joints: every per-joint panel has a series for joint 1 to 7, and
/// every plotted index is within the arrays of every message of its topic
/// in the log, read as a viewer reads it.
#[test]
fn a_run_writes_the_layout_of_its_arms_joints() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let cfg = config("panda-npd.toml");
    let (code, v, err) = npd_run(&cfg, &out, &["--mode", "lockstep", "--duration", "0.05"]);
    assert_eq!(
        code,
        0,
        "{err}\nrecorded {} of {} steps, gaps {}, process status {}\nfaults: {}\nnotes: {}",
        v["recorded_steps"],
        v["steps_run"],
        v["recorder_gaps"],
        v["process_status"],
        v["faults"],
        v["notes"]
    );
    let layout: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("layout.json")).unwrap()).unwrap();
    let (msgs, _) = read_like_a_viewer(&out.join("run.mcap"));
    let mut per_field: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for p in layout["configById"]
        .as_object()
        .unwrap()
        .values()
        .flat_map(|panel| panel["paths"].as_array().into_iter().flatten())
    {
        let path = p["value"].as_str().unwrap();
        let Some((field, index)) = path.strip_suffix(']').and_then(|f| f.split_once('[')) else {
            continue;
        };
        let index: usize = index.parse().unwrap();
        let (topic, name) = field.rsplit_once('.').unwrap();
        let of_topic: Vec<&Msg> = msgs.iter().filter(|m| m.topic == topic).collect();
        assert!(!of_topic.is_empty(), "{path}: no {topic} in the log");
        for m in of_topic {
            let len = m.body[name].as_array().map_or(0, Vec::len);
            assert!(index < len, "{path}: {topic}.{name} has {len} values");
        }
        per_field.entry(field.to_owned()).or_default().push(index);
    }
    for field in [
        "/npd/step.q",
        "/npd/step.q_target",
        "/npd/step.e",
        "/npd/step.tau_cmd",
        "/npd/step.tau",
        "/npd/step.tau_max",
        "/npd/step.kp",
        "/npd/step.kd",
    ] {
        assert_eq!(per_field.get(field), Some(&(0..7).collect()), "{field}");
    }
    assert_run_left_nothing(v["run_id"].as_str().unwrap());
}

/// A run of the paper's arm writes docs/foxglove-layout.json as its
/// `layout.json`, and its printed summary says where it is.
#[test]
fn a_paper_arm_run_writes_the_shipped_layout_and_says_where() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let cfg = config("paper-npd.toml");
    let args = [
        "run",
        cfg.to_str().unwrap(),
        "--mode",
        "lockstep",
        "--duration",
        "0.05",
    ];
    let o = run(&[&args[..], &["--out", out.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let layout = out.join("layout.json");
    let line = format!("with the layout {}\n", layout.display());
    assert!(stdout(&o).contains(&line), "{}", stdout(&o));
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/foxglove-layout.json");
    assert!(
        std::fs::read(&layout).unwrap() == std::fs::read(shipped).unwrap(),
        "the paper arm's layout.json is not docs/foxglove-layout.json"
    );
    let printed = stdout(&o);
    let run_id = printed
        .strip_prefix("run ")
        .and_then(|r| r.split(' ').next());
    assert_run_left_nothing(run_id.expect("the summary starts with the run id"));
}

/// docs/logs.md lists every topic with its type, and holds the definition
/// of each of npd-rt's own types as the log carries it.
#[test]
fn the_docs_list_every_topic_with_its_type_and_definition() {
    let docs = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/logs.md"))
        .unwrap();
    for d in npd_log::format::TOPICS {
        let row = format!("| `{}` | `{}` |", d.topic, d.schema_name);
        assert!(docs.contains(&row), "docs/logs.md lacks the row {row}");
        if d.schema_name.starts_with("npd_msgs/") {
            let def = format!("# {}\n{}", d.schema_name, (d.schema)());
            assert!(
                docs.contains(&def),
                "docs/logs.md lacks the definition:\n{def}"
            );
        }
    }
}
