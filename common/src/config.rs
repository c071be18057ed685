//! Typed, validated experiment configuration.
//!
//! A TOML file is first parsed into the `Raw*` structs, which mirror the file
//! one to one and reject unknown fields, and then validated into [`Config`],
//! whose fields are fixed-size and known to be physically meaningful. Nothing
//! downstream ever sees an unvalidated number. Validation is written as
//! positive containment checks (`v.is_finite() && v > 0.0`), so NaN fails.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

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

/// `[robot]`: the plant of section 4. Masses are point masses at the link ends.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawRobot {
    /// m1, m2 in kg.
    pub masses_kg: Vec<f64>,
    /// l1, l2 in m.
    pub lengths_m: Vec<f64>,
    /// g in m/s².
    pub gravity_mps2: f64,
    /// Actuator limits |τ_j| ≤ τ_j,max in N·m.
    pub torque_limits_nm: Vec<f64>,
    /// Viscous friction coefficients of F(q̇), N·m·s/rad.
    pub viscous_friction: Vec<f64>,
    /// Coulomb friction of F(q̇), N·m.
    pub coulomb_friction_nm: Vec<f64>,
    /// Amplitudes of the disturbance T_d = [A1 cos q1, A2 cos q2], N·m.
    pub disturbance_amplitude_nm: Vec<f64>,
}

/// `[initial]`: the state at t = 0.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawInitial {
    /// q(0) in rad.
    pub q_rad: Vec<f64>,
    /// q̇(0) in rad/s.
    pub dq_radps: Vec<f64>,
}

/// `[target]`: the set point q_d.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawTarget {
    /// q_d in rad.
    pub q_rad: Vec<f64>,
}

/// The controller's own model of G(q); defaults to the plant's parameters.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawGravityModel {
    /// Modelled m1, m2 in kg.
    pub masses_kg: Vec<f64>,
    /// Modelled l1, l2 in m.
    pub lengths_m: Vec<f64>,
    /// Modelled g in m/s².
    pub gravity_mps2: f64,
}

/// `[controller]`: which law and its gains.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum RawController {
    /// NPD, eq. (6).
    Npd {
        /// a_p of eq. (3).
        ap: Vec<f64>,
        /// b_p of eq. (3).
        bp: Vec<f64>,
        /// a_d of eq. (4).
        ad: Vec<f64>,
        /// The constant of eq. (4)'s denominator; the paper uses 0.001.
        #[serde(default = "default_epsilon")]
        epsilon: f64,
        /// Optional model of G(q) used for compensation.
        #[serde(default)]
        gravity_model: Option<RawGravityModel>,
    },
    /// Conventional PD, eqs. (9)-(10).
    Pd {
        /// k_p.
        kp: Vec<f64>,
        /// k_d.
        kd: Vec<f64>,
        /// Optional model of G(q) used for compensation.
        #[serde(default)]
        gravity_model: Option<RawGravityModel>,
    },
    /// A controller program of the user's, speaking protocol v1
    /// (docs/protocol.md); `npd run` starts it.
    External {
        /// Program and arguments, e.g. `["python3", "python/examples/pd_gravity.py"]`;
        /// a relative program path is taken from the working directory.
        command: Vec<String>,
        /// Model of G(q) for the plant's `hold` safe action; defaults to the plant's.
        #[serde(default)]
        gravity_model: Option<RawGravityModel>,
    },
}

fn default_epsilon() -> f64 {
    0.001
}

fn default_substeps() -> u32 {
    10
}

/// `[loop]`: timing of the control loop.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawLoop {
    /// Control rate in Hz (the paper's experiment: 1000).
    pub rate_hz: f64,
    /// Length of the run in s.
    pub duration_s: f64,
    /// RK4 substeps per control period.
    #[serde(default = "default_substeps")]
    pub integrator_substeps: u32,
}

/// Mode of the three-process loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// The plant keeps the period with absolute deadlines; late torques are misses.
    #[default]
    Realtime,
    /// No wall clock: the plant waits for every torque; deterministic.
    Lockstep,
}

