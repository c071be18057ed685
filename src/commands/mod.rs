//! One module per `npd` subcommand: each turns validated arguments into work
//! and output. Errors go up as `anyhow` chains; `main` maps them to exit codes.

pub mod reproduce;
pub mod run;
pub mod sim;

use std::path::Path;

use anyhow::{Context, Result};
use npd_common::Config;

/// Loads and validates a config; a [`npd_common::ConfigError`] stays at the
/// root of the chain, so `main` can give it exit status 2.
pub fn load_config(path: &Path) -> Result<Config> {
    Ok(Config::load(path)?)
}

/// Creates `dir` (and parents), naming it on failure.
pub fn create_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create output directory {}", dir.display()))
}
