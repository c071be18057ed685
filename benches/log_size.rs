//! Bytes per step on disk against the writer's time per step, for the
//! zstd levels and chunk sizes tried (docs/logs.md, "Size and speed").
//!
//! Re-writes the records of a real log through `McapLog` (the recorder's
//! writer) once per setting, interleaved over rounds, and prints a table:
//! the median time per step over the rounds, and the file's size per step.
//! The log is `NPD_BENCH_LOG` (a run's `run.mcap`, e.g. a 20 s realtime
//! run, whose timing has the machine's jitter), else the paper's NPD run
//! simulated in-process (its timing fields then come from a fixed
//! pseudo-random sequence).
//!
//! `cargo bench --bench log_size` (`NPD_BENCH_ROUNDS`, default 5).

#[path = "step_records.rs"]
mod step_records;

use std::path::Path;
use std::time::Instant;

use npd_log::npd_msgs::StepParts;
use npd_log::read::{LogReader, Message};
use npd_log::records::{EventRecord, StateRecord, TimingRecord, TorqueRecord};
use npd_log::robot::ArmGeometry;
use npd_log::write::{McapLog, Timeline};
use npd_model::Config;

/// The settings tried: (zstd level, chunk bytes); `NPD_BENCH_SETTINGS`
/// (`LEVEL:KIB,…`) picks others.
const SETTINGS: [(u32, u64); 9] = [
    (1, 256 << 10),
    (3, 256 << 10),
    (3, 1 << 20),
    (6, 256 << 10),
    (6, 1 << 20),
    (9, 1 << 20),
    (12, 1 << 20),
    (15, 1 << 20),
    (19, 1 << 20),
];

fn messages(cfg: &mut Config) -> Vec<(u64, Message)> {
    if let Ok(p) = std::env::var("NPD_BENCH_LOG") {
        let path = Path::new(&p);
        let mut r = LogReader::open(path).unwrap();
        let mut out = Vec::new();
        let mut wall = 0;
        while let Some(m) = r.next_message().unwrap() {
            if let Message::State { log_time_ns, .. } = &m {
                wall = *log_time_ns;
            }
            out.push((wall, m));
        }
        *cfg = r.finish().unwrap().config(path).unwrap();
        return out;
    }
    let traj = npd_sim::simulate(cfg).unwrap();
    let mut x = 0x9e37_79b9_7f4a_7c15u64;
    let mut out = Vec::new();
    for s in &traj.steps {
        x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
        let (state, torque, timing) = step_records::of(s, cfg, x >> 33);
        let wall = 1_700_000_000_000_000_000 + s.k * 1_000_000 + (x >> 40) % 50_000;
        out.push((
            wall,
            Message::State {
                log_time_ns: wall,
                record: state,
            },
        ));
        out.push((wall, Message::Torque(torque)));
        out.push((wall, Message::Timing(timing)));
    }
    out
}

/// What the writer is given: a step (its state, and its torque with its
/// timing) or an event, with its wall time (held in one Vec, unboxed).
#[allow(clippy::large_enum_variant)]
enum Item {
    Step(
        u64,
        Option<StateRecord>,
        Option<(TorqueRecord, TimingRecord)>,
    ),
    Event(u64, EventRecord),
}

/// The messages as the recorder hands them to the writer: each state with
/// the torque and timing of its step (they come in that order, per step).
fn items(msgs: Vec<(u64, Message)>) -> Vec<Item> {
    let mut out = Vec::new();
    let mut state: Option<(u64, StateRecord)> = None;
    let mut torque = None;
    for (wall, m) in msgs {
        match m {
            Message::State { record, .. } => {
                if let Some((w, s)) = state.replace((wall, record)) {
                    out.push(Item::Step(w, Some(s), None));
                }
            }
            Message::Torque(t) => torque = Some(t),
            Message::Timing(timing) => {
                let s = state.take_if(|(_, s)| s.seq == timing.seq);
                let w = s.as_ref().map_or(wall, |(w, _)| *w);
                let t = torque.take().expect("a torque before its timing");
                out.push(Item::Step(w, s.map(|(_, s)| s), Some((t, timing))));
            }
            Message::Event(e) => out.push(Item::Event(wall, e)),
        }
    }
    out
}

/// Writes every item with one setting; (seconds, bytes).
fn write(items: &[Item], cfg: &Config, level: u32, chunk: u64, path: &Path) -> (f64, u64) {
    let start = Instant::now();
    let mut log = McapLog::create_with(path, Timeline::WallClock, chunk, level)
        .unwrap()
        .with_robot(ArmGeometry::of(cfg).expect("the paper's arm"));
    for item in items {
        match item {
            Item::Step(wall, state, report) => {
                let parts = StepParts {
                    state: state.as_ref(),
                    report: report.as_ref().map(|(t, m)| (t, m)),
                };
                log.step(*wall, parts)
            }
            Item::Event(wall, e) => log.event(*wall, e),
        }
        .unwrap();
    }
    log.finish().unwrap();
    let secs = start.elapsed().as_secs_f64();
    (secs, std::fs::metadata(path).unwrap().len())
}

fn main() {
    let mut cfg =
        Config::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/paper-npd.toml"))
            .unwrap();
    let msgs = items(messages(&mut cfg));
    let steps = msgs
        .iter()
        .filter(|i| matches!(i, Item::Step(_, Some(_), _)))
        .count() as f64;
    let rounds: usize = std::env::var("NPD_BENCH_ROUNDS")
        .ok()
        .and_then(|r| r.parse().ok())
        .unwrap_or(5);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("size.mcap");
    let settings: Vec<(u32, u64)> = match std::env::var("NPD_BENCH_SETTINGS") {
        Ok(s) => s
            .split(',')
            .map(|p| {
                let (l, k) = p.split_once(':').expect("LEVEL:KIB");
                (l.parse().unwrap(), k.parse::<u64>().unwrap() << 10)
            })
            .collect(),
        Err(_) => SETTINGS.to_vec(),
    };
    let mut times = vec![Vec::new(); settings.len()];
    let mut sizes = vec![0u64; settings.len()];
    for _ in 0..rounds {
        for (i, (level, chunk)) in settings.iter().enumerate() {
            let (secs, bytes) = write(&msgs, &cfg, *level, *chunk, &path);
            times[i].push(secs / steps * 1e6);
            sizes[i] = bytes;
        }
    }
    println!("{} steps, {rounds} rounds (interleaved)", steps as u64);
    println!("zstd level  chunk [KiB]  B/step  writer us/step (median, min-max)");
    for (i, (level, chunk)) in settings.iter().enumerate() {
        let t = &mut times[i];
        t.sort_by(f64::total_cmp);
        println!(
            "{level:>10}  {:>11}  {:>6.1}  {:>6.2} ({:.2}-{:.2})",
            chunk >> 10,
            sizes[i] as f64 / steps,
            t[t.len() / 2],
            t[0],
            t[t.len() - 1]
        );
    }
}
