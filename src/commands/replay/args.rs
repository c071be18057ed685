//! `npd replay`'s command line.

use std::path::PathBuf;

use npd_protocol::services::RunId;

/// A topic `npd replay --publish` can publish.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Topic {
    /// The plant's joint states.
    State,
    /// The controller's torques.
    Torque,
}

/// Arguments of `npd replay`.
#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("action").required(true).args(["publish", "verify", "resim"])))]
pub struct ReplayArgs {
    /// A log written by `npd run`.
    pub log: PathBuf,
    /// Republish the recorded states and torques over iceoryx2.
    #[arg(long)]
    pub publish: bool,
    /// Re-run the recorded controller on the recorded states and compare its torques bit for bit.
    #[arg(long)]
    pub verify: bool,
    /// Re-run the whole closed loop from the recorded config and compare the trajectory.
    #[arg(long)]
    pub resim: bool,
    /// With --verify: re-run this config's controller instead and report how its torques differ.
    #[arg(long, value_name = "CONFIG", conflicts_with_all = ["publish", "resim"])]
    pub controller: Option<PathBuf>,
    /// With --publish: recorded timing scaled by 1/X (2 = twice as fast; 0 = as fast as possible).
    #[arg(long, default_value_t = 1.0, value_name = "X", value_parser = non_negative, conflicts_with_all = ["verify", "resim"])]
    pub rate: f64,
    /// With --publish: start again at the end, until Ctrl-C.
    #[arg(long = "loop", conflicts_with_all = ["verify", "resim"])]
    pub repeat: bool,
    /// With --publish: skip the steps before this simulated time, s.
    #[arg(long, default_value_t = 0.0, value_name = "S", value_parser = non_negative, conflicts_with_all = ["verify", "resim"])]
    pub start: f64,
    /// With --publish: which topics (state, torque).
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "state,torque",
        conflicts_with_all = ["verify", "resim"]
    )]
    pub topics: Vec<Topic>,
    /// With --publish: the run id whose services receive the messages.
    #[arg(long, default_value = "replay", value_parser = run_id, conflicts_with_all = ["verify", "resim"])]
    pub run_id: String,
    /// With --publish: wait this long for a subscriber on each topic, s.
    #[arg(long, default_value_t = 10.0, value_name = "S", value_parser = seconds, conflicts_with_all = ["verify", "resim"])]
    pub wait: f64,
    /// With --publish: stay this long after the last message, s. The messages live in the
    /// publisher's shared memory: a consumer stalled when the replay ends reads them only while
    /// it is there.
    #[arg(long, default_value_t = 1.0, value_name = "S", value_parser = seconds, conflicts_with_all = ["verify", "resim"])]
    pub linger: f64,
    /// Print the result as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// A number ≥ 0 (`--rate`, `--start`).
pub(super) fn non_negative(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err(format!("{s} is not a number ≥ 0")),
    }
}

/// A wait of 0 to 86400 s (`--wait`, `--linger`).
pub(super) fn seconds(s: &str) -> Result<f64, String> {
    match non_negative(s) {
        Ok(v) if v <= 86_400.0 => Ok(v),
        _ => Err(format!("{s} is not a number of seconds from 0 to 86400")),
    }
}

/// A run id iceoryx2 can name services with.
pub(super) fn run_id(s: &str) -> Result<String, String> {
    RunId::new(s)
        .map(|_| s.to_owned())
        .map_err(|e| e.to_string())
}
