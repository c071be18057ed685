//! `npd run` end to end: three real processes over iceoryx2.

mod common;

use std::path::Path;

use common::*;
use npd_model::Config;
use npd_sim::simulate;

fn sim_of(cfg: &Config) -> npd_model::Trajectory {
    simulate(cfg).unwrap()
}

#[test]
fn lockstep_run_equals_npd_sim_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let (code, v, err) = npd_run(
        &config("paper-npd.toml"),
        dir.path(),
        &["--mode", "lockstep"],
    );
    assert_eq!(code, 0, "{err}");
    assert_eq!(v["steps_run"], 2000);
    assert_eq!(v["recorded_steps"], 2000);
    assert_eq!(v["deadline_misses"], 0);
    let (log, traj, cfg) = recorded(dir.path());
    assert!(log.finished);
    assert_eq!(log.metadata["mode"], "lockstep");
    assert_bitwise_equal(&traj, &sim_of(&cfg));
    // The summary's metrics are those of `npd sim` on the same config.
    let sim = run(&["sim", config("paper-npd.toml").to_str().unwrap(), "--json"]);
    let sim: serde_json::Value = serde_json::from_str(&stdout(&sim)).unwrap();
    assert_eq!(v["metrics"]["joints"], sim["joints"]);
    assert_run_left_nothing(v["run_id"].as_str().unwrap());
}

#[test]
fn realtime_run_records_every_step_and_matches_sim_where_no_deadline_was_missed() {
    let dir = tempfile::tempdir().unwrap();
    // The watchdog's safe action is the faults tests' subject; here it must
    // not trip on a stall of the machine.
    let cfg_path = config_with_runtime(dir.path(), "paper-pd.toml", "watchdog_periods = 1000000");
    let out = dir.path().join("out");
    let (code, v, err) = npd_run(&cfg_path, &out, &["--duration", "0.5"]);
    assert_eq!(code, 0, "{err}");
    let dir = &out;
    let steps = 500;
    assert_eq!(v["steps_run"], steps);
    let (log, traj, cfg) = recorded(dir);
    assert_eq!(
        cfg.loop_.steps(),
        2000,
        "the log holds the config file as written"
    );
    assert_eq!(log.metadata["duration_s"], "0.5");
    for (topic, seqs) in [
        (
            "/npd/state",
            log.states.iter().map(|m| m.seq).collect::<Vec<_>>(),
        ),
        ("/npd/torque", log.torques.iter().map(|m| m.seq).collect()),
        ("/npd/timing", log.timings.iter().map(|m| m.seq).collect()),
    ] {
        assert_eq!(
            seqs,
            (0..steps).collect::<Vec<u64>>(),
            "{topic}: every step, in order"
        );
    }
    let misses = log.timings.iter().filter(|t| t.deadline_miss).count();
    assert_eq!(v["deadline_misses"], misses as u64);
    let causes: u64 = v["miss_causes"]
        .as_object()
        .unwrap()
        .values()
        .map(|n| n.as_u64().unwrap())
        .sum();
    assert_eq!(
        causes, misses as u64,
        "one cause per miss: {}",
        v["miss_causes"]
    );
    let wakeups: u64 = v["wakeup_causes"]
        .as_object()
        .unwrap()
        .values()
        .map(|n| n.as_u64().unwrap())
        .sum();
    assert_eq!(
        wakeups,
        v["late_wakeups"].as_u64().unwrap(),
        "{}",
        v["wakeup_causes"]
    );
    // Independently: the log's steps that started later than the budget
    // (half the 1 ms period) include every late timer wake-up.
    let late_in_log = log
        .timings
        .iter()
        .filter(|t| t.wake_late_ns >= 500_000)
        .count() as u64;
    assert!(v["late_wakeups"].as_u64().unwrap() <= late_in_log, "{v}");
    let events: Vec<&str> = log.events.iter().map(|e| e.kind.as_str()).collect();
    assert!(
        events.contains(&"start") && events.contains(&"stop"),
        "{events:?}"
    );
    assert_eq!(
        events.iter().filter(|k| **k == "deadline_miss").count(),
        misses
    );

    // The plant integrated exactly the torques it reports (physics is
    // deterministic), and every torque that arrived in time is the
    // controller's law on the recorded state, bit for bit.
    let mut controller = npd_control::Controller::from_config(&cfg).unwrap();
    let mut plant = npd_plant::ArmPlant::paper(&cfg);
    for (s, t) in traj.steps.iter().zip(&log.timings) {
        assert_eq!(bits(&s.q), bits(&plant.q()), "q at {}", s.k);
        if !t.deadline_miss {
            let tau = npd_sim::torque_for_state(&mut controller, &s.q, &s.dq);
            assert_eq!(bits(&tau), bits(&s.tau_cmd), "controller at {}", s.k);
        }
        plant.step(&s.tau_cmd);
    }
    let mut short = cfg;
    short.loop_.duration_s = 0.5;
    if misses == 0 {
        assert_bitwise_equal(&traj, &sim_of(&short));
    }
    assert_run_left_nothing(v["run_id"].as_str().unwrap());
}

