//! The writer and the readers against each other: what is written reads
//! back exactly, a torn file reads up to its last complete chunk, and a
//! tail reads each chunk once while the file grows.

use std::collections::BTreeMap;
use std::path::Path;

use npd_log::error::LogError;
use npd_log::npd_msgs::StepParts;
use npd_log::records::{StateRecord, TimingRecord, TorqueRecord};
use npd_log::run_log::{read_log, read_log_bytes};
use npd_log::tail::{LogTail, TailUpdate};
use npd_log::write::{McapLog, Timeline};

#[test]
fn write_then_read_round_trips_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.mcap");
    let mut log = McapLog::create(&path, Timeline::WallClock).unwrap();
    let s = StateRecord {
        seq: 0,
        t: 0.0,
        q: [0.1 + 0.2, std::f64::consts::PI].into(),
        dq: [1e-300, -0.0].into(),
        q_target: [1.0, 1.5].into(),
    };
    let t = TorqueRecord {
        seq: 0,
        t: 0.0,
        tau_cmd: [600.000000001, -3.0].into(),
        tau: [600.0, -3.0].into(),
        tau_max: [600.0, 200.0].into(),
        kp: Some([1.0, 2.0].into()),
        kd: None,
        e: Some([0.7, 0.8].into()),
        command_seq: Some(0),
    };
    let m = timing(0);
    log.step(1, both(&s, &t, &m)).unwrap();
    // A step whose report was lost, and one whose state was: each reads
    // back as the part it has, nothing made up.
    let t2 = TorqueRecord {
        seq: 2,
        t: 0.002,
        kp: None,
        ..t
    };
    let (s1, m2) = (state(1), timing(2));
    log.step(
        2,
        StepParts {
            state: Some(&s1),
            report: None,
        },
    )
    .unwrap();
    log.step(
        3,
        StepParts {
            state: None,
            report: Some((&t2, &m2)),
        },
    )
    .unwrap();
    log.metadata(BTreeMap::from([("mode".to_owned(), "lockstep".to_owned())]))
        .unwrap();
    log.attach("x.hgrm", "text/plain", b"hello", 1).unwrap();
    log.finish().unwrap();
    let back = read_log(&path).unwrap();
    assert!(back.finished);
    assert_eq!(back.states, vec![s, s1]);
    assert_eq!(back.states[0].q[0].to_bits(), (0.1f64 + 0.2).to_bits());
    assert_eq!(back.torques, vec![t, t2]);
    assert_eq!(back.timings, vec![m, m2]);
    assert_eq!(back.metadata["mode"], "lockstep");
    assert_eq!(back.attachments["x.hgrm"], b"hello");
}

#[test]
fn not_mcap_is_a_clear_error() {
    let e = read_log_bytes(b"hello, world, not mcap", Path::new("x.mcap")).unwrap_err();
    assert!(e.to_string().contains("not a readable MCAP log"), "{e}");
}

/// A step with its state and its report.
fn both<'a>(s: &'a StateRecord, t: &'a TorqueRecord, m: &'a TimingRecord) -> StepParts<'a> {
    StepParts {
        state: Some(s),
        report: Some((t, m)),
    }
}

fn only_state(s: &StateRecord) -> StepParts<'_> {
    StepParts {
        state: Some(s),
        report: None,
    }
}

fn timing(seq: u64) -> TimingRecord {
    TimingRecord {
        seq,
        t: seq as f64 * 1e-3,
        wake_late_ns: seq as i64,
        round_trip_ns: 2 * seq,
        compute_ns: 0,
        physics_ns: 0,
        state_latency_ns: 0,
        deadline_miss: seq.is_multiple_of(7),
        torque_rejected: false,
        safe_action: false,
    }
}

fn torque(seq: u64) -> TorqueRecord {
    TorqueRecord {
        seq,
        t: seq as f64 * 1e-3,
        tau_cmd: [1.0, -2.0].into(),
        tau: [1.0, -2.0].into(),
        tau_max: [600.0, 200.0].into(),
        kp: None,
        kd: None,
        e: None,
        command_seq: None,
    }
}

fn state(seq: u64) -> StateRecord {
    StateRecord {
        seq,
        t: seq as f64 * 1e-3,
        q: [seq as f64 * 0.25, -1.0].into(),
        dq: [0.5, seq as f64].into(),
        q_target: [1.0, 1.5].into(),
    }
}

/// A finished log of `n` states in chunks of `every`, as bytes.
fn finished_log(n: u64, every: u64) -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("u.mcap");
    let mut log = McapLog::create(&path, Timeline::Simulated).unwrap();
    log.metadata(BTreeMap::from([("mode".to_owned(), "lockstep".to_owned())]))
        .unwrap();
    for k in 0..n {
        log.step(1_700_000_000_000_000_000 + k, only_state(&state(k)))
            .unwrap();
        if (k + 1) % every == 0 {
            log.flush().unwrap();
        }
    }
    log.finish().unwrap();
    std::fs::read(&path).unwrap()
}

