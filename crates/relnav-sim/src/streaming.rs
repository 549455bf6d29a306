//! Sensor synthesis one sample at a time, for flights whose trajectory is
//! not known in advance (closed loop: the estimate steers the vehicle, so
//! the next state depends on the measurements already taken).
//!
//! Each stream's sample times, noise generator and error states (IMU bias
//! walks, barometer offset walk) are those of [`crate::simulate`]: the
//! same per-sample models of `sensors.rs`, the same `k / rate` clocks, one
//! generator per stream seeded by `(seed, stream)`. [`SensorSuite::next_time`]
//! says when the next sample of any stream is due; the caller brings the
//! world to that instant and calls [`SensorSuite::sample`].
//!
//! With a camera ([`SensorSuite::with_camera`]) the flow stream is the
//! correlation flow of rendered frames ([`CameraFlowStream`]) instead of the
//! ideal flow sensor, as [`crate::camera::simulate_with_camera`] does
//! for a trajectory known in advance.

use nalgebra::{UnitQuaternion, Vector3};

use super::camera::{CameraConfig, CameraFlowStream};
use super::config::SimConfig;
use super::sensors::{
    self, gaussian, gaussian3, height_above_ground, magnetic_field_b, noise_rng, rangefinder_range,
    specific_force_b, w_first, NoiseStream, SimRng,
};
use super::trajectory::TrueState;
use super::SimLog;
use relnav_flow::PSR_VALID;

/// Same constant as `sim::simulate` uses to separate the flow's faults.
const FLOW_FAULT_SEED: u64 = 0x9e37_79b9_7f4a_7c15;

/// A periodic stream's clock: sample `k` at `k / rate`.
#[derive(Clone, Copy, Debug)]
struct Periodic {
    rate: f64,
    k: u32,
    on: bool,
}

impl Periodic {
    fn new(rate: f64, on: bool) -> Self {
        Self { rate, k: 0, on }
    }

    fn next(&self) -> f64 {
        if self.on {
            f64::from(self.k) / self.rate
        } else {
            f64::INFINITY
        }
    }

    fn due(&self, t: f64) -> bool {
        self.on && self.next() == t
    }
}

/// One measurement row produced by [`SensorSuite::sample`], named by stream.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Row {
    /// `t, requester, responder, range`.
    Uwb([f64; 4]),
    /// `t, gyro xyz, acc xyz`.
    Imu([f64; 7]),
    /// `t, flow_x, flow_y, quality`.
    Flow([f64; 4]),
    /// `t, range`.
    Rangefinder([f64; 2]),
    /// `t, altitude`.
    Baro([f64; 2]),
    /// `t, mag xyz`.
    Mag([f64; 4]),
    /// `t, qw, qx, qy, qz` of `q_wt`.
    Target([f64; 5]),
    /// `t, p_tb_w, v_tb_w, q_wb` (w-first).
    Truth([f64; 11]),
}

/// Every stream of a flight, sampled on demand.
#[derive(Debug)]
pub struct SensorSuite {
    config: SimConfig,
    imu: Periodic,
    flow: Periodic,
    rangefinder: Periodic,
    baro: Periodic,
    mag: Periodic,
    target: Periodic,
    truth: Periodic,
    uwb_cycle: u32,
    uwb_step: usize,
    imu_rng: SimRng,
    uwb_rng: SimRng,
    uwb_fault_rng: SimRng,
    uwb_correlated: sensors::CorrelatedRangeErrors,
    flow_rng: SimRng,
    flow_fault_rng: SimRng,
    rangefinder_rng: SimRng,
    baro_rng: SimRng,
    mag_rng: SimRng,
    b_g: Vector3<f64>,
    b_a: Vector3<f64>,
    baro_offset: f64,
    /// The camera whose correlation flow replaces the ideal flow sensor.
    camera: Option<CameraFlowStream>,
    /// The log so far.
    log: SimLog,
}

impl SensorSuite {
    /// The streams of `config` (its trajectory is ignored), noise from `seed`.
    pub fn new(config: &SimConfig, seed: u64) -> Self {
        Self::with_camera(config, None, seed)
    }

