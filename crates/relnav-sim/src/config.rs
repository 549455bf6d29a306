//! What a synthetic flight is made of: duration, rig, trajectory, sensor
//! rates, noise, systematic errors and which streams are on.
//!
//! Every struct deserializes from a partial document (`#[serde(default)]`):
//! a scenario file states only what differs from the paper's setup, and an
//! unknown key is an error so that a misspelt key is never silently ignored.
//! Field names follow the estimator's configuration keys
//! (`docs/engine-api.md`) where the two describe the same thing, so a
//! simulated rig can be written out as `rig.yaml` unchanged. Units are in
//! each field's documentation, not in its name, as in that file.

use super::trajectory::HarmonicTrajectory;
pub use super::trajectory::{PathShape, TrajectoryConfig};
use crate::ranging::TwoWayRanging;
use serde::{Deserialize, Serialize};
use std::fmt;

/// Half the side of the paper's 0.55 m × 0.55 m square of MAV antennas, m.
const REQUESTER_HALF_SIDE: f64 = 0.275;
/// Half the ≈ 1 m spacing of the paper's two responders, m.
const RESPONDER_HALF_SPACING: f64 = 0.5;
/// Height of the paper's responders above the target frame origin, m.
pub const RESPONDER_HEIGHT: f64 = 1.75;

/// Length of one UWB ranging cycle of the paper, s (8 ranges per cycle).
pub const PAPER_UWB_CYCLE: f64 = 0.116;
/// Spacing of the four ranging steps within a cycle, s (then a 41 ms gap).
pub const PAPER_UWB_STEP_SPACING: f64 = 0.025;

/// Antenna geometry of the simulated rig, and the world facts the sensors
/// depend on.
///
/// Serializes with the keys of `rig.yaml` (docs/log-format.md).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self", default, deny_unknown_fields)]
pub struct RigConfig {
    /// MAV (requester) antenna positions `a_i_b` in the body frame `b`, m.
    /// Default: the corners of the paper's 0.55 m square at z = 0, in the
    /// dataset's order (front-left, front-right, rear-right, rear-left);
    /// requesters 0, 1 are radio A and 2, 3 radio B.
    pub requesters_b: Vec<[f64; 3]>,
    /// Target (responder) antenna positions `a_j_t` in the target frame `t`,
    /// m. Default: (0.5, 0, 1.75) and (−0.5, 0, 1.75), 1 m apart as in the
    /// paper.
    pub responders_t: Vec<[f64; 3]>,
    /// Height of the target frame origin above the ground, m: the altimeters
    /// and the flow camera see `h = p_tb_w.z + target_height`. Default 0
    /// (the paper's static target frame is the motion-capture frame, on the
    /// floor).
    pub target_height: f64,
    /// Earth magnetic field `m_w` in the world frame, any unit (the
    /// magnetometer stream inherits it). Default [1, 0, 0], the estimator's
    /// default direction.
    pub mag_field_w: [f64; 3],
}

impl Default for RigConfig {
    fn default() -> Self {
        let s = REQUESTER_HALF_SIDE;
        Self {
            requesters_b: vec![[s, s, 0.0], [s, -s, 0.0], [-s, -s, 0.0], [-s, s, 0.0]],
            responders_t: vec![
                [RESPONDER_HALF_SPACING, 0.0, RESPONDER_HEIGHT],
                [-RESPONDER_HALF_SPACING, 0.0, RESPONDER_HEIGHT],
            ],
            target_height: 0.0,
            mag_field_w: [1.0, 0.0, 0.0],
        }
    }
}

