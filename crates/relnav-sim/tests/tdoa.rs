//! TDoA against a fixed-anchor room: a simulated flight whose UWB is the
//! time differences of a Loco-like TDoA2 ring (and TDoA3 pairs) of eight
//! anchors, fused by the engine, scored against the truth and against the
//! posterior Cramér–Rao bound of the same measurements.

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use relnav::batch;
use relnav::event::{Event, Measurement, Sensor};
use relnav::metrics::score;
use relnav_sim::crlb::{position_variance, window_bound, BoundModel, TargetPrior};
use relnav_sim::synthetic;
use relnav_sim::{simulate_trajectory, HarmonicTrajectory, SimConfig, Trajectory};

/// Seconds at the start that scoring skips (the estimator's convergence).
use relnav_sim::scenarios::SETTLE;
/// σ of the simulated time differences, m.
const TDOA_SIGMA: f64 = 0.1;
/// Time differences per second, all pairs together (the Loco ring's rate).
const TDOA_RATE: f64 = 200.0;

/// Eight anchors around the flight, alternately low and high (the UTIL room).
fn anchors() -> Vec<[f64; 3]> {
    vec![
        [-3.0, -4.0, 0.2],
        [-3.2, 3.8, 2.9],
        [3.7, 3.7, 0.2],
        [4.1, -4.3, 3.2],
        [-3.0, -4.4, 3.0],
        [3.9, -3.8, 0.2],
        [4.1, 3.9, 3.1],
        [-3.2, 3.3, 0.2],
    ]
}

/// The flight: the paper's square, one tag near the body origin, the anchors
/// as a static target's responders, every sensor but UWB ranging.
fn room_flight(seconds: f64) -> SimConfig {
    let mut sim = SimConfig {
        duration: seconds,
        ..SimConfig::default()
    };
    sim.rig.requesters_b = vec![[-0.0124, 0.0013, 0.0908]];
    sim.rig.responders_t = anchors();
    sim.sensors.uwb = false;
    sim
}

/// Time differences along the truth: the TDoA2 ring (7-0, 0-1, …, 6-7) in
/// turn, or (TDoA3) a random pair each time, with white noise of σ.
fn tdoa_events(
    sim: &SimConfig,
    trajectory: &HarmonicTrajectory,
    ring: bool,
    seed: u64,
) -> Vec<Event> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed ^ 0x7d0a);
    let noise = Normal::new(0.0, TDOA_SIGMA).unwrap();
    let tag = Vector3::from(sim.rig.requesters_b[0]);
    let r: Vec<Vector3<f64>> = anchors().into_iter().map(Vector3::from).collect();
    let n = r.len();
    let mut out = Vec::new();
    let mut k = 0usize;
    let mut t = 0.01;
    while t < sim.duration {
        let state = trajectory.state(t);
        let p_a = state.p_tb_w + state.q_wb * tag;
        let (a, b) = if ring {
            ((k + n - 1) % n, k % n)
        } else {
            let a = rng.gen_range(0..n);
            (a, (a + rng.gen_range(1..n)) % n)
        };
        let diff = (p_a - r[b]).norm() - (p_a - r[a]).norm() + noise.sample(&mut rng);
        out.push(Event::new(
            t,
            Measurement::Tdoa {
                requester: 0,
                responder_a: a,
                responder_b: b,
                diff,
            },
        ));
        k += 1;
        t += 1.0 / TDOA_RATE;
    }
    out
}

/// Per axis: (engine RMSE, bound, RMS of the engine's own σ) and the NEES.
fn flight_scores(ring: bool, seed: u64) -> ([f64; 3], [f64; 3], [f64; 3], f64) {
    let sim = room_flight(40.0);
    let trajectory = HarmonicTrajectory::from_config(&sim.trajectory);
    let log = simulate_trajectory(&sim, &trajectory, seed);
    let mut events = synthetic::events(&log);
    events.extend(tdoa_events(&sim, &trajectory, ring, seed));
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