    /// [`SensorSuite::new`], with the flow stream from `camera`'s rendered
    /// frames when one is given (and `config.sensors.flow` is on): on the
    /// camera's clock (`camera.rate`), each frame matched against the
    /// previous one, de-rotated with the simulated gyroscope, the rows
    /// whose PSR reaches [`PSR_VALID`] kept. `config.rates.flow`,
    /// `noise.flow`, `systematic.flow_scale` and the flow faults then play
    /// no part. The camera's noise has a generator of its own, so every
    /// other stream is the same with or without it.
    ///
    /// # Panics
    /// If `camera` is invalid (see [`CameraConfig::validate`]).
    pub fn with_camera(config: &SimConfig, camera: Option<&CameraConfig>, seed: u64) -> Self {
        let (rates, on) = (&config.rates, &config.sensors);
        let uwb_on = on.uwb && !config.uwb_schedule.steps.is_empty();
        let camera = camera.filter(|_| on.flow);
        Self {
            imu: Periodic::new(rates.imu, on.imu),
            flow: Periodic::new(camera.map_or(rates.flow, |c| c.rate), on.flow),
            rangefinder: Periodic::new(rates.rangefinder, on.rangefinder),
            baro: Periodic::new(rates.baro, on.baro),
            mag: Periodic::new(rates.mag, on.mag),
            target: Periodic::new(rates.target, on.target),
            truth: Periodic::new(rates.truth, on.truth),
            uwb_cycle: if uwb_on { 0 } else { u32::MAX },
            uwb_step: 0,
            imu_rng: noise_rng(seed, NoiseStream::Imu),
            uwb_rng: noise_rng(seed, NoiseStream::Uwb),
            uwb_fault_rng: noise_rng(seed, NoiseStream::Faults),
            uwb_correlated: sensors::CorrelatedRangeErrors::new(config, seed),
            flow_rng: noise_rng(seed, NoiseStream::Flow),
            flow_fault_rng: noise_rng(seed ^ FLOW_FAULT_SEED, NoiseStream::Faults),
            rangefinder_rng: noise_rng(seed, NoiseStream::Rangefinder),
            baro_rng: noise_rng(seed, NoiseStream::Baro),
            mag_rng: noise_rng(seed, NoiseStream::Mag),
            b_g: Vector3::from(config.systematic.gyro_bias_b),
            b_a: Vector3::from(config.systematic.accel_bias_b),
            baro_offset: config.systematic.baro_offset,
            camera: camera.map(|c| CameraFlowStream::new(c, config.rig.target_height, seed)),
            log: SimLog {
                uwb: Vec::new(),
                imu: Vec::new(),
                flow: Vec::new(),
                rangefinder: Vec::new(),
                baro: Vec::new(),
                mag: Vec::new(),
                target: Vec::new(),
                truth: Vec::new(),
                imu_bias: Vec::new(),
                rig: config.rig.clone(),
            },
            config: config.clone(),
        }
    }

    fn uwb_next(&self) -> f64 {
        if self.uwb_cycle == u32::MAX {
            return f64::INFINITY;
        }
        let schedule = &self.config.uwb_schedule;
        f64::from(self.uwb_cycle) * schedule.cycle + schedule.steps[self.uwb_step].offset
    }

    /// Time of the next sample of any stream, s (∞ when every stream is off).
    pub fn next_time(&self) -> f64 {
        [
            self.uwb_next(),
            self.imu.next(),
            self.flow.next(),
            self.rangefinder.next(),
            self.baro.next(),
            self.mag.next(),
            self.target.next(),
            self.truth.next(),
        ]
        .into_iter()
        .fold(f64::INFINITY, f64::min)
    }

