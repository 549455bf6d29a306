//! Position accuracy of every fault scenario against the clean flight.
//! `cargo run --release -p relnav --example faults -- [SEEDS]`
use relnav::metrics::score;
use relnav::robustness::{run, scenarios, FAULT_FLIGHT_DURATION};
use relnav::Sensor;

fn main() {
    let seeds: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    for scenario in scenarios() {
        let mut rmse = 0.0;
        let mut nees = 0.0;
        let mut late = 0;
        for seed in 0..seeds {
            let (log, result) = run(&scenario, seed);
            let s = score(&result.rows, &log.truth, 5.0, FAULT_FLIGHT_DURATION).unwrap();
            rmse += s.rmse_3d / seeds as f64;
            nees += s.nees_mean / seeds as f64;
            late += result.counters.get(Sensor::Uwb).late;
        }
        println!(
            "{:24} rmse3d {:.3}  nees {:6.2}  late {}",
            scenario.name, rmse, nees, late
        );
    }
}
