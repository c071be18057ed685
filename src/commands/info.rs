//! `npd info FILE.mcap [--json]`: what is in a log at a glance.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::Result;
use npd_log::format::meta;
use npd_protocol::run_dir::hlog_attachment;
use serde::Serialize;

use npd_protocol::names::hist;
use npd_report::report::{LatencyLine, latency_table};

/// Arguments of `npd info`.
#[derive(Debug, clap::Args)]
pub struct InfoArgs {
    /// A log written by `npd run`.
    pub log: PathBuf,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Serialize)]
struct TopicInfo {
    count: u64,
    /// Messages a second of log time; none for a topic of fewer than
    /// [`MIN_MESSAGES_FOR_A_RATE`] messages (events, the URDF).
    rate_hz: Option<f64>,
}

/// Fewer messages than this give no rate: two events 0.4 ms apart are not
/// a 2 kHz topic.
const MIN_MESSAGES_FOR_A_RATE: u64 = 10;

#[derive(Debug, Serialize)]
struct Info {
    path: PathBuf,
    finished: bool,
    /// The log format: 3 (ROS 2's CDR and ros2msg, a step one message), 2
    /// (the same, a step on three topics) or 1 (JSON, before 0.2).
    format: u8,
    recovery: Option<String>,
    metadata: BTreeMap<String, String>,
    /// Log time of the first message [ns since the Unix epoch]: where a
    /// viewer's timeline starts.
    start_ns: u64,
    /// Log time of the last message [ns].
    end_ns: u64,
    duration_s: f64,
    topics: BTreeMap<String, TopicInfo>,
    steps_planned: u64,
    steps_recorded: usize,
    missing: Vec<(u64, u64)>,
    deadline_misses: usize,
    torques_rejected: usize,
    events: BTreeMap<String, usize>,
    latency: Vec<LatencyLine>,
}

/// Runs `npd info`.
pub fn run(args: &InfoArgs) -> Result<()> {
    let (log, cfg, ()) = super::scan_log(&args.log, |_, _| Ok(()))?;
    let first = log.topics.values().map(|t| t.first_ns).min().unwrap_or(0);
    let last = log.topics.values().map(|t| t.last_ns).max().unwrap_or(0);
    let duration_s = last.saturating_sub(first) as f64 / 1e9;
    let topics = log
        .topics
        .iter()
        .map(|(k, t)| {
            let span = t.last_ns.saturating_sub(t.first_ns) as f64 / 1e9;
            let rate_hz = (t.count >= MIN_MESSAGES_FOR_A_RATE && span > 0.0)
                .then(|| (t.count - 1) as f64 / span);
            (
                k.clone(),
                TopicInfo {
                    count: t.count,
                    rate_hz,
                },
            )
        })
        .collect();
    let events = log
        .events
        .iter()
        .map(|(k, &n)| (k.clone(), n as usize))
        .collect();
    let latency = hist::ALL
        .iter()
        .filter_map(|n| LatencyLine::from_hlog(n, log.attachments.get(&hlog_attachment(n))?))
        .collect();
    let mut metadata = log.metadata.clone();
    metadata.remove(meta::CONFIG);
    let info = Info {
        path: args.log.clone(),
        finished: log.finished,
        format: log.format,
        recovery: super::recovery_note(&log),
        metadata,
        start_ns: first,
        end_ns: last,
        duration_s,
        topics,
        steps_planned: cfg.loop_.steps(),
        steps_recorded: log.states as usize,
        missing: log.state_gaps.clone(),
        deadline_misses: log.deadline_misses as usize,
        torques_rejected: log.torques_rejected as usize,
        events,
        latency,
    };
    if args.json {
        println!("{}", serde_json::to_string(&info)?);
        return Ok(());
    }
    let m = |k: &str| info.metadata.get(k).map_or("?", String::as_str);
    println!(
        "log: {}{}",
        info.path.display(),
        match (info.finished, &info.recovery) {
            (true, _) => "",
            (false, Some(_)) => " (rebuilt by npd recover)",
            (false, None) =>
                " (UNFINISHED: its recorder did not close it; read up to its last complete chunk)",
        }
    );
    if let Some(r) = &info.recovery {
        println!("note: {r}");
    }
    println!(
        "run {}: {} mode, {} controller, wake {}, host {}, npd-rt {}",
        m(meta::RUN_ID),
        m(meta::MODE),
        m(meta::CONTROLLER),
        m(meta::WAKE),
        m(meta::HOST),
        m(meta::VERSION)
    );
    println!(
        "config: {} ({} Hz, {} s planned = {} steps)",
        m(meta::CONFIG_PATH),
        m(meta::RATE_HZ),
        m(meta::DURATION_S),
        info.steps_planned
    );
    println!(
        "format: {}; duration: {:.3} s of log time",
        match info.format {
            3 => "3 (ROS 2: cdr messages, ros2msg schemas; a step one /npd/step message)",
            2 => "2 (ROS 2: cdr, ros2msg; a step on /npd/state, /npd/torque, /npd/timing)",
            1 => "1 (JSON, written before npd-rt 0.2)",
            _ => "unknown",
        },
        info.duration_s
    );
    println!("{:<20}{:>10}{:>12}", "topic", "messages", "rate [Hz]");
    for (k, t) in &info.topics {
        let rate = t.rate_hz.map_or("-".into(), |r| format!("{r:.1}"));
        println!("{:<20}{:>10}{:>12}", k, t.count, rate);
    }
    let missing: u64 = info.missing.iter().map(|g| g.1).sum();
    println!(
        "steps: {} recorded, {} missing{}; deadline misses: {}; torques rejected: {}",
        info.steps_recorded,
        missing,
        if missing > 0 {
            format!(
                " ({})",
                info.missing
                    .iter()
                    .map(|(a, n)| format!("{a}..{}", a + n - 1))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        } else {
            String::new()
        },
        info.deadline_misses,
        info.torques_rejected
    );
    println!(
        "events: {}",
        info.events
            .iter()
            .map(|(k, n)| format!("{k} {n}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    if !info.latency.is_empty() {
        print!("{}", latency_table(&info.latency));
    }
    Ok(())
}