/// Sample rates of the periodic streams, Hz. UWB has a schedule instead
/// ([`UwbSchedule`]). Defaults are the paper's (Sec. III).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self", default, deny_unknown_fields)]
pub struct RateConfig {
    /// Gyroscope and accelerometer, Hz. Default 100.
    pub imu: f64,
    /// Optical flow, Hz. Default 30.
    pub flow: f64,
    /// Laser rangefinder, Hz. Default 40.
    pub rangefinder: f64,
    /// Barometer, Hz. Default 20 (not stated in the paper).
    pub baro: f64,
    /// Magnetometer, Hz. Default 50 (not stated in the paper).
    pub mag: f64,
    /// Target attitude received over UWB, Hz. Default 10.
    pub target: f64,
    /// Motion-capture truth, Hz. Default 35.
    pub truth: f64,
}

impl Default for RateConfig {
    fn default() -> Self {
        Self {
            imu: 100.0,
            flow: 30.0,
            rangefinder: 40.0,
            baro: 20.0,
            mag: 50.0,
            target: 10.0,
            truth: 35.0,
        }
    }
}

/// One step of the ranging schedule: the ranges taken simultaneously (one
/// per radio, on separate channels) at one instant of the cycle.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self", deny_unknown_fields)]
pub struct UwbStep {
    /// Time of the step from the start of its cycle, s.
    pub offset: f64,
    /// `[requester, responder]` index pairs ranged in this step, rows of
    /// `requesters_b` and `responders_t`.
    pub pairs: Vec<[usize; 2]>,
}

/// The repeating UWB ranging pattern: every `cycle` seconds, each step's
/// pairs are ranged at `cycle_start + step.offset`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self", default, deny_unknown_fields)]
pub struct UwbSchedule {
    /// Cycle length, s. Default 0.116 (the paper).
    pub cycle: f64,
    /// Steps in time order, offsets in `[0, cycle)`.
    ///
    /// Default, the pattern recorded in the paper's logs (radio A =
    /// requesters 0, 1; radio B = requesters 2, 3): at 0 ms 0→0 and 2→1;
    /// at 25 ms 0→1 and 2→0; at 50 ms 1→0 and 3→1; at 75 ms 1→1 and 3→0;
    /// then a 41 ms gap. Eight pairs per cycle, ≈ 69 ranges per second.
    pub steps: Vec<UwbStep>,
}

impl Default for UwbSchedule {
    fn default() -> Self {
        const PAIRS_BY_STEP: [[[usize; 2]; 2]; 4] = [
            [[0, 0], [2, 1]],
            [[0, 1], [2, 0]],
            [[1, 0], [3, 1]],
            [[1, 1], [3, 0]],
        ];
        let steps = PAIRS_BY_STEP
            .iter()
            .enumerate()
            .map(|(step, pairs)| UwbStep {
                offset: step as f64 * PAPER_UWB_STEP_SPACING,
                pairs: pairs.to_vec(),
            })
            .collect();
        Self {
            cycle: PAPER_UWB_CYCLE,
            steps,
        }
    }
}

/// Random sensor errors. Standard deviations are per sample unless named a
/// density; all zero gives exact measurements ([`NoiseConfig::zero`]).
///
/// The keys are the estimator's `noise.*` keys where the two describe the
/// same error, and a key left out takes the estimator's default
/// (`relnav::config::Noise`), so a simulation and the filter that runs on
/// it agree unless one of them says otherwise. The paper's setup
/// ([`SimConfig::default`]) states the scatter of the paper's logs,
/// [`NoiseConfig::paper_logs`], which is smaller.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self", default, deny_unknown_fields)]
pub struct NoiseConfig {
    /// UWB range white noise σ, m (the estimator's `noise.uwb_range`).
    pub uwb_range: f64,
    /// UWB range, time-correlated error σ per antenna pair (a first-order
    /// Gauss–Markov process: multipath and the antenna pattern, which
    /// change as the MAV moves), m. 0 (the default) uses the real-flight
    /// error model only when a rig states it (`relnav calibrate
    /// --error-model`).
    pub uwb_range_correlated: f64,
    /// Correlation time of [`NoiseConfig::uwb_range_correlated`], s.
    pub uwb_range_correlation_time: f64,
    /// Optical flow white noise σ per axis, 1/s.
    pub flow: f64,
    /// Rangefinder white noise σ, m.
    pub rangefinder: f64,
    /// Barometer white noise σ, m.
    pub baro: f64,
    /// Magnetometer white noise σ per axis, in the unit of `mag_field_w`.
    pub mag: f64,
    /// Gyroscope white-noise density, rad/s/√Hz; the per-sample σ is
    /// `gyro · √rate`.
    pub gyro: f64,
    /// Accelerometer white-noise density, m/s²/√Hz; the per-sample σ is
    /// `accel · √rate`.
    pub accel: f64,
    /// Gyroscope bias random walk, rad/s²/√Hz (rad/s per √s).
    pub gyro_bias_rw: f64,
    /// Accelerometer bias random walk, m/s³/√Hz (m/s² per √s).
    pub accel_bias_rw: f64,
    /// Barometer offset random walk, m/√s (0: a constant offset).
    pub baro_offset_rw: f64,
}

