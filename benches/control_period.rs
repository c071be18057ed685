//! One control period of the paper's experiment: controller + 10 RK4
//! substeps. Target (issue 2): at least 200,000 periods per second on one core.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use npd_control::Controller;
use npd_model::Config;
use npd_plant::ArmPlant;

fn config(name: &str) -> Config {
    Config::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("configs")
            .join(name),
    )
    .unwrap()
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("control_period");
    g.throughput(Throughput::Elements(1));
    for name in ["paper-npd.toml", "paper-pd.toml"] {
        let cfg = config(name);
        let mut controller = Controller::from_config(&cfg).unwrap();
        let start = ArmPlant::paper(&cfg);
        g.bench_function(name.trim_end_matches(".toml"), |b| {
            let mut plant = start.clone();
            let mut k = 0u32;
            b.iter(|| {
                // Restart every simulated 2 s so the state stays in the experiment's range.
                k += 1;
                if k == 2000 {
                    plant = start.clone();
                    k = 0;
                }
                let out = controller.compute(&plant.q(), &plant.dq());
                black_box(plant.step(black_box(&out.tau_cmd)))
            })
        });
    }
    let cfg = config("paper-npd.toml");
    let mut controller = Controller::from_config(&cfg).unwrap();
    g.bench_function("npd_law_only", |b| {
        b.iter(|| controller.compute(black_box(&[0.3, 0.9]), black_box(&[1.0, -2.0])))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
