//! `npd recover FILE.mcap [-o OUT] [--json]`: rebuild a finished, indexed log
//! from one whose recorder died (the file viewers refuse), like `mcap recover`.
//!
//! Exit status: 0 when every complete chunk was read; 1 when damage was
//! found (the readable rest is still written, and each damaged part named)
//! or the file is not MCAP; 2 when OUT is FILE itself.

use std::path::{Path, PathBuf};

use anyhow::Result;
use npd_log::recover::{Recovery, finished_file, recover};
use npd_protocol::RunDir;

/// Arguments of `npd recover`.
#[derive(Debug, clap::Args)]
pub struct RecoverArgs {
    /// An unfinished log (its recorder was killed).
    pub log: PathBuf,
    /// Where to write the rebuilt log (default: FILE with `.recovered.mcap`).
    #[arg(short, long, value_name = "OUT")]
    pub output: Option<PathBuf>,
    /// Print what was done as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// `run.mcap` → `run.recovered.mcap`.
pub fn default_output(log: &Path) -> PathBuf {
    let stem = log.file_stem().unwrap_or_default().to_string_lossy();
    log.with_file_name(format!("{stem}.recovered.mcap"))
}

/// Runs `npd recover`; returns the exit status.
pub fn run(args: &RecoverArgs) -> Result<u8> {
    let out = args
        .output
        .clone()
        .unwrap_or_else(|| default_output(&args.log));
    if npd_log::recover::same_file(&args.log, &out) {
        eprintln!(
            "error: -o {} is the input itself: give another file (the input is kept as evidence)",
            out.display()
        );
        return Ok(2);
    }
    if finished_file(&args.log)? == Some(true) && readable(&args.log)? {
        if args.json {
            println!(
                "{}",
                serde_json::json!({"input": args.log, "finished": true})
            );
        } else {
            println!(
                "{} is a finished log: nothing to recover",
                args.log.display()
            );
        }
        return Ok(0);
    }
    // A log of no step is no log (`npd info` would refuse it): none is
    // written, and an existing OUT is left as it was.
    let Some(r) = npd_log::recover::recover_if(&args.log, &out, |r| r.states > 0)? else {
        anyhow::bail!(
            "{}: no complete chunk holds a step (only its header survived): nothing to recover",
            args.log.display()
        );
    };
    if args.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        print!("{}", render(&r));
    }
    Ok(if r.skipped.is_empty() { 0 } else { 1 })
}

/// Whether a finished log reads to its end: a damaged one (a chunk whose
/// CRC fails) is rebuilt from its readable chunks like an unfinished one.
fn readable(log: &Path) -> Result<bool> {
    let mut r = npd_log::read::LogReader::open(log)?;
    loop {
        match r.next_message() {
            Ok(Some(_)) => {}
            Ok(None) => return Ok(r.finish().is_ok()),
            Err(npd_log::error::LogError::CorruptFinished { .. }) => return Ok(false),
            Err(e) => return Err(e.into()),
        }
    }
}

/// What was done, in words.
pub fn render(r: &Recovery) -> String {
    let mut o = format!(
        "recovered {} steps ({} messages in {} complete chunks, {} attachments) from {} into {}\n",
        r.states,
        r.messages,
        r.chunks,
        r.attachments,
        r.input.display(),
        r.output.display()
    );
    if r.torn_end {
        o += "the file ended inside the chunk its recorder was writing: what that chunk held is lost\n";
    }
    for s in &r.skipped {
        o += &format!("DAMAGED, skipped: {s}\n");
    }
    o
}

/// After a run: when `DIR/run.mcap` has no end (its recorder died), moves it
/// to `DIR/run.unfinished.mcap` and rebuilds `DIR/run.mcap` from it, so the
/// log the run leaves opens in a viewer. Returns what was done, in words.
pub fn after_recorder_died(dir: &Path) -> Option<String> {
    let run = RunDir::new(dir);
    let log = run.log();
    if finished_file(&log).ok()? != Some(false) {
        return None;
    }
    let kept = run.unfinished_log();
    if let Err(e) = std::fs::rename(&log, &kept) {
        return Some(format!(
            "the log is unfinished and could not be moved aside for recovery: {e}"
        ));
    }
    Some(match recover(&kept, &log) {
        Ok(r) => format!(
            "the log had no end: {} was rebuilt from its {} complete chunks ({} steps){}; the file as the recorder left it is {}",
            log.display(),
            r.chunks,
            r.states,
            if r.skipped.is_empty() {
                String::new()
            } else {
                format!(", DAMAGED parts skipped: {}", r.skipped.join("; "))
            },
            kept.display()
        ),
        Err(e) => {
            let _ = std::fs::rename(&kept, &log);
            format!("the log is unfinished and could not be rebuilt: {e}")
        }
    })
}
