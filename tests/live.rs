//! The live line of `npd run`: shown on a terminal, never in a pipe or with
//! `--json`.

mod common;

use std::path::Path;

use common::*;

/// Runs `npd run ARGS` on a pseudo-terminal (util-linux `script`) and
/// returns (exit status, what the terminal showed).
fn run_on_a_terminal(args: &[&str]) -> (i32, String) {
    let mut cmd = env!("CARGO_BIN_EXE_npd").to_owned();
    for a in args {
        cmd.push_str(&format!(" '{a}'"));
    }
    let o = std::process::Command::new("script")
        .args(["-qfec", &cmd, "/dev/null"])
        .env("COLUMNS", "160")
        .output()
        .expect("script(1) from util-linux runs");
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into_owned(),
    )
}

fn quiet_config(dir: &Path) -> std::path::PathBuf {
    config_with_runtime(dir, "paper-pd.toml", "watchdog_periods = 1000000")
}

#[test]
fn on_a_terminal_npd_run_shows_steps_misses_and_the_last_seconds_p99() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = quiet_config(dir.path());
    let run_id = format!("livetty{}", std::process::id());
    let out = dir.path().join("out");
    let (code, screen) = run_on_a_terminal(&[
        "run",
        cfg.to_str().unwrap(),
        "--duration",
        "2.5",
        "--run-id",
        &run_id,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{screen}");
    // The line moved while the loop ran: some step count short of the end
    // came with the last second's figures.
    let lines: Vec<&str> = screen
        .split(['\r', '\n'])
        .filter(|l| l.contains("/2500 steps") && l.contains("| misses "))
        .collect();
    assert!(!lines.is_empty(), "{screen}");
    assert!(
        lines
            .iter()
            .any(|l| l.contains("last s p99: wake ") && l.contains(" µs, rt "))
    );
    let counts: Vec<u64> = lines
        .iter()
        .filter_map(|l| {
            l.split("/2500")
                .next()?
                .split_whitespace()
                .last()?
                .parse()
                .ok()
        })
        .collect();
    assert!(counts.iter().any(|&n| n > 0 && n < 2500), "{counts:?}");
    assert!(counts.windows(2).all(|w| w[0] <= w[1]), "{counts:?}");
    // Then the summary, as without a terminal.
    assert!(screen.contains("2500 of 2500 steps"), "{screen}");
    assert_run_left_nothing(&run_id);
}

#[test]
fn nothing_of_it_in_a_pipe_or_with_json() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = quiet_config(dir.path());
    // Piped stdout and stderr.
    let out = dir.path().join("piped");
    let o = npd()
        .args(["run", cfg.to_str().unwrap(), "--duration", "1.5", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    for text in [stdout(&o), stderr(&o)] {
        assert!(!text.contains("/1500 steps"), "{text}");
    }
    assert!(stdout(&o).contains("1500 of 1500 steps"));
    // A terminal, but --json: one JSON object and nothing else.
    let run_id = format!("livejson{}", std::process::id());
    let out = dir.path().join("json");
    let (code, screen) = run_on_a_terminal(&[
        "run",
        cfg.to_str().unwrap(),
        "--duration",
        "1.5",
        "--json",
        "--run-id",
        &run_id,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{screen}");
    assert!(!screen.contains("/1500 steps"), "{screen}");
    let v: serde_json::Value = serde_json::from_str(screen.trim()).unwrap();
    assert_eq!(v["steps_run"], 1500);
    assert_run_left_nothing(&run_id);
}