#[test]
fn realtime_without_deadline_misses_equals_sim() {
    // 100 Hz with the torque due 9 ms into each 10 ms period. This VM
    // sometimes stalls for 100 ms and more (cyclictest sees it too), so a run
    // may miss; up to five runs are made (each is short) and the first clean
    // one must equal `npd sim` bit for bit.
    let dir = tempfile::tempdir().unwrap();
    // A large watchdog: a stall of the VM on the controller's CPU must not
    // turn a miss into a controller fault (exit 3); a run with a miss is
    // simply made again.
    let cfg_path = config_with_runtime(
        dir.path(),
        "paper-npd.toml",
        "torque_deadline_fraction = 0.9\nwatchdog_periods = 1000000",
    );
    let text = std::fs::read_to_string(&cfg_path)
        .unwrap()
        .replace("rate_hz = 1000.0", "rate_hz = 100.0");
    std::fs::write(&cfg_path, text).unwrap();
    let mut misses = Vec::new();
    for attempt in 0..5 {
        let out = dir.path().join(format!("out{attempt}"));
        let (code, v, err) = npd_run(&cfg_path, &out, &["--duration", "0.5"]);
        assert_eq!(code, 0, "{err}\n{v}");
        assert_run_left_nothing(v["run_id"].as_str().unwrap());
        if v["deadline_misses"] != 0 {
            misses.push(v["deadline_misses"].clone());
            continue;
        }
        let (_, traj, cfg) = recorded(&out);
        let cfg = cfg.with_duration(0.5, "test").unwrap();
        assert_eq!(traj.steps.len(), 50);
        assert_bitwise_equal(&traj, &sim_of(&cfg));
        return;
    }
    panic!("five realtime runs all missed 9 ms deadlines: {misses:?}");
}

#[test]
fn two_runs_in_parallel_do_not_interfere() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let ta = {
        let p = a.path().to_owned();
        std::thread::spawn(move || npd_run(&config("paper-npd.toml"), &p, &["--mode", "lockstep"]))
    };
    let (cb, vb, eb) = npd_run(&config("paper-pd.toml"), b.path(), &["--mode", "lockstep"]);
    let (ca, va, ea) = ta.join().unwrap();
    assert_eq!((ca, cb), (0, 0), "{ea}\n{eb}");
    assert_ne!(va["run_id"], vb["run_id"]);
    for dir in [a.path(), b.path()] {
        let (_, traj, cfg) = recorded(dir);
        assert_bitwise_equal(&traj, &sim_of(&cfg));
    }
    assert_eq!(va["metrics"]["controller"], "npd");
    assert_eq!(vb["metrics"]["controller"], "pd");
    assert_run_left_nothing(va["run_id"].as_str().unwrap());
    assert_run_left_nothing(vb["run_id"].as_str().unwrap());
}

