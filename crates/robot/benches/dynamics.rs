//! Nanoseconds per call of M (CRBA), G (RNEA at rest), RNEA and ABA for the
//! Panda and the UR5 of configs/robots/, at 1000 random states in turn, to
//! set beside Pinocchio's C++ (scripts/pinocchio-bench/run.sh) measured on
//! the same machine in the same hour.
//!
//! `cargo bench -p npd-robot --bench dynamics`

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use npd_robot::{Chain, ChainSpec, Workspace, urdf};

fn chain(robot: &str, fixed: &[(&str, f64)]) -> Chain {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../configs/robots/{robot}.urdf"));
    let spec = ChainSpec {
        fixed_joints: fixed.iter().map(|(j, v)| (j.to_string(), *v)).collect(),
        ..ChainSpec::default()
    };
    urdf::read_file(&path, &spec).unwrap()
}

/// 1000 states (q, q̇, τ) from a fixed linear congruential sequence.
fn states(n: usize) -> Vec<[Vec<f64>; 3]> {
    let mut x: u64 = 0x2545_f491_4f6c_dd1d;
    let mut next = |scale: f64| {
        x = x
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) * scale
    };
    (0..1000)
        .map(|_| {
            [
                (0..n).map(|_| next(2.5)).collect(),
                (0..n).map(|_| next(2.0)).collect(),
                (0..n).map(|_| next(10.0)).collect(),
            ]
        })
        .collect()
}

fn bench_robot(c: &mut Criterion, robot: &str, chain: &Chain) {
    let s = states(chain.dof());
    let mut w = Workspace::new(chain);
    let mut g = c.benchmark_group(robot);
    let mut k = 0;
    let mut pick = || {
        k = (k + 1) % s.len();
        &s[k]
    };
    g.bench_function("crba (M)", |b| {
        b.iter(|| black_box(chain.mass_matrix(&mut w, black_box(&pick()[0]))[(0, 0)]))
    });
    g.bench_function("gravity (G)", |b| {
        b.iter(|| black_box(chain.gravity_torques(&mut w, black_box(&pick()[0]))[0]))
    });
    g.bench_function("rnea", |b| {
        b.iter(|| {
            let [q, v, a] = pick();
            black_box(chain.inverse_dynamics(&mut w, black_box(q), black_box(v), black_box(a))[0])
        })
    });
    g.bench_function("aba", |b| {
        b.iter(|| {
            let [q, v, t] = pick();
            black_box(chain.forward_dynamics(&mut w, black_box(q), black_box(v), black_box(t))[0])
        })
    });
    g.finish();
}

fn dynamics(c: &mut Criterion) {
    bench_robot(
        c,
        "panda",
        &chain(
            "panda",
            &[("panda_finger_joint1", 0.0), ("panda_finger_joint2", 0.0)],
        ),
    );
    bench_robot(c, "ur5", &chain("ur5", &[]));
}

criterion_group!(benches, dynamics);
criterion_main!(benches);
