//! TDoA against a fixed-anchor room: a simulated flight whose UWB is the
//! time differences of a Loco-like TDoA2 ring (and TDoA3 pairs) of eight
//! anchors, fused by the engine, scored against the truth and against the
//! posterior Cramér–Rao bound of the same measurements.

mod common;

use common::{room_flight, tdoa_events, TDOA_RATE, TDOA_SIGMA};
use relnav::batch;
use relnav::event::Sensor;
use relnav::metrics::score;
use relnav_sim::crlb::{position_variance, window_bound, BoundModel, TargetPrior};
use relnav_sim::synthetic;
use relnav_sim::{simulate_trajectory, HarmonicTrajectory};

/// Seconds at the start that scoring skips (the estimator's convergence).
use relnav_sim::scenarios::SETTLE;
/// Per axis: (engine RMSE, bound, RMS of the engine's own σ) and the NEES.
fn flight_scores(ring: bool, seed: u64) -> ([f64; 3], [f64; 3], [f64; 3], f64) {
    let sim = room_flight(40.0);
    let trajectory = HarmonicTrajectory::from_config(&sim.trajectory);
    let log = simulate_trajectory(&sim, &trajectory, seed);
    let mut events = synthetic::events(&log);
    events.extend(tdoa_events(&sim, &trajectory, ring, None, seed));
    events.sort_by(|a, b| a.order_key().partial_cmp(&b.order_key()).unwrap());
    let mut config = synthetic::estimator_config(&sim);
    config.noise.tdoa = TDOA_SIGMA;
    let result = batch::run(config.clone(), events.clone()).unwrap();
    assert!(
        result.counters.get(Sensor::Tdoa).fused > (0.9 * TDOA_RATE * sim.duration) as u64,
        "the engine fuses the differences: {:?}",
        result.counters.get(Sensor::Tdoa)
    );
    let scores = score(&result.rows, &log.truth, SETTLE, sim.duration).unwrap();
    let times: Vec<f64> = log.truth.iter().map(|r| r[0]).collect();
    let model = BoundModel::new(&config, TargetPrior::Static);
    let variances = position_variance(&model, &events, &trajectory, &times).unwrap();
    let bound = window_bound(&times, &variances, SETTLE, sim.duration).unwrap();
    let row_times: Vec<f64> = result.rows.iter().map(|r| r[0]).collect();
    let row_vars: Vec<[f64; 3]> = result.rows.iter().map(|r| [r[11], r[12], r[13]]).collect();
    let sigma = window_bound(&row_times, &row_vars, SETTLE, sim.duration).unwrap();
    (scores.rmse, bound, sigma, scores.nees_mean)
}

#[test]
fn a_tdoa_flight_is_at_the_bound() {
    // TDoA2 ring and TDoA3 pairs, three seeds each: the engine starts from
    // the time differences alone (TDoA multilateration), its RMSE is within
    // the seeds' scatter of the Cramér–Rao bound of the same measurements,
    // its own σ is the bound's, and its NEES is near 3.
    for ring in [true, false] {
        let seeds = [1u64, 2, 3];
        let (mut mse, mut bound_sq, mut nees) = ([0.0; 3], [0.0; 3], 0.0);
        for &seed in &seeds {
            let (rmse, bound, sigma, seed_nees) = flight_scores(ring, seed);
            for k in 0..3 {
                mse[k] += rmse[k] * rmse[k] / seeds.len() as f64;
                bound_sq[k] += bound[k] * bound[k] / seeds.len() as f64;
                let agreement = sigma[k] / bound[k];
                assert!(
                    (0.95..1.05).contains(&agreement),
                    "ring {ring} seed {seed} axis {k}: engine sigma / bound = {agreement:.3}"
                );
            }
            nees += seed_nees / seeds.len() as f64;
        }
        for k in 0..3 {
            let ratio = (mse[k] / bound_sq[k]).sqrt();
            assert!(
                (0.8..1.25).contains(&ratio),
                "ring {ring} axis {k}: RMSE / bound = {ratio:.3} (bound {:.4} m)",
                bound_sq[k].sqrt()
            );
        }
        assert!((2.2..4.2).contains(&nees), "ring {ring}: NEES {nees:.2}");
    }
}