impl Default for NoiseConfig {
    /// The estimator's defaults, key for key.
    fn default() -> Self {
        let n = relnav::config::Noise::default();
        Self {
            uwb_range: n.uwb_range,
            uwb_range_correlated: n.uwb_range_correlated,
            uwb_range_correlation_time: n.uwb_range_correlation_time,
            flow: n.flow,
            rangefinder: n.rangefinder,
            baro: n.baro,
            mag: n.mag,
            gyro: n.gyro,
            accel: n.accel,
            gyro_bias_rw: n.gyro_bias_rw,
            accel_bias_rw: n.accel_bias_rw,
            baro_offset_rw: n.baro_offset_rw,
        }
    }
}

impl NoiseConfig {
    /// The scatter of the paper's logs, the noise of the paper's setup
    /// ([`SimConfig::default`]): UWB 0.03 m (the 0.025–0.04 m scatter
    /// against motion capture), flow 0.05 1/s, rangefinder 0.02 m,
    /// barometer 0.3 m, magnetometer 0.02 (2 % of the unit field), gyro
    /// 0.002 rad/s/√Hz (0.02 rad/s per sample at 100 Hz, an in-flight level
    /// including vibration), accelerometer 0.03 m/s²/√Hz (0.3 m/s² per
    /// sample at 100 Hz), bias random walks 2e-5 rad/s²/√Hz and
    /// 2e-4 m/s³/√Hz, a constant barometer offset; no correlated range
    /// error.
    pub fn paper_logs() -> Self {
        Self {
            uwb_range: 0.03,
            uwb_range_correlated: 0.0,
            uwb_range_correlation_time: 5.0,
            flow: 0.05,
            rangefinder: 0.02,
            baro: 0.3,
            mag: 0.02,
            gyro: 0.002,
            accel: 0.03,
            gyro_bias_rw: 2.0e-5,
            accel_bias_rw: 2.0e-4,
            baro_offset_rw: 0.0,
        }
    }

    /// No random error at all: every measurement equals its model exactly
    /// (plus the systematic errors of [`SystematicErrors`]).
    pub fn zero() -> Self {
        Self {
            uwb_range: 0.0,
            uwb_range_correlated: 0.0,
            uwb_range_correlation_time: 5.0,
            flow: 0.0,
            rangefinder: 0.0,
            baro: 0.0,
            mag: 0.0,
            gyro: 0.0,
            accel: 0.0,
            gyro_bias_rw: 0.0,
            accel_bias_rw: 0.0,
            baro_offset_rw: 0.0,
        }
    }
}

