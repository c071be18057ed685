//! Interleaved rounds: every condition (timer baseline, IPC baseline per
//! wake-up mechanism, full loop per mechanism, lockstep per mechanism) once
//! per round, in a seeded shuffled order, so that the machine's drift and
//! stalls fall on every condition alike. Each condition's histograms are kept
//! per round (for the bootstrap) and merged (for the table).

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, SystemTime};

use anyhow::{Result, bail};
use hdrhistogram::Histogram;
use npd_analysis::stats::RoundSet;
use npd_model::Config;
use npd_model::config::{Mode, RawWake};
use npd_protocol::run_dir::{Process, RunDir};
use npd_realtime::latency::{Latency, read_hlog, write_hlog};
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

use super::args::{BenchArgs, wake_name};
use super::baselines::{ipc_baseline, timer_baseline};
use crate::commands::run::{RunArgs, RunSummary, launch};

/// One thing measured once per round.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Condition {
    /// The bare periodic thread.
    Timer,
    /// The bare iceoryx2 ping-pong with this wake-up mechanism.
    Ipc(RawWake),
    /// The full realtime loop.
    Loop(RawWake),
    /// The full loop in lockstep.
    Lockstep(RawWake),
    /// The full realtime loop with the live view serving a viewer
    /// (`--live`).
    Live(RawWake),
    /// Condition B of `--vs` / `--vs-controller-cmd`: the full realtime
    /// loop with B's config or controller.
    VsLoop(RawWake),
    /// Condition B in lockstep.
    VsLockstep(RawWake),
}

/// Which condition of a `--vs` comparison a loop run measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// `--config` / `--controller-cmd`.
    A,
    /// `--vs` / `--vs-controller-cmd`.
    B,
}

/// The name prefix of condition B's distributions (`vs_loop_*/WAKE`) and
/// the key prefix of its lockstep rates (`vs/WAKE`).
pub const VS: &str = "vs";

impl Condition {
    /// `timer`, `ipc/event`, `loop/spin`, `lockstep/spin-then-block`.
    pub fn label(&self) -> String {
        match self {
            Condition::Timer => "timer".into(),
            Condition::Ipc(w) => format!("ipc/{}", wake_name(*w)),
            Condition::Loop(w) => loop_label(&wake_name(*w)),
            Condition::Lockstep(w) => format!("lockstep/{}", wake_name(*w)),
            Condition::Live(w) => format!("live/{}", wake_name(*w)),
            Condition::VsLoop(w) => vs_loop_label(&wake_name(*w)),
            Condition::VsLockstep(w) => format!("{VS}-lockstep/{}", wake_name(*w)),
        }
    }
}

/// The label of the realtime loop under mechanism `wake`: `loop/WAKE`.
pub fn loop_label(wake: &str) -> String {
    format!("loop/{wake}")
}

/// The label of condition B's realtime loop: `vs-loop/WAKE`.
pub fn vs_loop_label(wake: &str) -> String {
    format!("{VS}-loop/{wake}")
}

/// The conditions of one round, in a fixed order (shuffled per round);
/// with `vs`, condition B's loop beside A's.
pub fn conditions(
    realtime: bool,
    lockstep: bool,
    live: bool,
    vs: bool,
    wakes: &[RawWake],
) -> Vec<Condition> {
    let mut c = Vec::new();
    if realtime {
        c.push(Condition::Timer);
        for w in wakes {
            c.push(Condition::Ipc(*w));
            c.push(Condition::Loop(*w));
            if live {
                c.push(Condition::Live(*w));
            }
            if vs {
                c.push(Condition::VsLoop(*w));
            }
        }
    }
    if lockstep {
        for w in wakes {
            c.push(Condition::Lockstep(*w));
            if vs {
                c.push(Condition::VsLockstep(*w));
            }
        }
    }
    c
}

/// The order of the conditions in each round, from `seed`.
pub fn schedule(n_conditions: usize, rounds: usize, seed: u64) -> Vec<Vec<usize>> {
    let mut rng = StdRng::seed_from_u64(seed);
    (0..rounds)
        .map(|_| shuffled(n_conditions, &mut rng))
        .collect()
}

