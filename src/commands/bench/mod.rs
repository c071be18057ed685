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

mod args;
pub mod baselines;
pub mod compare;
pub mod figures;
mod judged;
pub mod render;
mod results;
pub mod rounds;
pub mod verdict;
pub mod viewer;
pub mod vs;

use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::time::{Duration, SystemTime};

use anyhow::{Context, Result};
use npd_analysis::stats;
use npd_realtime::latency::Latency;

pub use baselines::{PongArgs, pong};
use rounds::{Collected, Sets};

use npd_report::report::latency_figure;

pub use args::{BenchArgs, BenchMode, wake_name};
pub use judged::Judged;
pub use results::{BenchReport, Limits, LiveEffect, Measurement, MechanismResult};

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
        lockstep_reference_us_per_step: ipc.zip(physics).map(|(i, f)| us(i.p50) + us(f.p50)),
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