/// Deterministic sensor errors: the true values of what a calibration, or
/// the estimator's bias states, would recover.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self", default, deny_unknown_fields)]
pub struct SystematicErrors {
    /// Per-pair range bias `Δ_ij`, m, `n_requesters × n_responders`:
    /// measured = geometric + bias (the estimator's `range_offsets`
    /// convention). Empty (the default) means all zero.
    pub range_bias: Vec<Vec<f64>>,
    /// Barometer offset `b0` at t = 0, m: baro = h + b0. Default 0.3.
    pub baro_offset: f64,
    /// Flow scale: measured flow = `flow_scale` · model flow. Default 1.
    pub flow_scale: f64,
    /// Gyroscope bias at t = 0 in `b`, rad/s. Default zero.
    pub gyro_bias_b: [f64; 3],
    /// Accelerometer bias at t = 0 in `b`, m/s². Default zero.
    pub accel_bias_b: [f64; 3],
}

impl Default for SystematicErrors {
    fn default() -> Self {
        Self {
            range_bias: Vec::new(),
            baro_offset: 0.3,
            flow_scale: 1.0,
            gyro_bias_b: [0.0; 3],
            accel_bias_b: [0.0; 3],
        }
    }
}

impl SystematicErrors {
    /// No systematic error: zero biases and offset, unit flow scale.
    pub fn none() -> Self {
        Self {
            baro_offset: 0.0,
            ..Self::default()
        }
    }
}

/// Which streams the simulation writes. All on by default except the target
/// attitude: the paper's static target frame is `w`, and a log without
/// `target.csv` means exactly that.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(remote = "Self", default, deny_unknown_fields)]
pub struct SensorSwitches {
    /// `imu.csv`: gyroscope and accelerometer.
    pub imu: bool,
    /// `uwb.csv`: ranges.
    pub uwb: bool,
    /// `flow.csv`: optical flow.
    pub flow: bool,
    /// `rangefinder.csv`: downward laser.
    pub rangefinder: bool,
    /// `baro.csv`: barometric altitude.
    pub baro: bool,
    /// `mag.csv`: magnetometer.
    pub mag: bool,
    /// `target.csv`: target attitude `q_wt` as received over UWB.
    pub target: bool,
    /// `truth.csv`: motion capture.
    pub truth: bool,
}

impl Default for SensorSwitches {
    fn default() -> Self {
        Self {
            imu: true,
            uwb: true,
            flow: true,
            rangefinder: true,
            baro: true,
            mag: true,
            target: false,
            truth: true,
        }
    }
}

/// A complete synthetic-flight scenario. `Default` is the paper's static
/// target setup: a 60 s flight of the 4 m square at 0.9 m around two
/// responders 1 m apart, with the paper's rates, ranging schedule and the
/// noise of its logs ([`NoiseConfig::paper_logs`]). A document (JSON,
/// YAML) takes each absent key's own default: the paper's setup everywhere
/// except `noise`, whose keys default to the estimator's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self", default, deny_unknown_fields)]
pub struct SimConfig {
    /// Flight duration, s; samples lie in `[0, duration)`. Default 60.
    pub duration: f64,
    /// Antenna geometry and world facts.
    pub rig: RigConfig,
    /// The MAV's motion relative to the target.
    pub trajectory: TrajectoryConfig,
    /// Sample rates of the periodic streams.
    pub rates: RateConfig,
    /// UWB ranging pattern.
    pub uwb_schedule: UwbSchedule,
    /// Random errors; absent keys take the estimator's defaults.
    #[serde(default)]
    pub noise: NoiseConfig,
    /// Deterministic errors.
    pub systematic: SystematicErrors,
    /// Streams written.
    pub sensors: SensorSwitches,
    /// Two-way time-of-flight timing of the UWB radios (paper eq. (6)).
    pub ranging: TwoWayRanging,
    /// Occasional faults: UWB dropouts and NLOS outliers, flow dropouts.
    pub sample_faults: SampleFaults,
    /// Latency of the target attitude messages, s: the row received at `t`
    /// holds `q_wt(t − target_latency)`. Default 0.
    pub target_latency: f64,
}

