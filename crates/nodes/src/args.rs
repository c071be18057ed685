//! Command-line arguments shared by the plant, controller and recorder
//! processes, so `npd run` and a user at three terminals start them alike.

use std::path::PathBuf;

use npd_model::Config;
use npd_model::config::{Mode, RawWake};

use npd_protocol::services::{RunId, ServiceError};

/// Arguments of every loop process.
#[derive(Debug, Clone, clap::Args)]
pub struct ProcessArgs {
    /// Experiment config (TOML), the same file for all three processes.
    pub config: PathBuf,
    /// Run id: processes with the same id form one loop (`npd run` makes a fresh one).
    #[arg(long, default_value = "manual")]
    pub run_id: String,
    /// Override `[runtime] mode`.
    #[arg(long, value_enum)]
    pub mode: Option<Mode>,
    /// Override `[loop] duration_s`, seconds.
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Override `[runtime] wake`.
    #[arg(long, value_enum)]
    pub wake: Option<RawWake>,
    /// Override `[loop] rate_hz`.
    #[arg(long, value_name = "HZ")]
    pub rate: Option<f64>,
    /// Directory for the log, histograms and summaries.
    #[arg(long, value_name = "DIR", default_value = "out/manual")]
    pub out: PathBuf,
    /// Honour the config's `[fault_injection]` (the controller then sends
    /// bad torques on purpose); without it such a config is refused.
    #[arg(long)]
    pub allow_fault_injection: bool,
}

/// Why the arguments could not be turned into settings.
#[derive(Debug, thiserror::Error)]
pub enum ArgsError {
    /// Bad config file or override.
    #[error(transparent)]
    Config(#[from] npd_model::ConfigError),
    /// Bad run id.
    #[error(transparent)]
    Run(#[from] ServiceError),
    /// A config asks for fault injection without `--allow-fault-injection`.
    #[error(
        "{0}: [fault_injection] makes the controller send bad torques on purpose; pass --allow-fault-injection to run it"
    )]
    FaultInjectionRefused(String),
    /// A variable of the environment (`NPD_RATE_HZ`, `NPD_DURATION_S`, …) is
    /// set but is not what it must be.
    #[error("{var}={value:?}: {expected}")]
    Environment {
        /// The variable.
        var: String,
        /// Its value.
        value: String,
        /// What it must be.
        expected: &'static str,
    },
}

impl ProcessArgs {
    /// The validated config with the command-line overrides applied.
    pub fn settings(&self) -> Result<(Config, RunId), ArgsError> {
        let mut cfg = Config::load(&self.config)?;
        if cfg.fault_injection.is_some() && !self.allow_fault_injection {
            return Err(ArgsError::FaultInjectionRefused(
                self.config.display().to_string(),
            ));
        }
        if let Some(r) = self.rate {
            cfg = cfg.with_rate(r, "--rate")?;
        }
        if let Some(d) = self.duration {
            cfg = cfg.with_duration(d, "--duration")?;
        }
        if let Some(w) = self.wake {
            cfg.runtime.wake = cfg.runtime.wake.overridden_by(w);
        }
        if let Some(m) = self.mode {
            cfg.runtime.mode = m;
        }
        Ok((cfg, RunId::new(&self.run_id)?))
    }

    /// The arguments as a command line, for spawning a process.
    pub fn to_args(&self) -> Vec<String> {
        let mut v = vec![
            self.config.display().to_string(),
            "--run-id".into(),
            self.run_id.clone(),
            "--out".into(),
            self.out.display().to_string(),
        ];
        if let Some(m) = self.mode {
            v.extend(["--mode".into(), m.name().into()]);
        }
        if let Some(d) = self.duration {
            v.extend(["--duration".into(), format!("{d}")]);
        }
        if let Some(w) = self.wake {
            v.extend(["--wake".into(), value_name(w)]);
        }
        if let Some(r) = self.rate {
            v.extend(["--rate".into(), format!("{r}")]);
        }
        if self.allow_fault_injection {
            v.push("--allow-fault-injection".into());
        }
        v
    }
}

/// The command-line spelling of a value of a closed set.
pub fn value_name<T: clap::ValueEnum>(v: T) -> String {
    v.to_possible_value()
        .expect("no value is skipped")
        .get_name()
        .to_owned()
}

/// The value of a closed set spelled `s` as on the command line, if any.
pub fn parse_value<T: clap::ValueEnum>(s: &str) -> Option<T> {
    T::from_str(s, false).ok()
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::ValueEnum;

    #[test]
    fn closed_sets_are_spelled_as_in_configs() {
        for m in Mode::value_variants() {
            assert_eq!(value_name(*m), m.name());
            assert_eq!(parse_value::<Mode>(m.name()), Some(*m));
        }
        let names: Vec<String> = RawWake::value_variants()
            .iter()
            .map(|w| value_name(*w))
            .collect();
        assert_eq!(names, ["event", "spin", "spin-then-block"]);
        assert_eq!(parse_value::<RawWake>("poll"), None);
    }

    #[test]
    fn overrides_go_to_the_child_as_written() {
        let a = ProcessArgs {
            config: "c.toml".into(),
            run_id: "r".into(),
            mode: Some(Mode::Lockstep),
            duration: None,
            wake: Some(RawWake::SpinThenBlock),
            rate: None,
            out: "o".into(),
            allow_fault_injection: false,
        };
        let v = a.to_args();
        assert!(v.windows(2).any(|w| w == ["--mode", "lockstep"]), "{v:?}");
        assert!(
            v.windows(2).any(|w| w == ["--wake", "spin-then-block"]),
            "{v:?}"
        );
    }
}
