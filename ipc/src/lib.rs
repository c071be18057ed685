//! The one place that owns npd-rt's wire types, service names and iceoryx2
//! settings, and the real-time helpers the process shells share (clocks,
//! absolute-deadline sleep, scheduling, wake-up mechanisms, latency
//! histograms).
//!
//! Nothing here runs a control law or a physics step: that is the pure core
//! in `npd-plant` and `npd-controller`.
#![warn(missing_docs)]

pub mod args;
pub mod latency;
pub mod rt;
pub mod services;
pub mod wake;
pub mod wire;

pub use services::{LoopServices, RunId};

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
            eprintln!("{name}: error: {e:#}");
            let bad_input = e
                .chain()
                .any(|c| c.is::<npd_common::ConfigError>() || c.is::<args::ArgsError>());
            std::process::ExitCode::from(if bad_input { 2 } else { 1 })
        }
    }
}

/// Sets iceoryx2's log level so that only its errors reach the terminal.
pub fn quiet_iceoryx() {
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
}

/// SIGINT/SIGTERM latch of a process: set once a signal arrives.
#[derive(Debug, Clone)]
pub struct StopSignal {
    int: std::sync::Arc<std::sync::atomic::AtomicBool>,
    term: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

impl StopSignal {
    /// Installs the handlers (they only set a flag).
    pub fn install() -> std::io::Result<StopSignal> {
        let s = StopSignal {
            int: Default::default(),
            term: Default::default(),
        };
        signal_hook::flag::register(signal_hook::consts::SIGINT, s.int.clone())?;
        signal_hook::flag::register(signal_hook::consts::SIGTERM, s.term.clone())?;
        Ok(s)
    }

    /// True once SIGINT or SIGTERM arrived.
    pub fn raised(&self) -> bool {
        self.signal().is_some()
    }

    /// The signal number that arrived, if any.
    pub fn signal(&self) -> Option<i32> {
        use std::sync::atomic::Ordering::Relaxed;
        if self.int.load(Relaxed) {
            Some(signal_hook::consts::SIGINT)
        } else if self.term.load(Relaxed) {
            Some(signal_hook::consts::SIGTERM)
        } else {
            None
        }
    }
}

/// The frame every loop process runs in: validated settings, quiet
/// iceoryx2 logging, the SIGINT/SIGTERM latch, then `body`, and afterwards
/// (whatever `body` returned) the run's files removed if this process was
/// the last one out.
pub fn run_process<T>(
    args: &args::ProcessArgs,
    body: impl FnOnce(npd_common::Config, &RunId, &StopSignal) -> anyhow::Result<T>,
) -> anyhow::Result<T> {
    use anyhow::Context as _;
    let (cfg, run) = args.settings()?;
    quiet_iceoryx();
    let stop = StopSignal::install().context("installing signal handlers")?;
    let result = body(cfg, &run, &stop);
    services::leave_run(&run);
    result
}