/// Random faults of the radio link and the flow camera. All off by default.
///
/// Kept deliberately simple (independent per sample): richer fault models
/// (bursts, per-pair blockage) extend this struct.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self", default, deny_unknown_fields)]
pub struct SampleFaults {
    /// Probability that a scheduled range is lost (no row), in [0, 1].
    pub uwb_dropout: f64,
    /// Probability that a range is non-line-of-sight: it reads long by an
    /// exponentially distributed excess, in [0, 1].
    pub uwb_nlos: f64,
    /// Mean of that excess, m. Default 0.5.
    pub uwb_nlos_excess: f64,
    /// Probability that a flow sample is garbage (texture lost): its value
    /// is noise of σ = 1/s and its quality [`FAULT_FLOW_QUALITY`], in [0, 1].
    pub flow_dropout: f64,
}

/// Quality reported with a faulty flow sample (the paper's usable samples
/// have a peak-to-sidelobe ratio above 40).
pub const FAULT_FLOW_QUALITY: f64 = 5.0;

impl Default for SampleFaults {
    fn default() -> Self {
        Self {
            uwb_dropout: 0.0,
            uwb_nlos: 0.0,
            uwb_nlos_excess: 0.5,
            flow_dropout: 0.0,
        }
    }
}

/// Default flight duration, s.
const DEFAULT_DURATION: f64 = 60.0;

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            duration: DEFAULT_DURATION,
            rig: RigConfig::default(),
            trajectory: TrajectoryConfig::default(),
            rates: RateConfig::default(),
            uwb_schedule: UwbSchedule::default(),
            noise: NoiseConfig::paper_logs(),
            systematic: SystematicErrors::default(),
            sensors: SensorSwitches::default(),
            ranging: TwoWayRanging::default(),
            sample_faults: SampleFaults::default(),
            target_latency: 0.0,
        }
    }
}

/// Why a [`SimConfig`] cannot be simulated. The message names the key.
#[derive(Clone, Debug, PartialEq)]
pub struct SimConfigError {
    /// Key path of the offending setting, e.g. `rates.imu`.
    pub key: String,
    /// What is wrong with it.
    pub problem: String,
}

impl fmt::Display for SimConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "config: {}: {}", self.key, self.problem)
    }
}

impl std::error::Error for SimConfigError {}

fn error(key: impl Into<String>, problem: impl Into<String>) -> SimConfigError {
    SimConfigError {
        key: key.into(),
        problem: problem.into(),
    }
}

fn require_positive(key: &str, value: f64) -> Result<(), SimConfigError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(error(key, format!("must be finite and > 0, got {value}")))
    }
}

fn require_non_negative(key: &str, value: f64) -> Result<(), SimConfigError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(error(key, format!("must be finite and >= 0, got {value}")))
    }
}

fn require_finite(key: &str, values: &[f64]) -> Result<(), SimConfigError> {
    match values.iter().find(|v| !v.is_finite()) {
        None => Ok(()),
        Some(v) => Err(error(key, format!("must be finite, got {v}"))),
    }
}

impl SimConfig {
    /// Checks everything [`crate::simulate`] relies on: positive
    /// duration and rates, non-negative noise, a smooth start, schedule
    /// indices inside the rig, a bias matrix of the rig's shape.
    pub fn validate(&self) -> Result<(), SimConfigError> {
        self.validate_trajectory()?;
        self.validate_sensors()
    }

    /// Everything but the trajectory: what a simulation along a trajectory
    /// of its own ([`crate::simulate_trajectory`]) relies on.
    pub fn validate_sensors(&self) -> Result<(), SimConfigError> {
        require_positive("duration", self.duration)?;
        self.validate_rig()?;
        self.validate_rates()?;
        self.validate_schedule()?;
        self.validate_noise()?;
        self.validate_systematic()?;
        self.validate_faults()
    }

