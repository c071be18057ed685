//! No file a run creates is open to other users: every shared-memory file
//! of the run is owner-only, and so are its iceoryx2 root and the runs root.

mod common;

use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};

use common::*;

fn walk(p: &Path, out: &mut Vec<PathBuf>) {
    out.push(p.to_owned());
    if p.is_dir() && !p.is_symlink() {
        for e in std::fs::read_dir(p).unwrap().flatten() {
            walk(&e.path(), out);
        }
    }
}

#[test]
fn every_file_of_a_running_loop_is_owner_only() {
    let dir = tempfile::tempdir().unwrap();
    let runs_root = dir.path().join("runs");
    let out = dir.path().join("out");
    let run_id = format!("sec{}", std::process::id());
    // The watchdog is the faults tests' subject; here it must not trip on a
    // stall of the machine.
    let cfg = config_with_runtime(dir.path(), "paper-pd.toml", "watchdog_periods = 1000000");
    let child = npd()
        .env("NPD_RUNS_ROOT", &runs_root)
        .args([
            "run",
            cfg.to_str().unwrap(),
            "--run-id",
            &run_id,
            "--json",
            "--duration",
            "3",
            "--out",
        ])
        .arg(&out)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Once the loop steps, all three processes have their nodes and ports
    // (the plant steps only then); a sleep after start-up did not tell.
    wait_for_logged_steps(&run_id, &out);
    let prefix = format!("npd_{run_id}_");
    let shm: Vec<PathBuf> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        .map(|e| e.path())
        .collect();
    let mut under_root = Vec::new();
    walk(&runs_root, &mut under_root);
    let (code, v, err) = finish_run(child);
    assert_eq!(code, 0, "{err}\n{v}");

    assert!(
        shm.iter()
            .any(|p| p.to_string_lossy().ends_with(".global_mgmt")),
        "{shm:?}"
    );
    assert!(under_root.len() > 10, "{under_root:?}");
    let mode = |p: &Path| std::fs::symlink_metadata(p).map(|m| m.permissions().mode() & 0o7777);
    // SAFETY: no preconditions.
    let me = unsafe { libc::geteuid() };
    for p in shm.iter().chain(&under_root) {
        // Files a finished process removed while we looked are fine.
        let Ok(m) = mode(p) else { continue };
        assert_eq!(m & 0o077, 0, "{} has mode {m:o}", p.display());
        assert_eq!(std::fs::symlink_metadata(p).unwrap().uid(), me);
    }
    assert_run_left_nothing_in(&run_id, &runs_root);
}

#[test]
fn the_left_nothing_check_looks_under_the_runs_root_it_is_given() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("runs");
    let run_id = format!("leftover{}", std::process::id());
    // What a run that did not clean up leaves: its iceoryx2 root, with a file.
    std::fs::create_dir_all(root.join(&run_id)).unwrap();
    std::fs::write(root.join(&run_id).join("node"), b"").unwrap();
    let caught = |f: &dyn Fn()| std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).is_err();
    assert!(
        caught(&|| assert_run_left_nothing_in(&run_id, &root)),
        "the file left under the runs root was not seen"
    );
    // The check of the default root cannot see it: why the root is passed.
    assert!(!caught(&|| assert_run_left_nothing(&run_id)));
    // A root the run never used is refused, not passed.
    assert!(caught(&|| assert_run_left_nothing_in(
        &run_id,
        &dir.path().join("elsewhere")
    )));
    std::fs::remove_dir_all(root.join(&run_id)).unwrap();
    assert_run_left_nothing_in(&run_id, &root);
}
