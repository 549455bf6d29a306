//! Pure-Rust throughput of `relnav::batch::run` on a simulated log, the
//! reference for `bench/python_overhead.py`: the same log (the paper's
//! default flight of `SECONDS` with noise `SEED`, which the Python side gets
//! bit for bit from `relnav._core.simulate_flight` with `{"duration":
//! SECONDS, "noise": PAPER_LOG_NOISE_JSON}` and `SEED`), its events
//! concatenated stream by stream as `run_batch` builds
//! them, then sorted and run by `batch::run` exactly as `run_batch` does.
//! Prints one JSON line: events, estimate rows, best seconds of `REPEATS`.
//!
//! `cargo run --release -p relnav-sim --example batch_throughput -- [SECONDS] [SEED] [REPEATS]`
use std::time::Instant;

use relnav::batch;
use relnav::event::{Event, Sensor};
use relnav_sim::synthetic;
use relnav_sim::{simulate, SimConfig};

fn main() {
    let mut args = std::env::args().skip(1);
    let duration: f64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(600.0);
    let seed: u64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(1);
    let repeats: usize = args.next().and_then(|s| s.parse().ok()).unwrap_or(5);
    let sim = SimConfig {
        duration,
        ..SimConfig::default()
    };
    let log = simulate(&sim, seed);
    let config = synthetic::estimator_config(&sim);
    fn add<const K: usize>(out: &mut Vec<Event>, sensor: Sensor, rows: &[[f64; K]]) {
        out.extend(rows.iter().filter_map(|row| Event::from_row(sensor, row)));
    }
    // The order of `simulate_flight`'s streams, as `run_batch` receives them.
    let mut events = Vec::new();
    add(&mut events, Sensor::Uwb, &log.uwb);
    add(&mut events, Sensor::Imu, &log.imu);
    add(&mut events, Sensor::Flow, &log.flow);
    add(&mut events, Sensor::Rangefinder, &log.rangefinder);
    add(&mut events, Sensor::Baro, &log.baro);
    add(&mut events, Sensor::Mag, &log.mag);
    add(&mut events, Sensor::Target, &log.target);
    let mut best = f64::INFINITY;
    let mut rows = 0;
    for _ in 0..repeats.max(1) {
        let input = events.clone();
        let start = Instant::now();
        let result = batch::run(config.clone(), input).expect("a valid configuration");
        best = best.min(start.elapsed().as_secs_f64());
        rows = result.rows.len();
    }
    println!(
        "{{\"events\": {}, \"rows\": {rows}, \"seconds\": {best:.6}, \"events_per_second\": {:.0}}}",
        events.len(),
        events.len() as f64 / best
    );
}
