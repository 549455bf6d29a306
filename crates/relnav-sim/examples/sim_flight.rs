//! Simulates the default flight, runs the estimator, prints its scores.
//! `cargo run --release -p relnav-sim --example sim_flight -- [SEED]`
use relnav::{batch, metrics};
use relnav_sim::synthetic;
use relnav_sim::{simulate, SimConfig};

fn main() {
    let seed: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let sim = SimConfig::default();
    let log = simulate(&sim, seed);
    let config = synthetic::estimator_config(&sim);
    let result = batch::run(config, synthetic::events(&log)).expect("valid config");
    for sensor in relnav::Sensor::ALL {
        println!("{:12} {:?}", sensor.name(), result.counters.get(sensor));
    }
    let s = metrics::score(&result.rows, &log.truth, 5.0, sim.duration).expect("overlap");
    println!(
        "rmse {:.3?} sd {:.3?} 3d {:.3} nees {:.2} n {}",
        s.rmse, s.sd, s.rmse_3d, s.nees_mean, s.n
    );
}
