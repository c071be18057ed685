//! `npd`: simulate, run, record, replay and benchmark the paper's NPD and
//! PD controllers.
//!
//! Exit status: 0 success; 1 failure at run time; 2 bad input (config or
//! command line).

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use npd_rt::commands;

#[derive(Debug, Parser)]
#[command(
    name = "npd",
    version,
    about = "Nonlinear PD control of robot arms (the paper's two-link arm, or yours from a URDF): simulate, run over iceoryx2, record, replay, benchmark"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the experiment of a config in one process and print its step metrics.
    Sim(commands::sim::SimArgs),
    /// Run the paper's two configs, compare with its reported figures, draw Figs. 4-7.
    Reproduce(commands::reproduce::ReproduceArgs),
    /// Run the loop as three processes over iceoryx2 (plant, controller, recorder).
    Run(commands::run::RunArgs),
    /// What is in a log: config, topics, steps, misses, gaps, latency.
    Info(commands::info::InfoArgs),
    /// The loop's records of a log (states, torques, timings, events) as JSON lines (for jq, pandas, scripts).
    Export(commands::export::ExportArgs),
    /// Step metrics and plots from one or more logs (several overlay).
    Report(commands::report::ReportArgs),
    /// Rebuild a finished, indexed log from one whose recorder died.
    Recover(commands::recover::RecoverArgs),
    /// The serial chain npd-rt reads from a URDF: joints, limits, friction, masses, G(q).
    Robot(commands::robot::RobotArgs),
    /// Republish a log over iceoryx2, or verify it by re-running controller or closed loop.
    Replay(commands::replay::ReplayArgs),
    /// Tune NPD or PD gains under the paper's constraints; compare both fairly; test robustness.
    Tune(commands::tune::TuneArgs),
    /// Step tasks over the workspace: is NPD better than PD beyond the paper's step? Paired statistics, plots.
    Campaign(commands::campaign::CampaignArgs),
    /// Benchmark jitter and latency against this machine's own timer and IPC baselines.
    Bench(commands::bench::BenchArgs),
    /// The echo side of the IPC baseline of `npd bench` (internal).
    #[command(hide = true)]
    BenchPong(commands::bench::PongArgs),
    /// The plant process of a loop (what `npd run` starts; also by hand).
    Plant(npd_nodes::args::ProcessArgs),
    /// The controller process of a loop.
    Controller(npd_nodes::args::ProcessArgs),
    /// The recorder process of a loop.
    Recorder(npd_nodes::args::ProcessArgs),
}

/// The commands that only print what they read or compute: piped into
/// `head`, they end quietly when the pipe closes (SIGPIPE's default, as a
/// Unix tool does) rather than panic in `println!`. Not the loop's
/// commands, whose processes must end on their own terms.
fn quiet_on_closed_pipe(c: &Command) -> bool {
    matches!(
        c,
        Command::Info(_)
            | Command::Export(_)
            | Command::Report(_)
            | Command::Sim(_)
            | Command::Robot(_)
    )
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if quiet_on_closed_pipe(&cli.command) {
        // SAFETY: before any thread starts; resets one signal's disposition.
        unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
    }
    let result = match &cli.command {
        Command::Sim(a) => commands::sim::run(a),
        Command::Reproduce(a) => commands::reproduce::run(a),
        Command::Run(a) => match commands::run::run(a) {
            Ok(code) => return ExitCode::from(code),
            Err(e) => Err(e),
        },
        Command::Info(a) => commands::info::run(a),
        Command::Robot(a) => commands::robot::run(a),
        Command::Export(a) => commands::export::run(a),
        Command::Recover(a) => match commands::recover::run(a) {
            Ok(code) => return ExitCode::from(code),
            Err(e) => Err(e),
        },
        Command::Bench(a) => commands::bench::run(a),
        Command::Tune(a) => commands::tune::run(a),
        Command::Campaign(a) => commands::campaign::run(a),
        Command::BenchPong(a) => commands::bench::pong(a),
        Command::Report(a) => commands::report::run(a),
        Command::Replay(a) => match commands::replay::run(a) {
            Ok(code) => return ExitCode::from(code),
            Err(e) => Err(e),
        },
        Command::Plant(a) => {
            return npd_nodes::shell::exit_code("plant", npd_nodes::plant::run(a).map(|_| ()));
        }
        Command::Controller(a) => {
            return npd_nodes::shell::exit_code(
                "controller",
                npd_nodes::controller::run(a).map(|_| ()),
            );
        }
        Command::Recorder(a) => {
            return npd_nodes::shell::exit_code(
                "recorder",
                npd_nodes::recorder::run(a).map(|_| ()),
            );
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", npd_nodes::shell::one_line(&e));
            ExitCode::from(npd_nodes::shell::failure_status(&e))
        }
    }
}
