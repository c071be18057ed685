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

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, SystemTime};

use anyhow::{Context, Result, bail};
use npd_common::Config;
use npd_common::config::WakeMechanism;
use npd_ipc::latency::{Latency, Percentiles};
use npd_ipc::rt::{self, RealtimeRequest, mono_ns};
use npd_ipc::services::{self, LOOP_QUEUE, LoopServices, RunId};
use npd_ipc::wake::{NoMessage, Waiter, wake_peer};
use npd_ipc::wire::{JointState, STATE_LAST, Torque};
use serde::Serialize;

use super::run::{RunArgs, RunSummary, launch};
use crate::report::{latency_figure, percentile_header, percentile_row};

/// Arguments of `npd bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// The loop under test (its rate, priority, CPUs and deadline are used).
    #[arg(long, default_value = "configs/paper-npd.toml")]
    pub config: PathBuf,
    /// Length of each measurement, seconds.
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    pub duration: f64,
    /// Loop rate, Hz (default: the config's).
    #[arg(long, value_name = "HZ")]
    pub rate: Option<f64>,
    /// Which measurements: realtime (1-3), lockstep (4) or all.
    #[arg(long, default_value = "all", value_parser = ["realtime", "lockstep", "all"])]
    pub mode: String,
    /// Wake-up mechanisms to compare (default: all three).
    #[arg(long, value_delimiter = ',', default_value = "event,spin,spin-then-block", value_parser = ["event", "spin", "spin-then-block"])]
    pub wake: Vec<String>,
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
}

/// One measured distribution.
#[derive(Debug, Clone, Serialize)]
pub struct Measurement {
    /// What was measured, e.g. `timer_wake_late`, `ipc_round_trip/event`.
    pub name: String,
    /// Percentiles, ns.
    #[serde(flatten)]
    pub p: Percentiles,
    /// Periods without an answer in time.
    pub deadline_misses: u64,
}

/// A wake-up mechanism's figures.
#[derive(Debug, Clone, Serialize)]
pub struct MechanismResult {
    /// `event`, `spin` or `spin-then-block`.
    pub wake: String,
    /// CPU use of the two ping-pong processes, % of one core.
    pub ipc_cpu_pct: Option<f64>,
    /// CPU use of plant + controller in the realtime loop, % of one core.
    pub loop_cpu_pct: Option<f64>,
    /// Loop wake-up lateness p99 / timer baseline p99.
    pub wake_late_p99_ratio: Option<f64>,
    /// Loop round trip p50 / IPC baseline round trip p50.
    pub round_trip_p50_ratio: Option<f64>,
    /// Lockstep steps per second.
    pub lockstep_steps_per_second: Option<f64>,
    /// Peak RSS of each process of the realtime loop, bytes.
    pub peak_rss_bytes: std::collections::BTreeMap<String, u64>,
}

/// The result of `npd bench`.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    /// Machine description.
    pub machine: String,
    /// Rate, Hz.
    pub rate_hz: f64,
    /// Seconds per measurement.
    pub duration_s: f64,
    /// CPU-hog threads.
    pub load: usize,
    /// SCHED_FIFO was granted to the baselines.
    pub fifo: bool,
    /// Every distribution.
    pub measurements: Vec<Measurement>,
    /// Per mechanism.
    pub mechanisms: Vec<MechanismResult>,
    /// The run ids (iceoryx2 namespaces) the measurements used.
    pub run_ids: Vec<String>,
    /// The controller in the loop runs: `npd`'s own law, or the command line
    /// of an external one.
    pub controller: String,
}

fn mechanism(name: &str, cfg: &Config) -> WakeMechanism {
    match name {
        "event" => WakeMechanism::Event,
        "spin" => WakeMechanism::Spin,
        _ => WakeMechanism::SpinThenBlock {
            spin_us: match cfg.runtime.wake {
                WakeMechanism::SpinThenBlock { spin_us } => spin_us,
                _ => 50,
            },
        },
    }
}

fn realtime_request(cfg: &Config, cpu: Option<usize>) -> RealtimeRequest {
    RealtimeRequest {
        fifo_priority: cfg.runtime.fifo_priority,
        cpu,
        lock_memory: cfg.runtime.lock_memory,
        cpu_latency_zero: cfg.runtime.cpu_latency_zero,
    }
}

