//! `npd bench`: how good a real-time loop can be on this machine, and how
//! much of that the loop keeps. Every figure stands beside its baseline,
//! measured in the same invocation:
//!
//! 1. timer baseline: a bare periodic thread, same rate, priority and CPU as
//!    the plant, absolute-deadline sleep (what cyclictest measures);
//! 2. IPC baseline: a bare iceoryx2 ping-pong between two processes, per
//!    wake-up mechanism, paced like the loop;
//! 3. the full three-process loop (`npd run` machinery, recorder included),
//!    per wake-up mechanism;
//! 4. lockstep throughput of the full loop, per wake-up mechanism.
//!
//! Each runs once per round, the rounds interleaved in a shuffled order
//! ([`rounds`]); every ratio comes with a bootstrap interval over the rounds
//! ([`stats`], [`figures`]); [`render`] draws the table and [`compare`] sets
//! two saved results side by side, saying which of its differences two
//! separate runs cannot separate from the machine's drift; with `--vs` or
//! `--vs-controller-cmd` a condition B runs beside the loop in the same
//! rounds and [`vs`] gives every loop figure's B/A with a paired interval.
//! docs/bench.md explains the method.

pub mod baselines;
pub mod compare;
pub mod figures;
pub mod render;
pub mod rounds;
pub mod verdict;
pub mod viewer;
pub mod vs;

use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::{Duration, SystemTime};

use anyhow::{Context, Result};
use npd_analysis::stats::{self, Interval};
use npd_model::config::RawWake;
use npd_realtime::latency::{Latency, Percentiles};
use serde::{Deserialize, Serialize};

pub use baselines::{PongArgs, pong};
use rounds::{Collected, RoundsData, Sets};

use npd_report::report::latency_figure;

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
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub load: usize,
    /// Directory for .hgrm files, the runs' logs and the plot.
    #[arg(long, default_value = "out/bench", value_name = "DIR")]
    pub out: PathBuf,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Measure this controller program (protocol v1) in the full loop and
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
    fn wake_names(&self) -> Vec<String> {
        self.wake.iter().map(|w| wake_name(*w)).collect()
    }
}

/// One measured distribution, merged over the rounds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Measurement {
    /// What was measured, e.g. `timer_wake_late`, `ipc_round_trip/event`.
    pub name: String,
    /// Percentiles, ns.
    #[serde(flatten)]
    pub p: Percentiles,
    /// Periods without an answer in time.
    pub deadline_misses: u64,
}

/// A figure with its interval and a verdict in words.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Judged {
    /// The figure on all rounds.
    pub estimate: f64,
    /// 95 % percentile bootstrap interval over rounds.
    pub ci95: [f64; 2],
    /// "no measurable difference" or the factor and its interval.
    pub verdict: String,
}

impl Judged {
    fn ratio(i: Interval) -> Judged {
        Judged {
            estimate: i.estimate,
            ci95: i.ci95,
            verdict: verdict::ratio_verdict(&i),
        }
    }

    fn rate(i: Interval) -> Judged {
        Judged {
            estimate: i.estimate,
            ci95: i.ci95,
            verdict: format!(
                "{:.0} steps/s (95 % CI {:.0}-{:.0})",
                i.estimate, i.ci95[0], i.ci95[1]
            ),
        }
    }

    /// A difference in ns, given in µs; its verdict against 0.
    fn excess_us(i: Interval) -> Judged {
        let [lo, hi] = i.ci95.map(|x| x / 1000.0);
        let e = i.estimate / 1000.0;
        Judged {
            estimate: e,
            ci95: [lo, hi],
            verdict: if lo <= 0.0 && 0.0 <= hi {
                format!("no measurable difference ({e:+.1} us, 95 % CI {lo:+.1} to {hi:+.1})")
            } else {
                format!("{e:+.1} us (95 % CI {lo:+.1} to {hi:+.1})")
            },
        }
    }

    /// As an interval again.
    pub fn interval(&self) -> Interval {
        Interval {
            estimate: self.estimate,
            ci95: self.ci95,
        }
    }
}

