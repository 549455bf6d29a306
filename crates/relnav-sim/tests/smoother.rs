//! The Rauch-Tung-Striebel smoother (`relnav::smoother`) against the
//! filter on simulated flights with known truth.

use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use relnav::event::{Event, Measurement};
use relnav::metrics::score;
use relnav::smoother::run;
use relnav::Config;
use relnav_sim::{simulate, synthetic, SimConfig};

/// σ of the synthetic AHRS attitude, rad (roll, pitch and yaw).
const ATTITUDE_SIGMA: f64 = 0.01;
/// Yaw offset of the synthetic AHRS frame, rad.
const AHRS_YAW_OFFSET: f64 = 0.3;
/// Seconds not scored at the start (convergence).
use relnav_sim::scenarios::SETTLE;

/// A simulated kinematic flight (no IMU) of the paper's square, with an
/// attitude stream made from truth: `q_ahrs = Rz(ψ_off) q_wb Exp(n)`,
/// n ~ N(0, σ²I), at the truth's rate (the simulator has no AHRS stream).
fn kinematic_flight(seed: u64) -> (SimConfig, Vec<Event>, Vec<[f64; 11]>) {
    let mut sim = SimConfig {
        duration: 40.0,
        ..SimConfig::default()
    };
    sim.sensors.imu = false;
    let log = simulate(&sim, seed);
    let mut events = synthetic::events(&log);
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed ^ 0x5eed);
    let noise = Normal::new(0.0, ATTITUDE_SIGMA).unwrap();
    let offset = relnav::math::yaw_rotation(AHRS_YAW_OFFSET);
    for row in log.truth.iter().step_by(2) {
        let q_wb = relnav::math::quat_from_wxyz([row[7], row[8], row[9], row[10]]).unwrap();
        let n = nalgebra::Vector3::from_fn(|_, _| noise.sample(&mut rng));
        let q_ahrs = offset * q_wb * relnav::math::exp_so3(&n);
        events.push(Event {
            t: row[0],
            measurement: Measurement::Attitude {
                q_wb: relnav::math::quat_to_wxyz(&q_ahrs),
            },
        });
    }
    (sim, events, log.truth)
}

fn kinematic_config(sim: &SimConfig) -> Config {
    let mut config = synthetic::estimator_config(sim);
    config.motion_model = relnav::config::MotionModel::Kinematic;
    config.noise.attitude_roll_pitch = ATTITUDE_SIGMA;
    config.noise.attitude_yaw = ATTITUDE_SIGMA;
    config
}

#[test]
fn smoothing_beats_filtering_on_a_simulated_kinematic_flight() {
    for seed in [1, 2, 3] {
        let (sim, events, truth) = kinematic_flight(seed);
        let result = run(kinematic_config(&sim), events).unwrap();
        let filtered = score(&result.filtered, &truth, SETTLE, sim.duration).unwrap();
        let smoothed = score(&result.smoothed, &truth, SETTLE, sim.duration).unwrap();
        let rmse_3d =
            |s: &relnav::metrics::Scores| s.rmse.iter().map(|e| e * e).sum::<f64>().sqrt();
        let (f, s) = (rmse_3d(&filtered), rmse_3d(&smoothed));
        assert!(f < 0.2, "seed {seed}: the filter itself works ({f:.3} m)");
        assert!(
            s < 0.8 * f,
            "seed {seed}: smoothed {s:.4} m vs filtered {f:.4} m"
        );
        // The smoothed covariance is never larger than the filter's.
        for (rf, rs) in result.filtered.iter().zip(&result.smoothed) {
            assert_eq!(rf[0], rs[0]);
            for k in 11..14 {
                assert!(rs[k] <= rf[k] * (1.0 + 1e-9) + 1e-15, "var at t={}", rf[0]);
            }
        }
    }
}

#[test]
fn smoothing_an_inertial_flight_beats_filtering_with_nees_in_band() {
    // The demo's flight: the paper's square with every sensor, IMU-driven.
    let sim = SimConfig {
        duration: 40.0,
        ..SimConfig::default()
    };
    let mut nees = Vec::new();
    for seed in [1, 2] {
        let log = simulate(&sim, seed);
        let result = run(synthetic::estimator_config(&sim), synthetic::events(&log)).unwrap();
        let filtered = score(&result.filtered, &log.truth, SETTLE, sim.duration).unwrap();
        let smoothed = score(&result.smoothed, &log.truth, SETTLE, sim.duration).unwrap();
        let rmse_3d =
            |s: &relnav::metrics::Scores| s.rmse.iter().map(|e| e * e).sum::<f64>().sqrt();
        let (f, s) = (rmse_3d(&filtered), rmse_3d(&smoothed));
        assert!(f < 0.05, "seed {seed}: the filter itself works ({f:.3} m)");
        assert!(
            s < 0.75 * f,
            "seed {seed}: smoothed {s:.4} m vs filtered {f:.4} m"
        );
        nees.push(smoothed.nees_mean);
    }
    let mean = nees.iter().sum::<f64>() / nees.len() as f64;
    // 3 dof: a consistent smoother's NEES is near 3.
    assert!((2.3..4.0).contains(&mean), "smoothed NEES {nees:?}");
}
