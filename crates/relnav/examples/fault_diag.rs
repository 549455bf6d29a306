//! Error over time of one fault scenario (diagnostics).
//! `cargo run --release -p relnav --example fault_diag -- NAME [SEED]`
use relnav::metrics::score;
use relnav::robustness::{run_with_restarts, scenarios};

fn main() {
    let name = std::env::args().nth(1).unwrap_or_else(|| "nlos-10".into());
    let seed: u64 = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let scenario = scenarios()
        .into_iter()
        .find(|s| s.name == name)
        .expect("known scenario");
    let (log, result, restarts) = run_with_restarts(&scenario, seed);
    println!("restarts {restarts}");
    println!("first row t = {:.2}", result.rows[0][0]);
    for w in (0..60).step_by(5) {
        if let Some(s) = score(&result.rows, &log.truth, w as f64, w as f64 + 5.0) {
            println!(
                "{w:3}..{:3} s: rmse {:.3?} nees {:.1}",
                w + 5,
                s.rmse,
                s.nees_mean
            );
        }
    }
    for sensor in relnav::Sensor::ALL {
        println!("{:12} {:?}", sensor.name(), result.counters.get(sensor));
    }
}