    fn validate_faults(&self) -> Result<(), SimConfigError> {
        let faults = &self.sample_faults;
        for (key, probability) in [
            ("sample_faults.uwb_dropout", faults.uwb_dropout),
            ("sample_faults.uwb_nlos", faults.uwb_nlos),
            ("sample_faults.flow_dropout", faults.flow_dropout),
        ] {
            if !(0.0..=1.0).contains(&probability) {
                return Err(error(key, format!("must be in [0, 1], got {probability}")));
            }
        }
        require_non_negative("sample_faults.uwb_nlos_excess", faults.uwb_nlos_excess)?;
        require_non_negative("target_latency", self.target_latency)?;
        let ranging = &self.ranging;
        require_non_negative("ranging.reply_delay", ranging.reply_delay)?;
        require_finite("ranging.delay_correction", &[ranging.delay_correction])?;
        for (key, drifts) in [
            ("ranging.requester_drift", &ranging.requester_drift),
            ("ranging.responder_drift", &ranging.responder_drift),
        ] {
            if drifts.iter().any(|d| !d.is_finite() || d.abs() >= 1e-3) {
                return Err(error(
                    key,
                    "drifts must be finite and below 1e-3 (1000 ppm)",
                ));
            }
        }
        Ok(())
    }

    fn validate_rig(&self) -> Result<(), SimConfigError> {
        let rig = &self.rig;
        if self.sensors.uwb && (rig.requesters_b.is_empty() || rig.responders_t.is_empty()) {
            return Err(error(
                "rig",
                "UWB needs at least one requester and one responder",
            ));
        }
        for a_i_b in &rig.requesters_b {
            require_finite("rig.requesters_b", a_i_b)?;
        }
        for a_j_t in &rig.responders_t {
            require_finite("rig.responders_t", a_j_t)?;
        }
        require_finite("rig.target_height", &[rig.target_height])?;
        require_finite("rig.mag_field_w", &rig.mag_field_w)
    }

    fn validate_trajectory(&self) -> Result<(), SimConfigError> {
        let trajectory = &self.trajectory;
        require_finite("trajectory.center", &trajectory.center)?;
        require_finite("trajectory.altitude", &[trajectory.altitude])?;
        require_finite("trajectory.yaw_mean", &[trajectory.yaw_mean])?;
        require_non_negative("trajectory.side", trajectory.side)?;
        require_positive("trajectory.lap_period", trajectory.lap_period)?;
        require_non_negative(
            "trajectory.vertical_amplitude",
            trajectory.vertical_amplitude,
        )?;
        require_positive("trajectory.vertical_period", trajectory.vertical_period)?;
        require_non_negative("trajectory.yaw_amplitude", trajectory.yaw_amplitude)?;
        require_positive("trajectory.yaw_period", trajectory.yaw_period)?;
        require_non_negative("trajectory.hover", trajectory.hover)?;
        require_non_negative("trajectory.ramp", trajectory.ramp)?;
        if trajectory.hover > 0.0 && trajectory.ramp == 0.0 {
            return Err(error(
                "trajectory.ramp",
                "must be > 0 after a hover, or the velocity would jump",
            ));
        }
        let flight = HarmonicTrajectory::from_config(trajectory);
        if !flight.is_flyable() {
            return Err(error(
                "trajectory",
                format!(
                    "demands up to {:.2} m/s², more than a multirotor tilted below 45° can fly: \
                     enlarge lap_period, vertical_period or ramp, or shrink side",
                    flight.acceleration_bound()
                ),
            ));
        }
        Ok(())
    }

    fn validate_rates(&self) -> Result<(), SimConfigError> {
        let (rates, on) = (&self.rates, &self.sensors);
        let checks = [
            (on.imu, "rates.imu", rates.imu),
            (on.flow, "rates.flow", rates.flow),
            (on.rangefinder, "rates.rangefinder", rates.rangefinder),
            (on.baro, "rates.baro", rates.baro),
            (on.mag, "rates.mag", rates.mag),
            (on.target, "rates.target", rates.target),
            (on.truth, "rates.truth", rates.truth),
        ];
        for (enabled, key, rate) in checks {
            if enabled {
                require_positive(key, rate)?;
            }
        }
        Ok(())
    }