/// A seeded shuffle of `0..n`: the order of the conditions in one round.
fn shuffled(n: usize, rng: &mut StdRng) -> Vec<usize> {
    let mut v: Vec<usize> = (0..n).collect();
    v.shuffle(rng);
    v
}

/// Everything the rounds measured, round by round, as saved in bench.json:
/// enough to recompute every figure and interval (`npd bench --compare`).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoundsData {
    /// The order the conditions ran in, per round.
    pub order: Vec<Vec<String>>,
    /// Distribution name → each round's histogram as an HdrHistogram
    /// interval log (values in ns).
    pub hlog: BTreeMap<String, Vec<String>>,
    /// Wake-up mechanism → each round's lockstep steps per second (`vs/WAKE`
    /// for condition B).
    pub lockstep_steps_per_second: BTreeMap<String, Vec<f64>>,
    /// Realtime loop condition (`loop/WAKE`, `vs-loop/WAKE`) → each round's
    /// deadline misses (absent in results saved before `--vs`).
    #[serde(default)]
    pub deadline_misses: BTreeMap<String, Vec<u64>>,
}

/// What the rounds collected, in memory.
#[derive(Debug, Default)]
pub struct Collected {
    /// Rounds run.
    pub rounds: usize,
    /// Distribution names in table order.
    pub names: Vec<String>,
    /// Distribution name → one histogram per round.
    pub hists: BTreeMap<String, Vec<Histogram<u64>>>,
    /// Distribution name → periods without an answer in time, all rounds.
    pub misses: BTreeMap<String, u64>,
    /// Mechanism → causes of the realtime loop's deadline misses, all rounds.
    pub miss_causes: BTreeMap<String, BTreeMap<String, u64>>,
    /// Mechanism → causes of the IPC baseline's deadline misses, all rounds.
    pub ipc_miss_causes: BTreeMap<String, BTreeMap<String, u64>>,
    /// Mechanism → causes of the lockstep loop's deadline misses.
    pub lockstep_miss_causes: BTreeMap<String, BTreeMap<String, u64>>,
    /// Mechanism → each round's lockstep steps per second.
    pub lockstep: BTreeMap<String, Vec<f64>>,
    /// Mechanism → CPU % of the ping-pong, per round.
    pub ipc_cpu: BTreeMap<String, Vec<f64>>,
    /// Mechanism → CPU % of plant + controller, per round.
    pub loop_cpu: BTreeMap<String, Vec<f64>>,
    /// Mechanism → largest peak RSS per process over the rounds.
    pub peak_rss: BTreeMap<String, BTreeMap<String, u64>>,
    /// The order of each round, as labels.
    pub order: Vec<Vec<String>>,
    /// Run ids of every measurement.
    pub run_ids: Vec<String>,
    /// SCHED_FIFO granted to the timer baseline.
    pub fifo: bool,
    /// Mechanism → messages the `--live` viewer received, all rounds.
    pub live_messages: BTreeMap<String, u64>,
    /// Mechanism → the `--live` loop's deadline misses, all rounds.
    pub live_misses: BTreeMap<String, u64>,
    /// Realtime loop condition label → each round's deadline misses.
    pub round_misses: BTreeMap<String, Vec<u64>>,
}

impl Collected {
    fn put(&mut self, name: &str, round: usize, h: Histogram<u64>) {
        if !self.hists.contains_key(name) {
            self.names.push(name.to_owned());
        }
        let v = self.hists.entry(name.to_owned()).or_default();
        while v.len() < round {
            v.push(Latency::new(name).hist);
        }
        v.push(h);
    }

    fn put_misses(&mut self, label: String, round: usize, n: u64) {
        let v = self.round_misses.entry(label).or_default();
        v.resize(round, 0);
        v.push(n);
    }

    /// Pads every distribution to `rounds` (a loop round in which a
    /// histogram stayed empty wrote no file).
    fn finish(&mut self) {
        for (name, v) in &mut self.hists {
            while v.len() < self.rounds {
                v.push(Latency::new(name.as_str()).hist);
            }
        }
        for v in self.round_misses.values_mut() {
            v.resize(self.rounds, 0);
        }
    }

    /// The histogram of `name` merged over all rounds.
    pub fn merged(&self, name: &str) -> Latency {
        let mut l = Latency::new(name);
        for h in self.hists.get(name).into_iter().flatten() {
            let _ = l.hist.add(h);
        }
        l
    }

