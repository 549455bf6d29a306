//! A simulated flight made ready for the estimator: its events, and an
//! estimator configuration whose noise matches the simulation's.

use crate::{SimConfig, SimLog};
use relnav::config::{Config, MotionModel};
use relnav::event::{Event, Sensor};

/// Every measurement of a simulated log as engine events, in time order.
pub fn events(log: &SimLog) -> Vec<Event> {
    fn add<const K: usize>(out: &mut Vec<Event>, sensor: Sensor, rows: &[[f64; K]]) {
        out.extend(rows.iter().filter_map(|row| Event::from_row(sensor, row)));
    }
    let mut out = Vec::with_capacity(
        log.uwb.len()
            + log.imu.len()
            + log.flow.len()
            + log.rangefinder.len()
            + log.baro.len()
            + log.mag.len()
            + log.target.len(),
    );
    add(&mut out, Sensor::Uwb, &log.uwb);
    add(&mut out, Sensor::Imu, &log.imu);
    add(&mut out, Sensor::Flow, &log.flow);
    add(&mut out, Sensor::Rangefinder, &log.rangefinder);
    add(&mut out, Sensor::Baro, &log.baro);
    add(&mut out, Sensor::Mag, &log.mag);
    add(&mut out, Sensor::Target, &log.target);
    out.sort_by(|a, b| {
        a.order_key()
            .partial_cmp(&b.order_key())
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    out
}

/// Process noise on the relative velocity for a target that does not move,
/// m/s²/√Hz: small but non-zero so the filter never becomes over-certain.
const STATIC_TARGET_ACCEL: f64 = 0.01;
/// Lower bound on any noise σ handed to the filter (a noise-free simulation
/// must not make the filter singular).
const MIN_SIGMA: f64 = 1e-4;

/// The estimator configuration for a simulated flight: the simulated rig,
/// and measurement and process noise equal to the simulation's.
pub fn estimator_config(sim: &SimConfig) -> Config {
    let mut config =
        Config::with_antennas(sim.rig.requesters_b.clone(), sim.rig.responders_t.clone());
    config.target_height = sim.rig.target_height;
    config.mag_field_w = sim.rig.mag_field_w;
    config.motion_model = if sim.sensors.imu {
        MotionModel::Inertial
    } else {
        MotionModel::Kinematic
    };
    let s = &sim.noise;
    let n = &mut config.noise;
    let floor = |v: f64| v.max(MIN_SIGMA);
    n.uwb_range = floor(s.uwb_range);
    n.uwb_range_correlated = s.uwb_range_correlated;
    n.uwb_range_correlation_time = s.uwb_range_correlation_time;
    n.flow = floor(s.flow);
    n.rangefinder = floor(s.rangefinder);
    n.baro = floor(s.baro);
    let field = nalgebra::Vector3::from(sim.rig.mag_field_w).norm();
    n.mag = floor(s.mag / field);
    n.gyro = floor(s.gyro);
    n.accel = floor(s.accel);
    n.gyro_bias_rw = floor(s.gyro_bias_rw);
    n.accel_bias_rw = floor(s.accel_bias_rw);
    n.baro_offset_rw = floor(s.baro_offset_rw);
    n.target_accel = STATIC_TARGET_ACCEL;
    config.flow_scale = sim.systematic.flow_scale;
    // A simulated rig without range biases is a calibrated one: its
    // offsets are known to be zero (so none are learned); one with biases
    // leaves them to the estimator, as a real rig would.
    if sim.systematic.range_bias.is_empty() {
        let (n_i, n_j) = (sim.rig.requesters_b.len(), sim.rig.responders_t.len());
        config.range_offsets = vec![vec![0.0; n_j]; n_i];
    }
    // The simulated target is static unless a scenario drives it.
    config.filter.estimate_target_velocity = false;
    // The simulated ground is flat, at the target's ground.
    config.filter.estimate_terrain = false;
    config
}