/// CPU hogs for `--load`.
struct Load {
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl Load {
    fn start(n: usize) -> Load {
        let stop = Arc::new(AtomicBool::new(false));
        let threads = (0..n)
            .map(|_| {
                let stop = stop.clone();
                std::thread::spawn(move || {
                    let mut x = 0u64;
                    while !stop.load(Ordering::Relaxed) {
                        x = std::hint::black_box(
                            x.wrapping_mul(6364136223846793005).wrapping_add(1),
                        );
                    }
                })
            })
            .collect();
        Load { stop, threads }
    }

    fn stop(self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads {
            let _ = t.join();
        }
    }
}

/// 1. A bare periodic thread: wake-up lateness of an absolute-deadline sleep.
fn timer_baseline(cfg: &Config, steps: u64) -> Result<(Latency, bool)> {
    let req = realtime_request(cfg, cfg.runtime.plant_cpu);
    let rate = cfg.loop_.rate_hz;
    std::thread::spawn(move || {
        let grant = rt::setup_realtime(&req);
        let mut late = Latency::new("timer_wake_late");
        let t0 = mono_ns() + 2_000_000;
        for k in 0..steps {
            let scheduled = t0 + (k as f64 * 1e9 / rate) as u64;
            // As in the plant and in cyclictest: periods already past are
            // backlog, not wake-ups.
            let sleeps = mono_ns() < scheduled;
            rt::sleep_until(scheduled, || false);
            if sleeps {
                late.record(mono_ns().saturating_sub(scheduled));
            }
        }
        (late, grant.fifo)
    })
    .join()
    .map_err(|_| anyhow::anyhow!("the timer thread panicked"))
}

/// Arguments of the hidden `npd bench-pong` process.
#[derive(Debug, clap::Args)]
pub struct PongArgs {
    /// Experiment config (priority, CPUs).
    pub config: PathBuf,
    /// Run id of the ping-pong.
    #[arg(long)]
    pub run_id: String,
    /// Wake-up mechanism.
    #[arg(long, value_parser = ["event", "spin", "spin-then-block"])]
    pub wake: String,
    /// Rate override, Hz.
    #[arg(long)]
    pub rate: Option<f64>,
}

/// The pong side: answers every ping at once, then prints its CPU seconds.
pub fn pong(args: &PongArgs) -> Result<()> {
    let cfg = super::load_config(&args.config)?;
    let run = RunId::new(&args.run_id)?;
    npd_ipc::quiet_iceoryx();
    let result = (|| -> Result<f64> {
        let node = services::create_node(&run, "pong")?;
        let s = LoopServices::open(&node, &run)?;
        let listener = s
            .state_ready
            .listener_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let notifier = s
            .torque_ready
            .notifier_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let publisher = services::publisher(&s.torque, Duration::ZERO)?;
        let subscriber = services::subscriber(&s.state, LOOP_QUEUE)?;
        let wake = mechanism(&args.wake, &cfg);
        let _ = rt::setup_realtime(&realtime_request(&cfg, cfg.runtime.controller_cpu));
        let waiter = Waiter::new(&subscriber, &listener, wake);
        let cpu0 = rt::cpu_seconds();
        let never = || false;
        loop {
            match waiter.wait_until(mono_ns() + 10_000_000_000, &never) {
                Ok(ping) => {
                    let received = mono_ns();
                    let _ = publisher.send_copy(Torque {
                        seq: ping.seq,
                        state_received_mono_ns: received,
                        publish_mono_ns: mono_ns(),
                        ..Torque::default()
                    });
                    wake_peer(&notifier, wake);
                    if ping.flags & STATE_LAST != 0 {
                        break;
                    }
                }
                Err(NoMessage::TimedOut) => bail!("no ping for 10 s"),
                Err(NoMessage::Stopped) => break,
            }
        }
        Ok(rt::cpu_seconds() - cpu0)
    })();
    services::leave_run(&run);
    println!("{}", result?);
    Ok(())
}

struct PingResult {
    run_id: String,
    round_trip: Latency,
    one_way: Latency,
    misses: u64,
    cpu_pct: f64,
}

/// 2. A bare ping-pong over iceoryx2, paced like the loop.
fn ipc_baseline(args: &BenchArgs, cfg: &Config, wake: &str, steps: u64) -> Result<PingResult> {
    let run = RunId::unique();
    let exe = std::env::current_exe()?;
    let child = std::process::Command::new(exe)
        .args([
            "bench-pong",
            &args.config.display().to_string(),
            "--run-id",
            run.as_str(),
            "--wake",
            wake,
        ])
        .args(
            args.rate
                .map(|r| vec!["--rate".to_owned(), r.to_string()])
                .unwrap_or_default(),
        )
        .stdout(std::process::Stdio::piped())
        .spawn()
        .context("starting the pong process")?;
    let cfg = *cfg;
    let w = mechanism(wake, &cfg);
    let run2 = run.clone();
    let ping = std::thread::spawn(move || -> Result<(Latency, Latency, u64, f64)> {
        let node = services::create_node(&run2, "ping")?;
        let s = LoopServices::open(&node, &run2)?;
        let publisher = services::publisher(&s.state, Duration::ZERO)?;
        let subscriber = services::subscriber(&s.torque, LOOP_QUEUE)?;
        let notifier = s
            .state_ready
            .notifier_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let listener = s
            .torque_ready
            .listener_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let start = mono_ns();
        while services::publishers_of(&s.torque) == 0 || services::subscribers_of(&s.state) == 0 {
            if mono_ns() - start > 10_000_000_000 {
                bail!("the pong process did not connect within 10 s");
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        let _ = rt::setup_realtime(&realtime_request(&cfg, cfg.runtime.plant_cpu));
        let waiter = Waiter::new(&subscriber, &listener, w);
        let (mut rtt, mut one_way, mut misses) = (
            Latency::new("ipc_round_trip"),
            Latency::new("ipc_one_way"),
            0u64,
        );
        let rate = cfg.loop_.rate_hz;
        let budget = (cfg.runtime.torque_deadline_fraction * 1e9 / rate) as u64;
        let cpu0 = rt::thread_cpu_seconds();
        let t0 = mono_ns() + 2_000_000;
        let never = || false;
        for k in 0..steps {
            rt::sleep_until(t0 + (k as f64 * 1e9 / rate) as u64, never);
            let sent = mono_ns();
            let _ = publisher.send_copy(JointState {
                seq: k,
                publish_mono_ns: sent,
                flags: if k + 1 == steps { STATE_LAST } else { 0 },
                ..JointState::default()
            });
            wake_peer(&notifier, w);
            loop {
                match waiter.wait_until(sent + budget, &never) {
                    Ok(pong) if pong.seq == k => {
                        let now = mono_ns();
                        rtt.record(now - sent);
                        one_way.record(pong.state_received_mono_ns.saturating_sub(sent));
                        break;
                    }
                    Ok(_) => continue,
                    Err(_) => {
                        misses += 1;
                        break;
                    }
                }
            }
        }
        let wall = (mono_ns() - t0) as f64 / 1e9;
        Ok((
            rtt,
            one_way,
            misses,
            (rt::thread_cpu_seconds() - cpu0) / wall,
        ))
    });
    let result = ping
        .join()
        .map_err(|_| anyhow::anyhow!("the ping thread panicked"))?;
    let out = child.wait_with_output()?;
    services::leave_run(&run);
    let _ = services::remove_run_files(&run);
    let (rtt, one_way, misses, ping_cpu) = result?;
    let pong_cpu: f64 = String::from_utf8_lossy(&out.stdout)
        .trim()
        .parse()
        .unwrap_or(0.0);
    let wall = steps as f64 / cfg.loop_.rate_hz;
    Ok(PingResult {
        run_id: run.to_string(),
        round_trip: rtt,
        one_way,
        misses,
        cpu_pct: 100.0 * (ping_cpu + pong_cpu / wall),
    })
}

fn loop_run(args: &BenchArgs, wake: &str, mode: &str, out: &Path) -> Result<RunSummary> {
    // Lockstep runs 20x the steps: it is fast, and a short run would be
    // dominated by a single stall of the machine.
    let duration = if mode == "lockstep" {
        20.0 * args.duration
    } else {
        args.duration
    };
    let (summary, code) = launch(&RunArgs {
        config: args.config.clone(),
        mode: Some(mode.into()),
        duration: Some(duration),
        rate: args.rate,
        out: out.to_owned(),
        json: true,
        restart_controller: false,
        run_id: None,
        wake: Some(wake.into()),
        allow_fault_injection: false,
        controller_cmd: args.controller_cmd.clone(),
        live: None,
    })?;
    if summary.steps_run == 0 || code == 1 || code == 2 {
        bail!("the {mode} loop with {wake} wake-ups failed (status {code})");
    }
    Ok(summary)
}

fn write_hgrm(dir: &Path, l: &Latency) -> Result<()> {
    l.write_files(dir, SystemTime::now(), Duration::ZERO)
        .with_context(|| format!("writing {}", dir.display()))
}

fn ratio(a: u64, b: u64) -> Option<f64> {
    (b > 0).then(|| a as f64 / b as f64)
}

/// Runs `npd bench`.
pub fn run(args: &BenchArgs) -> Result<()> {
    let mut cfg = super::load_config(&args.config)?;
    if let Some(line) = &args.controller_cmd {
        // Bad input before the baselines run, not after.
        let cmd = super::run::split_command(line)?;
        super::run::find_program(&cmd[0]).map_err(|message| npd_common::ConfigError::Invalid {
            path: "--controller-cmd".into(),
            field: "program".into(),
            message,
        })?;
    }
    if let Some(r) = args.rate {
        cfg = cfg.with_rate(r, "--rate")?;
    }
    cfg = cfg.with_duration(args.duration, "--duration")?;
    let steps = cfg.loop_.steps();
    let realtime = args.mode != "lockstep";
    let lockstep = args.mode != "realtime";
    super::create_dir(&args.out)?;
    let hg = args.out.join("hgrm");
    let bar = indicatif::ProgressBar::new(
        (u64::from(realtime) * (1 + 2 * args.wake.len() as u64))
            + u64::from(lockstep) * args.wake.len() as u64,
    );
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let load = Load::start(args.load);
    let mut measurements = Vec::new();
    let mut mechanisms = Vec::new();
    let mut plot = Vec::new();
    let mut fifo = false;
    let mut run_ids = Vec::new();
    let mut timer_p99 = 0;

    if realtime {
        bar.set_message("timer baseline");
        let (late, granted) = timer_baseline(&cfg, steps)?;
        fifo = granted;
        timer_p99 = late.percentiles().p99;
        write_hgrm(&hg, &late)?;
        plot.push(("timer wake-up lateness".to_owned(), late.hist.clone()));
        measurements.push(Measurement {
            name: "timer_wake_late".into(),
            p: late.percentiles(),
            deadline_misses: 0,
        });
        bar.inc(1);
    }
    for wake in &args.wake {
        let mut m = MechanismResult {
            wake: wake.clone(),
            ipc_cpu_pct: None,
            loop_cpu_pct: None,
            wake_late_p99_ratio: None,
            round_trip_p50_ratio: None,
            lockstep_steps_per_second: None,
            peak_rss_bytes: Default::default(),
        };
        if realtime {
            bar.set_message(format!("IPC baseline, {wake}"));
            let ping = ipc_baseline(args, &cfg, wake, steps)?;
            run_ids.push(ping.run_id.clone());
            let mut rtt = ping.round_trip.clone();
            rtt.name = format!("ipc_round_trip-{wake}");
            let mut ow = ping.one_way.clone();
            ow.name = format!("ipc_one_way-{wake}");
            write_hgrm(&hg, &rtt)?;
            write_hgrm(&hg, &ow)?;
            plot.push((format!("IPC round trip, {wake}"), rtt.hist.clone()));
            let ipc_p50 = rtt.percentiles().p50;
            measurements.push(Measurement {
                name: format!("ipc_round_trip/{wake}"),
                p: rtt.percentiles(),
                deadline_misses: ping.misses,
            });
            measurements.push(Measurement {
                name: format!("ipc_one_way/{wake}"),
                p: ow.percentiles(),
                deadline_misses: ping.misses,
            });
            m.ipc_cpu_pct = Some(ping.cpu_pct);
            bar.inc(1);

            bar.set_message(format!("full loop, {wake}"));
            let dir = args.out.join(format!("loop-{wake}"));
            let s = loop_run(args, wake, "realtime", &dir)?;
            run_ids.push(s.run_id.clone());
            for l in &s.latency {
                if l.p.count == 0 {
                    continue;
                }
                measurements.push(Measurement {
                    name: format!("loop_{}/{wake}", l.name),
                    p: l.p,
                    deadline_misses: if l.name == "plant_round_trip" {
                        s.deadline_misses
                    } else {
                        0
                    },
                });
            }
            for name in ["plant_wake_late", "plant_round_trip"] {
                if let Ok(bytes) = std::fs::read(dir.join("latency").join(format!("{name}.hlog")))
                    && let Ok(h) = npd_ipc::latency::read_hlog(&bytes)
                {
                    plot.push((format!("loop {name}, {wake}"), h));
                }
            }
            let find = |n: &str| s.latency.iter().find(|l| l.name == n).map(|l| l.p);
            m.wake_late_p99_ratio = find("plant_wake_late").and_then(|p| ratio(p.p99, timer_p99));
            m.round_trip_p50_ratio = find("plant_round_trip").and_then(|p| ratio(p.p50, ipc_p50));
            let plant: Option<npd_plant::process::PlantSummary> = serde_json::from_slice(
                &std::fs::read(dir.join("plant-summary.json")).unwrap_or_default(),
            )
            .ok();
            let ctl: Option<npd_controller::process::ControllerSummary> = serde_json::from_slice(
                &std::fs::read(dir.join("controller-summary.json")).unwrap_or_default(),
            )
            .ok();
            if let (Some(p), Some(c)) = (plant, ctl)
                && p.loop_seconds > 0.0
            {
                m.loop_cpu_pct = Some(100.0 * (p.cpu_seconds + c.cpu_seconds) / p.loop_seconds);
            }
            m.peak_rss_bytes = s.peak_rss_bytes.clone();
            bar.inc(1);
        }
        if lockstep {
            bar.set_message(format!("lockstep, {wake}"));
            let dir = args.out.join(format!("lockstep-{wake}"));
            let s = loop_run(args, wake, "lockstep", &dir)?;
            run_ids.push(s.run_id.clone());
            m.lockstep_steps_per_second = Some(s.steps_per_second);
            bar.inc(1);
        }
        mechanisms.push(m);
    }
    load.stop();
    bar.finish_and_clear();
    if !plot.is_empty() {
        latency_figure(
            &format!("npd bench: {} Hz, load {}", cfg.loop_.rate_hz, args.load),
            &plot,
        )
        .save(&args.out, "percentiles")?;
    }
    let report = BenchReport {
        machine: machine(),
        rate_hz: cfg.loop_.rate_hz,
        duration_s: args.duration,
        load: args.load,
        fifo,
        measurements,
        mechanisms,
        run_ids,
        controller: match &args.controller_cmd {
            Some(c) => format!("external: {c}"),
            None => format!("npd's own ({})", cfg.controller.law.kind()),
        },
    };
    std::fs::write(
        args.out.join("bench.json"),
        serde_json::to_vec_pretty(&report)?,
    )?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        print!("{}", render(&report, &args.out));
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

fn render(r: &BenchReport, out: &Path) -> String {
    let mut o = format!(
        "npd bench on {}: {} Hz, {} s per measurement, load {}, SCHED_FIFO {}\ncontroller in the loop runs: {}\n\n{}{:>7}\n",
        r.machine,
        r.rate_hz,
        r.duration_s,
        r.load,
        r.fifo,
        r.controller,
        percentile_header("latency [us]", 40, true),
        "miss"
    );
    for m in &r.measurements {
        o += &format!(
            "{}{:>7}\n",
            percentile_row(&m.name, 40, &m.p, true),
            m.deadline_misses
        );
    }
    let f = |x: Option<f64>, d: usize| x.map_or_else(|| "-".into(), |v| format!("{v:.d$}"));
    o += &format!(
        "\n{:<17}{:>16}{:>16}{:>14}{:>14}{:>16}\n",
        "wake", "wake p99 ratio", "rtt p50 ratio", "IPC CPU [%]", "loop CPU [%]", "lockstep [1/s]"
    );
    for m in &r.mechanisms {
        o += &format!(
            "{:<17}{:>16}{:>16}{:>14}{:>14}{:>16}\n",
            m.wake,
            f(m.wake_late_p99_ratio, 2),
            f(m.round_trip_p50_ratio, 2),
            f(m.ipc_cpu_pct, 1),
            f(m.loop_cpu_pct, 1),
            f(m.lockstep_steps_per_second, 0)
        );
    }
    o += &format!(
        "\nratios: loop / baseline measured in this run (targets: wake p99 <= 1.25, rtt p50 <= 1.5)\nfiles: {0}/bench.json, {0}/hgrm/*.hgrm, {0}/percentiles.png, runs in {0}/loop-*/ and {0}/lockstep-*/\n",
        out.display()
    );
    o
}
