//! Microbenchmarks of the pieces of one control step: the physics period
//! alone (the paper's arm and the Panda), a message publish + receive over
//! iceoryx2, and the MCAP write of one step (`/npd/step`, and every 10 ms
//! `/joint_states`; CDR, zstd). Targets (issue 21): one step written in at
//! most 2 µs for the paper's arm, 4 µs for a 7-joint arm.

#[path = "step_records.rs"]
mod step_records;

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::Vector2;
use npd_log::npd_msgs::StepParts;
use npd_log::write::{McapLog, Timeline};
use npd_model::Config;
use npd_plant::{ArmPlant, Plant};
use npd_protocol::services::{self, LoopServices, RunId};
use npd_protocol::wire::JointState;

fn config() -> Config {
    Config::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/paper-npd.toml")).unwrap()
}

fn physics(c: &mut Criterion) {
    let mut g = c.benchmark_group("physics");
    g.throughput(Throughput::Elements(1));
    let paper = Plant::from_config(&config());
    let tau = Vector2::new(50.0, 10.0);
    periods(&mut g, "period_10_rk4_substeps", &paper, 2000, |p| {
        black_box(p.step(black_box(&tau)));
    });
    // One control period of the Franka Panda (7 joints: 10 RK4 substeps,
    // 40 ABA calls) as the plant process steps it, through `ArmPlant`.
    // Issue 19's target for the loop: physics p99 at most 30 µs.
    let (_, cfg, chain) = panda();
    let panda = ArmPlant::of_config(&cfg, chain);
    // A constant torque well under the limits; the arm is set back to its
    // start every 500 periods, so it stays in range.
    let tau: Vec<f64> = (0..panda.dof())
        .map(|j| if j == 1 { -5.0 } else { 0.5 })
        .collect();
    periods(&mut g, "panda_period_10_rk4_substeps", &panda, 500, |p| {
        black_box(p.step(black_box(&tau)));
    });
    g.finish();
}

/// Criterion's `physics/NAME`: one control period of a copy of `start` per
/// iteration, set back to `start` every `reset` periods.
fn periods<P: Clone>(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    start: &P,
    reset: u32,
    mut step: impl FnMut(&mut P),
) {
    g.bench_function(name, |b| {
        let mut plant = start.clone();
        let mut k = 0;
        b.iter(|| {
            k += 1;
            if k == reset {
                plant = start.clone();
                k = 0;
            }
            step(&mut plant)
        })
    });
}

/// `configs/panda-npd.toml`: its path, the config and its chain.
fn panda() -> (std::path::PathBuf, Config, Option<npd_robot::Chain>) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/panda-npd.toml");
    let cfg = Config::load(&path).unwrap();
    let chain = npd_model::config::robot_chain(&path).unwrap();
    (path, cfg, chain)
}

fn ipc(c: &mut Criterion) {
    npd_nodes::shell::quiet_iceoryx();
    let run = RunId::new(&format!("bench{}", std::process::id())).unwrap();
    {
        let node = services::create_node(&run, "bench").unwrap();
        let s = LoopServices::open(&node, &run).unwrap();
        let publisher = services::publisher(&s.state, std::time::Duration::ZERO).unwrap();
        let subscriber = services::subscriber(&s.state, services::LOOP_QUEUE).unwrap();
        let mut g = c.benchmark_group("iceoryx2");
        g.throughput(Throughput::Elements(1));
        g.bench_function("publish_receive_joint_state", |b| {
            let mut seq = 0;
            b.iter(|| {
                seq += 1;
                publisher
                    .send_copy(JointState {
                        seq,
                        ..JointState::default()
                    })
                    .unwrap();
                let m = subscriber.receive().unwrap().unwrap();
                black_box(m.payload().seq)
            })
        });
        g.finish();
    }
    services::leave_run(&run);
}

fn mcap_write(c: &mut Criterion) {
    mcap_write_paper(c, false);
    mcap_write_paper(c, true);
    mcap_write_panda(c);
}

/// One step of the paper's arm into the log, as the recorder writes it:
/// `/npd/step`, and the step's `/joint_states` (every 10 ms); with the
/// URDF on `/robot_description` (written once) or without. Target
/// (issue 21): at most 2 µs per step for the paper's arm.
fn mcap_write_paper(c: &mut Criterion, robot: bool) {
    let cfg = config();
    let traj = npd_sim::simulate(&cfg).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut log = McapLog::create(&dir.path().join("bench.mcap"), Timeline::WallClock).unwrap();
    if robot {
        log = log.with_robot(npd_log::robot::ArmGeometry::of(&cfg).expect("the paper's arm"));
    }
    let name = if robot {
        "write_one_step_with_joint_states_and_urdf"
    } else {
        "write_one_step_with_joint_states"
    };
    mcap_write_steps(c, name, &cfg, &traj, log);
}

/// One step of the Franka Panda (7 joints, `configs/panda-npd.toml`) into
/// the log as the recorder writes it: `/npd/step`, and every 10 ms
/// `/joint_states` and the `/tf` of all its links, with its URDF. Target
/// (issue 21): at most 4 µs per step for a 7-joint arm.
fn mcap_write_panda(c: &mut Criterion) {
    let (path, cfg, chain) = panda();
    let traj = npd_sim::simulate_arm(&cfg, chain).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let log = McapLog::create(&dir.path().join("bench.mcap"), Timeline::WallClock).unwrap();
    let log = npd_nodes::recorder::with_arm(log, &cfg, &path).unwrap();
    mcap_write_steps(c, "write_one_step_panda_with_urdf", &cfg, &traj, log);
}

/// Criterion's `mcap/NAME`: the steps of `traj`, one per iteration, into
/// `log` (then finished).
fn mcap_write_steps(
    c: &mut Criterion,
    name: &str,
    cfg: &Config,
    traj: &npd_model::Trajectory,
    mut log: McapLog,
) {
    let mut g = c.benchmark_group("mcap");
    g.throughput(Throughput::Elements(1));
    g.bench_function(name, |b| {
        let mut n = 0u64;
        let mut jitter = 0x9e37_79b9_7f4a_7c15u64;
        b.iter(|| {
            let s = &traj.steps[(n % traj.steps.len() as u64) as usize];
            jitter = jitter.wrapping_mul(6364136223846793005).wrapping_add(1);
            let (state, torque, timing) = step_records::of(s, cfg, jitter >> 33);
            let t = 1_700_000_000_000_000_000 + n * 1_000_000;
            n += 1;
            let parts = StepParts {
                state: Some(&state),
                report: Some((&torque, &timing)),
            };
            log.step(t, parts).unwrap();
        })
    });
    g.finish();
    log.finish().unwrap();
}

criterion_group!(benches, physics, ipc, mcap_write);
criterion_main!(benches);
