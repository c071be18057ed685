//! `npd export FILE.mcap`: every record of the loop's topics as JSON
//! lines, for `jq`, pandas and scripts; logs of any format. A step of
//! format 3 (one `/npd/step` message) is its three records, each named by
//! its topic of format 2 (`/npd/state`, `/npd/torque`, `/npd/timing`), so
//! that a script reads every format alike.

use std::io::{BufWriter, Write};
use std::path::PathBuf;

use anyhow::Result;
use npd_log::format::TOPIC_EVENTS;
use npd_log::format::v2::{TOPIC_STATE, TOPIC_TIMING, TOPIC_TORQUE};
use npd_log::read::{LogReader, Message};
use serde::Serialize;

/// Arguments of `npd export`.
#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// A log written by `npd run` (any format).
    pub log: PathBuf,
}

/// One line of the output.
#[derive(Serialize)]
struct Line<'a, T: Serialize> {
    topic: &'a str,
    /// The message's log time (states only, as the reader gives it).
    #[serde(skip_serializing_if = "Option::is_none")]
    log_time_ns: Option<u64>,
    record: &'a T,
}

fn line<T: Serialize>(
    out: &mut impl Write,
    topic: &str,
    log_time_ns: Option<u64>,
    record: &T,
) -> std::io::Result<()> {
    let l = Line {
        topic,
        log_time_ns,
        record,
    };
    serde_json::to_writer(&mut *out, &l)?;
    out.write_all(b"\n")
}

/// Runs `npd export`: one JSON object per message of `/npd/state`,
/// `/npd/torque`, `/npd/timing` and `/npd/events`, in file order, as
/// `{"topic": …, "record": {…}}` with the fields of `npd_log::records`
/// (`log_time_ns` too for states). A closed pipe (`| head`) ends it quietly.
pub fn run(args: &ExportArgs) -> Result<()> {
    let mut r = LogReader::open(&args.log)?;
    let stdout = std::io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    while let Some(m) = r.next_message()? {
        let written = match &m {
            Message::State {
                log_time_ns,
                record,
            } => line(&mut out, TOPIC_STATE, Some(*log_time_ns), record),
            Message::Torque(t) => line(&mut out, TOPIC_TORQUE, None, t),
            Message::Timing(t) => line(&mut out, TOPIC_TIMING, None, t),
            Message::Event(e) => line(&mut out, TOPIC_EVENTS, None, e),
        };
        match written {
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => return Ok(()),
            other => other?,
        }
    }
    match out.flush() {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => return Ok(()),
        other => other?,
    }
    let overview = r.finish()?;
    // An unfinished or rebuilt log is said, as npd info says it.
    if let Some(note) = super::recovery_note(&overview) {
        eprintln!("npd export: note: {note}");
    }
    Ok(())
}
