//! Control periods per second on one core: the scalar closed loop of
//! `npd sim` against the batched one of `npd_rt::batch`, with libm's
//! trigonometry (exact) and with the vectorisable one (fast) (issue 14: aim
//! for 4x). One iteration is a whole 2 s experiment (2000 periods) per lane,
//! so the throughput is in control periods.

use std::hint::black_box;
use std::path::Path;

use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, Criterion, Throughput, criterion_group, criterion_main};
use npd_common::Config;
use npd_rt::batch::{Exact, Fast, Trig, simulate_lanes_with};

fn config(name: &str) -> Config {
    Config::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("configs")
            .join(name),
    )
    .unwrap()
}

fn lanes<T: Trig, const N: usize>(
    g: &mut BenchmarkGroup<'_, WallTime>,
    cfg: &Config,
    name: &str,
    trig: &str,
) {
    let steps = cfg.loop_.steps();
    let cfgs = [*cfg; N];
    g.throughput(Throughput::Elements(steps * N as u64));
    g.bench_function(format!("{name}/batched_{trig}_{N}_lanes"), |b| {
        b.iter(|| simulate_lanes_with::<T, N>(black_box(&cfgs)))
    });
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("periods");
    g.sample_size(20);
    for name in ["paper-npd.toml", "paper-pd.toml"] {
        let cfg = config(name);
        let stem = name.trim_end_matches(".toml");
        g.throughput(Throughput::Elements(cfg.loop_.steps()));
        g.bench_function(format!("{stem}/scalar_sim"), |b| {
            b.iter(|| npd_rt::sim::simulate(black_box(&cfg)))
        });
        lanes::<Exact, 1>(&mut g, &cfg, stem, "exact");
        lanes::<Exact, 4>(&mut g, &cfg, stem, "exact");
        lanes::<Fast, 1>(&mut g, &cfg, stem, "fast");
        lanes::<Fast, 4>(&mut g, &cfg, stem, "fast");
        lanes::<Fast, 8>(&mut g, &cfg, stem, "fast");
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
