//! The files of a run directory (`npd run --out DIR`, `out/run/` by
//! default): the one place their names are spelled.
//!
//! ```text
//! DIR/run.mcap                  the log of every step (docs/logs.md)
//! DIR/run.unfinished.mcap       the recorder's partial log, kept by `npd recover`
//! DIR/plant-summary.json        each process's end-of-run summary
//! DIR/controller-summary.json
//! DIR/recorder-summary.json
//! DIR/misses.json               every deadline miss with its cause
//! DIR/controller.log            an external controller's stdout and stderr
//! DIR/latency/NAME.hgrm         each histogram, as percentiles
//! DIR/latency/NAME.hlog         and as a base64 HdrHistogram log
//! ```

use std::path::{Path, PathBuf};

/// The log's file name in a run directory.
pub const LOG: &str = "run.mcap";
/// The name `npd recover` keeps a dead recorder's partial log under.
pub const UNFINISHED_LOG: &str = "run.unfinished.mcap";
/// The folder of the histograms.
pub const LATENCY: &str = "latency";

/// One of the three loop processes, for their summary files.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Process {
    /// The plant simulator.
    Plant,
    /// The controller (built-in or external).
    Controller,
    /// The recorder.
    Recorder,
}

impl Process {
    /// The process's name, as in its summary file and in messages.
    pub fn name(self) -> &'static str {
        match self {
            Process::Plant => "plant",
            Process::Controller => "controller",
            Process::Recorder => "recorder",
        }
    }
}

/// A run directory and the path of each of its files.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunDir {
    root: PathBuf,
}

impl RunDir {
    /// The run directory at `root`.
    pub fn new(root: impl Into<PathBuf>) -> RunDir {
        RunDir { root: root.into() }
    }

    /// The directory itself.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The log of every step.
    pub fn log(&self) -> PathBuf {
        self.root.join(LOG)
    }

    /// A dead recorder's partial log, as `npd recover` keeps it.
    pub fn unfinished_log(&self) -> PathBuf {
        self.root.join(UNFINISHED_LOG)
    }

    /// The end-of-run summary of `process`.
    pub fn summary(&self, process: Process) -> PathBuf {
        self.root.join(format!("{}-summary.json", process.name()))
    }

    /// Every deadline miss with its cause.
    pub fn misses(&self) -> PathBuf {
        self.root.join("misses.json")
    }

    /// The Foxglove and Lichtblick layout for this run's arm (its joints).
    pub fn layout(&self) -> PathBuf {
        self.root.join("layout.json")
    }

    /// An external controller's stdout and stderr.
    pub fn controller_log(&self) -> PathBuf {
        self.root.join("controller.log")
    }

    /// `DIR/.npd-run.lock`: `npd run` holds a lock on it (flock) while it
    /// writes into DIR. The file stays; the lock goes with the process.
    pub fn lock(&self) -> PathBuf {
        self.root.join(".npd-run.lock")
    }

    /// `DIR/.peers-joined`: the plant writes it once every peer's ports are
    /// there (before the warm-up), so `npd run` knows that a controller
    /// which then ends had joined the loop.
    pub fn peers_joined(&self) -> PathBuf {
        self.root.join(".peers-joined")
    }

    /// The folder of the histograms.
    pub fn latency(&self) -> PathBuf {
        self.root.join(LATENCY)
    }

    /// Histogram `name` as a percentile table.
    pub fn hgrm(&self, name: &str) -> PathBuf {
        hgrm_in(&self.latency(), name)
    }

    /// Histogram `name` as an HdrHistogram interval log.
    pub fn hlog(&self, name: &str) -> PathBuf {
        hlog_in(&self.latency(), name)
    }
}

/// Histogram `name` as a percentile table in folder `dir` (a run's
/// `latency/`, or `npd bench`'s `hgrm/`).
pub fn hgrm_in(dir: &Path, name: &str) -> PathBuf {
    dir.join(format!("{name}.hgrm"))
}

/// Histogram `name` as an HdrHistogram interval log in folder `dir`.
pub fn hlog_in(dir: &Path, name: &str) -> PathBuf {
    dir.join(format!("{name}.hlog"))
}

/// The name of histogram `name`'s interval log when attached to the MCAP
/// log (the same relative path as in the run directory).
pub fn hlog_attachment(name: &str) -> String {
    format!("{LATENCY}/{name}.hlog")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_file_is_where_the_docs_say() {
        let d = RunDir::new("/o");
        let files = [
            d.log(),
            d.unfinished_log(),
            d.summary(Process::Plant),
            d.summary(Process::Controller),
            d.summary(Process::Recorder),
            d.misses(),
            d.layout(),
            d.controller_log(),
            d.lock(),
            d.peers_joined(),
            d.hgrm("plant_physics"),
            d.hlog("plant_physics"),
        ];
        let names: Vec<_> = files.iter().map(|p| p.to_str().unwrap()).collect();
        assert_eq!(
            names,
            [
                "/o/run.mcap",
                "/o/run.unfinished.mcap",
                "/o/plant-summary.json",
                "/o/controller-summary.json",
                "/o/recorder-summary.json",
                "/o/misses.json",
                "/o/layout.json",
                "/o/controller.log",
                "/o/.npd-run.lock",
                "/o/.peers-joined",
                "/o/latency/plant_physics.hgrm",
                "/o/latency/plant_physics.hlog",
            ]
        );
        assert_eq!(hlog_attachment("x"), "latency/x.hlog");
    }
}
