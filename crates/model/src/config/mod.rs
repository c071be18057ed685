//! Typed, validated experiment configuration.
//!
//! A TOML file is first parsed into the `Raw*` structs, which mirror the file
//! one to one and reject unknown fields, and then validated into [`Config`],
//! whose fields are fixed-size and known to be physically meaningful. Nothing
//! downstream ever sees an unvalidated number. Validation is written as
//! positive containment checks (`v.is_finite() && v > 0.0`), so NaN fails.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

pub use crate::joints::{JointVec, MAX_JOINTS};

/// Number of joints of the paper's arm (section 4, Fig. 3).
pub const JOINTS: usize = 2;

/// Why a configuration could not be loaded. Every message names the file
/// and, where there is one, the field and the offending value.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{path}: cannot read config: {source}")]
    Read {
        /// File that was asked for.
        path: PathBuf,
        /// Underlying I/O error.
        source: std::io::Error,
    },
    /// The file is not TOML, or does not have the expected shape.
    #[error("{path}: {message}")]
    Parse {
        /// File that was parsed.
        path: PathBuf,
        /// One-line description, with the line number where known.
        message: String,
    },
    /// A field has a value that makes no physical sense.
    #[error("{path}: {field}: {message}")]
    Invalid {
        /// File that was validated (`<inline>` for configs built in code).
        path: PathBuf,
        /// Dotted path of the field, e.g. `robot.masses_kg[1]`.
        field: String,
        /// What is wrong, with the value.
        message: String,
    },
}

mod raw;
#[cfg(test)]
mod tests;
mod validate;

pub use raw::*;

/// Validated parameters of a point-mass two-link arm (the part of the plant
/// that M, C and G depend on).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ArmParams {
    /// m1, m2 in kg, > 0.
    pub masses_kg: [f64; JOINTS],
    /// l1, l2 in m, > 0.
    pub lengths_m: [f64; JOINTS],
    /// g in m/s², ≥ 0.
    pub gravity_mps2: f64,
}

/// Which rigid body the plant is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum ArmModel {
    /// The paper's point-mass two-link arm, closed form (section 4).
    Paper(ArmParams),
    /// A serial arm from `[robot] urdf`: its chain is loaded by
    /// [`robot_chain`] (this type is `Copy`, a chain is not).
    Urdf {
        /// Joints of the chain.
        dof: usize,
        /// g, m/s².
        gravity_mps2: f64,
    },
}

impl ArmModel {
    /// The paper's arm, if this is it.
    pub fn paper(&self) -> Option<&ArmParams> {
        match self {
            ArmModel::Paper(a) => Some(a),
            ArmModel::Urdf { .. } => None,
        }
    }
}

/// Validated `[robot]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Robot {
    /// Rigid-body model.
    pub arm: ArmModel,
    /// τ_max per joint, > 0.
    pub torque_limits_nm: JointVec,
    /// Viscous friction, ≥ 0.
    pub viscous_friction: JointVec,
    /// Coulomb friction, ≥ 0.
    pub coulomb_friction_nm: JointVec,
    /// Disturbance amplitudes, finite (sign allowed).
    pub disturbance_amplitude_nm: JointVec,
    /// Per joint, a factor > 0 on the mass and rotational inertia of the
    /// body it moves, in the plant only: the controller's model of G(q)
    /// keeps the file's (a URDF arm; all 1 for the paper's arm, whose
    /// masses are `masses_kg`).
    pub mass_scale: JointVec,
}

/// Validated control law and gains.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum ControlLawConfig {
    /// NPD, eq. (6).
    Npd {
        /// a_p ≥ 0.
        ap: JointVec,
        /// b_p ≥ 0.
        bp: JointVec,
        /// a_d ≥ 0.
        ad: JointVec,
        /// ε > 0.
        epsilon: f64,
    },
    /// PD, eqs. (9)-(10).
    Pd {
        /// k_p ≥ 0.
        kp: JointVec,
        /// k_d ≥ 0.
        kd: JointVec,
    },
    /// A program of the user's (`[controller] kind = "external"`); its
    /// command line is in [`external_command`], since this type is `Copy`.
    External,
}

impl ControlLawConfig {
    /// `"npd"`, `"pd"` or `"external"`, as in the file.
    pub fn kind(&self) -> &'static str {
        match self {
            ControlLawConfig::Npd { .. } => "npd",
            ControlLawConfig::Pd { .. } => "pd",
            ControlLawConfig::External => "external",
        }
    }

    /// True for `kind = "external"`: no built-in law to run.
    pub fn is_external(&self) -> bool {
        matches!(self, ControlLawConfig::External)
    }
}