    /// The rounds as saved in bench.json.
    pub fn data(&self) -> Result<RoundsData> {
        let mut hlog = BTreeMap::new();
        for (name, v) in &self.hists {
            let texts = v
                .iter()
                .map(|h| {
                    let mut b = Vec::new();
                    write_hlog(h, &mut b, name, SystemTime::UNIX_EPOCH, Duration::ZERO)?;
                    Ok(String::from_utf8_lossy(&b).into_owned())
                })
                .collect::<std::io::Result<Vec<_>>>()?;
            hlog.insert(name.clone(), texts);
        }
        Ok(RoundsData {
            order: self.order.clone(),
            hlog,
            lockstep_steps_per_second: self.lockstep.clone(),
            deadline_misses: self.round_misses.clone(),
        })
    }
}

/// Bucket `(value, count)` pairs of a histogram, for [`RoundSet`].
pub fn pairs(h: &Histogram<u64>) -> Vec<(u64, u64)> {
    h.iter_recorded()
        .map(|v| (v.value_iterated_to(), v.count_at_value()))
        .collect()
}

/// The rounds' distributions ready for the statistics: decoded from
/// bench.json or taken from memory.
#[derive(Debug, Clone)]
pub struct Sets {
    /// Rounds.
    pub rounds: usize,
    /// Distribution name → its rounds.
    pub dist: BTreeMap<String, RoundSet>,
    /// Mechanism → each round's lockstep steps per second.
    pub lockstep: BTreeMap<String, Vec<f64>>,
    /// Realtime loop condition label → each round's deadline misses.
    pub misses: BTreeMap<String, Vec<u64>>,
}

impl Sets {
    /// From collected rounds.
    pub fn of(c: &Collected) -> Sets {
        Sets {
            rounds: c.rounds,
            dist: c
                .hists
                .iter()
                .map(|(n, v)| {
                    let p: Vec<_> = v.iter().map(pairs).collect();
                    (n.clone(), RoundSet::new(&p))
                })
                .collect(),
            lockstep: c.lockstep.clone(),
            misses: c.round_misses.clone(),
        }
    }

    /// From saved rounds; `Err` names what does not fit.
    pub fn from_data(d: &RoundsData, rounds: usize) -> Result<Sets, String> {
        let mut dist = BTreeMap::new();
        for (name, texts) in &d.hlog {
            if texts.len() != rounds {
                return Err(format!("{name} has {} rounds, not {rounds}", texts.len()));
            }
            let p = texts
                .iter()
                .map(|t| read_hlog(t.as_bytes()).map(|h| pairs(&h)))
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| format!("{name}: {e}"))?;
            dist.insert(name.clone(), RoundSet::new(&p));
        }
        for (w, v) in &d.lockstep_steps_per_second {
            if v.len() != rounds {
                return Err(format!("lockstep/{w} has {} rounds, not {rounds}", v.len()));
            }
        }
        for (label, v) in &d.deadline_misses {
            if v.len() != rounds {
                return Err(format!(
                    "misses of {label} have {} rounds, not {rounds}",
                    v.len()
                ));
            }
        }
        Ok(Sets {
            rounds,
            dist,
            lockstep: d.lockstep_steps_per_second.clone(),
            misses: d.deadline_misses.clone(),
        })
    }
}

fn loop_run(
    args: &BenchArgs,
    side: Side,
    wake: RawWake,
    mode: Mode,
    duration: f64,
    out: &Path,
    live: Option<String>,
) -> Result<RunSummary> {
    let (config, controller_cmd) = match side {
        Side::A => (&args.config, &args.controller_cmd),
        Side::B => (
            args.vs.as_ref().unwrap_or(&args.config),
            if args.vs_controller_cmd.is_some() {
                &args.vs_controller_cmd
            } else {
                &args.controller_cmd
            },
        ),
    };
    let (summary, code) = launch(&RunArgs {
        config: config.clone(),
        mode: Some(mode),
        duration: Some(duration),
        rate: args.rate,
        out: out.to_owned(),
        json: true,
        restart_controller: false,
        run_id: None,
        wake: Some(wake),
        allow_fault_injection: false,
        controller_cmd: controller_cmd.clone(),
        live,
        live_rate: args.live_rate,
        announce_live: false,
    })?;
    if summary.steps_run == 0 || code == 1 || code == 2 {
        let which = if side == Side::B {
            " of condition B"
        } else {
            ""
        };
        let (mode, wake) = (mode.name(), wake_name(wake));
        bail!("the {mode} loop{which} with {wake} wake-ups failed (status {code})");
    }
    Ok(summary)
}

