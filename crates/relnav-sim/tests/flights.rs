//! The filter against simulated flights with known truth: a hover, a
//! constant-velocity flight and the paper's square; consistency (NEES) over
//! Monte Carlo runs; arrival order within the lag window; late and bad events.

use nalgebra::{UnitQuaternion, Vector3};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use relnav::batch;
use relnav::event::{Event, Measurement, Sensor};
use relnav::fusion::{estimate_row, Engine, EstimateRow};
use relnav::metrics::{score, Scores};
use relnav_sim::synthetic;
use relnav_sim::{simulate, simulate_trajectory, SimConfig, SimLog};
use relnav_sim::{HarmonicTrajectory, Trajectory, TrueState};
use statrs::distribution::{ChiSquared, ContinuousCDF};

/// Seconds at the start that are not scored (the filter's convergence).
use relnav_sim::scenarios::SETTLE;

fn run_log(sim: &SimConfig, log: &SimLog) -> (Vec<EstimateRow>, relnav::Counters) {
    let result = batch::run(synthetic::estimator_config(sim), synthetic::events(log)).unwrap();
    (result.rows, result.counters)
}

fn scores(sim: &SimConfig, log: &SimLog) -> Scores {
    let (rows, _) = run_log(sim, log);
    score(&rows, &log.truth, SETTLE, sim.duration).expect("estimate overlaps truth")
}

/// A level flight along +x at constant velocity, heading 30°.
struct ConstantVelocity {
    start_w: Vector3<f64>,
    velocity_w: Vector3<f64>,
}

impl Trajectory for ConstantVelocity {
    fn state(&self, t: f64) -> TrueState {
        TrueState {
            p_tb_w: self.start_w + self.velocity_w * t,
            v_tb_w: self.velocity_w,
            a_tb_w: Vector3::zeros(),
            q_wb: UnitQuaternion::from_euler_angles(0.0, 0.0, 0.5),
            omega_b: Vector3::zeros(),
            q_wt: UnitQuaternion::identity(),
            v_wt_w: Vector3::zeros(),
            a_wt_w: Vector3::zeros(),
        }
    }
}

#[test]
fn hover_with_known_truth() {
    let sim = SimConfig {
        duration: 40.0,
        ..SimConfig::default()
    };
    let hover = HarmonicTrajectory::hover(Vector3::new(1.5, -2.0, 0.9), 0.4);
    let log = simulate_trajectory(&sim, &hover, 3);
    let s = scores(&sim, &log);
    // Measured 9.5, 9.4, 6.2 mm and NEES 2.7 (seed 3).
    assert!(s.rmse.iter().all(|&e| e < 0.015), "hover RMSE {:?}", s.rmse);
    assert!(
        s.nees_mean > 2.0 && s.nees_mean < 4.5,
        "hover NEES {}",
        s.nees_mean
    );
}

#[test]
fn constant_velocity_with_known_truth() {
    let sim = SimConfig {
        duration: 30.0,
        ..SimConfig::default()
    };
    let flight = ConstantVelocity {
        start_w: Vector3::new(-3.0, -1.5, 1.0),
        velocity_w: Vector3::new(0.2, 0.1, 0.0),
    };
    let log = simulate_trajectory(&sim, &flight, 4);
    let (rows, _) = run_log(&sim, &log);
    let s = score(&rows, &log.truth, SETTLE, sim.duration).unwrap();
    // Measured 8.0, 14.4, 5.6 mm (seed 4).
    assert!(
        s.rmse.iter().all(|&e| e < 0.022),
        "constant-velocity RMSE {:?}",
        s.rmse
    );
    // The velocity estimate converges to the true velocity.
    let last = rows.last().unwrap();
    let v_error = (Vector3::new(last[4], last[5], last[6]) - flight.velocity_w).norm();
    assert!(v_error < 0.05, "velocity error {v_error}");
}

#[test]
fn paper_square_flight_accuracy() {
    let sim = SimConfig::default();
    let log = simulate(&sim, 1);
    let s = scores(&sim, &log);
    // Measured 9.6, 11.4, 7.0 mm (seed 1).
    assert!(
        s.rmse.iter().all(|&e| e < 0.017),
        "square RMSE {:?}",
        s.rmse
    );
}

/// The 95% band of the mean of `n` independent χ²(3) samples.
fn nees_band(n: usize) -> (f64, f64) {
    let chi2 = ChiSquared::new(3.0 * n as f64).unwrap();
    (
        chi2.inverse_cdf(0.025) / n as f64,
        chi2.inverse_cdf(0.975) / n as f64,
    )
}