/// The validated `command` of `[controller] kind = "external"` in the file
/// at `path`, or `None` for a built-in law.
pub fn external_command(path: &Path) -> Result<Option<Vec<String>>, ConfigError> {
    let raw = read_raw(path)?;
    raw.validate(path)?;
    Ok(match raw.controller {
        RawController::External(e) => Some(e.command),
        _ => None,
    })
}

/// Validated `[controller]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ControllerConfig {
    /// Law and gains.
    pub law: ControlLawConfig,
    /// The controller's model of the arm for G(q) compensation (for a URDF
    /// arm, the same URDF).
    pub gravity_model: ArmModel,
}

/// Validated `[loop]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LoopConfig {
    /// Control rate in Hz, > 0.
    pub rate_hz: f64,
    /// Run length in s, > 0.
    pub duration_s: f64,
    /// RK4 substeps per period, ≥ 1.
    pub integrator_substeps: u32,
}

impl LoopConfig {
    /// Control period in s.
    pub fn period_s(&self) -> f64 {
        1.0 / self.rate_hz
    }

    /// Number of control steps in the run: one state sample and one torque
    /// each, the first at t = 0.
    pub fn steps(&self) -> u64 {
        // Rounded, so that 2.0 s at 1000 Hz is 2000 steps despite binary fractions.
        (self.duration_s * self.rate_hz).round().max(1.0) as u64
    }

    /// Simulated time of step `k`, computed from `k` rather than accumulated,
    /// so every process agrees on it bit for bit.
    pub fn time_of_step(&self, k: u64) -> f64 {
        k as f64 / self.rate_hz
    }
}

/// Validated wake-up mechanism.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum WakeMechanism {
    /// Block on an iceoryx2 event for every message.
    Event,
    /// Spin on the subscriber (one core busy).
    Spin,
    /// Spin for `spin_us` µs, then block on the event.
    SpinThenBlock {
        /// Spin budget, µs.
        spin_us: u64,
    },
}

impl WakeMechanism {
    /// As written in configs.
    pub fn name(self) -> &'static str {
        match self {
            WakeMechanism::Event => "event",
            WakeMechanism::Spin => "spin",
            WakeMechanism::SpinThenBlock { .. } => "spin-then-block",
        }
    }

    /// `w` in place of this mechanism (`--wake`), keeping this one's spin
    /// budget when it spins already, else 50 µs.
    pub fn overridden_by(self, w: RawWake) -> WakeMechanism {
        match w {
            RawWake::Event => WakeMechanism::Event,
            RawWake::Spin => WakeMechanism::Spin,
            RawWake::SpinThenBlock => WakeMechanism::SpinThenBlock {
                spin_us: match self {
                    WakeMechanism::SpinThenBlock { spin_us } => spin_us,
                    WakeMechanism::Event | WakeMechanism::Spin => 50,
                },
            },
        }
    }
}

/// Validated `[runtime]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RuntimeConfig {
    /// Loop mode.
    pub mode: Mode,
    /// Wake-up mechanism.
    pub wake: WakeMechanism,
    /// Torque deadline as a fraction of the period, in (0, 1).
    pub torque_deadline_fraction: f64,
    /// SCHED_FIFO priority, `None` = stay SCHED_OTHER.
    pub fifo_priority: Option<u8>,
    /// CPU of the plant's loop thread.
    pub plant_cpu: Option<usize>,
    /// CPU of the controller (npd's loop thread, or an external program).
    pub controller_cpu: Option<usize>,
    /// SCHED_FIFO priority of an external controller, `None` = SCHED_OTHER.
    pub external_fifo_priority: Option<u8>,
    /// mlockall.
    pub lock_memory: bool,
    /// Hold `/dev/cpu_dma_latency` at 0.
    pub cpu_latency_zero: bool,
    /// Peer silence taken as gone, ms.
    pub liveness_timeout_ms: u64,
    /// Start-up wait, ms.
    pub startup_timeout_ms: u64,
    /// Torques beyond this multiple of the limit are rejected, > 1.
    pub absurd_torque_multiple: f64,
    /// Consecutive misses that mean "controller lost", ≥ 1.
    pub watchdog_periods: u32,
    /// Warm-up answers in time before step 0 (realtime), 0 = none.
    pub warmup_answers: u32,
    /// The safe action.
    pub safe_action: SafeActionKind,
    /// Damping of `hold`, ≥ 0.
    pub safe_damping: JointVec,
}