impl Mode {
    /// As written in configs and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Realtime => "realtime",
            Mode::Lockstep => "lockstep",
        }
    }
}

/// How a loop process waits for its next message, as written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RawWake {
    /// Block on an iceoryx2 event.
    Event,
    /// Spin on the subscriber.
    Spin,
    /// Spin for `spin_us`, then block on the event.
    SpinThenBlock,
}

/// `[runtime]`: how the three-process loop runs (all optional).
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawRuntime {
    /// `realtime` (default) or `lockstep`.
    #[serde(default)]
    pub mode: Mode,
    /// Wake-up mechanism of plant and controller (default `spin-then-block`).
    #[serde(default = "default_wake")]
    pub wake: RawWake,
    /// Spin budget of `spin-then-block`, µs (default 50).
    #[serde(default = "default_spin_us")]
    pub spin_us: u64,
    /// The torque of step k must arrive by t_k + this fraction of the period (default 0.5).
    #[serde(default = "default_deadline_fraction")]
    pub torque_deadline_fraction: f64,
    /// SCHED_FIFO priority of plant and controller where permitted; 0 = do not ask (default 80).
    #[serde(default = "default_priority")]
    pub fifo_priority: u8,
    /// CPU to pin the plant's loop thread to (default 1; -1 = no pinning).
    #[serde(default = "default_plant_cpu")]
    pub plant_cpu: i64,
    /// CPU of the controller (default 0; -1 = no pinning): npd's controller
    /// pins its loop thread to it, `npd run` pins an external controller's
    /// process to it before the program starts.
    #[serde(default)]
    pub controller_cpu: i64,
    /// SCHED_FIFO priority `npd run` gives an external controller's process
    /// before the program starts; 0 = leave it SCHED_OTHER (default 0).
    #[serde(default)]
    pub external_fifo_priority: u8,
    /// mlockall where permitted (default true).
    #[serde(default = "default_true")]
    pub lock_memory: bool,
    /// Hold `/dev/cpu_dma_latency` at 0 where permitted, keeping CPUs out of deep idle (default true).
    #[serde(default = "default_true")]
    pub cpu_latency_zero: bool,
    /// A peer silent this long is taken as gone, ms (default 1000).
    #[serde(default = "default_liveness_ms")]
    pub liveness_timeout_ms: u64,
    /// How long processes wait for each other at start, ms (default 10000).
    #[serde(default = "default_startup_ms")]
    pub startup_timeout_ms: u64,
    /// The plant rejects a torque beyond this multiple of the actuator limit (default 100).
    #[serde(default = "default_absurd_multiple")]
    pub absurd_torque_multiple: f64,
    /// Consecutive missing torques after which the plant takes the controller as lost (default 3).
    #[serde(default = "default_watchdog")]
    pub watchdog_periods: u32,
    /// Realtime only: before step 0 the controller must answer this many
    /// warm-up states within the torque budget, the last `watchdog_periods`
    /// in a row (default 50; 0 = no warm-up). docs/protocol.md, "Warm-up".
    #[serde(default = "default_warmup_answers")]
    pub warmup_answers: u32,
    /// What the plant applies without a good torque: `hold` (gravity compensation plus damping, default) or `zero`.
    #[serde(default)]
    pub safe_action: SafeActionKind,
    /// Damping of the `hold` action per joint, N·m·s/rad (default [20, 5]).
    #[serde(default = "default_safe_damping")]
    pub safe_damping: Vec<f64>,
}

/// The plant's safe action.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SafeActionKind {
    /// τ = G(q) − D q̇ with the controller's gravity model: the arm holds still.
    #[default]
    Hold,
    /// τ = 0.
    Zero,
}

