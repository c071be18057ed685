//! Bring your own control law: implement [`ControlLaw::compute`] and get the
//! whole controller process of protocol v2 (docs/protocol.md) around it,
//! the same one npd's NPD and PD run in: real-time setup (SCHED_FIFO, CPU
//! pinning, locked memory), the configured wake-up mechanism, the state
//! latency and compute-time histograms, the end-of-run summary, and the
//! plant's faults (a silent plant, signals).
//!
//! ```no_run
//! use npd_control::{ControlLaw, ControlOutput};
//! use npd_nodes::control::main_with;
//!
//! /// Zero torque on every joint; logs e = −q.
//! struct Limp;
//! impl ControlLaw for Limp {
//!     fn compute(&mut self, _t: f64, q: &[f64], _dq: &[f64]) -> ControlOutput {
//!         let mut out = ControlOutput::zeros(q.len());
//!         out.e = out.e.map(|_| 0.0);
//!         for (e, q) in out.e.iter_mut().zip(q) {
//!             *e = -q;
//!         }
//!         out
//!     }
//! }
//!
//! fn main() -> std::process::ExitCode {
//!     main_with("limp", |_cfg, _chain| Ok(Limp))
//! }
//! ```
//!
//! Such a binary runs under `npd run CONFIG --controller-cmd PATH` (it then
//! reads the run from `NPD_*` in its environment) or by hand with the
//! arguments of `npd controller` (`CONFIG --run-id ID --out DIR ...`).

use std::path::PathBuf;

use npd_control::ControlLaw;
use npd_model::Config;
use npd_protocol::names::env;

use crate::args::{ArgsError, ProcessArgs};
use crate::shell::exit_code;

/// The process arguments from the environment `npd run --controller-cmd`
/// gives (`NPD_CONFIG`, `NPD_RUN_ID`, `NPD_OUT`, `NPD_MODE`, `NPD_RATE_HZ`,
/// `NPD_DURATION_S`, `NPD_WAKE`), or `None` outside such a run (no
/// `NPD_CONFIG` or `NPD_RUN_ID`). A variable that is set but is not what it
/// must be (`NPD_RATE_HZ=1kHz`, `NPD_MODE=fast`) is an error that names it
/// and its value, never silently the config's value.
pub fn args_from_env() -> Result<Option<ProcessArgs>, ArgsError> {
    args_from(|k| std::env::var(k).ok())
}

fn args_from(get: impl Fn(&str) -> Option<String>) -> Result<Option<ProcessArgs>, ArgsError> {
    let var = |k: &str| get(k).filter(|v| !v.is_empty());
    let bad = |var: &str, value: String, expected| ArgsError::Environment {
        var: var.to_owned(),
        value,
        expected,
    };
    let number = |k: &str, expected| -> Result<Option<f64>, ArgsError> {
        var(k)
            .map(|v| v.trim().parse::<f64>().map_err(|_| bad(k, v, expected)))
            .transpose()
    };
    fn one_of<T: clap::ValueEnum>(
        v: Option<String>,
        bad: impl Fn(String) -> ArgsError,
    ) -> Result<Option<T>, ArgsError> {
        v.map(|v| crate::args::parse_value(&v).ok_or_else(|| bad(v)))
            .transpose()
    }
    let (Some(config), Some(run_id)) = (var(env::CONFIG), var(env::RUN_ID)) else {
        return Ok(None);
    };
    Ok(Some(ProcessArgs {
        config: PathBuf::from(config),
        run_id,
        mode: one_of(var(env::MODE), |v| {
            bad(env::MODE, v, "expected realtime or lockstep")
        })?,
        duration: number(env::DURATION_S, "expected a duration in seconds")?,
        wake: one_of(var(env::WAKE), |v| {
            bad(env::WAKE, v, "expected event, spin or spin-then-block")
        })?,
        rate: number(env::RATE_HZ, "expected a rate in Hz")?,
        out: PathBuf::from(var(env::OUT).unwrap_or_else(|| "out/manual".into())),
        // `npd run` refused a config with `[fault_injection]` already,
        // unless it was allowed.
        allow_fault_injection: var(env::ALLOW_FAULT_INJECTION).is_some(),
    }))
}

