//! `npd sim CONFIG [--json] [--out DIR]`: the experiment in one process.

use std::io::BufWriter;
use std::path::PathBuf;

use anyhow::{Context, Result};

use npd_report::report::{MetricsReport, Run, write_run_figures};
use npd_sim::simulate_arm;

/// Arguments of `npd sim`.
#[derive(Debug, clap::Args)]
pub struct SimArgs {
    /// Experiment config (TOML), e.g. configs/paper-npd.toml.
    pub config: PathBuf,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Also write trajectory.csv and plots into this directory.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// Runs `npd sim`.
pub fn run(args: &SimArgs) -> Result<()> {
    let cfg = super::load_config(&args.config)?;
    super::require_builtin_law(&cfg, &args.config, "npd sim")?;
    super::require_memory_for_steps(&cfg, &args.config)?;
    let chain = npd_model::config::robot_chain(&args.config)?;
    let traj = simulate_arm(&cfg, chain)
        .with_context(|| format!("simulating {}", args.config.display()))?;
    let kind = cfg.controller.law.kind();
    let report = MetricsReport::new(&args.config.display().to_string(), kind, &traj);
    if let Some(dir) = &args.out {
        super::create_dir(dir)?;
        let csv = dir.join("trajectory.csv");
        let f =
            std::fs::File::create(&csv).with_context(|| format!("creating {}", csv.display()))?;
        traj.write_csv(BufWriter::new(f))
            .with_context(|| format!("writing {}", csv.display()))?;
        write_run_figures(dir, kind, Run::of(&kind.to_uppercase(), &traj))?;
    }
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print!("{}", report.table());
        if let Some(dir) = &args.out {
            println!("wrote trajectory.csv and plots to {}", dir.display());
        }
    }
    Ok(())
}
