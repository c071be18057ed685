//! One module per `npd` subcommand: each turns validated arguments into work
//! and output. Errors go up as `anyhow` chains; `main` maps them to exit codes.

pub mod bench;
pub mod campaign;
pub mod info;
pub mod progress;
pub mod recover;
pub mod replay;
pub mod report;
pub mod reproduce;
pub mod run;
pub mod sim;
pub mod tune;

use std::path::Path;

use anyhow::{Context, Result};
use npd_common::Config;

/// Loads and validates a config; a [`npd_common::ConfigError`] stays at the
/// root of the chain, so `main` can give it exit status 2.
pub fn load_config(path: &Path) -> Result<Config> {
    Ok(Config::load(path)?)
}

/// Fails with exit status 2 for `[controller] kind = "external"`, for the
/// commands that run the built-in laws in-process.
pub fn require_builtin_law(cfg: &Config, path: &Path, command: &str) -> Result<()> {
    if cfg.controller.law.is_external() {
        return Err(npd_common::ConfigError::Invalid {
            path: path.to_owned(),
            field: "controller.kind".into(),
            message: format!(
                "\"external\" names a program of yours, which {command} cannot run (only `npd run` starts it)"
            ),
        }
        .into());
    }
    Ok(())
}

/// Creates `dir` (and parents), naming it on failure.
pub fn create_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create output directory {}", dir.display()))
}

/// Reads a log of `npd run` and the config it ran, failing with one line
/// when the file is not such a log.
pub fn open_log(path: &Path) -> Result<(npd_recorder::log::RunLog, Config)> {
    let log = npd_recorder::log::read_log(path)?;
    log.require_loop_topics(path)?;
    let cfg = log.config(path)?;
    let cfg = match log
        .metadata
        .get("duration_s")
        .and_then(|d| d.parse::<f64>().ok())
    {
        Some(d) => cfg.with_duration(d, &path.display().to_string())?,
        None => cfg,
    };
    Ok((log, cfg))
}

/// "finished" or a sentence on how much of an unfinished log was recovered.
pub fn recovery_note(log: &npd_recorder::log::RunLog) -> Option<String> {
    if let Some(r) = &log.recovery {
        let get = |k: &str| r.get(k).map_or("?", String::as_str);
        let skipped = get("skipped");
        return Some(format!(
            "rebuilt by npd recover from {} (its recorder stopped without closing it): {} steps in {} complete chunks{}",
            get("source"),
            log.states.len(),
            get("chunks"),
            if skipped.is_empty() {
                String::new()
            } else {
                format!("; DAMAGED parts skipped: {skipped}")
            }
        ));
    }
    (!log.finished).then(|| {
        format!(
            "the log is unfinished (its recorder stopped without closing it): recovered {} steps up to the last complete chunk",
            log.states.len()
        )
    })
}