/// A second run into the same directory, or with the same run id, is
/// refused in one line, exit 2, and the first run's log is whole (with the
/// same id the second recorded the first's steps into its own log).
#[test]
fn a_second_run_into_the_same_directory_is_refused_and_the_first_log_is_kept() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_with_runtime(dir.path(), "paper-pd.toml", "watchdog_periods = 1000000");
    let run_id = format!("outlock{}", std::process::id());
    let first = spawn_run(&cfg, &run_id, dir.path(), &["--duration", "2"]);
    wait_for_logged_steps(&run_id, dir.path());
    let o = npd()
        .args(["run", cfg.to_str().unwrap(), "--duration", "1", "--out"])
        .arg(dir.path())
        .args(["--run-id", &format!("{run_id}b")])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(
        err.contains("another npd run") && err.contains(&first.id().to_string()),
        "{err}"
    );
    let other = tempfile::tempdir().unwrap();
    let o = npd()
        .args(["run", cfg.to_str().unwrap(), "--duration", "1", "--out"])
        .arg(other.path())
        .args(["--run-id", &run_id])
        .output()
        .unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains(&format!("run {run_id} is in use")), "{err}");
    assert!(!other.path().join("run.mcap").exists());
    // The first run's log is whole: the second removed and wrote nothing.
    let (code, v, e) = finish_run(first);
    assert_eq!(code, 0, "{e}\n{v}");
    let log = npd_log::run_log::read_log(&dir.path().join("run.mcap")).unwrap();
    assert!(log.finished);
    assert_eq!(log.states.len(), 2000);
    assert_run_left_nothing(&run_id);
    assert_run_left_nothing(&format!("{run_id}b"));
}

#[test]
fn every_wake_mechanism_runs_the_loop_end_to_end() {
    for wake in ["event", "spin", "spin-then-block"] {
        // Lockstep: the mechanism changes nothing in the trajectory.
        let dir = tempfile::tempdir().unwrap();
        let (code, v, err) = npd_run(
            &config("paper-pd.toml"),
            dir.path(),
            &["--mode", "lockstep", "--duration", "0.5", "--wake", wake],
        );
        assert_eq!(code, 0, "{wake}: {err}");
        let (log, traj, cfg) = recorded(dir.path());
        assert_eq!(log.metadata["wake"], wake);
        assert_bitwise_equal(&traj, &sim_of(&cfg.with_duration(0.5, "test").unwrap()));
        assert_run_left_nothing(v["run_id"].as_str().unwrap());
        // Real time: every step runs and is recorded. 0.6 s, so that the
        // half answered in time leaves room for 300 ms of stalls of the VM
        // (each costs a miss per period; 0.3 s left room for only 150 ms).
        let dir = tempfile::tempdir().unwrap();
        let cfg = config_with_runtime(dir.path(), "paper-pd.toml", "watchdog_periods = 1000000");
        let out = dir.path().join("out");
        let (code, v, err) = npd_run(&cfg, &out, &["--duration", "0.6", "--wake", wake]);
        assert_eq!(code, 0, "{wake}: {err}");
        assert_eq!(
            (v["steps_run"].as_u64(), v["recorded_steps"].as_u64()),
            (Some(600), Some(600)),
            "{wake}"
        );
        let (log, _, _) = recorded(&out);
        assert_eq!(log.metadata["wake"], wake);
        let answered = log
            .torques
            .iter()
            .filter(|t| t.command_seq == Some(t.seq))
            .count();
        assert!(
            answered > 300,
            "{wake}: the controller answered {answered} of 600 in time"
        );
        assert_run_left_nothing(v["run_id"].as_str().unwrap());
    }
}