/// A wake-up mechanism's figures.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct MechanismResult {
    /// `event`, `spin` or `spin-then-block`.
    pub wake: String,
    /// CPU use of the two ping-pong processes, % of one core, mean of rounds.
    pub ipc_cpu_pct: Option<f64>,
    /// CPU use of plant + controller in the realtime loop, % of one core.
    pub loop_cpu_pct: Option<f64>,
    /// Loop wake-up lateness p50 / timer baseline p50.
    pub wake_late_p50_ratio: Option<Judged>,
    /// Loop wake-up lateness p99 / timer baseline p99.
    pub wake_late_p99_ratio: Option<Judged>,
    /// Loop round trip p50 / IPC baseline round trip p50.
    pub round_trip_p50_ratio: Option<Judged>,
    /// Loop round trip p99 / IPC baseline round trip p99.
    pub round_trip_p99_ratio: Option<Judged>,
    /// Lockstep steps per second (all rounds' steps over their time).
    pub lockstep_steps_per_second: Option<Judged>,
    /// Causes of the realtime loop's deadline misses, all rounds
    /// (`npd run`'s `miss_causes` summed; they sum to the misses).
    pub miss_causes: BTreeMap<String, u64>,
    /// Causes of the lockstep loop's deadline misses, all rounds.
    pub lockstep_miss_causes: BTreeMap<String, u64>,
    /// Causes of the IPC baseline's deadline misses, all rounds (the same
    /// rules, the ping in the plant's place and the pong in the controller's).
    #[serde(default)]
    pub ipc_miss_causes: BTreeMap<String, u64>,
    /// Largest peak RSS of each process of the realtime loop, bytes.
    pub peak_rss_bytes: BTreeMap<String, u64>,
    /// How far the loop is from the machine's limits.
    #[serde(default)]
    pub limits: Limits,
    /// What the live view changed (`--live`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub live: Option<LiveEffect>,
}

/// The loop with its live view serving a viewer, over the same loop without
/// (`npd bench --live`), from the same rounds.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct LiveEffect {
    /// Wake-up lateness p50, live / plain.
    pub wake_late_p50_ratio: Option<Judged>,
    /// Wake-up lateness p99, live / plain.
    pub wake_late_p99_ratio: Option<Judged>,
    /// Round trip p50, live / plain.
    pub round_trip_p50_ratio: Option<Judged>,
    /// Round trip p99, live / plain.
    pub round_trip_p99_ratio: Option<Judged>,
    /// Deadline misses of the live loop, all rounds.
    pub deadline_misses: u64,
    /// Deadline misses of the plain loop, all rounds.
    pub plain_deadline_misses: u64,
    /// Messages the viewer received, all rounds.
    pub viewer_messages: u64,
}

/// How far the loop is from each limit, from the same rounds.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Limits {
    /// Loop wake-up lateness p50 minus the timer baseline's, µs.
    pub wake_late_p50_over_timer_us: Option<Judged>,
    /// Loop round trip p50 minus two IPC one-way hops p50 and the
    /// controller's compute p50, µs (target with `spin`: at most 2).
    pub round_trip_p50_over_hops_and_compute_us: Option<Judged>,
    /// Controller compute p50 and p99.9 in the loop, µs.
    pub compute_us: Option<[f64; 2]>,
    /// Physics step (10 RK4 substeps) p50 and p99.9 in the loop, µs.
    pub physics_us: Option<[f64; 2]>,
    /// Lockstep wall time per step, µs.
    pub lockstep_us_per_step: Option<f64>,
    /// The IPC baseline's round trip p50 plus the physics p50, µs: what a
    /// lockstep step cannot go below with this transport (the recorder and
    /// the loop's bookkeeping come on top).
    pub lockstep_floor_us_per_step: Option<f64>,
}

/// The result of `npd bench`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BenchReport {
    /// Rounds: every condition once per round.
    pub rounds: u32,
    /// Seed of the round order and of the bootstrap.
    pub seed: u64,
    /// Machine description.
    pub machine: String,
    /// Rate, Hz.
    pub rate_hz: f64,
    /// Seconds per measurement, over all rounds.
    pub duration_s: f64,
    /// CPU-hog threads.
    pub load: usize,
    /// SCHED_FIFO was granted to the baselines.
    pub fifo: bool,
    /// Every distribution, merged over the rounds.
    pub measurements: Vec<Measurement>,
    /// Per mechanism.
    pub mechanisms: Vec<MechanismResult>,
    /// The run ids (iceoryx2 namespaces) the measurements used.
    pub run_ids: Vec<String>,
    /// The controller in the loop runs: `npd`'s own law, or the command line
    /// of an external one.
    pub controller: String,
    /// Every round's measurements, for `--compare` and re-analysis.
    pub rounds_data: RoundsData,
    /// Condition B against A in the same rounds (`--vs`,
    /// `--vs-controller-cmd`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vs: Option<vs::VsReport>,
}

