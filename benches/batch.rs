//! Control periods per second on one core: the scalar closed loop of
//! `npd sim` against the batched one of `npd_sim::batch`, with libm's
//! trigonometry (exact) and with the vectorisable one (fast) (issue 14: aim
//! for 4x). One iteration is a whole 2 s experiment (2000 periods) per lane,
//! so the throughput is in control periods. The batched loop runs compiled
//! for each instruction set this CPU has (baseline SSE2, AVX2, AVX-512F);
//! `npd tune` and `npd campaign` use `Isa::best()`.
//!
//! Time is the benchmark thread's CPU time, not wall time: on a VM whose
//! two cores are shared with other builds, wall time counts the waits for a
//! core, which swamp the differences measured here. CPU time still moves
//! with cache and memory-bus contention, so only ratios from one run count.

use std::hint::black_box;
use std::path::Path;

use criterion::measurement::{Measurement, ValueFormatter};
use criterion::{BenchmarkGroup, Criterion, Throughput, criterion_group, criterion_main};
use npd_model::Config;
use npd_sim::batch::{Exact, Fast, Isa, Trig, simulate_lanes_on};

fn config(name: &str) -> Config {
    Config::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("configs")
            .join(name),
    )
    .unwrap()
}

/// CPU time of the calling thread, ns (`CLOCK_THREAD_CPUTIME_ID`).
struct CpuTime;

fn thread_cpu_ns() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid clock id and a valid pointer to a timespec.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID)");
    ts.tv_sec as f64 * 1e9 + ts.tv_nsec as f64
}

impl Measurement for CpuTime {
    type Intermediate = f64;
    type Value = f64;
    fn start(&self) -> f64 {
        thread_cpu_ns()
    }
    fn end(&self, start: f64) -> f64 {
        thread_cpu_ns() - start
    }
    fn add(&self, a: &f64, b: &f64) -> f64 {
        a + b
    }
    fn zero(&self) -> f64 {
        0.0
    }
    fn to_f64(&self, v: &f64) -> f64 {
        *v
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        &CpuFormatter
    }
}

/// Times in CPU µs, throughputs in thousands of elements per CPU second.
struct CpuFormatter;

impl ValueFormatter for CpuFormatter {
    fn scale_values(&self, _typical_ns: f64, values: &mut [f64]) -> &'static str {
        values.iter_mut().for_each(|v| *v /= 1e3);
        "µs (CPU)"
    }
    fn scale_throughputs(&self, _typical: f64, t: &Throughput, values: &mut [f64]) -> &'static str {
        let n = match *t {
            Throughput::Elements(n) | Throughput::ElementsAndBytes { elements: n, .. } => n,
            Throughput::Bytes(n) | Throughput::BytesDecimal(n) => n,
            Throughput::Bits(n) => n,
        } as f64;
        values.iter_mut().for_each(|v| *v = n * 1e9 / *v / 1e3);
        "K/CPU s"
    }
    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns"
    }
}

fn lanes<T: Trig, const N: usize>(
    g: &mut BenchmarkGroup<'_, CpuTime>,
    isa: Isa,
    cfg: &Config,
    name: &str,
    trig: &str,
) {
    if !isa.is_available() {
        return;
    }
    let steps = cfg.loop_.steps();
    let cfgs = [*cfg; N];
    let isa_name = format!("{isa:?}").to_lowercase();
    g.throughput(Throughput::Elements(steps * N as u64));
    g.bench_function(format!("{name}/{isa_name}_{trig}_{N}_lanes"), |b| {
        b.iter(|| simulate_lanes_on::<T, N>(isa, black_box(&cfgs)))
    });
}

fn bench(c: &mut Criterion<CpuTime>) {
    let mut g = c.benchmark_group("periods");
    g.sample_size(20);
    for name in ["paper-npd.toml", "paper-pd.toml"] {
        let cfg = config(name);
        let stem = name.trim_end_matches(".toml");
        g.throughput(Throughput::Elements(cfg.loop_.steps()));
        g.bench_function(format!("{stem}/scalar_sim"), |b| {
            b.iter(|| npd_sim::simulate(black_box(&cfg)))
        });
        lanes::<Exact, 1>(&mut g, Isa::Baseline, &cfg, stem, "exact");
        lanes::<Fast, 1>(&mut g, Isa::Baseline, &cfg, stem, "fast");
        for isa in Isa::ALL {
            lanes::<Exact, 4>(&mut g, isa, &cfg, stem, "exact");
            lanes::<Fast, 4>(&mut g, isa, &cfg, stem, "fast");
            lanes::<Fast, 8>(&mut g, isa, &cfg, stem, "fast");
        }
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().with_measurement(CpuTime);
    targets = bench
}
criterion_main!(benches);