#[test]
fn nees_is_inside_its_band_over_monte_carlo_runs() {
    // Average NEES over runs at samples 2 s apart (about independent in
    // time): for a consistent filter it lies in the χ² band of that count.
    let sim = SimConfig {
        duration: 40.0,
        ..SimConfig::default()
    };
    let mut total = 0.0;
    let mut count = 0usize;
    for seed in 0..8 {
        let log = simulate(&sim, 100 + seed);
        let (rows, _) = run_log(&sim, &log);
        let decimated: Vec<[f64; 11]> = log
            .truth
            .iter()
            .filter(|r| r[0] >= SETTLE)
            .step_by(70)
            .copied()
            .collect();
        for truth in &decimated {
            let s = score(&rows, std::slice::from_ref(truth), 0.0, sim.duration).unwrap();
            total += s.nees_mean;
            count += 1;
        }
    }
    let mean = total / count as f64;
    let (lo, hi) = nees_band(count);
    assert!(
        mean > lo && mean < hi,
        "mean NEES {mean:.2} outside [{lo:.2}, {hi:.2}] over {count} samples"
    );
}

fn push_all(events: &[Event], lag: f64) -> (Vec<EstimateRow>, relnav::Counters) {
    let sim = SimConfig::default();
    let mut config = synthetic::estimator_config(&sim);
    config.filter.lag = lag;
    let mut engine = Engine::new(config).unwrap();
    let mut rows = Vec::new();
    for e in events {
        engine.push_observed(*e, |t, ekf| rows.push(estimate_row(t, ekf)));
    }
    engine.flush_observed(|t, ekf| rows.push(estimate_row(t, ekf)));
    (rows, *engine.counters())
}

#[test]
fn shuffled_input_within_the_lag_window_gives_the_same_estimate() {
    let sim = SimConfig {
        duration: 20.0,
        ..SimConfig::default()
    };
    let log = simulate(&sim, 5);
    let sorted = synthetic::events(&log);
    let lag = 0.2;
    // Shuffle within consecutive blocks spanning less than the lag.
    let mut shuffled = sorted.clone();
    let mut rng = rand::rngs::StdRng::seed_from_u64(9);
    let mut start = 0;
    while start < shuffled.len() {
        let t0 = shuffled[start].t;
        let end = shuffled[start..]
            .iter()
            .position(|e| e.t > t0 + 0.5 * lag)
            .map_or(shuffled.len(), |k| start + k);
        shuffled[start..end].shuffle(&mut rng);
        start = end;
    }
    assert_ne!(sorted, shuffled);
    let (a, counters_a) = push_all(&sorted, lag);
    let (b, counters_b) = push_all(&shuffled, lag);
    assert_eq!(counters_a, counters_b);
    assert_eq!(counters_b.get(Sensor::Uwb).late, 0);
    assert_eq!(a, b);
}

#[test]
fn events_later_than_the_window_are_dropped_and_counted() {
    let sim = SimConfig {
        duration: 10.0,
        ..SimConfig::default()
    };
    let log = simulate(&sim, 6);
    let mut events = synthetic::events(&log);
    // Delay every 10th range by 0.5 s of arrival, beyond a 0.1 s window.
    let mut delayed = Vec::new();
    let mut kept = Vec::new();
    for (k, e) in events.drain(..).enumerate() {
        if e.measurement.sensor() == Sensor::Uwb && k % 10 == 0 && e.t > 2.0 {
            delayed.push(e);
        } else {
            kept.push(e);
        }
    }
    let mut arrival: Vec<(f64, Event)> = kept.iter().map(|e| (e.t, *e)).collect();
    arrival.extend(delayed.iter().map(|e| (e.t + 0.5, *e)));
    arrival.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap());
    let ordered: Vec<Event> = arrival.into_iter().map(|(_, e)| e).collect();
    let (_, counters) = push_all(&ordered, 0.1);
    assert_eq!(counters.get(Sensor::Uwb).late, delayed.len() as u64);
}

#[test]
fn bad_samples_are_rejected_counted_and_harmless() {
    let sim = SimConfig {
        duration: 20.0,
        ..SimConfig::default()
    };
    let log = simulate(&sim, 7);
    let mut events = synthetic::events(&log);
    let mut rng = rand::rngs::StdRng::seed_from_u64(10);
    let mut injected = 0u64;
    for e in events.iter_mut() {
        if let Measurement::Uwb {
            requester,
            responder,
            range,
        } = &mut e.measurement
        {
            match rng.gen_range(0..40) {
                0 => *range = f64::NAN,
                1 => *range = -1.0,
                2 => *requester = 17,
                3 => *responder = usize::MAX,
                4 => *range = f64::INFINITY,
                _ => continue,
            }
            injected += 1;
        }
    }
    // And a burst of absurd IMU samples.
    for e in events
        .iter_mut()
        .filter(|e| e.measurement.sensor() == Sensor::Imu)
        .skip(500)
        .take(5)
    {
        e.measurement = Measurement::Imu {
            gyro_b: Vector3::new(f64::NAN, 0.0, 0.0),
            accel_b: Vector3::zeros(),
        };
    }
    let (rows, counters) = push_all(&events, 0.2);
    assert_eq!(counters.get(Sensor::Uwb).invalid, injected);
    assert_eq!(counters.get(Sensor::Imu).invalid, 5);
    assert!(rows.iter().all(|r| r.iter().all(|v| v.is_finite())));
    let s = score(&rows, &log.truth, SETTLE, sim.duration).unwrap();
    // Measured 12.3, 9.5, 6.8 mm.
    assert!(
        s.rmse.iter().all(|&e| e < 0.02),
        "RMSE with bad samples {:?}",
        s.rmse
    );
}