/// `[fault_injection]`: makes the controller send bad torques, for testing
/// the plant's defences. Absent in normal configs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultInjection {
    /// What to send: `nan`, `inf` or `absurd` (1e6 × the limit).
    pub torque: InjectedTorque,
    /// First step to corrupt.
    pub at_step: u64,
    /// How many consecutive steps.
    #[serde(default = "default_one")]
    pub steps: u64,
    /// The delay of `sleep`, `busy` and `lie`, µs (default 3000).
    #[serde(default = "default_fault_delay_us")]
    pub delay_us: u64,
}

fn default_fault_delay_us() -> u64 {
    3000
}

/// A bad torque to inject.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum InjectedTorque {
    /// NaN on joint 1.
    Nan,
    /// +∞ on joint 2.
    Inf,
    /// 1e6 × the limit on joint 1.
    Absurd,
    /// A finite torque answering a state not yet published (seq + 1).
    #[serde(rename = "future_seq")]
    FutureSeq,
    /// The answer carries the previous state's seq (seq − 1).
    #[serde(rename = "stale_seq")]
    StaleSeq,
    /// Each answer is sent 16 times.
    Duplicate,
    /// The controller sleeps `delay_us` in its own code before answering.
    Sleep,
    /// The controller computes (spins) for `delay_us` before answering.
    Busy,
    /// It sleeps `delay_us`, and its answer claims the state reached it
    /// then and took no time to compute (a lie that blames the delivery).
    Lie,
    /// It stops answering, its process and node alive.
    Silent,
}

fn default_one() -> u64 {
    1
}
fn default_watchdog() -> u32 {
    3
}
fn default_warmup_answers() -> u32 {
    50
}
fn default_safe_damping() -> Vec<f64> {
    vec![20.0, 5.0]
}

fn default_wake() -> RawWake {
    RawWake::SpinThenBlock
}
fn default_spin_us() -> u64 {
    50
}
fn default_deadline_fraction() -> f64 {
    0.5
}
fn default_priority() -> u8 {
    80
}
fn default_plant_cpu() -> i64 {
    1
}
fn default_true() -> bool {
    true
}
fn default_liveness_ms() -> u64 {
    1000
}
fn default_startup_ms() -> u64 {
    10_000
}
fn default_absurd_multiple() -> f64 {
    // The paper's NPD gains command 16x the joint-2 limit at t = 0.
    100.0
}

impl Default for RawRuntime {
    fn default() -> Self {
        toml::from_str("").expect("every runtime field has a default")
    }
}

/// The whole file as written.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawConfig {
    /// `[robot]`.
    pub robot: RawRobot,
    /// `[initial]`.
    pub initial: RawInitial,
    /// `[target]`.
    pub target: RawTarget,
    /// `[controller]`.
    pub controller: RawController,
    /// `[loop]`.
    #[serde(rename = "loop")]
    pub loop_: RawLoop,
    /// `[runtime]`, optional.
    #[serde(default)]
    pub runtime: RawRuntime,
    /// `[fault_injection]`, for tests only.
    #[serde(default)]
    pub fault_injection: Option<FaultInjection>,
}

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

/// Validated `[robot]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Robot {
    /// Rigid-body parameters.
    pub arm: ArmParams,
    /// τ_max per joint, > 0.
    pub torque_limits_nm: [f64; JOINTS],
    /// Viscous friction, ≥ 0.
    pub viscous_friction: [f64; JOINTS],
    /// Coulomb friction, ≥ 0.
    pub coulomb_friction_nm: [f64; JOINTS],
    /// Disturbance amplitudes, finite (sign allowed).
    pub disturbance_amplitude_nm: [f64; JOINTS],
}

/// Validated control law and gains.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum ControlLawConfig {
    /// NPD, eq. (6).
    Npd {
        /// a_p ≥ 0.
        ap: [f64; JOINTS],
        /// b_p ≥ 0.
        bp: [f64; JOINTS],
        /// a_d ≥ 0.
        ad: [f64; JOINTS],
        /// ε > 0.
        epsilon: f64,
    },
    /// PD, eqs. (9)-(10).
    Pd {
        /// k_p ≥ 0.
        kp: [f64; JOINTS],
        /// k_d ≥ 0.
        kd: [f64; JOINTS],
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
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.to_owned(),
        source,
    })?;
    let raw = RawConfig::from_toml_str(&text, path)?;
    raw.validate(path)?;
    Ok(match raw.controller {
        RawController::External { command, .. } => Some(command),
        _ => None,
    })
}