    /// Takes every sample due at `t` (= [`SensorSuite::next_time`]) from the
    /// true `state` at `t`; `p_wt_w` is the target frame origin's position
    /// over the ground (m, in `w`, from any fixed point: what the camera
    /// sees moves with it; zero will do for a static target),
    /// `q_wt_measured` the target attitude the target message carries
    /// (measured `target_latency` earlier). Rows are appended to the log and
    /// returned in the engine's sensor order. A camera's flow row is stamped
    /// at the middle of its frame interval, half a frame before `t`.
    pub fn sample(
        &mut self,
        t: f64,
        state: &TrueState,
        p_wt_w: &Vector3<f64>,
        q_wt_measured: &UnitQuaternion<f64>,
        out: &mut Vec<Row>,
    ) {
        let config = &self.config;
        if self.uwb_next() == t {
            let step = &config.uwb_schedule.steps[self.uwb_step];
            for &[requester, responder] in &step.pairs {
                let slow = self.uwb_correlated.sample(t, requester, responder);
                if let Some(range) = sensors::uwb_measurement(
                    state,
                    config,
                    requester,
                    responder,
                    slow,
                    &mut self.uwb_rng,
                    &mut self.uwb_fault_rng,
                ) {
                    let row = [t, requester as f64, responder as f64, range];
                    self.log.uwb.push(row);
                    out.push(Row::Uwb(row));
                }
            }
            self.uwb_step += 1;
            if self.uwb_step == config.uwb_schedule.steps.len() {
                self.uwb_step = 0;
                self.uwb_cycle += 1;
            }
        }
        if self.imu.due(t) {
            let noise = &config.noise;
            let rate = config.rates.imu;
            let gyro_b =
                state.omega_b + self.b_g + gaussian3(&mut self.imu_rng, noise.gyro * rate.sqrt());
            let acc_b = specific_force_b(state)
                + self.b_a
                + gaussian3(&mut self.imu_rng, noise.accel * rate.sqrt());
            let row = [t, gyro_b.x, gyro_b.y, gyro_b.z, acc_b.x, acc_b.y, acc_b.z];
            let (b_g, b_a) = (self.b_g, self.b_a);
            self.log
                .imu_bias
                .push([t, b_g.x, b_g.y, b_g.z, b_a.x, b_a.y, b_a.z]);
            self.b_g += gaussian3(&mut self.imu_rng, noise.gyro_bias_rw * rate.recip().sqrt());
            self.b_a += gaussian3(&mut self.imu_rng, noise.accel_bias_rw * rate.recip().sqrt());
            if let Some(camera) = &mut self.camera {
                camera.push_gyro([t, gyro_b.x, gyro_b.y, gyro_b.z]);
            }
            self.log.imu.push(row);
            out.push(Row::Imu(row));
            self.imu.k += 1;
        }
        if self.flow.due(t) {
            let row = match &mut self.camera {
                Some(camera) => camera
                    .sample(t, state, p_wt_w)
                    .filter(|row| row.psr >= PSR_VALID)
                    .map(|row| row.log_row()),
                None => sensors::flow_measurement(
                    state,
                    config,
                    &mut self.flow_rng,
                    &mut self.flow_fault_rng,
                )
                .map(|[flow_x, flow_y, quality]| [t, flow_x, flow_y, quality]),
            };
            if let Some(row) = row {
                self.log.flow.push(row);
                out.push(Row::Flow(row));
            }
            self.flow.k += 1;
        }
        if self.rangefinder.due(t) {
            if let Some(range) = rangefinder_range(state, config.rig.target_height) {
                let row = [
                    t,
                    range + gaussian(&mut self.rangefinder_rng, config.noise.rangefinder),
                ];
                self.log.rangefinder.push(row);
                out.push(Row::Rangefinder(row));
            }
            self.rangefinder.k += 1;
        }
        if self.baro.due(t) {
            let height = height_above_ground(state, config.rig.target_height);
            let row = [
                t,
                height + self.baro_offset + gaussian(&mut self.baro_rng, config.noise.baro),
            ];
            self.baro_offset += gaussian(
                &mut self.baro_rng,
                config.noise.baro_offset_rw * config.rates.baro.recip().sqrt(),
            );
            self.log.baro.push(row);
            out.push(Row::Baro(row));
            self.baro.k += 1;
        }
        if self.mag.due(t) {
            let m_w = Vector3::from(config.rig.mag_field_w);
            let m_b =
                magnetic_field_b(state, &m_w) + gaussian3(&mut self.mag_rng, config.noise.mag);
            let row = [t, m_b.x, m_b.y, m_b.z];
            self.log.mag.push(row);
            out.push(Row::Mag(row));
            self.mag.k += 1;
        }
        if self.target.due(t) {
            let [qw, qx, qy, qz] = w_first(q_wt_measured);
            let row = [t, qw, qx, qy, qz];
            self.log.target.push(row);
            out.push(Row::Target(row));
            self.target.k += 1;
        }
        if self.truth.due(t) {
            let (p, v) = (state.p_tb_w, state.v_tb_w);
            let [qw, qx, qy, qz] = w_first(&state.q_wb);
            let row = [t, p.x, p.y, p.z, v.x, v.y, v.z, qw, qx, qy, qz];
            self.log.truth.push(row);
            out.push(Row::Truth(row));
            self.truth.k += 1;
        }
    }

    /// The log recorded so far.
    pub fn into_log(self) -> SimLog {
        self.log
    }
}