fn add_causes(into: &mut BTreeMap<String, u64>, from: &BTreeMap<String, u64>) {
    for (k, v) in from {
        *into.entry(k.clone()).or_default() += v;
    }
}

/// Keeps a loop run's histograms (its `DIR/latency/*.hlog`) as round `round`
/// of `PREFIX_NAME/WAKE`.
fn put_run_latencies(
    into: &mut Collected,
    s: &RunSummary,
    dir: &Path,
    prefix: &str,
    wake: &str,
    round: usize,
) {
    for l in &s.latency {
        let h = std::fs::read(RunDir::new(dir).hlog(&l.name))
            .ok()
            .and_then(|b| read_hlog(&b).ok());
        if let Some(h) = h {
            into.put(&format!("{prefix}_{}/{wake}", l.name), round, h);
        }
    }
}

/// One realtime loop run of condition A (`loop/WAKE`, its distributions
/// `loop_*/WAKE`) or B (`vs-loop/WAKE`, `vs_loop_*/WAKE`) as round `round`.
/// CPU use, peak RSS and miss causes are kept for A only.
fn realtime_loop(
    args: &BenchArgs,
    side: Side,
    w: RawWake,
    round: usize,
    round_s: f64,
    into: &mut Collected,
) -> Result<()> {
    let (label, prefix) = match side {
        Side::A => (Condition::Loop(w).label(), "loop".to_owned()),
        Side::B => (Condition::VsLoop(w).label(), format!("{VS}_loop")),
    };
    let wake = &wake_name(w);
    let dir = args
        .out
        .join(label.replace('/', "-"))
        .join(format!("round-{round}"));
    let s = loop_run(args, side, w, Mode::Realtime, round_s, &dir, None)?;
    into.run_ids.push(s.run_id.clone());
    put_run_latencies(into, &s, &dir, &prefix, wake, round);
    *into
        .misses
        .entry(format!("{prefix}_plant_round_trip/{wake}"))
        .or_default() += s.deadline_misses;
    into.put_misses(label, round, s.deadline_misses);
    if side == Side::B {
        return Ok(());
    }
    add_causes(
        into.miss_causes.entry(wake.clone()).or_default(),
        &s.miss_causes,
    );
    let plant: Option<npd_nodes::plant::PlantSummary> = serde_json::from_slice(
        &std::fs::read(RunDir::new(&dir).summary(Process::Plant)).unwrap_or_default(),
    )
    .ok();
    let ctl: Option<npd_nodes::controller::ControllerSummary> = serde_json::from_slice(
        &std::fs::read(RunDir::new(&dir).summary(Process::Controller)).unwrap_or_default(),
    )
    .ok();
    if let (Some(p), Some(c)) = (plant, ctl)
        && p.loop_seconds > 0.0
    {
        into.loop_cpu
            .entry(wake.clone())
            .or_default()
            .push(100.0 * (p.cpu_seconds + c.cpu_seconds) / p.loop_seconds);
    }
    let rss = into.peak_rss.entry(wake.clone()).or_default();
    for (k, v) in &s.peak_rss_bytes {
        let e = rss.entry(k.clone()).or_default();
        *e = (*e).max(*v);
    }
    Ok(())
}

/// One lockstep run of condition A (rates under `WAKE`, miss causes kept)
/// or B (rates under `vs/WAKE`) as round `round`.
fn lockstep_loop(
    args: &BenchArgs,
    side: Side,
    w: RawWake,
    round: usize,
    round_s: f64,
    into: &mut Collected,
) -> Result<()> {
    let wake = &wake_name(w);
    let (label, key) = match side {
        Side::A => (Condition::Lockstep(w).label(), wake.clone()),
        Side::B => (Condition::VsLockstep(w).label(), format!("{VS}/{wake}")),
    };
    // Lockstep runs 20x the steps: it is fast, and a short run would be
    // dominated by a single stall of the machine.
    let dir = args
        .out
        .join(label.replace('/', "-"))
        .join(format!("round-{round}"));
    let s = loop_run(args, side, w, Mode::Lockstep, 20.0 * round_s, &dir, None)?;
    into.run_ids.push(s.run_id.clone());
    if side == Side::A {
        add_causes(
            into.lockstep_miss_causes.entry(wake.clone()).or_default(),
            &s.miss_causes,
        );
    }
    into.lockstep
        .entry(key)
        .or_default()
        .push(s.steps_per_second);
    Ok(())
}