/// `main` of a controller binary around the law that `make` builds from the
/// run's validated config and, for a URDF arm, its chain (`None` for the
/// paper's arm; a law compensates gravity with it through
/// `npd_control::GravityModel::of_config`): arguments from the environment of `npd run
/// --controller-cmd` when there are no command-line arguments, else from the
/// command line as for `npd controller`. Errors are one line; exit status 0
/// success, 1 failure at run time, 2 bad input.
pub fn main_with<L: ControlLaw>(
    name: &str,
    make: impl FnOnce(&Config, Option<npd_robot::Chain>) -> anyhow::Result<L>,
) -> std::process::ExitCode {
    use clap::Parser;
    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: ProcessArgs,
    }
    // Arguments on the command line win; the environment is read (and a
    // bad value in it refused) only without them.
    let from_env = if std::env::args_os().len() == 1 {
        match args_from_env() {
            Ok(a) => a,
            Err(e) => return exit_code(name, Err(e.into())),
        }
    } else {
        None
    };
    let args = match from_env {
        Some(a) => a,
        None => Cli::parse().args,
    };
    exit_code(name, crate::controller::run_with(&args, make).map(|_| ()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(vars: &[(&str, &str)]) -> Result<Option<ProcessArgs>, ArgsError> {
        let vars: Vec<(String, String)> = vars
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        args_from(move |k| vars.iter().find(|(n, _)| n == k).map(|(_, v)| v.clone()))
    }

    const RUN: [(&str, &str); 2] = [("NPD_CONFIG", "/c.toml"), ("NPD_RUN_ID", "r1")];

    #[test]
    fn a_good_environment_gives_its_values() {
        let mut vars = RUN.to_vec();
        vars.extend([
            ("NPD_RATE_HZ", "500"),
            ("NPD_DURATION_S", "0.25"),
            ("NPD_MODE", "lockstep"),
            ("NPD_WAKE", "spin"),
            ("NPD_OUT", "/o"),
        ]);
        let a = env(&vars).unwrap().unwrap();
        assert_eq!(a.rate, Some(500.0));
        assert_eq!(a.duration, Some(0.25));
        assert_eq!(a.mode, Some(npd_model::config::Mode::Lockstep));
        assert_eq!(a.wake, Some(npd_model::config::RawWake::Spin));
        assert_eq!(a.out, PathBuf::from("/o"));
        assert_eq!(
            (a.config, a.run_id),
            (PathBuf::from("/c.toml"), "r1".into())
        );
        // Unset or empty: the config's own values.
        let a = env(&[RUN[0], RUN[1], ("NPD_RATE_HZ", "")])
            .unwrap()
            .unwrap();
        assert_eq!((a.rate, a.duration, a.mode), (None, None, None));
        // Outside a run: nothing.
        assert!(env(&[("NPD_RATE_HZ", "500")]).unwrap().is_none());
    }

    #[test]
    fn an_unparsable_value_is_refused_naming_the_variable_and_the_value() {
        for (var, value, says) in [
            (
                "NPD_RATE_HZ",
                "1kHz",
                "NPD_RATE_HZ=\"1kHz\": expected a rate in Hz",
            ),
            (
                "NPD_DURATION_S",
                "two",
                "NPD_DURATION_S=\"two\": expected a duration in seconds",
            ),
            (
                "NPD_MODE",
                "fast",
                "NPD_MODE=\"fast\": expected realtime or lockstep",
            ),
            (
                "NPD_WAKE",
                "poll",
                "NPD_WAKE=\"poll\": expected event, spin or spin-then-block",
            ),
        ] {
            let mut vars = RUN.to_vec();
            vars.push((var, value));
            let e = env(&vars).unwrap_err();
            assert!(matches!(e, ArgsError::Environment { .. }), "{e:?}");
            assert_eq!(e.to_string(), says);
        }
    }
}