/// Validated `[controller]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ControllerConfig {
    /// Law and gains.
    pub law: ControlLawConfig,
    /// The controller's model of the arm for G(q) compensation.
    pub gravity_model: ArmParams,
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
    pub safe_damping: [f64; JOINTS],
}

/// A validated experiment: the only form in which configs reach the core.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Config {
    /// The plant.
    pub robot: Robot,
    /// q(0).
    pub initial_q: [f64; JOINTS],
    /// q̇(0).
    pub initial_dq: [f64; JOINTS],
    /// q_d.
    pub target_q: [f64; JOINTS],
    /// The controller.
    pub controller: ControllerConfig,
    /// Loop timing.
    pub loop_: LoopConfig,
    /// How the three-process loop runs.
    pub runtime: RuntimeConfig,
    /// Fault injection (tests only).
    pub fault_injection: Option<FaultInjection>,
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
                message: format!("must be positive and give 1 to 1e9 steps, got {duration_s} s"),
            });
        }
        self.loop_.duration_s = duration_s;
        Ok(self)
    }
}

impl RawConfig {
    /// Parses TOML text without validating values.
    pub fn from_toml_str(text: &str, path: &Path) -> Result<RawConfig, ConfigError> {
        toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: path.to_owned(),
            message: one_line_toml_error(&e, text),
        })
    }

    /// Checks every value and produces the typed [`Config`].
    pub fn validate(&self, path: &Path) -> Result<Config, ConfigError> {
        let v = Validator { path };
        let r = &self.robot;
        let arm = ArmParams {
            masses_kg: v.array("robot.masses_kg", &r.masses_kg, Check::Positive)?,
            lengths_m: v.array("robot.lengths_m", &r.lengths_m, Check::Positive)?,
            gravity_mps2: v.scalar("robot.gravity_mps2", r.gravity_mps2, Check::NonNegative)?,
        };
        let robot = Robot {
            arm,
            torque_limits_nm: v.array(
                "robot.torque_limits_nm",
                &r.torque_limits_nm,
                Check::Positive,
            )?,
            viscous_friction: v.array(
                "robot.viscous_friction",
                &r.viscous_friction,
                Check::NonNegative,
            )?,
            coulomb_friction_nm: v.array(
                "robot.coulomb_friction_nm",
                &r.coulomb_friction_nm,
                Check::NonNegative,
            )?,
            disturbance_amplitude_nm: v.array(
                "robot.disturbance_amplitude_nm",
                &r.disturbance_amplitude_nm,
                Check::Finite,
            )?,
        };
        let initial_q = v.array("initial.q_rad", &self.initial.q_rad, Check::Finite)?;
        let initial_dq = v.array("initial.dq_radps", &self.initial.dq_radps, Check::Finite)?;
        let target_q = v.array("target.q_rad", &self.target.q_rad, Check::Finite)?;

        let (law, model) = match &self.controller {
            RawController::Npd {
                ap,
                bp,
                ad,
                epsilon,
                gravity_model,
            } => (
                ControlLawConfig::Npd {
                    ap: v.array("controller.ap", ap, Check::NonNegative)?,
                    bp: v.array("controller.bp", bp, Check::NonNegative)?,
                    ad: v.array("controller.ad", ad, Check::NonNegative)?,
                    epsilon: v.scalar("controller.epsilon", *epsilon, Check::Positive)?,
                },
                gravity_model,
            ),
            RawController::Pd {
                kp,
                kd,
                gravity_model,
            } => (
                ControlLawConfig::Pd {
                    kp: v.array("controller.kp", kp, Check::NonNegative)?,
                    kd: v.array("controller.kd", kd, Check::NonNegative)?,
                },
                gravity_model,
            ),
            RawController::External {
                command,
                gravity_model,
            } => {
                if command.first().is_none_or(|p| p.trim().is_empty()) {
                    return Err(ConfigError::Invalid {
                        path: path.to_owned(),
                        field: "controller.command".into(),
                        message: format!(
                            "must name a program and its arguments, e.g. [\"python3\", \"controller.py\"], got {command:?}"
                        ),
                    });
                }
                (ControlLawConfig::External, gravity_model)
            }
        };
        let gravity_model = match model {
            None => arm,
            Some(m) => ArmParams {
                masses_kg: v.array(
                    "controller.gravity_model.masses_kg",
                    &m.masses_kg,
                    Check::Positive,
                )?,
                lengths_m: v.array(
                    "controller.gravity_model.lengths_m",
                    &m.lengths_m,
                    Check::Positive,
                )?,
                gravity_mps2: v.scalar(
                    "controller.gravity_model.gravity_mps2",
                    m.gravity_mps2,
                    Check::NonNegative,
                )?,
            },
        };

        let l = &self.loop_;
        let rate_hz = v.scalar("loop.rate_hz", l.rate_hz, Check::Positive)?;
        let duration_s = v.scalar("loop.duration_s", l.duration_s, Check::Positive)?;
        if l.integrator_substeps == 0 {
            return Err(v.invalid("loop.integrator_substeps", "must be at least 1, got 0"));
        }
        if rate_hz > 100_000.0 {
            return Err(v.invalid(
                "loop.rate_hz",
                format!("{rate_hz} is above the supported 100000 Hz"),
            ));
        }
        let steps = duration_s * rate_hz;
        if !(0.5..=1e9).contains(&steps) {
            return Err(v.invalid(
                "loop.duration_s",
                format!(
                    "{duration_s} s at {rate_hz} Hz gives {steps} steps; must be between 1 and 1e9"
                ),
            ));
        }
        let rt = &self.runtime;
        let fraction = rt.torque_deadline_fraction;
        if !(fraction > 0.0 && fraction < 1.0) {
            return Err(v.invalid(
                "runtime.torque_deadline_fraction",
                format!("must be between 0 and 1 (exclusive), got {fraction}"),
            ));
        }
        for (field, p) in [
            ("runtime.fifo_priority", rt.fifo_priority),
            ("runtime.external_fifo_priority", rt.external_fifo_priority),
        ] {
            if p > 99 {
                return Err(v.invalid(field, format!("must be 0 (do not ask) or 1-99, got {p}")));
            }
        }
        let cpu = |field: &str, c: i64| -> Result<Option<usize>, ConfigError> {
            match c {
                -1 => Ok(None),
                c if (0..1024).contains(&c) => Ok(Some(c as usize)),
                c => Err(v.invalid(field, format!("must be a CPU number 0-1023 or -1, got {c}"))),
            }
        };
        for (field, ms) in [
            ("runtime.liveness_timeout_ms", rt.liveness_timeout_ms),
            ("runtime.startup_timeout_ms", rt.startup_timeout_ms),
        ] {
            // An hour at most: the processes count in ns.
            if !(1..=3_600_000).contains(&ms) {
                return Err(v.invalid(field, format!("must be 1 to 3600000 ms, got {ms}")));
            }
        }
        if rt.spin_us > 1_000_000 {
            return Err(v.invalid(
                "runtime.spin_us",
                format!("must be at most 1000000 µs, got {}", rt.spin_us),
            ));
        }
        let absurd = rt.absurd_torque_multiple;
        if !(absurd.is_finite() && absurd >= 1.0) {
            return Err(v.invalid(
                "runtime.absurd_torque_multiple",
                format!("must be finite and at least 1, got {absurd}"),
            ));
        }
        if rt.watchdog_periods == 0 {
            return Err(v.invalid("runtime.watchdog_periods", "must be at least 1, got 0"));
        }
        if rt.warmup_answers > 100_000 {
            return Err(v.invalid(
                "runtime.warmup_answers",
                format!("must be at most 100000, got {}", rt.warmup_answers),
            ));
        }
        let runtime = RuntimeConfig {
            watchdog_periods: rt.watchdog_periods,
            warmup_answers: rt.warmup_answers,
            safe_action: rt.safe_action,
            safe_damping: v.array("runtime.safe_damping", &rt.safe_damping, Check::NonNegative)?,
            absurd_torque_multiple: absurd,
            mode: rt.mode,
            wake: match rt.wake {
                RawWake::Event => WakeMechanism::Event,
                RawWake::Spin => WakeMechanism::Spin,
                RawWake::SpinThenBlock => WakeMechanism::SpinThenBlock {
                    spin_us: rt.spin_us,
                },
            },
            torque_deadline_fraction: fraction,
            fifo_priority: (rt.fifo_priority > 0).then_some(rt.fifo_priority),
            external_fifo_priority: (rt.external_fifo_priority > 0)
                .then_some(rt.external_fifo_priority),
            plant_cpu: cpu("runtime.plant_cpu", rt.plant_cpu)?,
            controller_cpu: cpu("runtime.controller_cpu", rt.controller_cpu)?,
            lock_memory: rt.lock_memory,
            cpu_latency_zero: rt.cpu_latency_zero,
            liveness_timeout_ms: rt.liveness_timeout_ms,
            startup_timeout_ms: rt.startup_timeout_ms,
        };
        Ok(Config {
            fault_injection: match self.fault_injection {
                Some(f) if f.delay_us > 1_000_000 => {
                    return Err(v.invalid(
                        "fault_injection.delay_us",
                        format!("must be at most 1000000 µs, got {}", f.delay_us),
                    ));
                }
                f => f,
            },
            runtime,
            robot,
            initial_q,
            initial_dq,
            target_q,
            controller: ControllerConfig { law, gravity_model },
            loop_: LoopConfig {
                rate_hz,
                duration_s,
                integrator_substeps: l.integrator_substeps,
            },
        })
    }
}

