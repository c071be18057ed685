//! The `Raw*` structs: the TOML file one to one, unknown fields rejected,
//! values not yet checked.

use serde::{Deserialize, Serialize};

/// `[robot]`: the plant. Either the point-mass two-link arm of section 4
/// (`masses_kg`, `lengths_m`) or a serial arm from a URDF (`urdf`), whose
/// masses, inertias and limits come from the file.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawRobot {
    /// A URDF file, relative to the config file's folder.
    #[serde(default)]
    pub urdf: Option<String>,
    /// With `urdf`: the link fixed to the world (the URDF's root if absent).
    #[serde(default)]
    pub base_link: Option<String>,
    /// With `urdf`: the last link of the chain (below the last moving joint if absent).
    #[serde(default)]
    pub tip_link: Option<String>,
    /// With `urdf`: moving joints held at a position (a gripper's fingers), rad or m.
    #[serde(default)]
    pub fixed_joints: std::collections::BTreeMap<String, f64>,
    /// With `urdf` and `tip_link`: hold every other moving joint off the
    /// chain (a mobile base's wheels, a head) at 0, or at its limit nearest 0.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub hold_off_chain: bool,
    /// m1, m2 in kg (the paper's arm).
    #[serde(default)]
    pub masses_kg: Option<Vec<f64>>,
    /// l1, l2 in m (the paper's arm).
    #[serde(default)]
    pub lengths_m: Option<Vec<f64>>,
    /// g in m/s² (9.81 for a URDF arm when absent).
    #[serde(default)]
    pub gravity_mps2: Option<f64>,
    /// Actuator limits |τ_j| ≤ τ_j,max in N·m (a URDF's `<limit effort>` when absent).
    #[serde(default)]
    pub torque_limits_nm: Option<Vec<f64>>,
    /// Viscous friction coefficients of F(q̇), N·m·s/rad (a URDF's `<dynamics damping>`).
    #[serde(default)]
    pub viscous_friction: Option<Vec<f64>>,
    /// Coulomb friction of F(q̇), N·m (a URDF's `<dynamics friction>`).
    #[serde(default)]
    pub coulomb_friction_nm: Option<Vec<f64>>,
    /// Amplitudes of the disturbance T_d,j = A_j cos q_j, N·m (zero for a URDF arm when absent).
    #[serde(default)]
    pub disturbance_amplitude_nm: Option<Vec<f64>>,
    /// With `urdf`: per joint, a factor on the mass and rotational inertia
    /// of the body it moves, the plant's only (1 when absent).
    #[serde(default)]
    pub mass_scale: Option<Vec<f64>>,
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

/// `[controller]`: which law (`kind`) and its gains.
///
/// Read by `kind` first and then as that kind's table, so that an error
/// names its key (`controller.epsilon: invalid type …`): serde's internally
/// tagged enums buffer the table and lose the key.
#[derive(Debug, Clone, Serialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum RawController {
    /// NPD, eq. (6).
    Npd(RawNpd),
    /// Conventional PD, eqs. (9)-(10).
    Pd(RawPd),
    /// A controller program of the user's, speaking protocol v2
    /// (docs/protocol.md); `npd run` starts it.
    External(RawExternal),
}

/// `[controller] kind = "npd"`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawNpd {
    /// a_p of eq. (3).
    pub ap: Vec<f64>,
    /// b_p of eq. (3).
    pub bp: Vec<f64>,
    /// a_d of eq. (4).
    pub ad: Vec<f64>,
    /// The constant of eq. (4)'s denominator; the paper uses 0.001.
    #[serde(default = "default_epsilon")]
    pub epsilon: f64,
    /// Optional model of G(q) used for compensation.
    #[serde(default)]
    pub gravity_model: Option<RawGravityModel>,
}

/// `[controller] kind = "pd"`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawPd {
    /// k_p.
    pub kp: Vec<f64>,
    /// k_d.
    pub kd: Vec<f64>,
    /// Optional model of G(q) used for compensation.
    #[serde(default)]
    pub gravity_model: Option<RawGravityModel>,
}

/// `[controller] kind = "external"`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawExternal {
    /// Program and arguments, e.g. `["python3", "python/examples/pd_gravity.py"]`;
    /// a relative program path is taken from the working directory.
    pub command: Vec<String>,
    /// Model of G(q) for the plant's `hold` safe action; defaults to the plant's.
    #[serde(default)]
    pub gravity_model: Option<RawGravityModel>,
}

impl RawController {
    /// The controller's model of G(q), if the config gives one.
    pub fn gravity_model(&self) -> &Option<RawGravityModel> {
        match self {
            RawController::Npd(c) => &c.gravity_model,
            RawController::Pd(c) => &c.gravity_model,
            RawController::External(c) => &c.gravity_model,
        }
    }
}

impl<'de> Deserialize<'de> for RawController {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let mut table = toml::Table::deserialize(d)?;
        let kind = match table.remove("kind") {
            Some(toml::Value::String(k)) => k,
            Some(other) => {
                return Err(D::Error::custom(format!(
                    "controller.kind: expected \"npd\", \"pd\" or \"external\", got {other}"
                )));
            }
            None => return Err(D::Error::custom("controller: missing field `kind`")),
        };
        let body = toml::Value::Table(table);
        let keyed = |e: toml::de::Error| D::Error::custom(keyed("controller", &e.to_string()));
        match kind.as_str() {
            "npd" => body.try_into().map(RawController::Npd).map_err(keyed),
            "pd" => body.try_into().map(RawController::Pd).map_err(keyed),
            "external" => body.try_into().map(RawController::External).map_err(keyed),
            other => Err(D::Error::custom(format!(
                "controller.kind: unknown variant `{other}`, expected one of `npd`, `pd`, `external`"
            ))),
        }
    }
}

/// toml's "invalid type: …\nin `gravity_model.masses_kg`\n" as
/// "controller.gravity_model.masses_kg: invalid type: …".
fn keyed(table: &str, message: &str) -> String {
    let message = message.trim_end();
    match message.rsplit_once("\nin `") {
        Some((what, key)) => format!("{table}.{}: {what}", key.trim_end_matches('`')),
        None => format!("{table}: {message}"),
    }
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
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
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
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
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
    /// Damping of the `hold` action per joint, N·m·s/rad (default [20, 5]
    /// for the paper's arm, a tenth of each joint's torque limit for a URDF's).
    #[serde(default)]
    pub safe_damping: Option<Vec<f64>>,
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
/// The `hold` damping of the paper's arm, N·m·s/rad.
pub const PAPER_SAFE_DAMPING: [f64; 2] = [20.0, 5.0];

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
