//! Logs read the way Foxglove and Lichtblick read them: the timeline from the
//! summary's chunk indexes, each channel's JSON schema through the rules of
//! the viewers' JSON-schema parser, and every message against its schema.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use common::*;
use serde_json::Value;

/// The rules of the JSON-schema parser of Foxglove and Lichtblick
/// (`parseJsonSchema` of their mcap-support package), written out here
/// independently: the root and every nested object has `"type": "object"`;
/// a field is one of boolean, string (optionally base64), number, integer,
/// object or array, or an enum written as `oneOf` of numeric `const`s; array
/// items are boolean, string, number, integer or object. Anything else (a
/// list of types, `null`, a field without `type` such as a `$ref`, a `oneOf`
/// of other things) makes the viewer drop the topic.
fn viewer_accepts(schema: &Value, at: &str) -> Result<(), String> {
    if schema.get("type") != Some(&Value::from("object")) {
        return Err(format!(
            "{at}: expected \"type\": \"object\", got {:?}",
            schema.get("type")
        ));
    }
    let Some(props) = schema.get("properties").and_then(Value::as_object) else {
        return Err(format!("{at}: an object without properties"));
    };
    for (name, field) in props {
        let at = format!("{at}.{name}");
        if let Some(alts) = field.get("oneOf") {
            let ok = alts.as_array().is_some_and(|a| {
                a.iter()
                    .all(|x| x.get("const").is_some_and(Value::is_number))
            });
            if !ok {
                return Err(format!("{at}: oneOf alternatives must have number values"));
            }
            continue;
        }
        match field.get("type").and_then(Value::as_str) {
            Some("boolean" | "number" | "integer") => {}
            Some("string") => match field.get("contentEncoding") {
                None => {}
                Some(e) if e == "base64" => {}
                Some(e) => return Err(format!("{at}: unsupported contentEncoding {e}")),
            },
            Some("object") => viewer_accepts(field, &at)?,
            Some("array") => {
                let items = field.get("items").cloned().unwrap_or(Value::Null);
                match items.get("type").and_then(Value::as_str) {
                    Some("boolean" | "number" | "integer") => {}
                    Some("string") if items.get("contentEncoding").is_none() => {}
                    Some("object") => viewer_accepts(&items, &format!("{at}[]"))?,
                    _ => {
                        return Err(format!(
                            "{at}: unsupported type {:?} for array item",
                            items.get("type")
                        ));
                    }
                }
            }
            _ => return Err(format!("{at}: unsupported type {:?}", field.get("type"))),
        }
    }
    Ok(())
}

#[test]
fn the_viewer_rules_refuse_what_the_viewers_refuse() {
    let ok = serde_json::json!({"type": "object", "properties": {
        "a": {"type": "number"}, "b": {"type": "array", "items": {"type": "integer"}},
        "c": {"type": "object", "properties": {"d": {"type": "string"}}},
        "e": {"oneOf": [{"title": "X", "const": 0}, {"title": "Y", "const": 1}]}}});
    viewer_accepts(&ok, "ok").unwrap();
    for bad in [
        serde_json::json!({"type": "object", "properties": {"kp": {"type": ["array", "null"], "items": {"type": "number"}}}}),
        serde_json::json!({"type": "object", "properties": {"n": {"type": ["integer", "null"]}}}),
        serde_json::json!({"type": "object", "properties": {"n": {"type": "null"}}}),
        serde_json::json!({"type": "object", "properties": {"p": {"$ref": "other.json#/Pose"}}}),
        serde_json::json!({"type": "object", "properties": {"p": {"oneOf": [{"type": "string"}, {"type": "number"}]}}}),
        serde_json::json!({"type": "object", "properties": {"a": {"type": "array", "items": {"type": "array"}}}}),
    ] {
        assert!(viewer_accepts(&bad, "bad").is_err(), "{bad}");
    }
}

