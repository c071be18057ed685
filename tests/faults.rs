//! Faults injected into real processes: each leads to a defined, safe,
//! logged outcome.

mod common;

use std::time::Duration;

use common::*;
use npd_model::JointVec;

const CONTROLLER_FAULT: i32 = 3;
const RECORDING_INCOMPLETE: i32 = 4;
const UNSTABLE: i32 = 5;
const INTERRUPTED: i32 = 130;

fn id(name: &str) -> String {
    format!("{name}{}", std::process::id())
}

/// Stops the `role` process of a running loop (SIGSTOP) `after` its first
/// logged steps for `pause`, then lets it go on (SIGCONT): hung, not dead.
/// Returns how many steps the log held before the stop.
fn stop_role_for(
    role: &str,
    run_id: &str,
    out: &std::path::Path,
    after: Duration,
    pause: Duration,
) -> u64 {
    let seen = kill_role_after(role, run_id, out, after, libc::SIGSTOP);
    std::thread::sleep(pause);
    let pid = role_pid(role, run_id).unwrap_or_else(|| panic!("{role} alive"));
    unsafe { libc::kill(pid as i32, libc::SIGCONT) };
    seen
}

/// Starts `npd run` of the PD paper config, SIGKILLs the `role` process
/// `after` the loop's first logged steps, and returns the run's outcome and
/// how many steps the log held before the kill.
fn kill_mid_run(
    name: &str,
    role: &str,
    after: Duration,
    extra: &[&str],
) -> (
    tempfile::TempDir,
    String,
    (i32, serde_json::Value, String),
    u64,
) {
    let dir = tempfile::tempdir().unwrap();
    let run_id = id(name);
    let child = spawn_run(&config("paper-pd.toml"), &run_id, dir.path(), extra);
    let seen = kill_role_after(role, &run_id, dir.path(), after, libc::SIGKILL);
    let outcome = finish_run(child);
    (dir, run_id, outcome, seen)
}

#[test]
fn controller_killed_engages_the_safe_action_and_every_step_is_recorded() {
    let (dir, run_id, (code, v, err), seen) =
        kill_mid_run("killctl", "controller", Duration::from_millis(800), &[]);
    assert_eq!(code, CONTROLLER_FAULT, "{err}\n{v}");
    assert_eq!(v["steps_run"], 2000, "the plant kept stepping to the end");
    assert_eq!(v["recorded_steps"], 2000);
    assert!(
        v["faults"].to_string().contains("killed by signal 9"),
        "{}",
        v["faults"]
    );
    let (log, traj, _) = recorded(dir.path());
    assert!(log.finished);
    let lost = log
        .events
        .iter()
        .filter(|e| e.kind == "controller_lost")
        .count();
    assert!(lost >= 1);
    // From the last loss on, the safe action runs every step: gravity
    // compensation plus damping holds the arm (it only drifts under the
    // unmodelled disturbance), and the state stays finite.
    let last_lost = v["controller_lost_at"]
        .as_array()
        .unwrap()
        .last()
        .unwrap()
        .clone();
    let k0 = last_lost.as_u64().unwrap() as usize;
    // Killed mid-run: after the steps the log held before the kill (a
    // constant lower bound broke when the loop started late), with most of
    // the run left for the safe action.
    assert!(
        k0 as u64 > seen && k0 < 1900,
        "lost at {k0}, {seen} logged before the kill"
    );
    assert!(log.timings[k0..].iter().all(|t| t.safe_action));
    for s in &traj.steps[k0..] {
        assert!(s.q.iter().chain(s.dq.iter()).all(|x| x.is_finite()));
        assert!(
            s.dq.iter().all(|w| w.abs() < 1.0),
            "held still: dq = {:?} at {}",
            s.dq,
            s.k
        );
    }
    assert_run_left_nothing(&run_id);
}

