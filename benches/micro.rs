//! Microbenchmarks of the pieces of one control step: the physics period
//! alone, a message publish + receive over iceoryx2, and the MCAP write of
//! one step (three messages). Target: the recorder sustains at least 100×
//! the 1 kHz message rate, i.e. one step written in under 10 µs.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::Vector2;
use npd_log::records::{StateRecord, TimingRecord, TorqueRecord};
use npd_log::write::{McapLog, Timeline};
use npd_model::Config;
use npd_plant::Plant;
use npd_protocol::services::{self, LoopServices, RunId};
use npd_protocol::wire::JointState;

fn config() -> Config {
    Config::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/paper-npd.toml")).unwrap()
}

fn physics(c: &mut Criterion) {
    let cfg = config();
    let start = Plant::from_config(&cfg);
    let mut g = c.benchmark_group("physics");
    g.throughput(Throughput::Elements(1));
    g.bench_function("period_10_rk4_substeps", |b| {
        let mut plant = start.clone();
        let mut k = 0;
        b.iter(|| {
            k += 1;
            if k == 2000 {
                plant = start.clone();
                k = 0;
            }
            black_box(plant.step(black_box(&Vector2::new(50.0, 10.0))))
        })
    });
    g.finish();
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
    mcap_write_with(c, false);
    mcap_write_with(c, true);
}

/// One step into the log: without or with the 3D arm (`/tf` every step,
/// `/arm` every 100).
fn mcap_write_with(c: &mut Criterion, arm: bool) {
    let dir = tempfile::tempdir().unwrap();
    let mut log = McapLog::create(&dir.path().join("bench.mcap"), Timeline::WallClock).unwrap();
    if arm {
        let cfg = Config::load(std::path::Path::new("configs/paper-npd.toml")).unwrap();
        log = log.with_arm(npd_log::foxglove::ArmView::of(&cfg));
    }
    let mut g = c.benchmark_group("mcap");
    g.throughput(Throughput::Elements(1));
    let name = if arm {
        "write_one_step_3_messages_and_3d_arm"
    } else {
        "write_one_step_3_messages"
    };
    g.bench_function(name, |b| {
        let mut seq = 0u64;
        b.iter(|| {
            seq += 1;
            let t = 1_700_000_000_000_000_000 + seq * 1_000_000;
            log.state(
                t,
                &StateRecord {
                    seq,
                    t: seq as f64 * 1e-3,
                    q: [0.123456789, 1.23456789],
                    dq: [-0.5, 0.25],
                    q_target: [1.0, 1.5],
                },
            )
            .unwrap();
            log.torque(
                t,
                &TorqueRecord {
                    seq,
                    t: seq as f64 * 1e-3,
                    tau_cmd: [123.456, -7.89],
                    tau: [123.456, -7.89],
                    tau_max: [600.0, 200.0],
                    kp: Some([90.5, 20.25]),
                    kd: Some([14000.0, 600.0]),
                    e: Some([0.001, -0.002]),
                    command_seq: Some(seq),
                },
            )
            .unwrap();
            log.timing(
                t,
                &TimingRecord {
                    seq,
                    t: seq as f64 * 1e-3,
                    wake_late_ns: 54_000,
                    round_trip_ns: 120_000,
                    compute_ns: 700,
                    physics_ns: 2_200,
                    state_latency_ns: 80_000,
                    deadline_miss: false,
                    torque_rejected: false,
                    safe_action: false,
                },
            )
            .unwrap();
        })
    });
    g.finish();
    log.finish().unwrap();
}

criterion_group!(benches, physics, ipc, mcap_write);
criterion_main!(benches);