/// What a killed recorder leaves: the complete chunks of a log (up to
/// the end of chunk `chunks`) and the placeholder header of the chunk it
/// was writing (length all ones).
fn unfinished_log(bytes: &[u8], chunks: usize) -> Vec<u8> {
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    // The message indexes of a chunk follow it; the next chunk starts after them.
    let end = summary.chunk_indexes[chunks].chunk_start_offset as usize;
    let mut out = bytes[..end].to_vec();
    out.push(0x06);
    out.extend_from_slice(&[0xff; 8]);
    out.extend_from_slice(&[0u8; 20]);
    out
}

#[test]
fn a_file_cut_anywhere_reads_as_unfinished_up_to_its_last_complete_chunk() {
    let bytes = finished_log(1000, 100);
    let torn = unfinished_log(&bytes, 9);
    let log = read_log_bytes(&torn, Path::new("u.mcap")).unwrap();
    assert!(!log.finished);
    assert_eq!(log.states, (0..900).map(state).collect::<Vec<_>>());
    let mut last = 0;
    let mut cuts = 0;
    for cut in (8..bytes.len() - 8).step_by(61) {
        let log = match read_log_bytes(&bytes[..cut], Path::new("u.mcap")) {
            Ok(log) => log,
            Err(LogError::Incomplete { .. }) => continue, // no chunk yet
            Err(e) => panic!("cut at {cut}: {e}"),
        };
        cuts += 1;
        assert!(!log.finished);
        let n = log.states.len();
        assert!(n >= last, "cut at {cut}: {n} < {last}");
        assert_eq!(n % 100, 0, "whole chunks only: {n} at {cut}");
        assert_eq!(log.states, (0..n as u64).map(state).collect::<Vec<_>>());
        last = n;
    }
    assert!(cuts > 50);
    assert_eq!(last, 1000);
}

#[test]
fn a_damaged_chunk_of_an_unfinished_file_is_reported_not_read_as_recovered() {
    let mut bytes = finished_log(1000, 100);
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let c = &summary.chunk_indexes[4];
    let mid = (c.chunk_start_offset + c.chunk_length / 2) as usize;
    for b in &mut bytes[mid..mid + 8] {
        *b ^= 0x5a;
    }
    let torn = unfinished_log(&bytes, 9);
    let e = read_log_bytes(&torn, Path::new("u.mcap")).unwrap_err();
    assert!(
        matches!(e, LogError::CorruptUnfinished { steps: 400, .. }),
        "{e}"
    );
    assert!(e.to_string().contains("npd recover"), "{e}");
}

#[test]
fn no_chunk_without_messages_and_simulated_log_times() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.mcap");
    let mut log = McapLog::create(&path, Timeline::Simulated).unwrap();
    log.metadata(BTreeMap::new()).unwrap();
    log.flush().unwrap(); // nothing written yet: no chunk
    let wall0 = 1_700_000_000_123_000_000;
    for k in 0..10 {
        // Lockstep: 10 steps of 1 ms within 10 µs of wall time.
        log.step(wall0 + k * 1_000, only_state(&state(k))).unwrap();
    }
    log.flush().unwrap();
    log.flush().unwrap(); // nothing new: no chunk
    log.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert_eq!(summary.chunk_indexes.len(), 1);
    let c = &summary.chunk_indexes[0];
    assert_eq!(c.message_start_time, wall0);
    assert_eq!(c.message_end_time, wall0 + 9_000_000);
    for (k, m) in mcap::MessageStream::new(&bytes).unwrap().enumerate() {
        let m = m.unwrap();
        assert_eq!(m.log_time, wall0 + k as u64 * 1_000_000);
        assert_eq!(m.publish_time, wall0 + k as u64 * 1_000);
    }
}

#[test]
fn a_tail_reads_each_completed_chunk_once_while_the_file_grows() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("g.mcap");
    let mut tail = LogTail::new(&path);
    assert_eq!(tail.poll().unwrap(), TailUpdate::default(), "no file yet");
    let mut log = McapLog::create(&path, Timeline::WallClock).unwrap();
    let mut seen = Vec::new();
    for round in 0..5u64 {
        for k in round * 10..round * 10 + 10 {
            log.step(k, both(&state(k), &torque(k), &timing(k)))
                .unwrap();
        }
        // Not yet flushed: the open chunk is not read.
        let before = tail.poll().unwrap();
        assert!(before.timings.is_empty(), "round {round}: {before:?}");
        log.flush().unwrap();
        let u = tail.poll().unwrap();
        assert_eq!(u.last_state_seq, Some(round * 10 + 9));
        seen.extend(u.timings);
    }
    log.finish().unwrap();
    assert!(tail.poll().unwrap().timings.is_empty(), "nothing twice");
    assert_eq!(seen, (0..50).map(timing).collect::<Vec<_>>());
}
