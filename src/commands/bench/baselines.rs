//! The machine's own limits, measured by `npd bench`: a bare periodic
//! thread (the timer baseline, what cyclictest measures), a bare iceoryx2
//! ping-pong between two processes (the IPC baseline, `npd bench-pong` is
//! its far side) and CPU hogs for `--load`. Nothing of the loop runs here.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use npd_analysis::causes::{self, LateAnswer, MissRecord};
use npd_model::Config;
use npd_model::config::{RawWake, WakeMechanism};
use npd_protocol::services::{self, LOOP_QUEUE, LoopServices, RunId};
use npd_protocol::wire::{JointState, STATE_LAST, Torque};
use npd_realtime::latency::Latency;
use npd_realtime::rt::{self, RealtimeRequest, mono_ns};
use npd_realtime::wake::{NoMessage, Waiter, wake_peer};

use super::args::{BenchArgs, wake_name};

fn realtime_request(cfg: &Config, cpu: Option<usize>) -> RealtimeRequest {
    RealtimeRequest {
        fifo_priority: cfg.runtime.fifo_priority,
        cpu,
        lock_memory: cfg.runtime.lock_memory,
        cpu_latency_zero: cfg.runtime.cpu_latency_zero,
    }
}

/// CPU hogs for `--load`.
pub(super) struct Load {
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl Load {
    pub(super) fn start(n: usize) -> Load {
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

    pub(super) fn stop(self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads {
            let _ = t.join();
        }
    }
}

/// 1. A bare periodic thread: wake-up lateness of an absolute-deadline sleep.
pub(super) fn timer_baseline(cfg: &Config, steps: u64) -> Result<(Latency, bool)> {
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
    #[arg(long, value_enum)]
    pub wake: RawWake,
    /// Rate override, Hz.
    #[arg(long)]
    pub rate: Option<f64>,
}

/// The pong side: answers every ping at once, then prints its CPU seconds.
pub fn pong(args: &PongArgs) -> Result<()> {
    let cfg = crate::commands::load_config(&args.config)?;
    let run = RunId::new(&args.run_id)?;
    npd_nodes::shell::quiet_iceoryx();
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
        let wake = cfg.runtime.wake.overridden_by(args.wake);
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

pub(super) struct PingResult {
    pub run_id: String,
    pub round_trip: Latency,
    pub one_way: Latency,
    pub misses: u64,
    /// One cause per miss, counted by name (`npd_analysis::causes`, the ping
    /// in the plant's place, the pong in the controller's).
    pub miss_causes: BTreeMap<String, u64>,
    pub cpu_pct: f64,
}

/// 2. A bare ping-pong over iceoryx2, paced like the loop.
pub(super) fn ipc_baseline(
    args: &BenchArgs,
    cfg: &Config,
    wake: RawWake,
    steps: u64,
) -> Result<PingResult> {
    let run = RunId::unique();
    let child = spawn_pong(args, &run, wake)?;
    let cfg = *cfg;
    let w = cfg.runtime.wake.overridden_by(wake);
    let sampler = npd_analysis::machine::Sampler::start(
        &std::env::temp_dir(),
        cfg.runtime.plant_cpu,
        cfg.runtime.controller_cpu,
        Arc::new(AtomicU32::new(child.id())),
        Arc::new(AtomicU32::new(0)),
    )
    .context("starting the machine sampler")?;
    let run2 = run.clone();
    let result = std::thread::spawn(move || ping(&run2, &cfg, w, steps))
        .join()
        .map_err(|_| anyhow::anyhow!("the ping thread panicked"));
    let samples = sampler
        .finish()
        .context("storing the machine sampler's samples")?;
    let result = result?;
    let out = child.wait_with_output()?;
    services::leave_run(&run);
    let _ = services::remove_run_files(&run);
    let side = result?;
    let timing = ping_timing(&cfg, steps);
    let samples = causes::evidence(
        samples.samples(),
        &causes::windows(&side.misses, &[], timing),
    );
    let miss_causes = causes::count(&causes::classify(&side.misses, &samples, timing));
    let pong_cpu: f64 = String::from_utf8_lossy(&out.stdout)
        .trim()
        .parse()
        .unwrap_or(0.0);
    let wall = steps as f64 / cfg.loop_.rate_hz;
    Ok(PingResult {
        run_id: run.to_string(),
        round_trip: side.round_trip,
        one_way: side.one_way,
        misses: side.misses.len() as u64,
        miss_causes,
        cpu_pct: 100.0 * (side.cpu + pong_cpu / wall),
    })
}

/// Starts `npd bench-pong` for run `run`.
fn spawn_pong(args: &BenchArgs, run: &RunId, wake: RawWake) -> Result<std::process::Child> {
    let exe = std::env::current_exe()?;
    std::process::Command::new(exe)
        .args([
            "bench-pong",
            &args.config.display().to_string(),
            "--run-id",
            run.as_str(),
            "--wake",
            &wake_name(wake),
        ])
        .args(
            args.rate
                .map(|r| vec!["--rate".to_owned(), r.to_string()])
                .unwrap_or_default(),
        )
        .stdout(std::process::Stdio::piped())
        .spawn()
        .context("starting the pong process")
}

/// The loop's timing for the classification of the ping's misses (the ping
/// in the plant's place, the pong in the controller's).
fn ping_timing(cfg: &Config, steps: u64) -> causes::Timing {
    let rate = cfg.loop_.rate_hz;
    causes::Timing {
        period_ns: (1e9 / rate) as u64,
        budget_ns: (cfg.runtime.torque_deadline_fraction * 1e9 / rate) as u64,
        steal_resolution_ns: 10_000_000,
        last_step: steps.saturating_sub(1),
    }
}

/// What the ping side measured.
struct PingSide {
    round_trip: Latency,
    one_way: Latency,
    misses: Vec<MissRecord>,
    /// CPU time of the ping thread over its wall time.
    cpu: f64,
}

/// The ping side: `steps` pings at the loop's rate, each answered within
/// the torque budget or a miss.
fn ping(run: &RunId, cfg: &Config, w: WakeMechanism, steps: u64) -> Result<PingSide> {
    let node = services::create_node(run, "ping")?;
    let s = LoopServices::open(&node, run)?;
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
    let _ = rt::setup_realtime(&realtime_request(cfg, cfg.runtime.plant_cpu));
    let waiter = Waiter::new(&subscriber, &listener, w);
    let mut side = PingSide {
        round_trip: Latency::new("ipc_round_trip"),
        one_way: Latency::new("ipc_one_way"),
        misses: Vec::with_capacity(steps as usize),
        cpu: 0.0,
    };
    let mut sent_at = vec![0u64; steps as usize];
    let rate = cfg.loop_.rate_hz;
    let budget = (cfg.runtime.torque_deadline_fraction * 1e9 / rate) as u64;
    let cpu0 = rt::thread_cpu_seconds();
    let t0 = mono_ns() + 2_000_000;
    let never = || false;
    for k in 0..steps {
        let scheduled = t0 + (k as f64 * 1e9 / rate) as u64;
        rt::sleep_until(scheduled, never);
        let sent = mono_ns();
        sent_at[k as usize] = sent;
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
                    side.round_trip.record(mono_ns() - sent);
                    side.one_way
                        .record(pong.state_received_mono_ns.saturating_sub(sent));
                    break;
                }
                Ok(pong) => note_late_answer(&mut side.misses, &sent_at, &pong, mono_ns()),
                Err(_) => {
                    side.misses.push(MissRecord {
                        step: k,
                        publish_mono_ns: sent,
                        plant_late_ns: sent as i64 - scheduled as i64,
                        answer: None,
                        wrong_answers: 0,
                        earlier_answers: 0,
                    });
                    break;
                }
            }
        }
    }
    let wall = (mono_ns() - t0) as f64 / 1e9;
    // The last ping can go unseen by a pong that fell far behind on a
    // loaded machine; it would then wait 10 s for more. Repeat the end
    // until the pong has gone (its torque publisher with it).
    let end = mono_ns();
    while services::publishers_of(&s.torque) > 0 && mono_ns() - end < 2_000_000_000 {
        let _ = publisher.send_copy(JointState {
            seq: steps,
            publish_mono_ns: mono_ns(),
            flags: STATE_LAST,
            ..JointState::default()
        });
        wake_peer(&notifier, w);
        std::thread::sleep(Duration::from_millis(5));
    }
    side.cpu = (rt::thread_cpu_seconds() - cpu0) / wall;
    Ok(side)
}

/// A late answer (at `now`) to an earlier ping: its timestamps tell why
/// that one missed.
fn note_late_answer(misses: &mut [MissRecord], sent_at: &[u64], pong: &Torque, now: u64) {
    let Some(m) = misses
        .iter_mut()
        .rev()
        .take(16)
        .find(|m| m.step == pong.seq && m.answer.is_none())
    else {
        return;
    };
    let s0 = sent_at[pong.seq as usize];
    let round_trip_ns = now.saturating_sub(s0);
    m.answer = Some(LateAnswer {
        state_latency_ns: pong
            .state_received_mono_ns
            .checked_sub(s0)
            .filter(|&l| l <= round_trip_ns),
        compute_ns: pong
            .publish_mono_ns
            .saturating_sub(pong.state_received_mono_ns),
        round_trip_ns,
        answer_published_ns: pong
            .publish_mono_ns
            .checked_sub(s0)
            .filter(|&p| p <= round_trip_ns),
    });
}
