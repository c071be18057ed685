//! Helpers shared by the end-to-end tests: the `npd` binary, the repository's
//! configs, and commands that return their output.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `npd` binary under test.
pub fn npd() -> Command {
    Command::new(env!("CARGO_BIN_EXE_npd"))
}

/// A file in configs/.
pub fn config(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("configs")
        .join(name)
}

/// Runs `npd ARGS`, returning its output.
pub fn run(args: &[&str]) -> Output {
    npd().args(args).output().expect("npd starts")
}

/// stdout as text.
pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// stderr as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Writes `text` as a config file in `dir` and returns its path.
pub fn write_config(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

/// The paper's NPD config as text, for tests that alter one line.
pub fn paper_npd_text() -> String {
    std::fs::read_to_string(config("paper-npd.toml")).unwrap()
}