/// Every value in a message is of one JSON type: no `null` anywhere.
fn assert_no_null(v: &Value, at: &str) {
    match v {
        Value::Null => panic!("null at {at}"),
        Value::Array(a) => a.iter().for_each(|x| assert_no_null(x, at)),
        Value::Object(o) => o
            .iter()
            .for_each(|(k, x)| assert_no_null(x, &format!("{at}.{k}"))),
        _ => {}
    }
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
    let mut validators = BTreeMap::new();
    for ch in summary.channels.values() {
        let schema = ch.schema.as_ref().expect("every channel has a schema");
        assert_eq!(schema.encoding, "jsonschema");
        assert_eq!(ch.message_encoding, "json");
        let s: Value = serde_json::from_slice(&schema.data).unwrap();
        viewer_accepts(&s, &schema.name)
            .unwrap_or_else(|e| panic!("the viewers would drop {}: {e}", ch.topic));
        validators.insert(ch.id, jsonschema::validator_for(&s).unwrap());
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
            let body: Value = serde_json::from_slice(&m.data).unwrap();
            let v = &validators[&m.channel.id];
            assert!(
                v.is_valid(&body),
                "{} does not validate: {body}",
                m.channel.topic
            );
            assert_no_null(&body, &m.channel.topic);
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
/// (the Foxglove topics carry Foxglove's timestamps instead).
fn assert_seq_and_t(msgs: &[Msg], steps: u64) {
    let mut per_topic = BTreeMap::<&str, u64>::new();
    let npd = ["/joint_state", "/torque", "/timing", "/events"];
    for m in msgs.iter().filter(|m| npd.contains(&m.topic.as_str())) {
        let seq = m.body["seq"].as_u64();
        let t = m.body["t"].as_f64();
        assert!(seq.is_some() && t.is_some(), "{}: {}", m.topic, m.body);
        if m.topic != "/events" {
            let seq = seq.unwrap();
            assert!(seq < steps);
            assert_eq!(t.unwrap(), seq as f64 / 1000.0, "{}: {}", m.topic, m.body);
        }
        *per_topic.entry(&m.topic).or_default() += 1;
    }
    for topic in ["/joint_state", "/torque", "/timing"] {
        assert_eq!(per_topic[topic], steps, "{topic}");
    }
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
    let states: Vec<&Msg> = msgs.iter().filter(|m| m.topic == "/joint_state").collect();
    let t0 = states[0].log_time;
    for m in msgs
        .iter()
        .filter(|m| m.body.get("t").is_some() && m.topic != "/events")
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
    // Steps without a controller message leave the gain fields out, not null.
    assert!(
        msgs.iter()
            .any(|m| m.topic == "/torque" && m.body.get("kp").is_some())
    );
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
fn a_step_without_a_controller_message_leaves_its_fields_out_not_null() {
    use npd_log::records::TorqueRecord;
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
        tau_cmd: [1.0, 2.0],
        tau: [1.0, 2.0],
        tau_max: [600.0, 200.0],
        kp: None,
        kd: None,
        e: None,
        command_seq: None,
    };
    let closed = TorqueRecord {
        seq: 1,
        t: 0.001,
        kp: Some([90.0, 20.0]),
        kd: Some([14000.0, 600.0]),
        e: Some([0.1, 0.2]),
        command_seq: Some(1),
        ..safe
    };
    log.torque(1_700_000_000_000_000_000, &safe).unwrap();
    log.torque(1_700_000_000_000_000_100, &closed).unwrap();
    log.finish().unwrap();
    let (msgs, _) = read_like_a_viewer(&path);
    let keys = |m: &Msg| {
        m.body
            .as_object()
            .unwrap()
            .keys()
            .cloned()
            .collect::<Vec<_>>()
    };
    assert_eq!(keys(&msgs[0]), ["seq", "t", "tau", "tau_cmd", "tau_max"]);
    assert_eq!(
        keys(&msgs[1]),
        [
            "command_seq",
            "e",
            "kd",
            "kp",
            "seq",
            "t",
            "tau",
            "tau_cmd",
            "tau_max"
        ]
    );
    // And the library reads both back as they were.
    let back = npd_log::run_log::read_log(&path).unwrap();
    assert_eq!(back.torques, vec![safe, closed]);
}

/// q ∘ v for a unit quaternion (x, y, z, w), written out independently of
/// the code under test.
fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let [x, y, z, w] = q;
    // v' = v + 2w (u × v) + 2 u × (u × v), u = (x, y, z).
    let u = [x, y, z];
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let c = cross(u, v);
    let cc = cross(u, c);
    [
        v[0] + 2.0 * w * c[0] + 2.0 * cc[0],
        v[1] + 2.0 * w * c[1] + 2.0 * cc[1],
        v[2] + 2.0 * w * c[2] + 2.0 * cc[2],
    ]
}

fn mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let [ax, ay, az, aw] = a;
    let [bx, by, bz, bw] = b;
    [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
}

/// The position of `frame` in `world`, composing the transforms of one
/// `foxglove.FrameTransforms` message.
fn position_in_world(tf: &Value, frame: &str) -> [f64; 3] {
    let list = tf["transforms"].as_array().unwrap();
    let mut chain = Vec::new();
    let mut f = frame.to_owned();
    while f != "world" {
        let t = list
            .iter()
            .find(|t| t["child_frame_id"] == f.as_str())
            .unwrap_or_else(|| panic!("no transform to {f}"));
        chain.push(t);
        f = t["parent_frame_id"].as_str().unwrap().to_owned();
    }
    let (mut p, mut r) = ([0.0; 3], [0.0, 0.0, 0.0, 1.0]);
    for t in chain.iter().rev() {
        let tr = &t["translation"];
        let ro = &t["rotation"];
        let d = rotate(
            r,
            [
                tr["x"].as_f64().unwrap(),
                tr["y"].as_f64().unwrap(),
                tr["z"].as_f64().unwrap(),
            ],
        );
        p = [p[0] + d[0], p[1] + d[1], p[2] + d[2]];
        r = mul(r, ["x", "y", "z", "w"].map(|k| ro[k].as_f64().unwrap()));
    }
    p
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
    v["sec"].as_u64().unwrap() * 1_000_000_000 + v["nsec"].as_u64().unwrap()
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
    // Every message, the Foxglove ones included, validated against the
    // schema in the log (Foxglove's own) and the viewers' parser rules.
    let (msgs, _) = read_like_a_viewer(&dir.path().join("run.mcap"));
    let cfg = npd_model::Config::load(&config("paper-npd.toml")).unwrap();
    let l = cfg.robot.arm.lengths_m;
    let states: Vec<&Msg> = msgs.iter().filter(|m| m.topic == "/joint_state").collect();
    let tfs: Vec<&Msg> = msgs.iter().filter(|m| m.topic == "/tf").collect();
    assert_eq!(tfs.len(), states.len());
    let mut far = 0.0f64;
    for (s, t) in states.iter().zip(&tfs) {
        assert_eq!(t.log_time, s.log_time);
        let q = [0, 1].map(|j| s.body["q"][j].as_f64().unwrap());
        let want = tip(l, q);
        let got = position_in_world(&t.body, "tip");
        for k in 0..3 {
            assert!(
                (got[k] - want[k]).abs() < 1e-12,
                "tip {got:?} vs {want:?} at q {q:?}"
            );
        }
        far = far.max((got[0] - tip(l, [0.0, 0.0])[0]).abs());
        let target = position_in_world(&t.body, "target_tip");
        let want = tip(l, cfg.target_q);
        assert!((0..3).all(|k| (target[k] - want[k]).abs() < 1e-12));
        for tr in t.body["transforms"].as_array().unwrap() {
            assert_eq!(stamp_ns(&tr["timestamp"]), t.log_time);
        }
    }
    assert!(far > 0.1, "the arm moved ({far} m)");
    // The scene ten times a second, locked to the link frames.
    let scenes: Vec<&Msg> = msgs.iter().filter(|m| m.topic == "/arm").collect();
    assert_eq!(scenes.len(), 5);
    let frames: Vec<&str> = scenes[0].body["entities"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            assert_eq!(e["frame_locked"], true);
            assert_eq!(e["spheres"].as_array().unwrap().len(), 1);
            assert_eq!(e["cylinders"].as_array().unwrap().len(), 1);
            e["frame_id"].as_str().unwrap()
        })
        .collect();
    assert_eq!(frames, ["link1", "link2", "target_link1", "target_link2"]);
    // Every /events record is also a /log line at the same time.
    let events: Vec<&Msg> = msgs.iter().filter(|m| m.topic == "/events").collect();
    let logs: Vec<&Msg> = msgs.iter().filter(|m| m.topic == "/log").collect();
    assert_eq!(events.len(), logs.len());
    assert!(!events.is_empty());
    for (e, g) in events.iter().zip(&logs) {
        assert_eq!(e.log_time, g.log_time);
        assert_eq!(stamp_ns(&g.body["timestamp"]), g.log_time);
        assert!(
            g.body["message"]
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
    use npd_log::foxglove::ArmView;
    use npd_log::records::EventRecord;
    use npd_log::write::{McapLog, Timeline};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("events.mcap");
    let cfg = npd_model::Config::load(&config("paper-pd.toml")).unwrap();
    let mut log = McapLog::create(&path, Timeline::WallClock)
        .unwrap()
        .with_arm(ArmView::of(&cfg));
    log.metadata(BTreeMap::new()).unwrap();
    // Foxglove's levels: 2 info, 3 warning, 4 error, 5 fatal.
    let kinds = [
        ("start", 2),
        ("deadline_miss", 3),
        ("torque_rejected", 3),
        ("controller_lost", 4),
        ("recorder_gap", 4),
        ("controller_resumed", 2),
        ("state_non_finite", 5),
        ("stop", 2),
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
        .filter(|m| m.topic == "/log")
        .map(|m| {
            let text = m.body["message"].as_str().unwrap();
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
/// every plotted path names a field of that topic's schema.
#[test]
fn the_shipped_layout_shows_topics_and_fields_the_log_has() {
    let layout: Value = serde_json::from_str(
        &std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/foxglove-layout.json"),
        )
        .unwrap(),
    )
    .unwrap();
    let schemas: BTreeMap<&str, Value> = npd_log::format::SCHEMAS
        .iter()
        .map(|(topic, _, s)| (*topic, serde_json::from_str(s).unwrap()))
        .collect();
    let panels = layout["configById"].as_object().unwrap();
    let mut plotted = 0;
    for (id, panel) in panels {
        for p in panel["paths"].as_array().into_iter().flatten() {
            let path = p["value"].as_str().unwrap();
            let (topic, field) = path[1..].split_once('.').unwrap();
            let topic = format!("/{topic}");
            let field = field.split('[').next().unwrap();
            let schema = schemas
                .get(topic.as_str())
                .unwrap_or_else(|| panic!("{id}: no topic {topic}"));
            assert!(
                schema["properties"].get(field).is_some(),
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
