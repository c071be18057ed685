//! The command line of `npd bench`.

use std::path::PathBuf;

use npd_model::config::RawWake;

/// `--mode`: which measurements run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BenchMode {
    /// The timer and IPC baselines and the realtime loop (1-3).
    Realtime,
    /// The lockstep throughput (4).
    Lockstep,
    /// Both.
    All,
}

/// The spelling of a wake-up mechanism in configs, on the command line and
/// in the names of the bench's distributions (`loop_plant_wake_late/spin`).
pub fn wake_name(w: RawWake) -> String {
    npd_nodes::args::value_name(w)
}

/// Arguments of `npd bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// The loop under test (its rate, priority, CPUs and deadline are used).
    #[arg(long, default_value = "configs/paper-npd.toml")]
    pub config: PathBuf,
    /// Length of each measurement, seconds, over all rounds.
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    pub duration: f64,
    /// Rounds: every condition runs once per round, in a shuffled order,
    /// for DURATION / ROUNDS seconds (at least 2, for the intervals).
    #[arg(long, default_value_t = 10, value_name = "R", value_parser = clap::value_parser!(u32).range(2..=10_000))]
    pub rounds: u32,
    /// Seed of the round order and of the bootstrap (default: from the clock,
    /// printed and saved).
    #[arg(long, value_name = "N")]
    pub seed: Option<u64>,
    /// Loop rate, Hz (default: the config's).
    #[arg(long, value_name = "HZ")]
    pub rate: Option<f64>,
    /// Which measurements: realtime (1-3), lockstep (4) or all.
    #[arg(long, value_enum, default_value_t = BenchMode::All)]
    pub mode: BenchMode,
    /// Wake-up mechanisms to compare (default: all three).
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "event,spin,spin-then-block"
    )]
    pub wake: Vec<RawWake>,
    /// Run this many CPU-hog threads during every measurement.
    #[arg(long, default_value_t = 0, value_name = "N",
          value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(0..=64))]
    pub load: usize,
    /// Directory for .hgrm files, the runs' logs and the plot.
    #[arg(long, default_value = "out/bench", value_name = "DIR")]
    pub out: PathBuf,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Measure this controller program (protocol v2) in the full loop and
    /// lockstep runs instead of npd's own, beside the same baselines.
    #[arg(long, value_name = "\"PROGRAM ARGS...\"")]
    pub controller_cmd: Option<String>,
    /// Also run every realtime loop with its live view serving a viewer
    /// (`npd run --live` and a WebSocket client subscribed to every topic),
    /// and give the live/plain ratios: does the live view change the loop?
    #[arg(long)]
    pub live: bool,
    /// With --live: the live view's rate per topic, as `npd run --live-rate`.
    #[arg(long, value_name = "HZ", requires = "live",
          default_value_t = npd_nodes::live::DEFAULT_RATE_HZ,
          value_parser = crate::commands::run::parse_live_rate)]
    pub live_rate: f64,
    /// Condition B: also run the loop (and lockstep) with this config in
    /// the same rounds, in the same shuffled order, and give every loop
    /// figure's B/A with a paired interval over rounds (A is `--config`).
    #[arg(long, value_name = "CONFIG_B")]
    pub vs: Option<PathBuf>,
    /// Condition B: also run the loop (and lockstep) with this controller
    /// program in the same rounds (with `--vs`: B's config and this program).
    #[arg(long, value_name = "\"PROGRAM ARGS...\"")]
    pub vs_controller_cmd: Option<String>,
    /// Measure nothing: set two saved results (bench.json or --json output)
    /// side by side, each figure's B/A with its interval.
    #[arg(long, num_args = 2, value_names = ["A.json", "B.json"])]
    pub compare: Option<Vec<PathBuf>>,
}

impl BenchArgs {
    /// `--wake` as spelled, in the order given.
    pub(super) fn wake_names(&self) -> Vec<String> {
        self.wake.iter().map(|w| wake_name(*w)).collect()
    }
}
