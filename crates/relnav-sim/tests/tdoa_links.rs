//! Time differences whose tag–anchor links carry slowly changing errors
//! (multipath that follows the tag): the white-noise model averages them
//! down and reports a σ that is too small; with the links' Gauss–Markov
//! model (`noise.uwb_range_correlated`, `noise.uwb_range_correlation_time`)
//! as consider states in the pair slots, the σ is honest.

mod common;

use common::{room_flight, tdoa_events_with_links, TDOA_SIGMA};
use relnav::batch;
use relnav::metrics::score;
use relnav_sim::scenarios::SETTLE;
use relnav_sim::synthetic;
use relnav_sim::{simulate_trajectory, HarmonicTrajectory};

/// The links' error: σ, m, and correlation time, s.
const LINKS: (f64, f64) = (0.1, 1.0);

/// (3D RMSE, NEES) of one flight, with or without the links modelled.
fn run(seed: u64, modelled: bool) -> (f64, f64) {
    let sim = room_flight(60.0);
    let trajectory = HarmonicTrajectory::from_config(&sim.trajectory);
    let log = simulate_trajectory(&sim, &trajectory, seed);
    let mut events = synthetic::events(&log);
    events.extend(tdoa_events_with_links(
        &sim,
        &trajectory,
        false,
        None,
        Some(LINKS),
        seed,
    ));
    events.sort_by(|a, b| a.order_key().partial_cmp(&b.order_key()).unwrap());
    let mut config = synthetic::estimator_config(&sim);
    config.noise.tdoa = TDOA_SIGMA;
    if modelled {
        config.noise.uwb_range_correlated = LINKS.0;
        config.noise.uwb_range_correlation_time = LINKS.1;
        config.filter.estimate_range_bias = Some(false);
    }
    let result = batch::run(config, events).unwrap();
    let scores = score(&result.rows, &log.truth, SETTLE, sim.duration).unwrap();
    let rmse = scores.rmse.iter().map(|v| v * v).sum::<f64>().sqrt();
    (rmse, scores.nees_mean)
}

#[test]
fn correlated_link_errors_are_consider_states_of_the_time_differences() {
    for seed in [1, 2, 3] {
        let (white_rmse, white_nees) = run(seed, false);
        let (rmse, nees) = run(seed, true);
        println!(
            "seed {seed}: white model RMSE {white_rmse:.4} m NEES {white_nees:.2}; \
             links modelled RMSE {rmse:.4} m NEES {nees:.2}"
        );
        assert!(white_nees > 6.0, "seed {seed}: white NEES {white_nees:.2}");
        assert!((1.6..4.5).contains(&nees), "seed {seed}: NEES {nees:.2}");
        assert!(
            rmse < 1.2 * white_rmse,
            "seed {seed}: {rmse:.4} against {white_rmse:.4}"
        );
    }
}
