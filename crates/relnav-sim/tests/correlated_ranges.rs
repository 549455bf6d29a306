//! Time-correlated range errors (multipath, antenna pattern): simulated by
//! `noise.uwb_range_correlated` (a Gauss–Markov process per pair) and
//! modelled by the filter's consider states of the same name. Treated as
//! white noise of the same total variance, the filter and the smoother
//! claim far more than they know; with the model, the NEES of both is in
//! the band of a consistent estimator.

use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use relnav::config::MotionModel;
use relnav::event::{Event, Measurement};
use relnav::metrics::score;
use relnav::{batch, smoother, Config};
use relnav_sim::synthetic;
use relnav_sim::{simulate, SimConfig};

const WHITE: f64 = 0.01;
const CORRELATED: f64 = 0.03;
const TAU: f64 = 10.0;
const SETTLE: f64 = 10.0;
const ATTITUDE_SIGMA: f64 = 0.01;
const SEEDS: [u64; 4] = [1, 2, 3, 4];

fn flight(kinematic: bool) -> SimConfig {
    let mut sim = SimConfig {
        duration: 100.0,
        ..SimConfig::default()
    };
    sim.noise.uwb_range = WHITE;
    sim.noise.uwb_range_correlated = CORRELATED;
    sim.noise.uwb_range_correlation_time = TAU;
    sim.sensors.imu = !kinematic;
    sim
}

/// The flight's events; without an IMU, an AHRS attitude stream made from
/// the truth (`q_wb Exp(n)`, n ~ N(0, σ²I)).
fn events(sim: &SimConfig, seed: u64) -> (Vec<Event>, Vec<[f64; 11]>) {
    let log = simulate(sim, seed);
    let mut events = synthetic::events(&log);
    if !sim.sensors.imu {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed ^ 0x5eed);
        let noise = Normal::new(0.0, ATTITUDE_SIGMA).unwrap();
        for row in log.truth.iter().step_by(2) {
            let q_wb = relnav::math::quat_from_wxyz([row[7], row[8], row[9], row[10]]).unwrap();
            let n = nalgebra::Vector3::from_fn(|_, _| noise.sample(&mut rng));
            let q = q_wb * relnav::math::exp_so3(&n);
            events.push(Event {
                t: row[0],
                measurement: Measurement::Attitude {
                    q_wb: relnav::math::quat_to_wxyz(&q),
                },
            });
        }
    }
    (events, log.truth)
}

/// The correctly configured estimator, or (`white`) one that takes the
/// whole range error for white noise of the same variance.
fn config(sim: &SimConfig, white: bool) -> Config {
    let mut config = synthetic::estimator_config(sim);
    if white {
        config.noise.uwb_range = (WHITE * WHITE + CORRELATED * CORRELATED).sqrt();
        config.noise.uwb_range_correlated = 0.0;
    }
    if !sim.sensors.imu {
        config.motion_model = MotionModel::Kinematic;
        config.noise.attitude_roll_pitch = ATTITUDE_SIGMA;
        config.noise.attitude_yaw = ATTITUDE_SIGMA;
    }
    config
}

fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len() as f64
}

#[test]
fn the_filter_is_consistent_with_correlated_ranges_modelled() {
    let sim = flight(false);
    let (mut modelled, mut white) = (Vec::new(), Vec::new());
    for seed in SEEDS {
        let (events, truth) = events(&sim, seed);
        for (out, is_white) in [(&mut modelled, false), (&mut white, true)] {
            let result = batch::run(config(&sim, is_white), events.clone()).unwrap();
            let s = score(&result.rows, &truth, SETTLE, sim.duration).unwrap();
            out.push(s.nees_mean);
        }
    }
    let (m, w) = (mean(&modelled), mean(&white));
    eprintln!("inertial filter NEES: modelled {modelled:.2?} ({m:.2}), white {white:.2?} ({w:.2})");
    assert!((2.0..4.5).contains(&m), "modelled: NEES {m:.2}");
    assert!(w > 2.0 * m, "white: NEES {w:.2} against {m:.2}");
}

#[test]
fn the_smoother_is_consistent_with_correlated_ranges_modelled() {
    let sim = flight(true);
    let (mut filter, mut smoothed, mut white) = (Vec::new(), Vec::new(), Vec::new());
    for seed in SEEDS {
        let (events, truth) = events(&sim, seed);
        let result = smoother::run(config(&sim, false), events.clone()).unwrap();
        filter.push(
            score(&result.filtered, &truth, SETTLE, sim.duration)
                .unwrap()
                .nees_mean,
        );
        smoothed.push(
            score(&result.smoothed, &truth, SETTLE, sim.duration)
                .unwrap()
                .nees_mean,
        );
        let plain = smoother::run(config(&sim, true), events).unwrap();
        white.push(
            score(&plain.smoothed, &truth, SETTLE, sim.duration)
                .unwrap()
                .nees_mean,
        );
    }
    let (f, s, w) = (mean(&filter), mean(&smoothed), mean(&white));
    eprintln!(
        "kinematic: filter {filter:.2?} ({f:.2}), smoother {smoothed:.2?} ({s:.2}), white smoother {white:.2?} ({w:.2})"
    );
    assert!((2.0..4.5).contains(&f), "filter: NEES {f:.2}");
    assert!((1.5..4.5).contains(&s), "smoother: NEES {s:.2}");
    assert!(w > 2.0 * s, "white smoother: NEES {w:.2} against {s:.2}");
}