#[derive(Clone, Copy)]
enum Check {
    Finite,
    NonNegative,
    Positive,
}

impl Check {
    fn holds(self, x: f64) -> bool {
        match self {
            Check::Finite => x.is_finite(),
            Check::NonNegative => x.is_finite() && x >= 0.0,
            Check::Positive => x.is_finite() && x > 0.0,
        }
    }

    fn requirement(self) -> &'static str {
        match self {
            Check::Finite => "must be a finite number",
            Check::NonNegative => "must be finite and non-negative",
            Check::Positive => "must be finite and positive",
        }
    }
}

struct Validator<'a> {
    path: &'a Path,
}

impl Validator<'_> {
    fn invalid(&self, field: &str, message: impl Into<String>) -> ConfigError {
        ConfigError::Invalid {
            path: self.path.to_owned(),
            field: field.to_owned(),
            message: message.into(),
        }
    }

    fn scalar(&self, field: &str, x: f64, check: Check) -> Result<f64, ConfigError> {
        if check.holds(x) {
            Ok(x)
        } else {
            Err(self.invalid(field, format!("{}, got {x}", check.requirement())))
        }
    }

    fn array(&self, field: &str, xs: &[f64], check: Check) -> Result<[f64; JOINTS], ConfigError> {
        let out: [f64; JOINTS] = xs.try_into().map_err(|_| {
            self.invalid(
                field,
                format!(
                    "expected {JOINTS} values (one per joint), got {} ({xs:?})",
                    xs.len()
                ),
            )
        })?;
        for (j, &x) in out.iter().enumerate() {
            self.scalar(&format!("{field}[{j}]"), x, check)?;
        }
        Ok(out)
    }
}

