//! The names shared between processes, files and the Python package: the
//! environment of a controller started by `npd run`, the histograms, and
//! the exit statuses. `tests/contract_names.rs` checks the Python package's
//! copies against these.

/// The environment `npd run` gives every process it starts (an external
/// controller reads its run from it; docs/protocol.md).
pub mod env {
    /// The config file's absolute path.
    pub const CONFIG: &str = "NPD_CONFIG";
    /// The run id: the iceoryx2 namespace of the run's services.
    pub const RUN_ID: &str = "NPD_RUN_ID";
    /// The directory under which every run keeps its iceoryx2 root.
    pub const RUNS_ROOT: &str = "NPD_RUNS_ROOT";
    /// The run directory.
    pub const OUT: &str = "NPD_OUT";
    /// `realtime` or `lockstep`.
    pub const MODE: &str = "NPD_MODE";
    /// The loop's rate, Hz.
    pub const RATE_HZ: &str = "NPD_RATE_HZ";
    /// The run's duration, s.
    pub const DURATION_S: &str = "NPD_DURATION_S";
    /// The wake-up mechanism: `event`, `spin` or `spin-then-block`.
    pub const WAKE: &str = "NPD_WAKE";
    /// The wire protocol's version the plant speaks.
    pub const PROTOCOL_VERSION: &str = "NPD_PROTOCOL_VERSION";
    /// Set when the config's `[fault_injection]` was allowed.
    pub const ALLOW_FAULT_INJECTION: &str = "NPD_ALLOW_FAULT_INJECTION";
    /// The external controller's command line, for the log's metadata.
    pub const CONTROLLER_COMMAND: &str = "NPD_CONTROLLER_COMMAND";
    /// Bytes of uncompressed records after which the recorder ends a chunk.
    pub const LOG_CHUNK_BYTES: &str = "NPD_LOG_CHUNK_BYTES";
    /// The live view's address (`npd run --live`).
    pub const LIVE: &str = "NPD_LIVE";
    /// The live view's message rate, Hz.
    pub const LIVE_RATE: &str = "NPD_LIVE_RATE";
    /// Set to keep the live view's address off the terminal.
    pub const LIVE_QUIET: &str = "NPD_LIVE_QUIET";

    /// Every name above, for the test against the Python package.
    pub const ALL: [&str; 15] = [
        CONFIG,
        RUN_ID,
        RUNS_ROOT,
        OUT,
        MODE,
        RATE_HZ,
        DURATION_S,
        WAKE,
        PROTOCOL_VERSION,
        ALLOW_FAULT_INJECTION,
        CONTROLLER_COMMAND,
        LOG_CHUNK_BYTES,
        LIVE,
        LIVE_RATE,
        LIVE_QUIET,
    ];
}

/// The iceoryx2 node names of a run's processes: a peer is alive while its
/// node is (`services::node_alive`), whichever program holds it.
pub mod node {
    /// The plant simulator's node.
    pub const PLANT: &str = "plant";
    /// The controller's node (npd's own or an external one).
    pub const CONTROLLER: &str = "controller";
    /// The recorder's node.
    pub const RECORDER: &str = "recorder";
}

/// The latency histograms of a run (docs/loop.md): each is a file pair in
/// the run directory and an attachment of the log.
pub mod hist {
    /// How late the plant woke for each period.
    pub const PLANT_WAKE_LATE: &str = "plant_wake_late";
    /// How late the plant started each step's work.
    pub const PLANT_START_LATE: &str = "plant_start_late";
    /// State publication → torque reception at the plant.
    pub const PLANT_ROUND_TRIP: &str = "plant_round_trip";
    /// The physics of one step (RK4 substeps).
    pub const PLANT_PHYSICS: &str = "plant_physics";
    /// State publication → reception at the controller.
    pub const CONTROLLER_STATE_LATENCY: &str = "controller_state_latency";
    /// The control law's compute time.
    pub const CONTROLLER_COMPUTE: &str = "controller_compute";
    /// Step report → written in the log.
    pub const RECORDER_LAG: &str = "recorder_lag";

    /// Every histogram a run writes, in the order of the summary's table.
    pub const ALL: [&str; 7] = [
        PLANT_WAKE_LATE,
        PLANT_START_LATE,
        PLANT_ROUND_TRIP,
        CONTROLLER_STATE_LATENCY,
        CONTROLLER_COMPUTE,
        PLANT_PHYSICS,
        RECORDER_LAG,
    ];
}

/// Exit statuses (README, docs/loop.md).
pub mod exit {
    /// Success.
    pub const OK: u8 = 0;
    /// A failure at run time.
    pub const FAILURE: u8 = 1;
    /// Bad input: a config or command line that does not parse or validate.
    pub const BAD_INPUT: u8 = 2;
    /// `npd run`: the controller's own fault put the arm under the safe
    /// action, or the plant rejected its torques.
    pub const CONTROLLER_FAULT: u8 = 3;
    /// `npd run`: the log misses steps, or the recorder failed.
    pub const RECORDING_INCOMPLETE: u8 = 4;
    /// `npd run`: the state became non-finite.
    pub const UNSTABLE: u8 = 5;
    /// Stopped by SIGINT or SIGTERM (128 + 2).
    pub const INTERRUPTED: u8 = 130;
}