/// Distribution names in table order: the timer, then per mechanism the IPC
/// baseline and the loop (whatever order the rounds ran them in).
fn table_order(c: &Collected, wakes: &[String]) -> Vec<String> {
    let mut names = c.names.clone();
    names.sort_by_key(|n| match n.split_once('/') {
        None => (0, 0),
        Some((what, w)) => (
            1 + wakes.iter().position(|x| x == w).unwrap_or(wakes.len()),
            if what == "ipc_round_trip" {
                0
            } else if what == "ipc_one_way" {
                1
            } else {
                2
            },
        ),
    });
    names
}

fn mean(v: Option<&Vec<f64>>) -> Option<f64> {
    let v = v?;
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

fn limits(c: &Collected, sets: &Sets, w: &str, seed: u64) -> Limits {
    let [(_, late), (_, rtt)] = figures::limits(w);
    let p = |name: String| {
        let m = c.merged(&name).percentiles();
        (m.count > 0).then_some(m)
    };
    let us = |ns: u64| ns as f64 / 1000.0;
    let compute = p(format!("loop_controller_compute/{w}"));
    let physics = p(format!("loop_plant_physics/{w}"));
    let ipc = p(format!("ipc_round_trip/{w}"));
    let rate = sets.eval(
        &figures::Figure::Rate { wake: w.into() },
        &stats::all_rounds(sets.rounds),
    );
    Limits {
        wake_late_p50_over_timer_us: sets.interval(&late, seed).map(Judged::excess_us),
        round_trip_p50_over_hops_and_compute_us: sets.interval(&rtt, seed).map(Judged::excess_us),
        compute_us: compute.map(|m| [us(m.p50), us(m.p999)]),
        physics_us: physics.map(|m| [us(m.p50), us(m.p999)]),
        lockstep_us_per_step: rate.map(|r| 1e6 / r),
        lockstep_floor_us_per_step: ipc.zip(physics).map(|(i, f)| us(i.p50) + us(f.p50)),
    }
}

fn controller(cmd: &Option<String>, cfg: &npd_model::Config) -> String {
    match cmd {
        Some(c) => format!("external: {c}"),
        None => format!("npd's own ({})", cfg.controller.law.kind()),
    }
}

/// The report of collected rounds; `vs_b` is condition B's config with
/// `--vs` or `--vs-controller-cmd`.
fn report(
    args: &BenchArgs,
    cfg: &npd_model::Config,
    vs_b: Option<&npd_model::Config>,
    seed: u64,
    c: &Collected,
) -> Result<BenchReport> {
    let sets = Sets::of(c);
    let wakes = args.wake_names();
    let measurements = table_order(c, &wakes)
        .iter()
        .map(|n| Measurement {
            name: n.clone(),
            p: c.merged(n).percentiles(),
            deadline_misses: c.misses.get(n).copied().unwrap_or(0),
        })
        .collect();
    let mechanisms = wakes
        .iter()
        .map(|w| {
            let mut r: BTreeMap<&str, Option<Judged>> = figures::ratios(w)
                .into_iter()
                .map(|(name, f)| (name, sets.interval(&f, seed).map(Judged::ratio)))
                .collect();
            let mut take = |k: &str| r.remove(k).flatten();
            MechanismResult {
                wake: w.clone(),
                ipc_cpu_pct: mean(c.ipc_cpu.get(w)),
                loop_cpu_pct: mean(c.loop_cpu.get(w)),
                wake_late_p50_ratio: take("wake_late_p50_ratio"),
                wake_late_p99_ratio: take("wake_late_p99_ratio"),
                round_trip_p50_ratio: take("round_trip_p50_ratio"),
                round_trip_p99_ratio: take("round_trip_p99_ratio"),
                lockstep_steps_per_second: sets
                    .interval(&figures::Figure::Rate { wake: w.clone() }, seed)
                    .map(Judged::rate),
                miss_causes: c.miss_causes.get(w).cloned().unwrap_or_default(),
                lockstep_miss_causes: c.lockstep_miss_causes.get(w).cloned().unwrap_or_default(),
                ipc_miss_causes: c.ipc_miss_causes.get(w).cloned().unwrap_or_default(),
                peak_rss_bytes: c.peak_rss.get(w).cloned().unwrap_or_default(),
                limits: limits(c, &sets, w, seed),
                live: args.live.then(|| {
                    // In the order of `figures::live_ratios`.
                    let [wake_p50, wake_p99, rtt_p50, rtt_p99] = figures::live_ratios(w)
                        .map(|(_, f)| sets.interval(&f, seed).map(Judged::ratio));
                    LiveEffect {
                        wake_late_p50_ratio: wake_p50,
                        wake_late_p99_ratio: wake_p99,
                        round_trip_p50_ratio: rtt_p50,
                        round_trip_p99_ratio: rtt_p99,
                        deadline_misses: c.live_misses.get(w).copied().unwrap_or(0),
                        plain_deadline_misses: c
                            .misses
                            .get(&format!("loop_plant_round_trip/{w}"))
                            .copied()
                            .unwrap_or(0),
                        viewer_messages: c.live_messages.get(w).copied().unwrap_or(0),
                    }
                }),
            }
        })
        .collect();
    Ok(BenchReport {
        rounds: c.rounds as u32,
        seed,
        machine: machine(),
        rate_hz: cfg.loop_.rate_hz,
        duration_s: args.duration,
        load: args.load,
        fifo: c.fifo,
        measurements,
        mechanisms,
        run_ids: c.run_ids.clone(),
        controller: controller(&args.controller_cmd, cfg),
        rounds_data: c.data()?,
        vs: vs_b.map(|cfg_b| {
            let a = format!(
                "{} with {}",
                args.config.display(),
                controller(&args.controller_cmd, cfg)
            );
            let b_cmd = args
                .vs_controller_cmd
                .as_ref()
                .or(args.controller_cmd.as_ref());
            let b = format!(
                "{} with {}",
                args.vs.as_ref().unwrap_or(&args.config).display(),
                controller(&b_cmd.cloned(), cfg_b)
            );
            vs::report(&sets, &wakes, seed, [a, b])
        }),
    })
}

fn write_hgrm(dir: &std::path::Path, l: &Latency) -> Result<()> {
    l.write_files(dir, SystemTime::now(), Duration::ZERO)
        .with_context(|| format!("writing {}", dir.display()))
}

/// Runs `npd bench`.
pub fn run(args: &BenchArgs) -> Result<()> {
    if let Some(files) = &args.compare {
        return compare::run(&files[0], &files[1], args.json);
    }
    let rounds = args.rounds as usize;
    // Bad input (of A and of B) before the baselines run, not after.
    let cfg = checked_config(args, &args.config)?;
    check_controller(&args.controller_cmd, "--controller-cmd")?;
    let vs_b = if args.vs.is_some() || args.vs_controller_cmd.is_some() {
        check_controller(&args.vs_controller_cmd, "--vs-controller-cmd")?;
        Some(checked_config(
            args,
            args.vs.as_ref().unwrap_or(&args.config),
        )?)
    } else {
        None
    };
    let seed = args.seed.unwrap_or_else(|| {
        SystemTime::now()
            .duration_since(SystemTime::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64)
    });
    let conds = rounds::conditions(
        args.mode != BenchMode::Lockstep,
        args.mode != BenchMode::Realtime,
        args.live,
        vs_b.is_some(),
        &args.wake,
    );
    let order = rounds::schedule(conds.len(), rounds, seed);
    super::create_dir(&args.out)?;

    let collected = measure(args, &cfg, &conds, &order, seed)?;
    write_distributions(args, &cfg, &collected)?;
    let report = report(args, &cfg, vs_b.as_ref(), seed, &collected)?;
    std::fs::write(
        args.out.join("bench.json"),
        serde_json::to_vec_pretty(&report)?,
    )?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print!("{}", render::render(&report, &args.out));
    }
    Ok(())
}

