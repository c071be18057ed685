//! What `npd run` sets for an external controller in realtime mode: the CPU
//! of `[runtime] controller_cpu` and SCHED_FIFO at `external_fifo_priority`,
//! inherited by what the program starts (here `sh -c` starts Python, which
//! starts a thread); a refusal is one line and the run goes on; lockstep
//! sets neither. The program reports what it got from inside, with
//! sched_getaffinity and sched_getscheduler on itself, then exits without
//! joining the loop (the plant gives up after `startup_timeout_ms`).

mod common;

use common::*;

const REPORT: &str = r#"
import os, threading
def report(who):
    p = os.sched_getparam(0).sched_priority
    print(who, "cpus", sorted(os.sched_getaffinity(0)), "policy", os.sched_getscheduler(0), "priority", p, flush=True)
report("main")
t = threading.Thread(target=report, args=("thread",))
t.start()
t.join()
"#;

/// What the program said about itself: (who, cpus, policy, priority).
type Seen = Vec<(String, Vec<usize>, i32, i32)>;

/// Runs the reporting program under `npd run` with `runtime` settings;
/// returns what it saw, the summary and npd run's stderr.
fn run_reporter(runtime: &str, extra: &[&str], tag: &str) -> (Seen, serde_json::Value, String) {
    let dir = tempfile::tempdir().unwrap();
    let program = dir.path().join("report.py");
    std::fs::write(&program, REPORT).unwrap();
    let cfg = config_with_runtime(
        dir.path(),
        "paper-pd.toml",
        &format!("startup_timeout_ms = 1500\n{runtime}"),
    );
    let out = dir.path().join("run");
    let run_id = format!("extrt{tag}{}", std::process::id());
    let o = npd()
        .args(["run", cfg.to_str().unwrap(), "--run-id", &run_id, "--json"])
        .arg("--out")
        .arg(&out)
        .args(extra)
        .arg("--controller-cmd")
        .arg(format!("sh -c 'python3 {}'", program.display()))
        .output()
        .unwrap();
    let err = stderr(&o);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_default();
    // The program never joins the loop: the plant gives up, exit 1.
    assert_eq!(o.status.code(), Some(1), "{err}\n{v}");
    assert_eq!(v["process_status"][1], 0, "the program's status: {v}");
    assert_run_left_nothing(&run_id);
    let log = std::fs::read_to_string(out.join("controller.log")).unwrap();
    (parse(&log), v, err)
}

fn parse(log: &str) -> Seen {
    let seen: Seen = log
        .lines()
        .filter_map(|l| {
            let (who, rest) = l.split_once(" cpus [")?;
            let (cpus, rest) = rest.split_once("] policy ")?;
            let (policy, priority) = rest.split_once(" priority ")?;
            Some((
                who.to_owned(),
                cpus.split(", ").map(|c| c.parse().unwrap()).collect(),
                policy.parse().unwrap(),
                priority.trim().parse().unwrap(),
            ))
        })
        .collect();
    assert_eq!(
        seen.len(),
        2,
        "a line from the program and its thread: {log}"
    );
    seen
}

/// The CPUs this test may use.
fn my_cpus() -> Vec<usize> {
    npd_realtime::rt::affinity_of(0)
}

#[test]
fn an_external_controller_gets_the_cpu_and_priority_asked_and_its_threads_inherit_them() {
    // Not CPU 0, the default, where there is another: the setting must show.
    let cpu = *my_cpus().last().unwrap();
    let (seen, v, err) = run_reporter(
        &format!("controller_cpu = {cpu}\nexternal_fifo_priority = 7"),
        &[],
        "asked",
    );
    let fifo_refused = err.contains("npd run: external controller: SCHED_FIFO priority 7 refused");
    for (who, cpus, policy, priority) in &seen {
        assert_eq!(cpus, &[cpu], "{who} runs on CPUs {cpus:?}, asked {cpu}");
        if fifo_refused {
            // An unprivileged machine: refused, said once, normal priority.
            assert_eq!((*policy, *priority), (libc::SCHED_OTHER, 0), "{who}");
        } else {
            assert_eq!((*policy, *priority), (libc::SCHED_FIFO, 7), "{who}: {err}");
        }
    }
    assert_eq!(v["fifo"][1], !fifo_refused, "summary's fifo: {v}");
    assert!(!err.contains("pinning to CPU"), "{err}");
    assert!(
        err.matches("npd run: external controller:").count() <= 1,
        "{err}"
    );
}

#[test]
fn a_refused_cpu_is_one_line_and_the_program_runs_where_it_may() {
    let (seen, v, err) = run_reporter("controller_cpu = 1023", &[], "refused");
    let line = "npd run: external controller: pinning to CPU 1023 refused (it may run on CPUs";
    assert_eq!(err.matches(line).count(), 1, "{err}");
    for (who, cpus, policy, _) in &seen {
        assert_eq!(cpus, &my_cpus(), "{who}");
        assert_eq!(*policy, libc::SCHED_OTHER, "{who}: not asked, not given");
    }
    assert_eq!(v["fifo"][1], false, "{v}");
}

#[test]
fn in_lockstep_npd_run_sets_neither() {
    let cpu = *my_cpus().last().unwrap();
    let (seen, _, err) = run_reporter(
        &format!("controller_cpu = {cpu}\nexternal_fifo_priority = 7"),
        &["--mode", "lockstep"],
        "lockstep",
    );
    for (who, cpus, policy, _) in &seen {
        assert_eq!(cpus, &my_cpus(), "{who}");
        assert_eq!(*policy, libc::SCHED_OTHER, "{who}");
    }
    assert!(!err.contains("npd run: external controller:"), "{err}");
}
