//! Events per second of the engine on the paper's sensor mix over a long
//! simulated flight, for profiling and for the README's one-hour figure.
//! `cargo run --release -p relnav-sim --example throughput -- [SECONDS]`
use std::time::Instant;

use relnav::fusion::Engine;
use relnav_sim::synthetic;
use relnav_sim::{simulate, SimConfig};

fn main() {
    let duration: f64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(600.0);
    let mut sim = SimConfig {
        duration,
        ..SimConfig::default()
    };
    sim.sensors.baro = false;
    sim.sensors.mag = false;
    sim.sensors.target = true;
    let log = simulate(&sim, 1);
    let events = synthetic::events(&log);
    let mut engine = Engine::new(synthetic::estimator_config(&sim)).unwrap();
    let start = Instant::now();
    for e in &events {
        engine.push(*e);
    }
    engine.flush();
    let seconds = start.elapsed().as_secs_f64();
    println!(
        "{} events of a {duration} s flight in {seconds:.3} s: {:.0} events/s",
        events.len(),
        events.len() as f64 / seconds
    );
}
