//! `npd report FILE.mcap… [--out DIR] [--json]`: the step metrics of
//! `npd sim` and plots, computed from recorded logs; several logs overlay.

use std::path::{Path, PathBuf};

use anyhow::Result;
use npd_protocol::names::hist;
use npd_protocol::run_dir::hlog_attachment;
use npd_report::report::{
    MetricsReport, Run, error_figure, gains_figure, latency_figure, step_response_figure,
    torque_figure,
};

/// Arguments of `npd report`.
#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// One or more logs written by `npd run`.
    #[arg(required = true)]
    pub logs: Vec<PathBuf>,
    /// Directory for the plots (PNG and SVG).
    #[arg(long, value_name = "DIR", default_value = "out/report")]
    pub out: PathBuf,
    /// Print one JSON object per log (the object of `npd sim --json`).
    #[arg(long)]
    pub json: bool,
}

fn label(path: &Path, controller: &str, several: bool) -> String {
    let c = controller.to_uppercase();
    if !several {
        return c;
    }
    // out/npd/run.mcap → "NPD (npd)"; a.mcap → "NPD (a)".
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned());
    let dir = path
        .parent()
        .and_then(Path::file_name)
        .map(|s| s.to_string_lossy().into_owned());
    let tag = match stem.as_deref() {
        Some("run") => dir.or(stem),
        _ => stem,
    };
    format!("{c} ({})", tag.unwrap_or_default())
}

/// Runs `npd report`.
pub fn run(args: &ReportArgs) -> Result<()> {
    let several = args.logs.len() > 1;
    let (mut names, mut curves, mut hists) = (Vec::new(), Vec::new(), Vec::new());
    for path in &args.logs {
        let (log, cfg, steps) =
            super::scan_log(path, |_, cfg| Ok(super::StepStream::new(cfg, true)))?;
        let kind = cfg.controller.law.kind();
        let report = MetricsReport::of_score(&path.display().to_string(), kind, &steps.score);
        if args.json {
            println!("{}", serde_json::to_string(&report)?);
        } else {
            print!("{}", report.table());
            if let Some(note) = super::recovery_note(&log) {
                println!("note: {note}");
            }
            println!();
        }
        let name = label(path, kind, several);
        hists.extend(
            hist::ALL
                .iter()
                .filter(|n| {
                    [
                        hist::PLANT_WAKE_LATE,
                        hist::PLANT_ROUND_TRIP,
                        hist::CONTROLLER_COMPUTE,
                    ]
                    .contains(n)
                })
                .filter_map(|n| {
                    let bytes = log.attachments.get(&hlog_attachment(n))?;
                    let h = npd_realtime::latency::read_hlog(bytes).ok()?;
                    (!h.is_empty()).then(|| (format!("{name} {n}"), h))
                }),
        );
        curves.push(steps.curves.expect("asked for"));
        names.push(name);
    }
    let runs: Vec<Run<'_>> = names
        .iter()
        .zip(curves)
        .map(|(name, curves)| Run { name, curves })
        .collect();
    super::create_dir(&args.out)?;
    let o = &args.out;
    step_response_figure("Joint positions with target and 2 % band", &runs).save(o, "position")?;
    error_figure("Position errors with the 2 % band", &runs).save(o, "error")?;
    torque_figure("Commanded and applied torques with the limits", &runs).save(o, "torque")?;
    gains_figure("Proportional gain in force, k_p(e) (eq. 3)", &runs, false).save(o, "gain-kp")?;
    gains_figure("Derivative gain in force, k_d(e) (eq. 4)", &runs, true).save(o, "gain-kd")?;
    if !hists.is_empty() {
        latency_figure("Latency distribution of the run", &hists).save(o, "latency")?;
    }
    if !args.json {
        println!(
            "plots (PNG and SVG) in {}: position, error, torque, gain-kp, gain-kd{}",
            o.display(),
            if hists.is_empty() { "" } else { ", latency" }
        );
    }
    Ok(())
}