/// Runs the rounds (under `--load`), with a progress bar on a terminal.
fn measure(
    args: &BenchArgs,
    cfg: &npd_model::Config,
    conds: &[rounds::Condition],
    order: &[Vec<usize>],
    seed: u64,
) -> Result<Collected> {
    let rounds = order.len();
    let show = !args.json && std::io::stdout().is_terminal();
    let bar = if show {
        indicatif::ProgressBar::new((conds.len() * rounds) as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:30} {pos}/{len} {msg} [{elapsed}/~{duration}]",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    if show {
        eprintln!(
            "npd bench: {rounds} rounds of {} conditions, seed {seed}",
            conds.len()
        );
    }
    let load = baselines::Load::start(args.load);
    let collected = rounds::run_rounds(args, cfg, conds, order, |done, r, c| {
        bar.set_position(done as u64);
        bar.set_message(format!("round {}/{rounds}: {}", r + 1, c.label()));
    });
    load.stop();
    bar.finish_and_clear();
    collected
}

/// The legend of a distribution in percentiles.png (`None`: not plotted).
fn plot_label(name: &str) -> Option<String> {
    match name {
        "timer_wake_late" => Some("timer wake-up lateness".to_owned()),
        n if n.starts_with("ipc_round_trip/") => {
            Some(format!("IPC round trip, {}", &n["ipc_round_trip/".len()..]))
        }
        n if n.starts_with("loop_plant_wake_late/") || n.starts_with("loop_plant_round_trip/") => {
            let (what, wake) = n.split_once('/').unwrap_or((n, ""));
            Some(format!("loop {}, {wake}", &what["loop_".len()..]))
        }
        n if n.starts_with("live_loop_plant_wake_late/")
            || n.starts_with("live_loop_plant_round_trip/") =>
        {
            let (what, wake) = n.split_once('/').unwrap_or((n, ""));
            Some(format!(
                "loop --live {}, {wake}",
                &what["live_loop_".len()..]
            ))
        }
        _ => None,
    }
}