#[test]
fn a_sign_error_in_the_lever_arms_is_caught() {
    // If the rig file gave the antennas mirrored (a frame mistake users
    // make), the filter's estimate is measurably worse: the flight tests
    // can tell the right convention from the wrong one.
    let sim = SimConfig::default();
    let log = simulate(&sim, 8);
    let good = scores(&sim, &log);
    let mut config = synthetic::estimator_config(&sim);
    for a in config.requesters_b.iter_mut() {
        a[1] = -a[1];
        a[0] = -a[0];
    }
    let result = batch::run(config, synthetic::events(&log)).unwrap();
    let bad = score(&result.rows, &log.truth, SETTLE, sim.duration).unwrap();
    assert!(
        bad.rmse_3d > 2.0 * good.rmse_3d || bad.nees_mean > 3.0 * good.nees_mean,
        "good {good:?} bad {bad:?}"
    );
}

#[test]
fn batch_rows_are_on_a_regular_grid_at_the_output_rate() {
    let sim = SimConfig::default();
    let log = simulate(&sim, 1);
    let (rows, _) = run_log(&sim, &log);
    let config = synthetic::estimator_config(&sim);
    let period = 1.0 / config.filter.output_rate;
    let t0 = rows[0][0];
    // Exactly one row at every t0 + k period, from the first estimate to the last.
    for (k, row) in rows.iter().enumerate() {
        assert!(
            (row[0] - (t0 + k as f64 * period)).abs() < 1e-9,
            "row {k} at {}",
            row[0]
        );
    }
    let last_event = log.uwb.last().map_or(0.0, |r| r[0]);
    assert!(rows.last().unwrap()[0] > last_event - 0.05);
}

#[test]
fn grid_rows_carry_the_latest_state_to_their_time() {
    // A row between events is the state before it carried at its velocity:
    // against truth it is as good as the rows at event times.
    let sim = SimConfig::default();
    let log = simulate(&sim, 2);
    let mut config = synthetic::estimator_config(&sim);
    config.filter.output_rate = 1000.0;
    let fine = batch::run(config, synthetic::events(&log)).unwrap();
    let coarse = run_log(&sim, &log).0;
    let a = score(&fine.rows, &log.truth, SETTLE, sim.duration).unwrap();
    let b = score(&coarse, &log.truth, SETTLE, sim.duration).unwrap();
    assert!(
        (a.rmse_3d - b.rmse_3d).abs() < 0.1 * b.rmse_3d,
        "1000 Hz {a:?} 100 Hz {b:?}"
    );
    assert!(a.nees_mean < 1.5 * b.nees_mean && b.nees_mean < 1.5 * a.nees_mean);
}

#[test]
fn kinematic_model_with_external_attitude_and_yaw_offset() {
    // A log with no raw IMU (like the paper's published logs): attitude from
    // an AHRS whose yaw reference is 0.3 rad off w, fused with UWB,
    // rangefinder and flow through the kinematic model.
    let mut sim = SimConfig {
        duration: 60.0,
        ..SimConfig::default()
    };
    sim.sensors.imu = false;
    sim.sensors.baro = false;
    sim.sensors.mag = false;
    let log = simulate(&sim, 11);
    let yaw_offset = 0.3;
    let mut rng = rand::rngs::StdRng::seed_from_u64(12);
    let mut events = synthetic::events(&log);
    for row in &log.truth {
        let q_wb = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            row[7], row[8], row[9], row[10],
        ));
        let noise = Vector3::new(
            rng.gen_range(-0.01..0.01),
            rng.gen_range(-0.01..0.01),
            rng.gen_range(-0.02..0.02),
        );
        let q_ahrs = relnav::math::yaw_rotation(yaw_offset) * q_wb * relnav::math::exp_so3(&noise);
        events.push(Event::new(
            row[0],
            Measurement::Attitude {
                q_wb: relnav::math::quat_to_wxyz(&q_ahrs),
            },
        ));
    }
    let mut config = synthetic::estimator_config(&sim);
    assert_eq!(config.motion_model, relnav::config::MotionModel::Kinematic);
    config.noise.kinematic_accel = 1.0;
    let mut engine = Engine::new(config.clone()).unwrap();
    events.sort_by(|a, b| a.order_key().partial_cmp(&b.order_key()).unwrap());
    let mut rows = Vec::new();
    for e in &events {
        engine.push_observed(*e, |t, ekf| rows.push(estimate_row(t, ekf)));
    }
    engine.flush();
    let s = score(&rows, &log.truth, SETTLE, sim.duration).unwrap();
    assert!(
        s.rmse.iter().all(|&e| e < 0.10),
        "kinematic RMSE {:?}",
        s.rmse
    );
    let estimated_offset = engine.filter().x.yaw_offset;
    assert!(
        (estimated_offset - yaw_offset).abs() < 0.05,
        "yaw offset {estimated_offset}"
    );
    assert!(engine.counters().get(Sensor::Attitude).fused > 1000);
}
