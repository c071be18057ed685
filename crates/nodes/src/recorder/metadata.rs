//! The run's metadata record, as the recorder writes it: the keys are
//! [`npd_log::format::meta`], so that every reader finds them there.

use std::collections::BTreeMap;

use anyhow::{Context, Result};
use npd_log::format::meta;
use npd_log::write::Timeline;
use npd_model::Config;
use npd_protocol::names;
use npd_protocol::services::RunId;
use npd_protocol::wire;

use crate::args::ProcessArgs;

/// Set by `npd run` to the command line of an external controller; the
/// recorder writes it into the metadata as `controller_command` (and
/// `controller = "external"`).
pub const CONTROLLER_COMMAND_ENV: &str = names::env::CONTROLLER_COMMAND;

/// The run's metadata record: the config and how the run was made.
pub(super) fn run_metadata(
    args: &ProcessArgs,
    cfg: &Config,
    run: &RunId,
    timeline: Timeline,
) -> Result<BTreeMap<String, String>> {
    let config_text = std::fs::read_to_string(&args.config)
        .with_context(|| format!("reading {}", args.config.display()))?;
    let entries: [(&str, String); 15] = [
        (meta::CONFIG, config_text),
        // Absolute: a URDF arm's file is found from it wherever the log is read.
        (
            meta::CONFIG_PATH,
            std::path::absolute(&args.config)
                .unwrap_or_else(|_| args.config.clone())
                .display()
                .to_string(),
        ),
        (meta::MODE, cfg.runtime.mode.name().into()),
        (meta::LOG_TIME, timeline.name().into()),
        (meta::WAKE, cfg.runtime.wake.name().into()),
        (meta::DURATION_S, format!("{}", cfg.loop_.duration_s)),
        (meta::RATE_HZ, format!("{}", cfg.loop_.rate_hz)),
        (meta::STEPS, cfg.loop_.steps().to_string()),
        (meta::CONTROLLER, cfg.controller.law.kind().into()),
        (meta::RUN_ID, run.to_string()),
        (meta::HOST, hostname()),
        (meta::PROGRAM, "npd-rt".into()),
        (meta::VERSION, env!("CARGO_PKG_VERSION").into()),
        (meta::PROTOCOL_VERSION, wire::PROTOCOL_VERSION.to_string()),
        (meta::LOG_FORMAT, npd_log::format::LOG_FORMAT.into()),
    ];
    let mut metadata: BTreeMap<String, String> = entries
        .into_iter()
        .map(|(k, v)| (k.to_owned(), v))
        .collect();
    if let Ok(cmd) = std::env::var(CONTROLLER_COMMAND_ENV) {
        metadata.insert(meta::CONTROLLER_COMMAND.into(), cmd);
        metadata.insert(meta::CONTROLLER.into(), "external".into());
    }
    Ok(metadata)
}

fn hostname() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: buf is writable for its length; gethostname NUL-terminates or truncates.
    let r = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) };
    if r != 0 {
        return "unknown".into();
    }
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    String::from_utf8_lossy(&buf[..end]).into_owned()
}