/// A validated experiment: the only form in which configs reach the core.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Config {
    /// The plant.
    pub robot: Robot,
    /// q(0).
    pub initial_q: JointVec,
    /// q̇(0).
    pub initial_dq: JointVec,
    /// q_d.
    pub target_q: JointVec,
    /// The controller.
    pub controller: ControllerConfig,
    /// Loop timing.
    pub loop_: LoopConfig,
    /// How the three-process loop runs.
    pub runtime: RuntimeConfig,
    /// Fault injection (tests only).
    pub fault_injection: Option<FaultInjection>,
}

/// The config file at `path`, parsed but not validated.
fn read_raw(path: &Path) -> Result<RawConfig, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.to_owned(),
        source,
    })?;
    RawConfig::from_toml_str(&text, path)
}

/// The serial chain of `[robot] urdf` in the config file at `path`,
/// read as `[robot]` says (base and tip link, held joints, g), or `None`
/// for the paper's arm. The URDF path is taken from the config file's
/// folder.
pub fn robot_chain(path: &Path) -> Result<Option<npd_robot::Chain>, ConfigError> {
    read_raw(path)?.chain(path)
}

/// The file `[robot] urdf` of the config file at `path` names (taken from
/// the config file's folder) and how its chain is read, or `None` for the
/// paper's arm.
pub fn robot_urdf(path: &Path) -> Result<Option<(PathBuf, npd_robot::ChainSpec)>, ConfigError> {
    read_raw(path)?.urdf(path)
}

/// A run's config from what its log recorded: the TOML `text` and, for a
/// URDF arm, the URDF's own `urdf` text as the run read it, so that neither
/// file need still exist where the run found it. Gives the config and its
/// chain (`None` for the paper's arm); `path` is the config's recorded path.
/// Without `urdf`, a URDF arm's file is read from disk as [`Config::load`]
/// reads it.
pub fn from_recorded(
    text: &str,
    urdf: Option<&str>,
    path: &Path,
) -> Result<(Config, Option<npd_robot::Chain>), ConfigError> {
    let raw = RawConfig::from_toml_str(text, path)?;
    let chain = raw.chain_of(path, urdf)?;
    Ok((raw.validate_on(path, chain.clone())?, chain))
}

impl Config {
    /// Reads, parses and validates a TOML file.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_owned(),
            source,
        })?;
        Config::from_toml_str(&text, path)
    }

    /// Parses and validates TOML text; `path` is used in messages only.
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Config, ConfigError> {
        let raw = RawConfig::from_toml_str(text, path)?;
        raw.validate(path)
    }
}

impl Config {
    /// This config with the loop rate overridden (from `--rate`).
    pub fn with_rate(mut self, rate_hz: f64, source: &str) -> Result<Config, ConfigError> {
        if !(rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= 100_000.0) {
            return Err(ConfigError::Invalid {
                path: PathBuf::from(source),
                field: "rate".into(),
                message: format!("must be between 0 and 100000 Hz, got {rate_hz}"),
            });
        }
        self.loop_.rate_hz = rate_hz;
        let d = self.loop_.duration_s;
        self.with_duration(d, source)
    }

    /// This config with the run length overridden (from `--duration`).
    pub fn with_duration(mut self, duration_s: f64, source: &str) -> Result<Config, ConfigError> {
        let steps = duration_s * self.loop_.rate_hz;
        if !(duration_s.is_finite() && duration_s > 0.0 && (0.5..=1e9).contains(&steps)) {
            return Err(ConfigError::Invalid {
                path: PathBuf::from(source),
                field: "duration".into(),
                message: format!(
                    "must be positive and give 1 to 1e9 steps, got {} s",
                    number(duration_s)
                ),
            });
        }
        self.loop_.duration_s = duration_s;
        Ok(self)
    }
}

/// `x` as an error message shows it: as Rust prints it, or in scientific
/// notation where that would run past 20 characters (1e300, not three
/// hundred digits).
pub fn number(x: f64) -> String {
    let plain = x.to_string();
    match plain.len() > 20 {
        true => format!("{x:e}"),
        false => plain,
    }
}
