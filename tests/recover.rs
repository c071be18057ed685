//! Crash-safe logs: the timed flush, a recorder killed mid-run, and
//! `npd recover` on torn and damaged files.

mod common;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::Duration;

use common::*;
use serde_json::Value;

/// The `/npd/step` seqs of a finished log, read through its summary and
/// chunk indexes (the indexed reading a viewer does), per chunk.
fn indexed_state_seqs(path: &Path) -> Vec<Vec<u64>> {
    let bytes = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("an indexed log has a summary");
    summary
        .chunk_indexes
        .iter()
        .map(|idx| {
            summary
                .stream_chunk(&bytes, idx)
                .unwrap()
                .map(|m| m.unwrap())
                .filter(|m| m.channel.topic == "/npd/step")
                .map(|m| {
                    // seq is the body's first field (after the 4-byte header).
                    u64::from_le_bytes(m.data[4..12].try_into().unwrap())
                })
                .collect()
        })
        .collect()
}

fn json(o: &std::process::Output) -> Value {
    serde_json::from_str(&stdout(o)).unwrap_or_else(|e| panic!("{e}: {}", stdout(o)))
}

#[test]
fn a_killed_recorder_leaves_a_log_that_opens_indexed_and_info_and_report_agree() {
    let dir = tempfile::tempdir().unwrap();
    let run_id = format!("recoverkill{}", std::process::id());
    let child = spawn_run(&config("paper-pd.toml"), &run_id, dir.path(), &[]);
    let seen = kill_role_after(
        "recorder",
        &run_id,
        dir.path(),
        Duration::from_millis(600),
        libc::SIGKILL,
    );
    let (code, v, err) = finish_run(child);
    assert_eq!(code, 4, "recording incomplete: {err}\n{v}");
    assert!(
        v["faults"].to_string().contains("was rebuilt"),
        "{}",
        v["faults"]
    );
    let log = dir.path().join("run.mcap");
    let kept = dir.path().join("run.unfinished.mcap");
    let raw = std::fs::read(&kept).unwrap();
    assert_ne!(
        &raw[raw.len() - 8..],
        mcap::MAGIC,
        "the kept file is the torn one"
    );
    // run.mcap is finished and indexed; its steps are those of the torn
    // file's complete chunks, in order, none twice; at least what the log
    // held before the kill (a constant bound broke when the loop started late).
    let seqs: Vec<u64> = indexed_state_seqs(&log).concat();
    let n = seqs.len() as u64;
    assert!(
        n >= seen && n < 2000,
        "{n} steps survived, {seen} logged before the kill"
    );
    assert_eq!(seqs, (0..n).collect::<Vec<_>>());
    let torn = npd_log::run_log::read_log(&kept).unwrap();
    let rebuilt = npd_log::run_log::read_log(&log).unwrap();
    assert_eq!(torn.states, rebuilt.states);
    assert_eq!(torn.torques, rebuilt.torques);
    assert_eq!(torn.metadata, rebuilt.metadata);
    assert_eq!(v["recorded_steps"], n);

    let info = json(&run(&["info", log.to_str().unwrap(), "--json"]));
    assert_eq!(info["steps_recorded"], n);
    assert_eq!(info["finished"], false, "not closed by its recorder");
    assert!(
        info["recovery"]
            .as_str()
            .unwrap()
            .contains("rebuilt by npd recover"),
        "{info}"
    );
    let o = run(&[
        "report",
        log.to_str().unwrap(),
        "--json",
        "--out",
        dir.path().join("plots").to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let report = json(&o);
    // The trajectory joins states and torques on seq: as many as both hold.
    let both = rebuilt
        .states
        .iter()
        .filter(|s| rebuilt.torques.iter().any(|t| t.seq == s.seq))
        .count();
    // (The torque of a step is written once its report and torque are both
    // in, so the last complete chunk may hold a few hundred states ahead.)
    assert_eq!(report["steps"], both);
    assert!(both > 0);
    assert_run_left_nothing(&run_id);
}

#[test]
fn the_timed_flush_ends_a_chunk_at_least_once_a_second() {
    // Chunks far larger than the run, so that only the timed flush ends them.
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_with_runtime(dir.path(), "paper-pd.toml", "watchdog_periods = 1000000");
    let out = dir.path().join("out");
    let o = npd()
        .env("NPD_LOG_CHUNK_BYTES", (64u64 << 20).to_string())
        .args([
            "run",
            cfg.to_str().unwrap(),
            "--duration",
            "2.5",
            "--json",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let bytes = std::fs::read(out.join("run.mcap")).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let spans: Vec<f64> = summary
        .chunk_indexes
        .iter()
        .map(|c| (c.message_end_time - c.message_start_time) as f64 / 1e9)
        .collect();
    // 2.5 s of wall-clock log time flushed every second: at least 3 chunks;
    // a stall of the recorder may stretch one, never to the whole run.
    assert!(spans.len() >= 3, "chunks spanning {spans:?} s");
    assert!(
        spans.iter().all(|s| *s < 1.9),
        "chunks spanning {spans:?} s"
    );
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_run_left_nothing(v["run_id"].as_str().unwrap());
}

/// A lockstep log of 3 s in `dir`: at least 4 chunks by size alone (about
/// 680 steps of 2 joints fill a 256 KiB chunk), whatever the timed flushes.
fn make_log(dir: &Path) -> PathBuf {
    let (code, _, err) = npd_run(
        &config("paper-npd.toml"),
        dir,
        &["--mode", "lockstep", "--duration", "3.0"],
    );
    assert_eq!(code, 0, "{err}");
    dir.join("run.mcap")
}

#[test]
fn recover_rebuilds_a_torn_log_and_names_a_damaged_chunk_it_skips() {
    let dir = tempfile::tempdir().unwrap();
    let log = make_log(dir.path());
    let mut bytes = std::fs::read(&log).unwrap();
    let chunks = indexed_state_seqs(&log);
    assert!(chunks.len() >= 4, "{} chunks", chunks.len());
    let keep = chunks.len() - 1;

    // Torn only: every complete chunk comes back, exit 0.
    let torn = dir.path().join("torn.mcap");
    std::fs::write(&torn, tear(&bytes, keep)).unwrap();
    let out = dir.path().join("torn.recovered.mcap");
    // npd export reads what the torn file holds and says it is unfinished.
    let o = run(&["export", torn.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("the log is unfinished"),
        "{}",
        stderr(&o)
    );
    let o = run(&["recover", torn.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("ended inside the chunk"),
        "{}",
        stdout(&o)
    );
    assert_eq!(indexed_state_seqs(&out).concat(), chunks[..keep].concat());

    // A damaged chunk in the middle: info refuses the torn file in one line
    // (it is not "recovered N steps"), recover skips that chunk, says so,
    // exits 1, and keeps every other complete chunk.
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let c = &summary.chunk_indexes[1];
    let mid = (c.chunk_start_offset + c.chunk_length / 2) as usize;
    for b in &mut bytes[mid..mid + 16] {
        *b ^= 0x5a;
    }
    let bad = dir.path().join("bad.mcap");
    std::fs::write(&bad, tear(&bytes, keep)).unwrap();
    let o = run(&["info", bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert_eq!(e.trim_end().lines().count(), 1, "{e}");
    assert!(e.contains("chunk 2") && e.contains("npd recover"), "{e}");
    let fixed = dir.path().join("fixed.mcap");
    let o = run(&[
        "recover",
        bad.to_str().unwrap(),
        "-o",
        fixed.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let r = json(&o);
    assert_eq!(r["skipped"].as_array().unwrap().len(), 1, "{r}");
    assert!(
        r["skipped"][0].as_str().unwrap().starts_with("chunk 2 "),
        "{r}"
    );
    let mut expected = chunks[..keep].to_vec();
    expected.remove(1);
    assert_eq!(indexed_state_seqs(&fixed).concat(), expected.concat());
    let info = json(&run(&["info", fixed.to_str().unwrap(), "--json"]));
    assert!(
        info["recovery"].as_str().unwrap().contains("DAMAGED"),
        "{info}"
    );
    let missing: BTreeSet<u64> = chunks[1].iter().copied().collect();
    let gaps = info["missing"].as_array().unwrap();
    assert_eq!(gaps.len(), 1, "{info}");
    assert_eq!(gaps[0][0], *missing.first().unwrap());
    assert_eq!(gaps[0][1], missing.len());
}

#[test]
fn recover_refuses_to_overwrite_its_input_and_leaves_finished_logs_alone() {
    let dir = tempfile::tempdir().unwrap();
    let log = make_log(dir.path());
    let o = run(&[
        "recover",
        log.to_str().unwrap(),
        "-o",
        log.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(stderr(&o).trim_end().lines().count(), 1, "{}", stderr(&o));
    assert!(stderr(&o).contains("is the input itself"), "{}", stderr(&o));

    // A torn log and another name of it (a hard link): refused as the input
    // itself, and the library's recover, given the link as its output
    // anyway, writes beside it and renames, so the input is whole.
    let bytes = std::fs::read(&log).unwrap();
    let torn = dir.path().join("torn.mcap");
    let torn_bytes = tear(
        &bytes,
        mcap::Summary::read(&bytes)
            .unwrap()
            .unwrap()
            .chunk_indexes
            .len()
            - 1,
    );
    std::fs::write(&torn, &torn_bytes).unwrap();
    let link = dir.path().join("link.mcap");
    std::fs::hard_link(&torn, &link).unwrap();
    let o = run(&[
        "recover",
        torn.to_str().unwrap(),
        "-o",
        link.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("is the input itself"), "{}", stderr(&o));
    let e = npd_log::recover::recover(&torn, &link).unwrap_err();
    assert!(e.to_string().contains("is the input itself"), "{e}");
    assert_eq!(
        std::fs::read(&torn).unwrap(),
        torn_bytes,
        "the input is untouched"
    );
    // A new output: written beside, renamed. An existing directory as the
    // output: refused. Neither leaves a partial file.
    let other = dir.path().join("other.mcap");
    assert!(npd_log::recover::recover(&torn, &other).unwrap().states > 0);
    assert!(npd_log::recover::finished_file(&other).unwrap() == Some(true));
    let e = npd_log::recover::recover(&torn, dir.path()).unwrap_err();
    assert!(e.to_string().contains("not a regular file"), "{e}");
    assert_eq!(
        std::fs::read_dir(dir.path())
            .unwrap()
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().ends_with(".partial"))
            .count(),
        0
    );

    let o = run(&["recover", log.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0));
    assert!(stdout(&o).contains("nothing to recover"), "{}", stdout(&o));

    // A finished log with a damaged chunk: every reader refuses it and
    // points at npd recover, which rebuilds it from the other chunks (it
    // said "nothing to recover").
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let c = &summary.chunk_indexes[1];
    let mid = (c.chunk_start_offset + c.chunk_length / 2) as usize;
    let mut damaged = bytes.clone();
    for b in &mut damaged[mid..mid + 16] {
        *b ^= 0x5a;
    }
    let bad = dir.path().join("damaged.mcap");
    std::fs::write(&bad, &damaged).unwrap();
    let o = run(&["info", bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("`npd recover` rebuilds it"),
        "{}",
        stderr(&o)
    );
    let fixed = dir.path().join("damaged.recovered.mcap");
    let o = run(&["recover", bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}", stdout(&o));
    assert!(
        stdout(&o).contains("DAMAGED, skipped: chunk 2"),
        "{}",
        stdout(&o)
    );
    let all = indexed_state_seqs(&log);
    let mut kept = all.clone();
    kept.remove(1);
    assert_eq!(indexed_state_seqs(&fixed).concat(), kept.concat());
    assert!(!dir.path().join("run.recovered.mcap").exists());
    // Only the magic survived: nothing to recover, and no output left that
    // no reader would open (it wrote one and said "recovered 0 steps").
    let magic = dir.path().join("magic.mcap");
    std::fs::write(&magic, mcap::MAGIC).unwrap();
    let o = run(&["recover", magic.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}", stdout(&o));
    assert!(stderr(&o).contains("nothing to recover"), "{}", stderr(&o));
    assert!(!dir.path().join("magic.recovered.mcap").exists());
    // An existing OUT is left as it was (it was deleted).
    let keep = dir.path().join("keep.mcap");
    std::fs::write(&keep, b"kept").unwrap();
    let o = run(&[
        "recover",
        magic.to_str().unwrap(),
        "-o",
        keep.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert_eq!(std::fs::read(&keep).unwrap(), b"kept");
    let not = dir.path().join("not.mcap");
    std::fs::write(&not, "not mcap at all").unwrap();
    let o = run(&["recover", not.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("not a readable MCAP log"),
        "{}",
        stderr(&o)
    );
}
