//! Range-bias estimation study (diagnostics).
use relnav::metrics::score;
use relnav::robustness::pair_biases;
use relnav::sim::{simulate, SimConfig};
use relnav::{batch, synthetic};

fn main() {
    let sim0 = SimConfig {
        duration: 60.0,
        ..SimConfig::default()
    };
    let seed: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let mut biased = sim0.clone();
    biased.systematic.range_bias = pair_biases(4, 2, seed);
    println!("{:?}", biased.systematic.range_bias);
    for (name, sim, estimate, known) in [
        ("clean, no est", &sim0, false, false),
        ("clean, est", &sim0, true, false),
        ("biased, known", &biased, false, true),
        ("biased, est", &biased, true, false),
    ] {
        let log = simulate(sim, 0);
        let mut config = synthetic::estimator_config(sim);
        config.filter.estimate_range_bias = estimate;
        if known {
            config.range_offsets = pair_biases(4, 2, seed);
        }
        let r = batch::run(config, synthetic::events(&log)).unwrap();
        let s1 = score(&r.rows, &log.truth, 5.0, 30.0).unwrap();
        let s2 = score(&r.rows, &log.truth, 30.0, 60.0).unwrap();
        println!(
            "{name:16} 5-30: {:.3} nees {:6.1} | 30-60: {:.3} nees {:6.1}",
            s1.rmse_3d, s1.nees_mean, s2.rmse_3d, s2.nees_mean
        );
    }
}