/// toml's own messages span several lines with a source snippet; a user's
/// terminal wants one line with the line number and, where the span points
/// into a `key = value` line, the dotted field name.
fn one_line_toml_error(e: &toml::de::Error, text: &str) -> String {
    let msg = e.message().trim().replace('\n', " ");
    let Some(span) = e.span() else {
        return msg;
    };
    let start = span.start.min(text.len());
    let line_no = text[..start].matches('\n').count() + 1;
    let line = text.lines().nth(line_no - 1).unwrap_or("");
    let field = line
        .split_once('=')
        .map(|(k, _)| k.trim())
        .filter(|k| !k.is_empty() && !k.starts_with('[') && !k.starts_with('#'));
    match field {
        Some(key) => {
            let table = text
                .lines()
                .take(line_no)
                .filter_map(|l| {
                    let l = l.trim();
                    l.strip_prefix('[')
                        .and_then(|l| l.strip_suffix(']'))
                        .map(str::trim)
                })
                .last();
            let dotted = table.map_or_else(|| key.to_owned(), |t| format!("{t}.{key}"));
            format!("line {line_no}: {dotted}: {msg}")
        }
        None => format!("line {line_no}: {msg}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PAPER_NPD: &str = include_str!("../../configs/paper-npd.toml");

    fn load(text: &str) -> Result<Config, ConfigError> {
        Config::from_toml_str(text, Path::new("test.toml"))
    }

    #[test]
    fn paper_config_loads_with_table_1_gains() {
        let c = load(PAPER_NPD).unwrap();
        assert_eq!(
            c.controller.law,
            ControlLawConfig::Npd {
                ap: [90.0, 20.0],
                bp: [560.0, 950.0],
                ad: [14.0, 0.6],
                epsilon: 0.001
            }
        );
        assert_eq!(c.loop_.steps(), 2000);
        assert_eq!(c.controller.gravity_model, c.robot.arm);
    }

    #[test]
    fn negative_mass_names_field_and_value() {
        let text = PAPER_NPD.replace("masses_kg = [10.0, 3.0]", "masses_kg = [10.0, -3.0]");
        let e = load(&text).unwrap_err().to_string();
        assert!(e.contains("robot.masses_kg[1]"), "{e}");
        assert!(e.contains("-3"), "{e}");
    }

    #[test]
    fn unknown_field_is_rejected() {
        let text = PAPER_NPD.replace("[target]", "[target]\nspeed = 3");
        let e = load(&text).unwrap_err().to_string();
        assert!(e.contains("unknown field `speed`"), "{e}");
        assert!(!e.contains('\n'), "one line: {e}");
    }

    #[test]
    fn wrong_length_is_rejected() {
        let text = PAPER_NPD.replace("q_rad = [1.0, 1.5]", "q_rad = [1.0, 1.5, 2.0]");
        let e = load(&text).unwrap_err().to_string();
        assert!(e.contains("target.q_rad") && e.contains("got 3"), "{e}");
    }

    #[test]
    fn nan_rate_and_zero_rate_are_rejected() {
        for bad in [
            "rate_hz = nan",
            "rate_hz = 0.0",
            "rate_hz = -5.0",
            "rate_hz = inf",
        ] {
            let text = PAPER_NPD.replace("rate_hz = 1000.0", bad);
            let e = load(&text).unwrap_err().to_string();
            assert!(e.contains("loop.rate_hz"), "{bad}: {e}");
        }
    }

    #[test]
    fn unknown_controller_kind_is_rejected() {
        let text = PAPER_NPD.replace("kind = \"npd\"", "kind = \"pid\"");
        let e = load(&text).unwrap_err().to_string();
        assert!(e.contains("pid"), "{e}");
    }

    #[test]
    fn custom_gravity_model_is_used() {
        let text = PAPER_NPD.replace(
            "epsilon = 0.001",
            "epsilon = 0.001\ngravity_model = { masses_kg = [11.0, 3.0], lengths_m = [1.1, 0.8], gravity_mps2 = 9.81 }",
        );
        let c = load(&text).unwrap();
        assert_eq!(c.controller.gravity_model.masses_kg, [11.0, 3.0]);
        assert_eq!(c.robot.arm.masses_kg, [10.0, 3.0]);
    }
}