#[test]
fn every_message_decodes_by_its_ros2msg_schema_with_the_mcap_crates_own_reader() {
    let dir = tempfile::tempdir().unwrap();
    let (code, v, err) = npd_run(
        &config("paper-npd.toml"),
        dir.path(),
        &["--mode", "lockstep", "--duration", "0.2"],
    );
    assert_eq!(code, 0, "{err}");
    assert_run_left_nothing(v["run_id"].as_str().unwrap());
    let bytes = std::fs::read(dir.path().join("run.mcap")).unwrap();
    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a finished log has a summary");
    let stats = summary.stats.expect("statistics");
    assert!(stats.chunk_count >= 1);
    assert!(
        stats.attachment_count >= 5,
        "histograms attached: {}",
        stats.attachment_count
    );
    // Every message decodes by its channel's ros2msg schema with no byte
    // left over (the tests' own CDR reader; it asserts the encodings).
    let mut per_topic = std::collections::BTreeMap::<String, usize>::new();
    let mut slots = std::collections::BTreeSet::new();
    for (topic, log_time, _) in common::cdr::messages(&bytes) {
        if topic == "/npd/step" {
            slots.insert(log_time / 10_000_000);
        }
        assert!(
            log_time > 1_600_000_000_000_000_000,
            "log time is wall-clock ns since the epoch"
        );
        *per_topic.entry(topic).or_default() += 1;
    }
    // One message a step (format 3), and no topic of format 2.
    assert_eq!(per_topic["/npd/step"], 200);
    assert!(!per_topic.contains_key("/npd/state"), "{per_topic:?}");
    // For viewers, at 100 Hz: one in each 10 ms of log time with a state.
    assert_eq!(per_topic["/joint_states"], slots.len());
    assert_eq!(per_topic["/robot_description"], 1);
    assert_eq!(per_topic["/rosout"], per_topic["/npd/events"]);
    // The summary's statistics count what the file holds.
    assert_eq!(
        stats.message_count as usize,
        per_topic.values().sum::<usize>()
    );
    let meta = summary.metadata_indexes.first().expect("metadata record");
    let meta = mcap::read::metadata(&bytes, meta).unwrap();
    for key in ["config", "mode", "host", "version"] {
        assert!(meta.metadata.contains_key(key), "metadata lacks {key}");
    }
}

