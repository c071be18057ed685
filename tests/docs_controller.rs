//! A controller from the docs alone: the Python program of
//! docs/own-controller.md, taken out of the document as it stands (ctypes and
//! the iceoryx2 bindings, no npd_rt), joins a lockstep loop and reproduces
//! `npd sim` bit for bit with both paper configs: q, q̇, τ_cmd, τ, and the
//! logged k_p, k_d and e. The reference is the in-process simulation, which
//! shares no code with the program.

mod common;

use std::path::{Path, PathBuf};

use common::*;

/// The line of docs/own-controller.md right before the program's code block.
const MARKER: &str = "<!-- tests/docs_controller.rs runs the program below -->";

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The first ```python block after [`MARKER`] in `md`.
fn program_in(md: &str) -> String {
    let after = md
        .split_once(MARKER)
        .unwrap_or_else(|| panic!("no {MARKER:?} in docs/own-controller.md"))
        .1;
    let code = after
        .split_once("```python\n")
        .expect("a ```python block after the marker")
        .1;
    code.split_once("\n```")
        .expect("the block ends")
        .0
        .to_owned()
}

/// The document's program, written into `dir`.
fn docs_program(dir: &Path) -> PathBuf {
    let md = std::fs::read_to_string(root().join("docs/own-controller.md")).unwrap();
    let code = program_in(&md);
    // Only the standard library and the iceoryx2 bindings: no npd_rt.
    let imported: Vec<&str> = code
        .lines()
        .filter_map(|l| {
            l.strip_prefix("import ")
                .or_else(|| l.strip_prefix("from "))
                .and_then(|rest| rest.split_whitespace().next())
        })
        .collect();
    let allowed = ["ctypes", "math", "os", "sys", "time", "tomllib", "iceoryx2"];
    assert!(
        !imported.is_empty() && imported.iter().all(|m| allowed.contains(m)),
        "the program of the docs imports {imported:?}; it may import only {allowed:?}"
    );
    let path = dir.join("docs_controller.py");
    std::fs::write(&path, code).unwrap();
    path
}

/// Runs `config` in lockstep with the document's program as the controller
/// and compares the log with `npd sim`, bit for bit.
fn lockstep_equals_sim(paper: &str, tag: &str) {
    let dir = tempfile::tempdir().unwrap();
    let program = docs_program(dir.path());
    let out = dir.path().join("run");
    let run_id = format!("docsctl{tag}{}", std::process::id());
    // Run from the temporary directory, so that nothing of the repository
    // (python/npd_rt) is importable: only the venv's iceoryx2.
    let o = npd()
        .env("PATH", path_with_venv())
        .env_remove("PYTHONPATH")
        .current_dir(dir.path())
        .args(["run", config(paper).to_str().unwrap(), "--run-id", &run_id])
        .args(["--mode", "lockstep", "--json", "--out"])
        .arg(&out)
        .arg("--controller-cmd")
        .arg(format!("python3 {}", program.display()))
        .output()
        .unwrap();
    let err = stderr(&o);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_default();
    assert_eq!(o.status.code(), Some(0), "{err}\n{v}");
    assert_eq!(v["process_status"][1], 0, "the program's exit status: {v}");
    assert!(err.contains("answered 2000 states"), "{err}");
    assert_run_left_nothing(&run_id);
    assert!(processes_with_run_env(&run_id).is_empty());

    let (_, traj, cfg) = recorded(&out);
    let sim = npd_sim::simulate(&cfg).unwrap();
    // How far apart, said before the bitwise check stops at the first step
    // that differs (docs/laws.md quotes it for an order broken on purpose).
    let worst = |f: fn(&npd_model::StepRecord) -> npd_model::JointVec| {
        traj.steps
            .iter()
            .zip(&sim.steps)
            .flat_map(|(a, b)| (0..2).map(move |j| (f(a)[j] - f(b)[j]).abs()))
            .fold(0.0_f64, f64::max)
    };
    eprintln!(
        "{paper}: largest difference from npd sim over the run: q {:e} rad, dq {:e} rad/s, tau_cmd {:e} N m, tau {:e} N m",
        worst(|s| s.q),
        worst(|s| s.dq),
        worst(|s| s.tau_cmd),
        worst(|s| s.tau),
    );
    assert_bitwise_equal(&traj, &sim);
    for (a, b) in traj.steps.iter().zip(&sim.steps) {
        assert_eq!(bits(&a.kp), bits(&b.kp), "k_p at step {}", a.k);
        assert_eq!(bits(&a.kd), bits(&b.kd), "k_d at step {}", a.k);
        assert_eq!(bits(&a.e), bits(&b.e), "e at step {}", a.k);
    }
    // The arm moved, and far: agreement is not that of two idle runs.
    let last = traj.steps.last().unwrap();
    assert!(
        (last.q[0] - cfg.target_q[0]).abs() < 0.1 && (last.q[1] - cfg.target_q[1]).abs() < 0.1,
        "{last:?}"
    );
}

#[test]
fn the_docs_python_controller_reproduces_npd_sim_with_pd_bit_for_bit() {
    lockstep_equals_sim("paper-pd.toml", "pd");
}

#[test]
fn the_docs_python_controller_reproduces_npd_sim_with_npd_bit_for_bit() {
    lockstep_equals_sim("paper-npd.toml", "npd");
}