    fn validate_schedule(&self) -> Result<(), SimConfigError> {
        if !self.sensors.uwb {
            return Ok(());
        }
        let schedule = &self.uwb_schedule;
        require_positive("uwb_schedule.cycle", schedule.cycle)?;
        if schedule.steps.is_empty() {
            return Err(error("uwb_schedule.steps", "must not be empty"));
        }
        let mut previous_offset = 0.0;
        for step in &schedule.steps {
            let in_cycle = (0.0..schedule.cycle).contains(&step.offset);
            if !in_cycle || step.offset < previous_offset {
                return Err(error(
                    "uwb_schedule.steps",
                    format!(
                        "offsets must be non-decreasing in [0, cycle), got {}",
                        step.offset
                    ),
                ));
            }
            previous_offset = step.offset;
            for &[requester, responder] in &step.pairs {
                if requester >= self.rig.requesters_b.len()
                    || responder >= self.rig.responders_t.len()
                {
                    return Err(error(
                        "uwb_schedule.steps",
                        format!("pair [{requester}, {responder}] is not in the rig"),
                    ));
                }
            }
        }
        Ok(())
    }

    fn validate_noise(&self) -> Result<(), SimConfigError> {
        let noise = &self.noise;
        let checks = [
            ("noise.uwb_range", noise.uwb_range),
            ("noise.uwb_range_correlated", noise.uwb_range_correlated),
            ("noise.flow", noise.flow),
            ("noise.rangefinder", noise.rangefinder),
            ("noise.baro", noise.baro),
            ("noise.mag", noise.mag),
            ("noise.gyro", noise.gyro),
            ("noise.accel", noise.accel),
            ("noise.gyro_bias_rw", noise.gyro_bias_rw),
            ("noise.accel_bias_rw", noise.accel_bias_rw),
            ("noise.baro_offset_rw", noise.baro_offset_rw),
        ];
        for (key, sigma) in checks {
            require_non_negative(key, sigma)?;
        }
        require_positive(
            "noise.uwb_range_correlation_time",
            noise.uwb_range_correlation_time,
        )?;
        Ok(())
    }

    fn validate_systematic(&self) -> Result<(), SimConfigError> {
        let systematic = &self.systematic;
        let bias = &systematic.range_bias;
        let (n_requesters, n_responders) =
            (self.rig.requesters_b.len(), self.rig.responders_t.len());
        if !bias.is_empty()
            && (bias.len() != n_requesters || bias.iter().any(|row| row.len() != n_responders))
        {
            return Err(error(
                "systematic.range_bias",
                format!("must be empty or {n_requesters} x {n_responders}"),
            ));
        }
        for row in bias {
            require_finite("systematic.range_bias", row)?;
        }
        require_finite("systematic.baro_offset", &[systematic.baro_offset])?;
        require_finite("systematic.flow_scale", &[systematic.flow_scale])?;
        require_finite("systematic.gyro_bias_b", &systematic.gyro_bias_b)?;
        require_finite("systematic.accel_bias_b", &systematic.accel_bias_b)
    }

    /// Range bias `Δ_ij` of one pair, m (zero when none is configured).
    pub fn range_bias(&self, requester: usize, responder: usize) -> f64 {
        self.systematic
            .range_bias
            .get(requester)
            .and_then(|row| row.get(responder))
            .copied()
            .unwrap_or(0.0)
    }
}

// A list where one of these belongs would be read field by field, in order.
relnav::mapping_only!(
    RigConfig,
    RateConfig,
    UwbStep,
    UwbSchedule,
    NoiseConfig,
    SystematicErrors,
    SensorSwitches,
    SimConfig,
    SampleFaults
);