/// Every merged distribution as DIR/hgrm/NAME.hgrm, and the plotted ones
/// in DIR/percentiles.png.
fn write_distributions(
    args: &BenchArgs,
    cfg: &npd_model::Config,
    collected: &Collected,
) -> Result<()> {
    let hg = args.out.join("hgrm");
    let mut plot = Vec::new();
    for name in &table_order(collected, &args.wake_names()) {
        let mut l = collected.merged(name);
        l.name = name.replace('/', "-");
        write_hgrm(&hg, &l)?;
        if let Some(label) = plot_label(name)
            && !l.hist.is_empty()
        {
            plot.push((label, l.hist));
        }
    }
    if !plot.is_empty() {
        latency_figure(
            &format!("npd bench: {} Hz, load {}", cfg.loop_.rate_hz, args.load),
            &plot,
        )
        .save(&args.out, "percentiles")?;
    }
    Ok(())
}

/// The config at `path` as a round runs it, `--rate` applied; validates the
/// whole measurement and each round's share of it.
fn checked_config(args: &BenchArgs, path: &std::path::Path) -> Result<npd_model::Config> {
    let mut cfg = super::load_config(path)?;
    if let Some(r) = args.rate {
        cfg = cfg.with_rate(r, "--rate")?;
    }
    cfg.with_duration(args.duration, "--duration")?;
    let rounds = f64::from(args.rounds);
    Ok(cfg.with_duration(args.duration / rounds, "--duration / --rounds")?)
}

/// The program of a controller command line exists.
fn check_controller(line: &Option<String>, flag: &str) -> Result<()> {
    if let Some(line) = line {
        let cmd = super::run::split_command(line).map_err(|e| match e {
            npd_model::ConfigError::Invalid { field, message, .. } => {
                npd_model::ConfigError::Invalid {
                    path: flag.into(),
                    field,
                    message,
                }
            }
            e => e,
        })?;
        super::run::find_program(&cmd[0]).map_err(|message| npd_model::ConfigError::Invalid {
            path: flag.into(),
            field: "program".into(),
            message,
        })?;
    }
    Ok(())
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|c| {
            c.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_owned())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let n = std::thread::available_parallelism().map_or(0, |n| n.get());
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease").unwrap_or_default();
    format!("{n} x {cpu}, Linux {}", kernel.trim())
}
