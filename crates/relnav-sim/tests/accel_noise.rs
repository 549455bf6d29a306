//! The accelerometer's slow noise measured online (`noise.accel_measured`),
//! on simulated room flights like the Crazyflie's without a flow deck (an
//! IMU, a barometer, a magnetometer, time differences to eight anchors).
//!
//! - A vibrating accelerometer: in flight its body-x reading carries an
//!   offset that wanders with the motors (−2.4 m/s² and ±1.2 about it, as
//!   on the UTIL flow-deck flights), which goes at once when they slow
//!   down, and the time differences are lost from then on, so the filter
//!   coasts on the offset it learned. With the configured white noise it
//!   is confidently wrong on most of the coast. With the noise measured:
//!   on none of a 1.5 s coast; on part of a 3 s one, where the stale offset
//!   has carried it 12 m (the measure is a white noise's: it grows the
//!   position's variance with t³, the stale offset its error with t²).
//! - A white accelerometer of the configured density: measuring its noise
//!   changes neither the error nor the NEES that matters.

mod common;

use common::{confidently_wrong, room_flight, tdoa_events_with_links};
use relnav::event::{Event, Measurement};
use relnav::fusion::{estimate_row, Engine, EstimateRow};
use relnav::metrics::score;
use relnav::Config;
use relnav_sim::scenarios::SETTLE;
use relnav_sim::synthetic;
use relnav_sim::{simulate_trajectory, HarmonicTrajectory, SimLog};
use std::ops::Range;

const SECONDS: f64 = 40.0;
/// The motors slow down and the time differences are lost, s.
const STOP: f64 = 25.0;
/// The links' error: σ, m, and correlation time, s.
const LINKS: (f64, f64) = (0.1, 1.0);

/// The offset vibration gives the accelerometer in body x before
/// [`STOP`], m/s²: a mean and two slow wanders.
fn vibration_offset(t: f64) -> f64 {
    if t >= STOP {
        return 0.0;
    }
    let tau = core::f64::consts::TAU;
    -2.4 + 0.8 * (tau * 0.7 * t).sin() + 0.4 * (tau * 1.9 * t + 1.0).sin()
}

/// The flight's log and events (with the vibration offset if `vibrating`,
/// and then without the time differences over `coast`), and the
/// estimator's configuration.
fn flight(seed: u64, vibrating: bool, coast: &Range<f64>) -> (SimLog, Vec<Event>, Config) {
    let mut sim = room_flight(SECONDS);
    sim.sensors.flow = false;
    sim.sensors.rangefinder = false;
    let trajectory = HarmonicTrajectory::from_config(&sim.trajectory);
    let log = simulate_trajectory(&sim, &trajectory, seed);
    let mut events = synthetic::events(&log);
    if vibrating {
        for event in events.iter_mut() {
            if let Measurement::Imu {
                ref mut accel_b, ..
            } = event.measurement
            {
                accel_b.x += vibration_offset(event.t);
            }
        }
    }
    events.extend(
        tdoa_events_with_links(&sim, &trajectory, true, None, Some(LINKS), seed)
            .into_iter()
            .filter(|e| !(vibrating && coast.contains(&e.t))),
    );
    events.sort_by(|a, b| a.order_key().partial_cmp(&b.order_key()).unwrap());
    let mut config = synthetic::estimator_config(&sim);
    config.noise.tdoa_link_correlated = LINKS.0;
    config.noise.tdoa_link_correlation_time = LINKS.1;
    // The Crazyflie platform's offset that follows the motors.
    config.noise.accel_bias_rw = 0.05;
    (log, events, config)
}

fn rows_of(config: &Config, events: &[Event]) -> Vec<EstimateRow> {
    let mut engine = Engine::new(config.clone()).unwrap();
    let mut rows = Vec::new();
    for event in events {
        engine.push_observed(*event, |t, ekf| rows.push(estimate_row(t, ekf)));
    }
    engine.flush_observed(|t, ekf| rows.push(estimate_row(t, ekf)));
    rows
}

/// Per seed, the confidently wrong shares over a coast of `seconds`, with
/// the white noise and with the noise measured.
fn coast(seconds: f64) -> Vec<(f64, f64)> {
    let coast = STOP..STOP + seconds;
    [1, 2, 3]
        .into_iter()
        .map(|seed| {
            let (log, events, mut config) = flight(seed, true, &coast);
            let (white, white_worst) = confidently_wrong(&log, &rows_of(&config, &events), &coast);
            config.noise.accel_measured = true;
            let (measured, worst) = confidently_wrong(&log, &rows_of(&config, &events), &coast);
            println!(
                "{seconds} s, seed {seed}: confidently wrong {:.1}% (worst {white_worst:.2} m) \
                 white, {:.1}% (worst {worst:.2} m) measured",
                100.0 * white,
                100.0 * measured
            );
            (white, measured)
        })
        .collect()
}

#[test]
fn an_offset_that_goes_with_the_vibration_is_covered_over_a_short_coast() {
    for (white, measured) in coast(1.5) {
        // The case is hard: the stale offset carries the filter away.
        assert!(white > 0.5, "{white:.3}");
        assert!(measured < 0.02, "{measured:.3}");
    }
}

#[test]
fn over_a_long_coast_the_measured_noise_covers_only_part_of_the_stale_offset() {
    for (white, measured) in coast(3.0) {
        assert!(white > 0.7, "{white:.3}");
        assert!(measured < 0.5 * white, "{measured:.3} against {white:.3}");
    }
}

#[test]
fn a_white_accelerometer_loses_nothing_to_the_measured_noise() {
    for seed in [1, 2, 3] {
        let (log, events, mut config) = flight(seed, false, &(0.0..0.0));
        let white = score(&rows_of(&config, &events), &log.truth, SETTLE, SECONDS).unwrap();
        config.noise.accel_measured = true;
        let measured = score(&rows_of(&config, &events), &log.truth, SETTLE, SECONDS).unwrap();
        println!(
            "seed {seed}: RMSE {:.4} m NEES {:.2} white, {:.4} m {:.2} measured",
            white.rmse_3d, white.nees_mean, measured.rmse_3d, measured.nees_mean
        );
        assert!(
            (measured.rmse_3d / white.rmse_3d - 1.0).abs() < 0.03,
            "seed {seed}: {:.4} against {:.4}",
            measured.rmse_3d,
            white.rmse_3d
        );
        assert!(
            (measured.nees_mean / white.nees_mean - 1.0).abs() < 0.1,
            "seed {seed}: NEES {:.2} against {:.2}",
            measured.nees_mean,
            white.nees_mean
        );
    }
}
