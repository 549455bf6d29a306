//! Throughput of the engine on the paper's sensor mix: IMU 100 Hz, UWB
//! 69 Hz (8 pairs per 0.116 s), flow 30 Hz, rangefinder 40 Hz, target
//! attitude 10 Hz. Reports fused events per second (criterion "elements").
//!
//! `cargo bench -p relnav --bench engine`

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use relnav::fusion::Engine;
use relnav::sim::{simulate, SimConfig};
use relnav::synthetic;

fn paper_mix() -> (relnav::Config, Vec<relnav::Event>) {
    let mut sim = SimConfig {
        duration: 120.0,
        ..SimConfig::default()
    };
    sim.sensors.baro = false;
    sim.sensors.mag = false;
    sim.sensors.target = true;
    let log = simulate(&sim, 1);
    (synthetic::estimator_config(&sim), synthetic::events(&log))
}

fn engine_throughput(c: &mut Criterion) {
    let (config, events) = paper_mix();
    let mut group = c.benchmark_group("engine");
    group.throughput(Throughput::Elements(events.len() as u64));
    group.sample_size(20);
    group.bench_function("paper_mix_120s", |b| {
        b.iter_batched(
            || Engine::new(config.clone()).unwrap(),
            |mut engine| {
                for e in &events {
                    engine.push(*e);
                }
                engine.flush();
                engine
            },
            BatchSize::LargeInput,
        )
    });
    group.finish();
}

criterion_group!(benches, engine_throughput);
criterion_main!(benches);
