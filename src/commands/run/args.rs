//! The command line of `npd run`.

use std::path::PathBuf;

/// Arguments of `npd run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// Experiment config (TOML), e.g. configs/paper-npd.toml.
    pub config: PathBuf,
    /// Loop mode (default: `[runtime] mode` of the config, else realtime).
    #[arg(long, value_enum)]
    pub mode: Option<npd_model::config::Mode>,
    /// Run length in seconds (default: `[loop] duration_s`).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Directory for run.mcap, histograms and summaries.
    #[arg(long, value_name = "DIR", default_value = "out/run")]
    pub out: PathBuf,
    /// Print the summary as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Restart the controller if it dies; the plant resumes closed-loop control.
    #[arg(long)]
    pub restart_controller: bool,
    /// Use this run id (default: a fresh one), e.g. to attach `npd replay` or a viewer.
    #[arg(long, value_name = "ID")]
    pub run_id: Option<String>,
    /// Override `[runtime] wake`.
    #[arg(long, value_enum)]
    pub wake: Option<npd_model::config::RawWake>,
    /// Override `[loop] rate_hz`.
    #[arg(long, value_name = "HZ")]
    pub rate: Option<f64>,
    /// Honour the config's `[fault_injection]` (for tests of the fault
    /// handling); without it such a config is refused with exit 2.
    #[arg(long)]
    pub allow_fault_injection: bool,
    /// Run this program as the controller instead of npd's own (protocol v2,
    /// docs/protocol.md), e.g. "python3 python/examples/pd_gravity.py".
    /// Overrides `[controller] command`. A program that cannot be found or
    /// started: exit status 2, before any process starts.
    #[arg(long, value_name = "\"PROGRAM ARGS...\"")]
    pub controller_cmd: Option<String>,
    /// Serve the log's topics (the arm in 3D, plots, events) over the Foxglove WebSocket
    /// protocol while the loop runs, from the recorder process [default ADDR: 127.0.0.1:8765].
    #[arg(long, value_name = "ADDR", num_args = 0..=1,
          default_missing_value = npd_nodes::live::DEFAULT_ADDR, value_parser = parse_live_addr)]
    pub live: Option<String>,
    /// With --live: send each topic at most HZ times a second of log time (the first message of
    /// each 1/HZ); every /npd/events and /rosout record is sent. The log holds every step whatever HZ.
    #[arg(long, value_name = "HZ", requires = "live",
          default_value_t = npd_nodes::live::DEFAULT_RATE_HZ, value_parser = parse_live_rate)]
    pub live_rate: f64,
    /// Whether the recorder says where it serves the live view (`npd bench`
    /// runs many loops and says it once).
    #[arg(skip = true)]
    pub announce_live: bool,
}

/// A positive, finite rate in Hz (`--live-rate`).
pub fn parse_live_rate(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(r) if r.is_finite() && r > 0.0 => Ok(r),
        _ => Err(format!(
            "expected a positive number of Hz such as 100, got {s}"
        )),
    }
}

fn parse_live_addr(s: &str) -> Result<String, String> {
    s.parse::<std::net::SocketAddr>()
        .map(|_| s.to_owned())
        .map_err(|e| format!("expected HOST:PORT such as 127.0.0.1:8765 ({e})"))
}

/// How often `--restart-controller` restarts a dead controller.
pub(super) const MAX_RESTARTS: u32 = 10;