/// Runs condition `c` as round `round`: `cfg` has the round's duration.
pub fn run_condition(
    args: &BenchArgs,
    cfg: &Config,
    c: &Condition,
    round: usize,
    into: &mut Collected,
) -> Result<()> {
    let steps = cfg.loop_.steps();
    let round_s = steps as f64 / cfg.loop_.rate_hz;
    match c {
        Condition::Timer => {
            let (late, granted) = timer_baseline(cfg, steps)?;
            into.fifo |= granted;
            into.put("timer_wake_late", round, late.hist);
        }
        Condition::Ipc(w) => {
            let ping = ipc_baseline(args, cfg, *w, steps)?;
            let wake = &wake_name(*w);
            into.run_ids.push(ping.run_id.clone());
            for (name, h) in [
                (format!("ipc_round_trip/{wake}"), ping.round_trip.hist),
                (format!("ipc_one_way/{wake}"), ping.one_way.hist),
            ] {
                *into.misses.entry(name.clone()).or_default() += ping.misses;
                into.put(&name, round, h);
            }
            into.ipc_cpu
                .entry(wake.clone())
                .or_default()
                .push(ping.cpu_pct);
            add_causes(
                into.ipc_miss_causes.entry(wake.clone()).or_default(),
                &ping.miss_causes,
            );
        }
        Condition::Loop(w) => realtime_loop(args, Side::A, *w, round, round_s, into)?,
        Condition::VsLoop(w) => realtime_loop(args, Side::B, *w, round, round_s, into)?,
        Condition::Live(w) => {
            let wake = &wake_name(*w);
            // The same loop, its recorder serving the live view to a viewer
            // subscribed to every topic.
            let dir = args
                .out
                .join(format!("live-{wake}"))
                .join(format!("round-{round}"));
            let addr = super::viewer::free_addr()?;
            let viewer = super::viewer::Viewer::start(&addr);
            let s = loop_run(args, Side::A, *w, Mode::Realtime, round_s, &dir, Some(addr));
            let received = viewer.finish();
            let s = s?;
            into.run_ids.push(s.run_id.clone());
            *into.live_messages.entry(wake.clone()).or_default() += received;
            *into.live_misses.entry(wake.clone()).or_default() += s.deadline_misses;
            put_run_latencies(into, &s, &dir, "live_loop", wake, round);
        }
        Condition::Lockstep(w) => lockstep_loop(args, Side::A, *w, round, round_s, into)?,
        Condition::VsLockstep(w) => lockstep_loop(args, Side::B, *w, round, round_s, into)?,
    }
    Ok(())
}

/// Runs `rounds` rounds of `conds` in the order of `schedule`, calling
/// `progress(done, round, condition)` before each condition.
pub fn run_rounds(
    args: &BenchArgs,
    cfg: &Config,
    conds: &[Condition],
    order: &[Vec<usize>],
    mut progress: impl FnMut(usize, usize, &Condition),
) -> Result<Collected> {
    let mut c = Collected {
        rounds: order.len(),
        ..Collected::default()
    };
    for (r, perm) in order.iter().enumerate() {
        c.order
            .push(perm.iter().map(|&i| conds[i].label()).collect());
        for (k, &i) in perm.iter().enumerate() {
            progress(r * perm.len() + k, r, &conds[i]);
            run_condition(args, cfg, &conds[i], r, &mut c)?;
        }
    }
    c.finish();
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shuffles_are_seeded_permutations() {
        let a = shuffled(10, &mut StdRng::seed_from_u64(5));
        let mut sorted = a.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..10).collect::<Vec<_>>());
        assert_eq!(a, shuffled(10, &mut StdRng::seed_from_u64(5)));
        assert_ne!(a, shuffled(10, &mut StdRng::seed_from_u64(6)));
    }
}