#[test]
fn a_restarted_controller_resumes_closed_loop_control() {
    let dir = tempfile::tempdir().unwrap();
    let run_id = id("restart");
    let child = spawn_run(
        &config("paper-pd.toml"),
        &run_id,
        dir.path(),
        &["--duration", "3", "--restart-controller"],
    );
    kill_role_after(
        "controller",
        &run_id,
        dir.path(),
        Duration::from_millis(400),
        libc::SIGKILL,
    );
    let (code, v, err) = finish_run(child);
    assert_eq!(code, CONTROLLER_FAULT, "{err}\n{v}");
    assert!(v["controller_restarts"].as_u64().unwrap() >= 1);
    let lost = v["controller_lost_at"]
        .as_array()
        .unwrap()
        .last()
        .unwrap()
        .as_u64()
        .unwrap();
    let resumed: Vec<u64> = v["controller_resumed_at"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap())
        .collect();
    assert!(
        resumed.iter().any(|&r| r > lost),
        "resumed after the loss at {lost}: {resumed:?}"
    );
    // The outage is the dead controller's silence, not the machine's (the
    // restarted process's start-up counters once made it "preempted").
    assert!(
        v["miss_causes"]["controller_silent"].as_u64().unwrap() >= 3,
        "{}",
        v["miss_causes"]
    );
    // Resumed, so not lost at the end: the controller gets the whole grace.
    let plant = common::plant_summary(dir.path());
    assert_eq!(
        plant["controller_lost_at_end"], false,
        "lost at {}, resumed at {}",
        plant["controller_lost_at"], plant["controller_resumed_at"]
    );
    let (log, traj, _) = recorded(dir.path());
    assert!(log.events.iter().any(|e| e.kind == "controller_resumed"));
    // Closed-loop control brought the arm back to the target.
    let last = traj.steps.last().unwrap();
    assert!(
        (last.q[0] - 1.0).abs() < 0.05 && (last.q[1] - 1.5).abs() < 0.05,
        "{:?}",
        last.q
    );
    assert_run_left_nothing(&run_id);
}

#[test]
fn recorder_killed_the_loop_goes_on_and_the_partial_log_is_readable() {
    let (dir, run_id, (code, v, err), seen) =
        kill_mid_run("killrec", "recorder", Duration::from_millis(600), &[]);
    assert_eq!(code, RECORDING_INCOMPLETE, "{err}\n{v}");
    assert_eq!(v["steps_run"], 2000, "the loop went on");
    assert!(
        v["faults"].to_string().contains("recording stopped"),
        "{}",
        v["faults"]
    );
    let plant = common::plant_summary(dir.path());
    assert!(
        plant["loop_seconds"].as_f64().unwrap() < 2.5,
        "the plant was not held up: {plant}"
    );
    // The log was flushed as it went, so what was in it before the kill
    // (about the first second) survives.
    let o = run(&[
        "info",
        dir.path().join("run.mcap").to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let info: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(info["finished"], false);
    let n = info["steps_recorded"].as_u64().unwrap();
    assert!(
        n >= seen && n < 2000,
        "recovered {n} steps, {seen} logged before the kill"
    );
    assert_run_left_nothing(&run_id);
}

#[test]
fn plant_killed_controller_and_recorder_stop_within_a_second() {
    let dir = tempfile::tempdir().unwrap();
    let run_id = id("killplant");
    let child = spawn_run(
        &config("paper-pd.toml"),
        &run_id,
        dir.path(),
        &["--duration", "20"],
    );
    let seen = kill_role_after(
        "plant",
        &run_id,
        dir.path(),
        Duration::from_millis(600),
        libc::SIGKILL,
    );
    let killed = std::time::Instant::now();
    let (code, v, err) = finish_run(child);
    assert!(
        killed.elapsed() < Duration::from_secs(4),
        "took {:?}",
        killed.elapsed()
    );
    assert_eq!(code, 1, "{err}\n{v}");
    assert!(
        v["faults"]
            .to_string()
            .contains("the plant was killed by signal 9"),
        "{}",
        v["faults"]
    );
    let ctl: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("controller-summary.json")).unwrap())
            .unwrap();
    assert_eq!(ctl["ended_by"], "plant_silent");
    let (log, _, _) = recorded(dir.path());
    assert!(log.finished, "the recorder finished the log");
    assert!(log.states.len() > 300 && log.states.len() as u64 >= seen);
    // The dead plant wrote no summary: the steps run are at least the
    // log's, not 0.
    assert_eq!(v["steps_run"], log.states.len() as u64, "{v}");
    assert_run_left_nothing(&run_id);
}

