//! `npd info`, `npd report` and `npd replay` on logs made by `npd run` in
//! the tests themselves, and on broken files.

mod common;

use std::path::{Path, PathBuf};

use common::*;
use serde_json::Value;

/// A lockstep log of a paper config (deterministic), in `dir`.
fn make_log(dir: &Path, paper: &str, duration: &str) -> PathBuf {
    let (code, v, err) = npd_run(
        &config(paper),
        dir,
        &["--mode", "lockstep", "--duration", duration],
    );
    assert_eq!(code, 0, "{err}");
    assert_run_left_nothing(v["run_id"].as_str().unwrap());
    dir.join("run.mcap")
}

fn json(o: &std::process::Output) -> Value {
    serde_json::from_str(&stdout(o)).unwrap_or_else(|e| panic!("{e}: {}", stdout(o)))
}

#[test]
fn report_of_a_run_equals_sim_and_draws_the_plots() {
    let dir = tempfile::tempdir().unwrap();
    let log = make_log(dir.path(), "paper-npd.toml", "2.0");
    let plots = dir.path().join("plots");
    let o = run(&[
        "report",
        log.to_str().unwrap(),
        "--json",
        "--out",
        plots.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let sim = run(&["sim", config("paper-npd.toml").to_str().unwrap(), "--json"]);
    assert_eq!(json(&o)["joints"], json(&sim)["joints"]);
    for stem in [
        "position", "error", "torque", "gain-kp", "gain-kd", "latency",
    ] {
        for ext in ["png", "svg"] {
            assert!(plots.join(format!("{stem}.{ext}")).exists(), "{stem}.{ext}");
        }
    }
}

#[test]
fn report_of_two_logs_overlays_them_and_prints_one_object_each() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let la = make_log(a.path(), "paper-npd.toml", "0.5");
    let lb = make_log(b.path(), "paper-pd.toml", "0.5");
    let plots = a.path().join("plots");
    let o = run(&[
        "report",
        la.to_str().unwrap(),
        lb.to_str().unwrap(),
        "--json",
        "--out",
        plots.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let lines: Vec<Value> = stdout(&o)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 2);
    assert_eq!(lines[0]["controller"], "npd");
    assert_eq!(lines[1]["controller"], "pd");
    let svg = std::fs::read_to_string(plots.join("position.svg")).unwrap();
    assert!(
        svg.contains("NPD (") && svg.contains("PD ("),
        "both runs in the legend"
    );
}

#[test]
fn info_summarises_the_log() {
    let dir = tempfile::tempdir().unwrap();
    let log = make_log(dir.path(), "paper-pd.toml", "0.5");
    let o = run(&["info", log.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json(&o);
    assert_eq!(v["finished"], true);
    assert_eq!(v["format"], 3);
    assert_eq!(v["metadata"]["log_format"], "3");
    assert_eq!(v["steps_recorded"], 500);
    assert_eq!(v["topics"]["/npd/step"]["count"], 500);
    // 100 Hz over 0.5 s of log time: 50, or 51 when the steps straddle.
    let js = v["topics"]["/joint_states"]["count"].as_u64().unwrap();
    assert!((50..=51).contains(&js), "{js}");
    assert_eq!(v["metadata"]["mode"], "lockstep");
    assert_eq!(v["missing"].as_array().unwrap().len(), 0);
    let names: Vec<&str> = v["latency"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l["name"].as_str().unwrap())
        .collect();
    assert!(
        names.contains(&"plant_round_trip") && names.contains(&"controller_compute"),
        "{names:?}"
    );
    let text = run(&["info", log.to_str().unwrap()]);
    assert!(stdout(&text).contains("/npd/step") && stdout(&text).contains("latency [us]"));
}

/// Copies a log, changing one `/npd/step` message's `tau_cmd[0]` by one
/// ULP (in its CDR bytes, found and checked with the tests' own reader).
fn alter_one_torque(src: &Path, dst: &Path, seq: u64) {
    let bytes = std::fs::read(src).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let mut w =
        mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(dst).unwrap())).unwrap();
    let mut ids = std::collections::HashMap::new();
    let mut channels: Vec<_> = summary.channels.values().cloned().collect();
    channels.sort_by_key(|c| c.id);
    for c in channels {
        let s = c.schema.as_ref().unwrap();
        let sid = w.add_schema(&s.name, &s.encoding, &s.data).unwrap();
        ids.insert(
            c.id,
            w.add_channel(sid, &c.topic, &c.message_encoding, &c.metadata)
                .unwrap(),
        );
    }
    for mi in &summary.metadata_indexes {
        w.write_metadata(&mcap::read::metadata(&bytes, mi).unwrap())
            .unwrap();
    }
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let mut data = m.data.to_vec();
        if m.channel.topic == "/npd/step" {
            let schema = common::cdr::Schema::parse(
                std::str::from_utf8(&m.channel.schema.as_ref().unwrap().data).unwrap(),
            );
            let v = schema.decode(&data);
            if v["seq"] == seq {
                // 4 bytes of header; seq, t; q, dq and q_target (a count,
                // padding, two f64 each); the count of tau_cmd, padding.
                let at = 4 + 16 + 3 * 24 + 8;
                let x = v["tau_cmd"][0].as_f64().unwrap();
                let bumped = f64::from_bits(x.to_bits() + 1);
                data[at..at + 8].copy_from_slice(&bumped.to_le_bytes());
                assert_eq!(schema.decode(&data)["tau_cmd"][0], bumped);
            }
        }
        let header = mcap::records::MessageHeader {
            channel_id: ids[&m.channel.id],
            sequence: m.sequence,
            log_time: m.log_time,
            publish_time: m.publish_time,
        };
        w.write_to_known_channel(&header, &data).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn verify_passes_on_an_untouched_log_and_fails_on_one_altered_torque() {
    let dir = tempfile::tempdir().unwrap();
    let log = make_log(dir.path(), "paper-npd.toml", "0.5");
    let ok = run(&["replay", log.to_str().unwrap(), "--verify"]);
    assert_eq!(ok.status.code(), Some(0), "{}{}", stdout(&ok), stderr(&ok));
    assert!(
        stdout(&ok).contains("all 500 controller torques"),
        "{}",
        stdout(&ok)
    );

    let altered = dir.path().join("altered.mcap");
    alter_one_torque(&log, &altered, 123);
    let bad = run(&["replay", altered.to_str().unwrap(), "--verify", "--json"]);
    assert_eq!(bad.status.code(), Some(1), "{}", stderr(&bad));
    let v = json(&bad);
    assert_eq!(v["agree"], false);
    assert_eq!(v["first_difference"]["seq"], 123);
}

#[test]
fn verify_with_another_controller_reports_the_difference() {
    let dir = tempfile::tempdir().unwrap();
    let log = make_log(dir.path(), "paper-npd.toml", "0.3");
    let same = run(&[
        "replay",
        log.to_str().unwrap(),
        "--verify",
        "--controller",
        config("paper-npd.toml").to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(json(&same)["steps_differing"], 0);
    let other = run(&[
        "replay",
        log.to_str().unwrap(),
        "--verify",
        "--controller",
        config("paper-pd.toml").to_str().unwrap(),
        "--json",
    ]);
    assert!(other.status.success());
    let v = json(&other);
    assert_eq!(v["steps"], 300);
    assert_eq!(v["steps_differing"], 300);
    assert!(v["max_abs_difference_nm"][1].as_f64().unwrap() > 100.0);
}

#[test]
fn resim_reproduces_a_lockstep_log() {
    let dir = tempfile::tempdir().unwrap();
    let log = make_log(dir.path(), "paper-pd.toml", "0.4");
    let o = run(&["replay", log.to_str().unwrap(), "--resim", "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stdout(&o));
    let v = json(&o);
    assert_eq!(v["plant_reproduces_log"], true);
    assert_eq!(v["closed_loop_identical"], true);
    assert_eq!(v["steps"], 400);
}

/// A log that ends early (a torn copy: its recorder died) is compared over
/// the steps it holds, which equal npd sim's; it was said to differ "from
/// step N on" with a difference of 0.
#[test]
fn resim_of_a_log_that_ends_early_compares_the_steps_it_holds() {
    let dir = tempfile::tempdir().unwrap();
    let log = make_log(dir.path(), "paper-pd.toml", "2.0");
    let bytes = std::fs::read(&log).unwrap();
    let torn = dir.path().join("torn.mcap");
    std::fs::write(&torn, tear(&bytes, 1)).unwrap();
    let held = npd_log::run_log::read_log(&torn).unwrap().states.len();
    assert!(held > 0 && held < 2000, "{held}");
    let o = run(&["replay", torn.to_str().unwrap(), "--resim", "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}{}", stdout(&o), stderr(&o));
    let v = json(&o);
    assert_eq!(v["plant_reproduces_log"], true, "{v}");
    assert_eq!(v["closed_loop_identical"], true, "{v}");
    assert_eq!(v["steps_compared"], held, "{v}");
    assert_eq!(v["not_compared_from"], held, "{v}");
    // The whole log still must hold every step: compared in full.
    let o = run(&["replay", log.to_str().unwrap(), "--resim", "--json"]);
    let v = json(&o);
    assert_eq!(
        (v["steps_compared"].as_u64(), v.get("not_compared_from")),
        (Some(2000), None),
        "{v}"
    );
}

#[test]
fn publish_at_rate_zero_delivers_every_message_in_order() {
    publish_delivers_every_message_in_order("paper-npd.toml", 2, "replaytest");
}

#[test]
fn publish_of_a_panda_log_delivers_its_seven_joints_in_order() {
    publish_delivers_every_message_in_order("panda-npd.toml", 7, "replaypanda");
}

/// `npd replay --publish --rate 0` of a 0.3 s lockstep log of `name`
/// (`dof` joints) gives a subscriber every state and torque, in order, bit
/// for bit.
fn publish_delivers_every_message_in_order(name: &str, dof: usize, prefix: &str) {
    use npd_protocol::services::{self, LoopServices, RunId};
    let dir = tempfile::tempdir().unwrap();
    let log_path = make_log(dir.path(), name, "0.3");
    let log = npd_log::run_log::read_log(&log_path).unwrap();
    assert_eq!(log.states[0].q.len(), dof, "{name}");

    let run = RunId::new(&format!("{prefix}{}", std::process::id())).unwrap();
    let node = services::create_node(&run, "viewer").unwrap();
    let s = LoopServices::open(&node, &run).unwrap();
    let states = services::subscriber(&s.state, services::RECORDER_QUEUE).unwrap();
    let torques = services::subscriber(&s.torque, services::RECORDER_QUEUE).unwrap();
    let mut child = npd()
        .args([
            "replay",
            log_path.to_str().unwrap(),
            "--publish",
            "--rate",
            "0",
            "--run-id",
            run.as_str(),
        ])
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // A consumer stalled while the replay publishes and ends (as a VM stall
    // does): the replay stays (--linger, 1 s by default) so that it still
    // finds every message, which lives in the replay's shared memory.
    std::thread::sleep(std::time::Duration::from_millis(300));
    let (mut got_s, mut got_t) = (Vec::new(), Vec::new());
    let started = std::time::Instant::now();
    while (got_s.len() < 300 || got_t.len() < 300) && started.elapsed().as_secs() < 20 {
        while let Ok(Some(m)) = states.receive() {
            got_s.push(*m.payload());
        }
        while let Ok(Some(m)) = torques.receive() {
            got_t.push(*m.payload());
        }
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    assert!(child.wait().unwrap().success());
    assert_eq!(got_s.len(), 300);
    assert_eq!(got_t.len(), 300);
    for (i, (m, r)) in got_s.iter().zip(&log.states).enumerate() {
        assert_eq!(m.seq, i as u64, "states in order");
        assert_eq!(m.dof as usize, dof, "{name}");
        assert_eq!(bits(&m.q()), bits(&r.q));
        assert_eq!(bits(&m.dq()), bits(&r.dq));
    }
    for (m, r) in got_t.iter().zip(&log.torques) {
        assert_eq!(m.seq, r.seq);
        assert_eq!(bits(&m.tau_cmd()), bits(&r.tau_cmd));
    }
    assert_eq!(got_s.last().unwrap().flags, npd_protocol::wire::STATE_LAST);
    drop((states, torques, s, node));
    services::leave_run(&run);
    assert_run_left_nothing(run.as_str());
}

fn assert_one_line_error(args: &[&str], needle: &str) {
    let o = run(args);
    assert_eq!(o.status.code(), Some(1), "{args:?}: {}", stderr(&o));
    let err = stderr(&o);
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(err.contains(needle), "expected {needle:?} in {err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn a_file_that_is_not_mcap_is_a_one_line_error() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("notes.mcap");
    std::fs::write(&p, "these are not the bytes you are looking for").unwrap();
    for cmd in ["info", "report"] {
        assert_one_line_error(
            &[
                cmd,
                p.to_str().unwrap(),
                "--out",
                dir.path().to_str().unwrap(),
            ][..if cmd == "info" { 2 } else { 4 }],
            "not a readable MCAP log",
        );
    }
    assert_one_line_error(
        &["replay", p.to_str().unwrap(), "--verify"],
        "not a readable MCAP log",
    );
    assert_one_line_error(&["info", "/nonexistent/run.mcap"], "/nonexistent/run.mcap");
}

#[test]
fn a_truncated_log_is_read_up_to_its_last_complete_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let log = make_log(dir.path(), "paper-npd.toml", "2.0");
    let bytes = std::fs::read(&log).unwrap();
    // Cut in the middle of the middle chunk (the attachments at the end can
    // be a large part of the file, so a cut at a fraction of its size may
    // keep every chunk).
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let mut chunks: Vec<_> = summary.chunk_indexes.iter().collect();
    chunks.sort_by_key(|c| c.chunk_start_offset);
    assert!(chunks.len() >= 2, "{} chunks", chunks.len());
    let mid = chunks[chunks.len() / 2];
    let at = (mid.chunk_start_offset + mid.chunk_length / 2) as usize;
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..at]).unwrap();
    let o = run(&["info", cut.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json(&o);
    assert_eq!(v["finished"], false);
    let n = v["steps_recorded"].as_u64().unwrap();
    assert!(n > 0 && n < 2000, "recovered {n} of 2000 steps");
    assert!(
        v["recovery"]
            .as_str()
            .unwrap()
            .contains(&format!("recovered {n} steps"))
    );
    let r = run(&[
        "report",
        cut.to_str().unwrap(),
        "--out",
        dir.path().join("p").to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(stdout(&r).contains("unfinished"), "{}", stdout(&r));
}

#[test]
fn a_corrupted_chunk_is_a_one_line_error() {
    let dir = tempfile::tempdir().unwrap();
    let log = make_log(dir.path(), "paper-npd.toml", "1.0");
    let mut bytes = std::fs::read(&log).unwrap();
    // Flip bytes in the middle of the first chunk's compressed records.
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let chunk = &summary.chunk_indexes[0];
    let mid = (chunk.chunk_start_offset + chunk.chunk_length / 2) as usize;
    for b in &mut bytes[mid..mid + 16] {
        *b ^= 0x5a;
    }
    let bad = dir.path().join("bad.mcap");
    std::fs::write(&bad, &bytes).unwrap();
    assert_one_line_error(&["info", bad.to_str().unwrap()], "not a readable MCAP log");
}

fn write_mcap(path: &Path, topic: &str, payload: &[u8]) {
    write_mcap_as(path, topic, ("jsonschema", "json"), payload);
}

fn write_cdr_mcap(path: &Path, topic: &str, payload: &[u8]) {
    write_mcap_as(path, topic, ("ros2msg", "cdr"), payload);
}

/// A log of one message on `topic`, with (schema, message) encodings.
fn write_mcap_as(path: &Path, topic: &str, encodings: (&str, &str), payload: &[u8]) {
    let mut w = mcap::Writer::new(std::io::BufWriter::new(
        std::fs::File::create(path).unwrap(),
    ))
    .unwrap();
    let sid = w.add_schema("x", encodings.0, b"uint64 seq\n").unwrap();
    let ch = w
        .add_channel(sid, topic, encodings.1, &Default::default())
        .unwrap();
    let header = mcap::records::MessageHeader {
        channel_id: ch,
        sequence: 0,
        log_time: 1,
        publish_time: 1,
    };
    w.write_to_known_channel(&header, payload).unwrap();
    w.finish().unwrap();
}

#[test]
fn a_log_without_the_loop_topics_or_with_foreign_messages_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let other = dir.path().join("other.mcap");
    write_mcap(&other, "/camera", b"{}");
    assert_one_line_error(&["info", other.to_str().unwrap()], "not a log of npd run");
    // A format-1 (JSON) state that is not one, and a CDR state cut short.
    let wrong = dir.path().join("wrong.mcap");
    write_mcap(
        &wrong,
        "/joint_state",
        br#"{"seq": "zero", "angles": [1, 2]}"#,
    );
    assert_one_line_error(
        &["info", wrong.to_str().unwrap()],
        "does not match its schema",
    );
    let short = dir.path().join("short.mcap");
    write_cdr_mcap(&short, "/npd/state", &[0, 1, 0, 0, 7, 0, 0, 0]);
    assert_one_line_error(
        &["info", short.to_str().unwrap()],
        "message 0 on /npd/state does not match its schema",
    );
}

#[test]
fn a_bad_attachment_crc_is_a_one_line_error_and_recover_skips_that_attachment() {
    let dir = tempfile::tempdir().unwrap();
    let log = make_log(dir.path(), "paper-pd.toml", "0.3");
    let mut bytes = std::fs::read(&log).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let a = summary
        .attachment_indexes
        .iter()
        .find(|a| a.name.ends_with(".hlog"))
        .expect("histograms are attached");
    // The last bytes of an attachment record are its data, then its CRC.
    let at = (a.offset + a.length) as usize - 4 - 2;
    bytes[at] ^= 0x01;
    let bad = dir.path().join("bad-attachment.mcap");
    std::fs::write(&bad, &bytes).unwrap();
    assert_one_line_error(&["info", bad.to_str().unwrap()], "Attachment CRC failed");
    // Without its end (a torn file), recover keeps everything but that attachment.
    let summary_start = summary.chunk_indexes.last().unwrap().chunk_start_offset as usize;
    assert!(summary_start < at, "the attachments follow the last chunk");
    let end = bytes.len() - 8 - 30;
    let torn = dir.path().join("torn.mcap");
    std::fs::write(&torn, &bytes[..end]).unwrap();
    let out = dir.path().join("fixed.mcap");
    let o = run(&[
        "recover",
        torn.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let r = json(&o);
    let skipped = r["skipped"].as_array().unwrap();
    assert_eq!(skipped.len(), 1, "{r}");
    assert!(
        skipped[0]
            .as_str()
            .unwrap()
            .contains("Attachment CRC failed"),
        "{r}"
    );
    let fixed = npd_log::run_log::read_log(&out).unwrap();
    assert!(!fixed.attachments.contains_key(&a.name));
    assert_eq!(
        fixed.attachments.len() as u64,
        r["attachments"].as_u64().unwrap()
    );
    assert_eq!(fixed.states.len(), 300);
}

/// A log kept as it was written in `tests/data/`, read by every command:
/// `npd info --json` (its object returned), `npd export` (the records per
/// topic counted, and the first state), `replay --resim` and `--verify`
/// (both must pass), and `npd info` naming its format as `says`.
fn an_old_log_reads(file: &str, says: &str) -> (Value, [usize; 4], Value) {
    let log = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(file);
    let log = log.to_str().unwrap();
    let o = run(&["info", log, "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let info = json(&o);
    let o = run(&["export", log]);
    assert!(o.status.success(), "{}", stderr(&o));
    let lines: Vec<Value> = stdout(&o)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let count = |topic: &str| lines.iter().filter(|l| l["topic"] == topic).count();
    let counts = ["/npd/state", "/npd/torque", "/npd/timing", "/npd/events"].map(count);
    for args in [["replay", log, "--resim"], ["replay", log, "--verify"]] {
        let o = run(&args);
        assert_eq!(
            o.status.code(),
            Some(0),
            "{args:?}: {}{}",
            stdout(&o),
            stderr(&o)
        );
    }
    let o = run(&["info", log]);
    assert!(stdout(&o).contains(says), "{}", stdout(&o));
    (info, counts, lines[0]["record"].clone())
}

/// A log of format 1 (JSON messages, written by the build of commit
/// 6caa4d7: `npd run configs/paper-npd.toml --mode lockstep --duration
/// 0.2`), kept as it was written: every command still reads it.
#[test]
fn a_format_1_json_log_still_reads_in_info_export_and_replay() {
    let (v, counts, first) = an_old_log_reads("format1-paper-npd-lockstep.mcap", "format: 1 (JSON");
    assert_eq!(v["format"], 1);
    assert_eq!(v["steps_recorded"], 200);
    assert_eq!(v["topics"]["/joint_state"]["count"], 200);
    assert_eq!(v["topics"]["/tf"]["count"], 200);
    assert_eq!(counts, [200, 200, 200, 2]);
    assert_eq!(first["q"], serde_json::json!([0.0, 0.0]));
}

/// A log of format 2 (a step on `/npd/state`, `/npd/torque` and
/// `/npd/timing`, written by the build of commit 7d22acf: `npd run
/// configs/paper-npd.toml --mode lockstep --duration 0.2`), kept as it was
/// written: every command still reads it, and exports it as format 3's.
#[test]
fn a_format_2_log_still_reads_in_info_export_and_replay() {
    let (v, counts, _) = an_old_log_reads("format2-paper-npd-lockstep.mcap", "format: 2 (ROS 2");
    assert_eq!(
        (v["format"].clone(), v["steps_recorded"].clone()),
        (2.into(), 200.into())
    );
    assert_eq!(v["topics"]["/npd/torque"]["count"], 200);
    assert_eq!(counts, [200, 200, 200, 2]);
}

/// `npd export LOG | head -1`: the command ends when the pipe closes (by
/// SIGPIPE, as a Unix tool does, or quietly by itself), without a panic or
/// an error. The export (120 KB) overfills the pipe, so the closing is met.
#[test]
fn export_into_a_closed_pipe_ends_quietly() {
    use std::io::{BufRead, BufReader};
    use std::os::unix::process::ExitStatusExt;
    let log =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/format1-paper-npd-lockstep.mcap");
    let mut child = npd()
        .args(["export", log.to_str().unwrap()])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    // The reader is dropped here: the pipe is closed with most lines unread.
    assert!(first.starts_with("{\"topic\""), "{first}");
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.is_empty(), "{err}");
    assert!(
        o.status.success() || o.status.signal() == Some(libc::SIGPIPE),
        "{:?}: {err}",
        o.status
    );
}

/// A lockstep run stopped by SIGINT leaves a finished log of fewer steps
/// than planned: `--resim` compares the steps it holds (it said the log
/// differed from npd sim where the log ended).
#[test]
fn resim_of_an_interrupted_run_compares_the_steps_it_ran() {
    let dir = tempfile::tempdir().unwrap();
    let run_id = format!("resimint{}", std::process::id());
    let child = spawn_run(
        &config("paper-pd.toml"),
        &run_id,
        dir.path(),
        &["--mode", "lockstep", "--duration", "600"],
    );
    wait_for_logged_steps(&run_id, dir.path());
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let (code, v, err) = finish_run(child);
    assert_eq!(code, 130, "{err}\n{v}");
    let ran = v["steps_run"].as_u64().unwrap();
    assert!(ran > 0 && ran < 600_000, "{v}");
    let log = dir.path().join("run.mcap");
    let o = run(&["replay", log.to_str().unwrap(), "--resim", "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}{}", stdout(&o), stderr(&o));
    let r = json(&o);
    assert_eq!(r["closed_loop_identical"], true, "{r}");
    // The step the signal cut short is left out when its torque is not
    // the controller's answer to it (whether it is depends on when the
    // signal came).
    let compared = r["steps_compared"].as_u64().unwrap();
    assert!(compared == ran || compared + 1 == ran, "{ran} ran: {r}");
    assert_eq!(r["not_compared_from"], compared, "{r}");
}