#[test]
fn sigint_stops_all_three_and_leaves_a_finished_log() {
    let dir = tempfile::tempdir().unwrap();
    let run_id = format!("sigint{}", std::process::id());
    let child = spawn_run(
        &config("paper-pd.toml"),
        &run_id,
        dir.path(),
        &["--duration", "30"],
    );
    // Wait until the loop has stepped (its log holds steps: a sleep after
    // the log file appears did not tell), then interrupt npd alone.
    let seen = wait_for_logged_steps(&run_id, dir.path());
    std::thread::sleep(std::time::Duration::from_millis(300));
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let o = child.wait_with_output().unwrap();
    assert_eq!(
        o.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(v["interrupted"].as_bool().unwrap());
    let steps = v["steps_run"].as_u64().unwrap();
    assert!(
        steps >= seen && seen > 0 && steps < 30_000,
        "{steps} steps, {seen} logged before the signal"
    );
    let (log, _, _) = recorded(dir.path());
    assert!(log.finished, "the MCAP was finished");
    assert_eq!(
        log.states.len() as u64,
        steps,
        "every step that ran is recorded"
    );
    assert!(log.events.iter().any(|e| e.kind == "interrupted"));
    // The wake-up the signal cut short is no sample: each histogram holds
    // one value per step that ran, at most.
    let plant = plant_summary(dir.path());
    for h in ["wake_late", "start_late"] {
        let n = plant[h]["count"].as_u64().unwrap();
        assert!(n <= steps, "{h}: {n} values for {steps} steps");
    }
    assert!(
        v["notes"].to_string().contains(&format!(
            "interrupted by a signal after {steps} of the 30000 steps"
        )),
        "the summary says so: {}",
        v["notes"]
    );
    assert_run_left_nothing(v["run_id"].as_str().unwrap());
}

#[test]
fn a_second_torque_publisher_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    // The first controller waits this long for a plant that never comes; the
    // test kills it once the second has been refused.
    let cfg = config_with_runtime(dir.path(), "paper-npd.toml", "startup_timeout_ms = 60000");
    let run_id = format!("test2pub{}", std::process::id());
    let args = |out: &str| {
        vec![
            "controller".to_owned(),
            cfg.display().to_string(),
            "--run-id".into(),
            run_id.clone(),
            "--out".into(),
            dir.path().join(out).display().to_string(),
        ]
    };
    let mut first = npd()
        .args(args("a"))
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Wait until the first one publishes torques (a fixed sleep could end
    // before a slow start-up had got there), seen from a probe node of the run.
    let id = npd_protocol::RunId::new(&run_id).unwrap();
    {
        let probe = npd_protocol::services::create_node(&id, "probe").unwrap();
        let s = npd_protocol::services::LoopServices::open(&probe, &id).unwrap();
        let started = std::time::Instant::now();
        while npd_protocol::services::publishers_of(&s.torque) == 0 {
            assert!(
                started.elapsed().as_secs() < 30,
                "the first controller never published"
            );
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
    }
    let second = npd().args(args("b")).output().unwrap();
    let _ = first.kill();
    let _ = first.wait();
    assert_eq!(second.status.code(), Some(1));
    let err = stderr(&second);
    assert!(
        err.contains("another controller already publishes torques"),
        "{err}"
    );
    npd_protocol::services::remove_run_files(&id).unwrap();
    assert_run_left_nothing(&run_id);
}

#[test]
fn bad_config_is_refused_before_any_process_starts() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_with_runtime(
        dir.path(),
        "paper-npd.toml",
        "torque_deadline_fraction = 1.5",
    );
    let (code, _, err) = npd_run(&cfg, &dir.path().join("out"), &[]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("runtime.torque_deadline_fraction"), "{err}");
    assert!(!Path::new(&dir.path().join("out/run.mcap")).exists());
}

#[test]
fn a_peer_that_does_not_start_in_time_fails_the_run_with_status_1() {
    // The controller is a program that starts and never opens its node,
    // so it cannot be in time however fast the machine is (a 1 ms timeout
    // with the built-in controller once lost the race the other way).
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_with_runtime(dir.path(), "paper-pd.toml", "startup_timeout_ms = 300");
    let (code, v, err) = npd_run(
        &cfg,
        &dir.path().join("out"),
        &["--mode", "lockstep", "--controller-cmd", "sleep 60"],
    );
    assert_eq!(code, 1, "{err}\n{v}");
    assert_eq!(v["steps_run"], 0, "{v}");
    assert!(err.contains("within 300 ms of start"), "{err}");
    assert!(err.contains("controller"), "{err}");
    // It never opened its node: killed 1 s after the plant's end, not 5.
    assert!(
        v["notes"]
            .to_string()
            .contains("did not end within 1 s of the plant's end and was killed"),
        "{}",
        v["notes"]
    );
    assert!(
        v["faults"]
            .to_string()
            .contains("the plant failed with status 1"),
        "{}",
        v["faults"]
    );
    assert_run_left_nothing(v["run_id"].as_str().unwrap());
}

/// A plant of run `run_id` (under its own runs root `root`) killed with
/// SIGKILL once its iceoryx2 root exists and `made(its shared-memory
/// files)` holds: a crashed run.
fn crash_a_plant(
    dir: &Path,
    run_id: &str,
    root: &Path,
    made: impl Fn(&[std::path::PathBuf]) -> bool,
) {
    let cfg = config_with_runtime(dir, "paper-npd.toml", "startup_timeout_ms = 5000");
    let mut plant = npd()
        .env("NPD_RUNS_ROOT", root)
        .args(["plant", cfg.to_str().unwrap(), "--run-id", run_id, "--out"])
        .arg(dir.join("crashed"))
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    while (!made(&shm_files(run_id)) || !root.join(run_id).exists())
        && started.elapsed().as_secs() < 5
    {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    plant.kill().unwrap(); // SIGKILL: no chance to clean up
    plant.wait().unwrap();
    assert!(
        !shm_files(run_id).is_empty(),
        "the crashed plant left shared memory behind"
    );
    assert!(root.join(run_id).exists());
}

/// `npd run RUN_ID` of the paper's PD arm, lockstep, 0.1 s, under `root`;
/// killed and failed if it has not ended after 60 s (a run that hangs).
fn run_after_crash(dir: &Path, next_id: &str, root: &Path) -> std::process::Output {
    let child = npd()
        .env("NPD_RUNS_ROOT", root)
        .args([
            "run",
            config("paper-pd.toml").to_str().unwrap(),
            "--run-id",
            next_id,
        ])
        .args(["--mode", "lockstep", "--duration", "0.1", "--out"])
        .arg(dir.join("out"))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let started = std::time::Instant::now();
    let waiter = std::thread::spawn(move || child.wait_with_output().unwrap());
    while !waiter.is_finished() {
        if started.elapsed().as_secs() >= 60 {
            // SAFETY: kill has no memory-safety preconditions.
            unsafe { libc::kill(pid as i32, libc::SIGKILL) };
            let _ = waiter.join();
            panic!("npd run did not end within 60 s after a crashed run");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    waiter.join().unwrap()
}

#[test]
fn a_run_cleans_up_what_a_crashed_run_left_behind() {
    let dir = tempfile::tempdir().unwrap();
    let run_id = format!("crashed{}", std::process::id());
    // A runs root of its own: other tests' runs cannot clean this crash up first.
    let root = dir.path().join("runs");
    // Both the shared memory and the iceoryx2 root exist once the node is
    // made (the first shared-memory file comes before the root).
    crash_a_plant(dir.path(), &run_id, &root, |files| !files.is_empty());
    let next_id = format!("aftercrash{}", std::process::id());
    let o = run_after_crash(dir.path(), &next_id, &root);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("crashed earlier run"), "{}", stderr(&o));
    assert!(
        !root.join(&run_id).exists(),
        "the crashed run's iceoryx2 root is gone"
    );
    assert_run_left_nothing_in(&run_id, &root);
    assert_run_left_nothing_in(&next_id, &root);
}

/// A process killed between making a shared-memory segment and sizing it
/// leaves a zero-sized, write-only file, which iceoryx2 0.10 waits for
/// forever when it opens it to clean up (seen once in this suite, when the
/// test above killed its plant at that instant: every later `npd run`
/// hung at its start). Made here on purpose: each of the crashed run's
/// service segments truncated to nothing, as their creator left them.
#[test]
fn a_crashed_run_with_a_segment_made_but_never_sized_does_not_hang_the_next() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let run_id = format!("unsized{}", std::process::id());
    let root = dir.path().join("runs");
    let is_dynamic = |p: &std::path::PathBuf| p.extension().is_some_and(|e| e == "dynamic");
    // Killed once a service's segment is made and sized.
    crash_a_plant(dir.path(), &run_id, &root, |files| {
        files
            .iter()
            .any(|p| is_dynamic(p) && std::fs::metadata(p).is_ok_and(|m| m.len() > 0))
    });
    let dynamic: Vec<_> = shm_files(&run_id).into_iter().filter(is_dynamic).collect();
    assert!(!dynamic.is_empty(), "the plant made its services");
    for path in &dynamic {
        let file = std::fs::OpenOptions::new().write(true).open(path).unwrap();
        file.set_len(0).unwrap();
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o200)).unwrap();
    }
    let next_id = format!("aftersized{}", std::process::id());
    let o = run_after_crash(dir.path(), &next_id, &root);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("crashed earlier run"), "{}", stderr(&o));
    assert_run_left_nothing_in(&run_id, &root);
    assert_run_left_nothing_in(&next_id, &root);
}

#[test]
fn the_three_processes_started_by_hand_form_a_loop_and_clean_up() {
    let dir = tempfile::tempdir().unwrap();
    let run_id = format!("byhand{}", std::process::id());
    let cfg = config("paper-pd.toml");
    let start = |role: &str| {
        npd()
            .args([
                role,
                cfg.to_str().unwrap(),
                "--run-id",
                &run_id,
                "--mode",
                "lockstep",
                "--duration",
                "0.3",
                "--out",
            ])
            .arg(dir.path())
            .spawn()
            .unwrap()
    };
    // Any order works: the plant waits for its peers.
    let mut plant = start("plant");
    let mut controller = start("controller");
    let mut recorder = start("recorder");
    for (name, c) in [
        ("plant", &mut plant),
        ("controller", &mut controller),
        ("recorder", &mut recorder),
    ] {
        assert!(c.wait().unwrap().success(), "{name} failed");
    }
    let (log, traj, cfg) = recorded(dir.path());
    assert_eq!(log.states.len(), 300);
    assert_bitwise_equal(&traj, &sim_of(&cfg.with_duration(0.3, "test").unwrap()));
    assert_run_left_nothing(&run_id);
}