#[test]
fn sigterm_to_npd_run_stops_all_three_with_a_finished_log() {
    let dir = tempfile::tempdir().unwrap();
    let run_id = id("term");
    let child = spawn_run(
        &config("paper-npd.toml"),
        &run_id,
        dir.path(),
        &["--duration", "30"],
    );
    let start = std::time::Instant::now();
    while role_pid("plant", &run_id).is_none() || !dir.path().join("run.mcap").exists() {
        assert!(start.elapsed().as_secs() < 20);
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(500));
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let (code, v, err) = finish_run(child);
    assert_eq!(code, INTERRUPTED, "{err}");
    let (log, _, _) = recorded(dir.path());
    assert!(log.finished);
    assert_eq!(log.states.len() as u64, v["steps_run"].as_u64().unwrap());
    assert_run_left_nothing(&run_id);
}

fn injected(
    kind: &str,
    runtime: &str,
) -> (
    i32,
    serde_json::Value,
    npd_log::run_log::RunLog,
    npd_model::Trajectory,
    npd_model::Config,
    tempfile::TempDir,
) {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(config("paper-npd.toml")).unwrap()
        + &format!(
            "\n[runtime]\n{runtime}\n[fault_injection]\ntorque = \"{kind}\"\nat_step = 100\nsteps = 2\n"
        );
    let cfg = write_config(dir.path(), "inject.toml", &text);
    let out = dir.path().join("out");
    let (code, v, err) = npd_run(
        &cfg,
        &out,
        &[
            "--mode",
            "lockstep",
            "--duration",
            "0.5",
            "--allow-fault-injection",
        ],
    );
    assert!(v.is_object(), "{err}");
    assert_run_left_nothing(v["run_id"].as_str().unwrap());
    let (log, traj, cfg) = recorded(&out);
    (code, v, log, traj, cfg, dir)
}

/// Checks a run with bad torques injected at steps 100 and 101: each is
/// rejected with its event, the plant applied `expected(state)` instead,
/// bit for bit, and control went back to the controller at step 102.
fn check_rejected(
    kind: &str,
    runtime: &str,
    expected: impl Fn(&npd_model::StepRecord) -> [f64; 2],
) {
    let (code, v, log, traj, _cfg, dir) = injected(kind, runtime);
    let out_dir = dir.path().join("out");
    assert_eq!(code, CONTROLLER_FAULT, "{kind}: {v}");
    assert_eq!(v["torques_rejected"], 2, "{kind}");
    assert_eq!(v["deadline_misses"], 0, "{kind}: a rejection is not a miss");
    assert_eq!(v["recorded_steps"], 500);
    for k in [100usize, 101] {
        assert!(
            log.timings[k].torque_rejected && log.timings[k].safe_action,
            "{kind} step {k}"
        );
        assert_eq!(
            log.torques[k].command_seq, None,
            "{kind}: no controller torque at {k}"
        );
        assert_eq!(
            bits(traj.steps[k].tau_cmd),
            bits(expected(&traj.steps[k])),
            "{kind}: the safe action was applied at step {k}"
        );
    }
    for k in [99usize, 102] {
        assert!(
            !log.timings[k].safe_action,
            "{kind}: the controller's torque at {k}"
        );
        assert_eq!(log.torques[k].command_seq, Some(k as u64));
    }
    let rejected: Vec<u64> = log
        .events
        .iter()
        .filter(|e| e.kind == "torque_rejected")
        .map(|e| e.seq)
        .collect();
    assert_eq!(rejected, [100, 101], "{kind}");
    assert!(
        log.states
            .iter()
            .all(|s| s.q.iter().chain(s.dq.iter()).all(|x| x.is_finite()))
    );
    // The log replays: the plant re-integrates it bit for bit, `npd sim`
    // parts from it exactly where the safe action ran, and every torque that
    // was the controller's is its law on the recorded state.
    let mcap = out_dir.join("run.mcap");
    let o = run(&["replay", mcap.to_str().unwrap(), "--resim", "--json"]);
    assert_eq!(o.status.code(), Some(1), "{kind}: {}", stderr(&o));
    let r: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(r["plant_reproduces_log"], true, "{kind}: {r}");
    assert_eq!(r["closed_loop_first_difference"], 100, "{kind}: {r}");
    assert!(
        r["closed_loop_first_difference_cause"]
            .as_str()
            .unwrap()
            .contains("safe action")
    );
    let o = run(&["replay", mcap.to_str().unwrap(), "--verify", "--json"]);
    assert_eq!(o.status.code(), Some(0), "{kind}: {}", stdout(&o));
    let r: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(
        (r["compared"].as_u64(), r["safe_action"].as_u64()),
        (Some(498), Some(2)),
        "{kind}"
    );
}

