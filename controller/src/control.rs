//! Bring your own control law: implement [`ControlLaw::compute`] and get the
//! whole controller process of protocol v1 (docs/protocol.md) around it,
//! the same one npd's NPD and PD run in: real-time setup (SCHED_FIFO, CPU
//! pinning, locked memory), the configured wake-up mechanism, the state
//! latency and compute-time histograms, the end-of-run summary, and the
//! plant's faults (a silent plant, signals).
//!
//! ```no_run
//! use nalgebra::Vector2;
//! use npd_controller::ControlOutput;
//! use npd_controller::control::{ControlLaw, main_with};
//!
//! struct Hold;
//! impl ControlLaw for Hold {
//!     fn compute(&mut self, _t: f64, q: &Vector2<f64>, _dq: &Vector2<f64>) -> ControlOutput<2> {
//!         ControlOutput { tau_cmd: Vector2::zeros(), kp: Vector2::zeros(), kd: Vector2::zeros(), e: -q }
//!     }
//! }
//!
//! fn main() -> std::process::ExitCode {
//!     main_with("hold", |_cfg| Ok(Hold))
//! }
//! ```
//!
//! Such a binary runs under `npd run CONFIG --controller-cmd PATH` (it then
//! reads the run from `NPD_*` in its environment) or by hand with the
//! arguments of `npd controller` (`CONFIG --run-id ID --out DIR ...`).

use std::path::PathBuf;

use nalgebra::Vector2;
use npd_common::Config;
use npd_common::config::JOINTS;
use npd_ipc::args::ProcessArgs;

use crate::laws::{ControlOutput, Controller};

/// A control law: one torque per measured state. Called once per control
/// period on the loop's hot path, so it must not block, and should not
/// allocate.
pub trait ControlLaw {
    /// The torque command (before saturation) for state (q, q̇) at simulated
    /// time `t` (s); `kp`, `kd` and `e` of the output are only logged.
    fn compute(&mut self, t: f64, q: &Vector2<f64>, dq: &Vector2<f64>) -> ControlOutput<JOINTS>;

    /// Name in the controller's summary.
    fn name(&self) -> &str {
        "custom"
    }
}

impl ControlLaw for Controller {
    fn compute(&mut self, _t: f64, q: &Vector2<f64>, dq: &Vector2<f64>) -> ControlOutput<JOINTS> {
        Controller::compute(self, q, dq)
    }

    fn name(&self) -> &str {
        match self.law() {
            crate::BuiltinLaw::Npd(_) => "npd",
            crate::BuiltinLaw::Pd(_) => "pd",
        }
    }
}

/// The process arguments from the environment `npd run --controller-cmd`
/// gives (`NPD_CONFIG`, `NPD_RUN_ID`, `NPD_OUT`, `NPD_MODE`, `NPD_RATE_HZ`,
/// `NPD_DURATION_S`, `NPD_WAKE`), or `None` outside such a run.
pub fn args_from_env() -> Option<ProcessArgs> {
    let var = |k: &str| std::env::var(k).ok().filter(|v| !v.is_empty());
    Some(ProcessArgs {
        config: PathBuf::from(var("NPD_CONFIG")?),
        run_id: var("NPD_RUN_ID")?,
        mode: var("NPD_MODE"),
        duration: var("NPD_DURATION_S").and_then(|d| d.parse().ok()),
        wake: var("NPD_WAKE"),
        rate: var("NPD_RATE_HZ").and_then(|r| r.parse().ok()),
        out: PathBuf::from(var("NPD_OUT").unwrap_or_else(|| "out/manual".into())),
        // `npd run` refused a config with `[fault_injection]` already,
        // unless it was allowed.
        allow_fault_injection: var("NPD_ALLOW_FAULT_INJECTION").is_some(),
    })
}

/// `main` of a controller binary around the law that `make` builds from the
/// run's validated config: arguments from the environment of `npd run
/// --controller-cmd` when there are no command-line arguments, else from the
/// command line as for `npd controller`. Errors are one line; exit status 0
/// success, 1 failure at run time, 2 bad input.
pub fn main_with<L: ControlLaw>(
    name: &str,
    make: impl FnOnce(&Config) -> anyhow::Result<L>,
) -> std::process::ExitCode {
    use clap::Parser;
    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: ProcessArgs,
    }
    let args = match args_from_env() {
        Some(a) if std::env::args_os().len() == 1 => a,
        _ => Cli::parse().args,
    };
    npd_ipc::exit_code(name, crate::process::run_with(&args, make).map(|_| ()))
}
