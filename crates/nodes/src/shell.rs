//! The frame of a loop process binary: arguments, quiet iceoryx2 logging,
//! the signal latch, the run's files removed by the last one out, and the
//! error chain printed as one line with its documented exit status.

use npd_protocol::RunId;
use npd_protocol::names::exit;
use npd_protocol::services;
use npd_realtime::StopSignal;

use crate::args;

/// `main` of a loop process binary: parses [`args::ProcessArgs`], runs `body`,
/// prints an error chain as one line and maps it to the exit status
/// (0 success, 1 failure at run time, 2 bad input).
pub fn process_main(
    name: &str,
    body: impl FnOnce(&args::ProcessArgs) -> anyhow::Result<()>,
) -> std::process::ExitCode {
    use clap::Parser;
    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: args::ProcessArgs,
    }
    let cli = Cli::parse();
    exit_code(name, body(&cli.args))
}

/// Prints `result`'s error, if any, and gives the documented exit status.
pub fn exit_code(name: &str, result: anyhow::Result<()>) -> std::process::ExitCode {
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{name}: error: {}", one_line(&e));
            std::process::ExitCode::from(failure_status(&e))
        }
    }
}

/// An error and its causes as one line, `outer: cause: cause`, without a
/// cause that the message before it already spells (a library error whose
/// message ends in its source's would print it twice, as in "failed to
/// fill whole buffer: failed to fill whole buffer").
pub fn one_line(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if line.contains(&text) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    line
}

/// The error of a state from another arm's plant, for the controller and
/// the recorder: bad input (exit 2), the processes' configs disagree.
pub fn other_arm(config: &std::path::Path, dof: u32, n: usize) -> anyhow::Error {
    npd_model::ConfigError::Invalid {
        path: config.to_owned(),
        field: "robot".into(),
        message: format!(
            "the plant publishes states of {dof} joints; this config's arm has {n} (start every process of a run with the same config)"
        ),
    }
    .into()
}

/// The exit status of an error: bad input (a [`npd_model::ConfigError`] or
/// an [`args::ArgsError`] anywhere in its chain) or a failure at run time.
pub fn failure_status(e: &anyhow::Error) -> u8 {
    let bad_input = e.chain().any(|c| {
        c.is::<npd_model::ConfigError>()
            || c.is::<args::ArgsError>()
            || c.is::<npd_robot::UrdfFileError>()
    });
    if bad_input {
        exit::BAD_INPUT
    } else {
        exit::FAILURE
    }
}

/// Sets iceoryx2's log level so that only its errors reach the terminal.
pub fn quiet_iceoryx() {
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
}

/// The frame every loop process runs in: validated settings, quiet
/// iceoryx2 logging, the SIGINT/SIGTERM latch, then `body`, and afterwards
/// (whatever `body` returned) the run's files removed if this process was
/// the last one out.
pub fn run_process<T>(
    args: &args::ProcessArgs,
    body: impl FnOnce(npd_model::Config, &RunId, &StopSignal) -> anyhow::Result<T>,
) -> anyhow::Result<T> {
    use anyhow::Context as _;
    let (cfg, run) = args.settings()?;
    quiet_iceoryx();
    let stop = StopSignal::install().context("installing signal handlers")?;
    let result = body(cfg, &run, &stop);
    services::leave_run(&run);
    result
}

#[cfg(test)]
mod tests {
    use super::one_line;

    #[derive(Debug, thiserror::Error)]
    #[error("run.mcap: {source}")]
    struct WithSource {
        source: std::io::Error,
    }

    #[test]
    fn an_error_chain_is_one_line_and_says_each_cause_once() {
        let io = std::io::Error::new(std::io::ErrorKind::UnexpectedEof, "failed to fill");
        let e = anyhow::Error::new(WithSource { source: io }).context("cannot read the log");
        assert_eq!(
            one_line(&e),
            "cannot read the log: run.mcap: failed to fill"
        );
        let e = anyhow::anyhow!("inner").context("outer");
        assert_eq!(one_line(&e), "outer: inner");
    }
}