#[test]
fn nan_inf_absurd_and_future_torques_are_rejected_and_the_safe_action_applied_instead() {
    for kind in ["nan", "inf", "absurd", "future_seq"] {
        let cfg = npd_model::Config::load(&config("paper-npd.toml")).unwrap();
        check_rejected(kind, "", |s| hold_torque(&cfg, s.q, s.dq));
    }
}

#[test]
fn the_zero_safe_action_applies_no_torque() {
    check_rejected("absurd", "safe_action = \"zero\"", |_| [0.0, 0.0]);
}

#[test]
fn fault_injection_is_refused_without_its_flag() {
    let dir = tempfile::tempdir().unwrap();
    let text = paper_npd_text() + "\n[fault_injection]\ntorque = \"nan\"\nat_step = 1\n";
    let cfg = write_config(dir.path(), "inject.toml", &text);
    let out = dir.path().join("out");
    let o = run(&["run", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("[fault_injection]") && err.contains("--allow-fault-injection"),
        "{err}"
    );
    assert!(!out.join("run.mcap").exists(), "nothing started");
    // The processes refuse it too when started by hand.
    let o = run(&[
        "controller",
        cfg.to_str().unwrap(),
        "--run-id",
        &id("refuse"),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

#[test]
fn a_state_that_goes_non_finite_stops_the_run_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(config("paper-pd.toml"))
        .unwrap()
        .replace("kp = [460.0, 115.0]", "kp = [1e12, 1e12]")
        .replace("kd = [160.0, 28.0]", "kd = [1e12, 1e12]")
        .replace(
            "torque_limits_nm = [600.0, 200.0]",
            "torque_limits_nm = [1e300, 1e300]",
        );
    let cfg = write_config(dir.path(), "unstable.toml", &text);
    let out = dir.path().join("out");
    let (code, v, err) = npd_run(&cfg, &out, &["--mode", "lockstep"]);
    assert_eq!(code, UNSTABLE, "{err}\n{v}");
    assert!(err.contains("non-finite"), "{err}");
    let k = v["non_finite_at"].as_u64().unwrap();
    assert!(k < 2000);
    let (log, _, _) = recorded(&out);
    assert!(log.finished, "the MCAP is finished");
    assert!(log.events.iter().any(|e| e.kind == "state_non_finite"));
    assert_run_left_nothing(v["run_id"].as_str().unwrap());
}

/// G(q) of the paper's arm, eqs. (7)-(8), written out here from the masses
/// and lengths of the controller's model (the safe action compensates with
/// it), independently of the plant's code.
fn paper_gravity(cfg: &npd_model::Config, q: [f64; 2]) -> [f64; 2] {
    let arm = *cfg.controller.gravity_model.paper().unwrap();
    let [m1, m2] = arm.masses_kg;
    let [l1, l2] = arm.lengths_m;
    let g = arm.gravity_mps2;
    let c12 = (q[0] + q[1]).cos();
    [
        m2 * l2 * g * c12 + (m1 + m2) * l1 * g * q[0].cos(),
        m2 * l2 * g * c12,
    ]
}

/// The `hold` safe action, τ = G(q) − D q̇, from the recorded state.
fn hold_torque(cfg: &npd_model::Config, q: JointVec, dq: JointVec) -> [f64; 2] {
    let g = paper_gravity(cfg, q.pair());
    let d = cfg.runtime.safe_damping;
    [g[0] - d[0] * dq[0], g[1] - d[1] * dq[1]]
}

fn bits(v: impl AsRef<[f64]>) -> Vec<u64> {
    v.as_ref().iter().map(|x| x.to_bits()).collect()
}

/// `v` (sorted) as ranges of consecutive values, for messages.
fn runs_of(v: &[u64]) -> String {
    let mut out = Vec::new();
    let mut i = 0;
    while i < v.len() {
        let mut j = i + 1;
        while j < v.len() && v[j] == v[j - 1] + 1 {
            j += 1;
        }
        out.push(format!("{}..={}", v[i], v[j - 1]));
        i = j;
    }
    out.join(", ")
}

/// The longest run of consecutive steps that applied the safe action.
fn longest_safe_run(log: &npd_log::run_log::RunLog) -> std::ops::Range<usize> {
    let mut best = 0..0;
    let mut start = None;
    for (k, t) in log.timings.iter().enumerate() {
        match (t.safe_action, start) {
            (true, None) => start = Some(k),
            (false, Some(s)) => {
                if k - s > best.len() {
                    best = s..k;
                }
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start
        && log.timings.len() - s > best.len()
    {
        best = s..log.timings.len();
    }
    best
}

#[test]
fn a_hung_controller_does_not_slow_the_plant_and_the_watchdog_trips_at_exactly_its_miss() {
    let dir = tempfile::tempdir().unwrap();
    let run_id = id("hung");
    let child = spawn_run(
        &config("paper-pd.toml"),
        &run_id,
        dir.path(),
        &["--duration", "3"],
    );
    // The controller stops answering without dying (as in a deadlock) for
    // 300 ms, then goes on.
    stop_role_for(
        "controller",
        &run_id,
        dir.path(),
        Duration::from_millis(500),
        Duration::from_millis(300),
    );
    let (code, v, err) = finish_run(child);
    assert_eq!(code, CONTROLLER_FAULT, "{err}\n{v}");
    assert_eq!(v["steps_run"], 3000, "{v}");
    assert_eq!(v["recorded_steps"], 3000, "every step recorded: {v}");
    let (log, traj, cfg) = recorded(dir.path());
    assert!(log.finished);

    let outage = longest_safe_run(&log);
    // Every miss has a cause; those of the outage are the controller's
    // silence (no answer came), whatever the machine did meanwhile.
    let causes = v["miss_causes"].as_object().unwrap();
    let sum: u64 = causes.values().map(|n| n.as_u64().unwrap()).sum();
    assert_eq!(sum, v["deadline_misses"].as_u64().unwrap(), "{causes:?}");
    assert!(
        causes["controller_silent"].as_u64().unwrap() >= outage.len() as u64,
        "{causes:?}"
    );
    // The plant kept its period through the outage: 300 ms of it are ~300
    // steps (a plant that waited on its controller made one every ~8 ms),
    // and the typical step was not held back by the silence. A plant that
    // blocked for the 300 ms and then caught up would have a median
    // lateness near 150 ms; 50 ms leaves room for a loaded CI machine
    // (a 4.2 ms median was seen there, beside other tests' loops) and still
    // fails for a waiting plant. The lateness figures themselves are
    // `npd bench`'s, not a test's.
    assert!(outage.len() >= 250, "outage of {} steps", outage.len());
    let mut late: Vec<i64> = log.timings[outage.clone()]
        .iter()
        .map(|t| t.wake_late_ns)
        .collect();
    late.sort_unstable();
    let median = late[late.len() / 2];
    eprintln!(
        "outage {outage:?}: {} steps, start lateness median {median} ns, max {} ns",
        outage.len(),
        late[late.len() - 1]
    );
    assert!(
        median < 50_000_000,
        "median start lateness {median} ns during the outage"
    );

    // The watchdog: the W − 1 misses before the outage held the last good
    // torque (of the step before the first miss), the W-th engaged it.
    let w = cfg.runtime.watchdog_periods as usize;
    let first_miss = outage.start + 1 - w;
    let last_good = first_miss - 1;
    assert!(!log.timings[last_good].deadline_miss);
    let good = log.torques[last_good];
    assert_eq!(good.command_seq, Some(last_good as u64));
    for k in first_miss..outage.start {
        assert!(
            log.timings[k].deadline_miss && !log.timings[k].safe_action,
            "step {k}"
        );
        assert_eq!(
            bits(log.torques[k].tau_cmd),
            bits(good.tau_cmd),
            "held at {k}"
        );
        assert_eq!(log.torques[k].command_seq, Some(last_good as u64));
    }
    assert!(log.timings[outage.start].deadline_miss);
    let lost: Vec<u64> = log
        .events
        .iter()
        .filter(|e| e.kind == "controller_lost")
        .map(|e| e.seq)
        .collect();
    assert!(
        lost.contains(&(outage.start as u64)),
        "lost at {lost:?}, outage {outage:?}"
    );

    // The safe action ran every period of the outage, τ = G(q) − D q̇ of the
    // state of that step, bit for bit.
    for k in outage.clone() {
        let s = &traj.steps[k];
        assert_eq!(
            bits(s.tau_cmd),
            bits(hold_torque(&cfg, s.q, s.dq)),
            "safe action at step {k}"
        );
    }
    // `npd replay --verify` on a log with misses: a held torque is compared
    // with the state it answered, and the safe action is nobody's torque.
    let mcap = dir.path().join("run.mcap");
    let o = run(&["replay", mcap.to_str().unwrap(), "--verify", "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}{}", stdout(&o), stderr(&o));
    let r: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let held = log
        .torques
        .iter()
        .filter(|t| t.command_seq.is_some_and(|c| c != t.seq))
        .count();
    let safe = log
        .torques
        .iter()
        .filter(|t| t.command_seq.is_none())
        .count();
    assert!(held >= w - 1 && safe >= outage.len());
    assert_eq!(r["held"], held as u64);
    assert_eq!(r["safe_action"], safe as u64);
    assert_eq!(r["compared"], (3000 - safe) as u64);
    // Closed-loop control resumed, and brought the arm to the target.
    assert!(outage.end < 3000, "never resumed");
    assert!(
        log.events
            .iter()
            .any(|e| e.kind == "controller_resumed" && e.seq == outage.end as u64)
    );
    let last = traj.steps.last().unwrap();
    assert!(
        (last.q[0] - 1.0).abs() < 0.05 && (last.q[1] - 1.5).abs() < 0.05,
        "{:?}",
        last.q
    );
    assert_run_left_nothing(&run_id);
}

/// A run at 2 kHz of `duration` s whose recorder is stopped about 0.3 s in
/// for `pause_ms`: its dir, out dir, run id, the steps logged before the
/// stop, and its outcome.
fn stalled_recorder(
    name: &str,
    duration: &str,
    pause_ms: u64,
) -> (
    tempfile::TempDir,
    std::path::PathBuf,
    String,
    u64,
    (i32, serde_json::Value, String),
) {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_with_runtime(dir.path(), "paper-pd.toml", "watchdog_periods = 1000000");
    let text = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace("rate_hz = 1000.0", "rate_hz = 2000.0");
    std::fs::write(&cfg, text).unwrap();
    let out = dir.path().join("out");
    let run_id = id(name);
    let child = spawn_run(&cfg, &run_id, &out, &["--duration", duration]);
    let (after, pause) = (Duration::from_millis(300), Duration::from_millis(pause_ms));
    let seen = stop_role_for("recorder", &run_id, &out, after, pause);
    (dir, out, run_id, seen, finish_run(child))
}

/// `npd replay OUT/run.mcap --resim --json`.
fn resim(out: &std::path::Path) -> serde_json::Value {
    let o = run(&[
        "replay",
        out.join("run.mcap").to_str().unwrap(),
        "--resim",
        "--json",
    ]);
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", stderr(&o)))
}

/// A recorder stalled past the end of the run loses the last steps: no
/// later step shows that gap, the recorder's event does, and `replay
/// --resim` counts those steps missing, not a log that ends early or
/// differs from npd sim there (it said "differs from step N on").
#[test]
fn a_gap_at_the_end_of_the_log_is_missing_steps_for_resim() {
    // Stopped at about 0.3 s for 3.5 s: its queues fill 2.05 s later, and
    // the run's last 0.6 s or so are lost.
    let (_dir, out, run_id, _, (code, v, err)) = stalled_recorder("endgap", "3", 3500);
    assert_eq!(code, RECORDING_INCOMPLETE, "{err}\n{v}");
    assert_eq!(v["steps_run"], 6000, "{v}");
    let (log, _, _) = recorded(&out);
    let last = log.states.iter().map(|s| s.seq).max().unwrap();
    assert!(last < 5900, "the last steps are lost: {last}");
    let r = resim(&out);
    assert_eq!(r["plant_reproduces_log"], true, "{r}");
    let (compared, missing) = (
        r["steps_compared"].as_u64().unwrap(),
        r["steps_missing"].as_u64().unwrap(),
    );
    assert_eq!(compared + missing, 6000, "{r}");
    assert!(missing >= 6000 - last - 1, "{r}");
    assert_eq!(r.get("not_compared_from"), None, "{r}");
    assert_run_left_nothing(&run_id);
}

#[test]
fn a_stalled_recorder_costs_the_plant_nothing_and_its_gap_is_reported_with_status_4() {
    // At 2 kHz the recorder's 4096-message queues hold 2 s; the recorder is
    // stopped for 2.6 s, so the plant must drop messages for it (never wait).
    let (_dir, out, run_id, seen, (code, v, err)) = stalled_recorder("gap", "4", 2600);
    assert_eq!(code, RECORDING_INCOMPLETE, "{err}\n{v}");
    assert_eq!(v["steps_run"], 8000);
    let plant = common::plant_summary(&out);
    let drops = plant["recorder_drops"].as_u64().unwrap();
    assert!(drops > 0, "{plant}");
    assert!(
        plant["loop_seconds"].as_f64().unwrap() < 4.5,
        "the plant was not held up: {plant}"
    );
    // The recorder lived on, saw the gap, and finished the log.
    let (log, _, _) = recorded(&out);
    assert!(log.finished, "the recorder finished the log");
    let gaps: Vec<&npd_log::records::EventRecord> = log
        .events
        .iter()
        .filter(|e| e.kind == "recorder_gap")
        .collect();
    assert!(!gaps.is_empty());
    let recorded = log.states.len() as u64;
    assert_eq!(v["recorded_steps"], recorded);
    // The plant counts the step reports the recorder did not take; each
    // report it took is a /timing record of the log: the two agree exactly.
    let missing = |seqs: std::collections::BTreeSet<u64>| -> Vec<u64> {
        (0..8000).filter(|k| !seqs.contains(k)).collect()
    };
    let lost_states = missing(log.states.iter().map(|s| s.seq).collect());
    let lost_reports = missing(log.timings.iter().map(|t| t.seq).collect());
    assert_eq!(lost_reports.len() as u64, drops, "{plant}");
    assert_eq!(lost_states.len() as u64, 8000 - recorded, "no seq twice");
    // The summary's count of steps missing from the log is the log's own
    // (it added the lost reports of the same steps to the lost states).
    assert_eq!(v["recorder_gaps"], lost_states.len() as u64, "{v}");
    assert_eq!(v["recorder_report_gaps"], lost_reports.len() as u64, "{v}");
    // Both queues overflowed: the recorder was stopped 2.6 s, its queues
    // hold 2.05 s, so each lost about 0.55 s of steps (1100); 500 leaves
    // 300 ms for stalls of the VM. The two losses are not equal, and which
    // is the larger depends on where the stop caught the recorder's loop:
    // it drains states, torques, then reports, writing as it goes, and a
    // turn that writes a full queue's backlog takes hundreds of ms in a
    // debug build, while the other queue stays full (seen: 1452 states and
    // 1110 reports lost, or 1118 states and 2026 reports). Near the restart
    // a queue can flip between full and not, so a loss need not be one run.
    assert!(
        recorded < 8000 && lost_states.len() >= 500 && drops >= 500,
        "{recorded} recorded, {drops} reports dropped; states lost {}, reports lost {}",
        runs_of(&lost_states),
        runs_of(&lost_reports)
    );
    // `replay --resim` takes up again after the gap: the plant, put where
    // the log has it after each gap, re-integrates every step the log
    // holds (a step needs its state and its torque) bit for bit.
    let r = resim(&out);
    assert_eq!(r["plant_reproduces_log"], true, "{r}");
    let compared = r["steps_compared"].as_u64().unwrap();
    assert_eq!(compared + r["steps_missing"].as_u64().unwrap(), 8000, "{r}");
    assert!(compared <= recorded && compared > 8000 - 4000, "{r}");
    // (A step is missing when its state is, or its torque.)
    assert!(
        r["first_missing_step"].as_u64().unwrap() <= lost_states[0],
        "{r}"
    );
    // Nothing the log held before the stop was lost.
    assert!(
        lost_states[0] >= seen && lost_reports[0] >= seen,
        "{seen} logged before the stop; states lost {}",
        runs_of(&lost_states)
    );
    assert_run_left_nothing(&run_id);
}

#[test]
fn in_lockstep_a_dead_controller_is_lost_at_its_first_silence_not_one_timeout_per_step() {
    // Killed as soon as the log shows steps (about 400 of 5000): a fixed
    // delay from start-up could come after the end of a fast lockstep run.
    let (dir, run_id, (code, v, err), _) = kill_mid_run(
        "killlock",
        "controller",
        Duration::ZERO,
        &["--mode", "lockstep", "--duration", "5"],
    );
    assert_eq!(code, CONTROLLER_FAULT, "{err}\n{v}");
    assert_eq!(v["steps_run"], 5_000, "{v}");
    assert_eq!(v["recorded_steps"], 5_000, "{v}");
    let (log, _, _) = recorded(dir.path());
    let first_miss = log
        .timings
        .iter()
        .position(|t| t.deadline_miss)
        .expect("a miss");
    assert_eq!(v["controller_lost_at"][0], first_miss as u64, "{v}");
    // Every step after it is a miss of the 1 ms lockstep budget, not of a
    // whole liveness timeout (1 s): thousands of those would take hours.
    let misses = v["deadline_misses"].as_u64().unwrap();
    assert!(misses > 500, "killed early enough: {misses} misses");
    let plant = common::plant_summary(dir.path());
    assert!(
        plant["loop_seconds"].as_f64().unwrap() < 0.1 * misses as f64,
        "{plant}"
    );
    assert_run_left_nothing(&run_id);
}

#[test]
fn in_lockstep_a_hung_controller_holds_the_plant_up_one_timeout_then_not_at_all() {
    // The controller stops answering (SIGSTOP) for 2.5 s, its queues fill,
    // and the plant must not wait on them: after one liveness timeout it
    // steps on with the safe action, 1 ms per step, and resumes after.
    let dir = tempfile::tempdir().unwrap();
    let run_id = id("hunglock");
    let child = spawn_run(
        &config("paper-pd.toml"),
        &run_id,
        dir.path(),
        &["--mode", "lockstep", "--duration", "5"],
    );
    stop_role_for(
        "controller",
        &run_id,
        dir.path(),
        Duration::ZERO,
        Duration::from_millis(2500),
    );
    let (code, v, err) = finish_run(child);
    assert_eq!(code, CONTROLLER_FAULT, "{err}\n{v}");
    assert_eq!(v["recorded_steps"], v["steps_run"], "{v}");
    let (log, _, _) = recorded(dir.path());
    let outage = longest_safe_run(&log);
    eprintln!("lockstep outage {outage:?}");
    // 1.5 s of the stop after the first timeout, at 1 ms a step: ~1000
    // steps (a plant that waited a timeout per publish made two or three).
    assert!(outage.len() > 300, "outage of {} steps", outage.len());
    assert!(
        log.events
            .iter()
            .any(|e| e.kind == "controller_resumed" && e.seq >= outage.end as u64),
        "resumed after the outage {outage:?}"
    );
    assert_run_left_nothing(&run_id);
}
