//! The estimator's configuration: the rig file's keys (docs/log-format.md).
//!
//! Deserialised with serde from whatever the front end read (YAML converted
//! to JSON); unknown keys are rejected so a misspelt setting never passes
//! silently. [`Config::validate`] checks values that types cannot.

use serde::{Deserialize, Serialize};

use crate::state::MAX_BIAS_PAIRS;

/// The highest `filter.output_rate`, Hz: a row per millisecond.
pub const MAX_OUTPUT_RATE: f64 = 1000.0;

/// A configuration value that cannot be used.
#[derive(Clone, Debug, PartialEq)]
pub struct ConfigError {
    /// Dotted path of the offending key, e.g. `noise.uwb_range`.
    pub key: String,
    /// What is wrong with it.
    pub problem: String,
}

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.key, self.problem)
    }
}

impl std::error::Error for ConfigError {}

/// How the state is propagated between measurements.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum MotionModel {
    /// IMU-driven strapdown prediction, the paper's (2)–(4).
    #[default]
    Inertial,
    /// Constant velocity with white-acceleration noise and attitude from an
    /// external AHRS stream, for logs with no raw IMU.
    Kinematic,
}

/// How optical flow is fused.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum FlowModel {
    /// The flow model (8) with its full Jacobian.
    #[default]
    Full,
    /// The paper's Algorithm 1 lines 12–14: flow turned into a 3D velocity
    /// with the estimate's own vertical component, fused as a velocity.
    Augmented,
}

/// The robust loss of the UWB update.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum RobustKind {
    /// Least squares: only the χ² gate protects against outliers.
    None,
    /// Huber: linear influence beyond the threshold.
    #[default]
    Huber,
    /// Geman–McClure: redescending influence.
    GemanMcclure,
    /// Cauchy (Student-t with one degree of freedom): `w = 1/(1 + e²/c²)`,
    /// redescending more gently than Geman–McClure; the loss of a noise
    /// whose tails are heavy at every scale.
    Cauchy,
}

/// The whole configuration.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// MAV (requester) antennas in the body frame b, m.
    pub requesters_b: Vec<[f64; 3]>,
    /// Target (responder) antennas in the target frame t, m.
    pub responders_t: Vec<[f64; 3]>,
    /// Height of the target frame's origin above the ground, m.
    #[serde(default)]
    pub target_height: f64,
    /// Direction of the Earth's magnetic field in w (normalised internally).
    #[serde(default = "default_mag_field")]
    pub mag_field_w: [f64; 3],
    /// Known range offset per pair, `[requester][responder]`, m: the engine
    /// models `measured = true + offset`.
    #[serde(default)]
    pub range_offsets: Vec<Vec<f64>>,
    /// Scale of the flow sensor: `measured = flow_scale · model`.
    #[serde(default = "one")]
    pub flow_scale: f64,
    /// The motion model.
    #[serde(default)]
    pub motion_model: MotionModel,
    /// Sensor and process noise.
    #[serde(default)]
    pub noise: Noise,
    /// Filter settings.
    #[serde(default)]
    pub filter: FilterSettings,
    /// Initial uncertainty after the multilateration start.
    #[serde(default)]
    pub initial: Initial,
}

/// Measurement noise (1σ) and process noise densities.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Noise {
    /// UWB range, m: the white part of the range error.
    pub uwb_range: f64,
    /// UWB range, the time-correlated part of the error (multipath, antenna
    /// pattern), m: one first-order Gauss–Markov error per antenna pair,
    /// held as a consider state (0 = none).
    pub uwb_range_correlated: f64,
    /// Correlation time of [`Noise::uwb_range_correlated`], s.
    pub uwb_range_correlation_time: f64,
    /// Optical flow, 1/s.
    pub flow: f64,
    /// Rangefinder, m.
    pub rangefinder: f64,
    /// Barometer, m.
    pub baro: f64,
    /// Magnetometer, components of the unit field vector.
    pub mag: f64,
    /// External attitude, roll and pitch, rad.
    pub attitude_roll_pitch: f64,
    /// External attitude, yaw, rad.
    pub attitude_yaw: f64,
    /// Gyro white noise, rad/s/√Hz.
    pub gyro: f64,
    /// Accelerometer white noise, m/s²/√Hz.
    pub accel: f64,
    /// Gyro bias random walk, rad/s²/√Hz.
    pub gyro_bias_rw: f64,
    /// Accelerometer bias random walk, m/s³/√Hz.
    pub accel_bias_rw: f64,
    /// Target acceleration as process noise on the relative velocity, m/s²/√Hz.
    pub target_accel: f64,
    /// White acceleration of the kinematic model, m/s²/√Hz.
    pub kinematic_accel: f64,
    /// Attitude random walk of the kinematic model, rad/√s.
    pub kinematic_attitude: f64,
    /// Barometer offset random walk, m/√s.
    pub baro_offset_rw: f64,
    /// Range bias random walk, m/√s.
    pub range_bias_rw: f64,
    /// Yaw offset random walk, rad/√s.
    pub yaw_offset_rw: f64,
    /// Target velocity random walk, m/s/√s.
    pub target_velocity_rw: f64,
    /// UWB time difference of arrival, m: the core of a heavy-tailed
    /// noise (the robust loss `filter.tdoa_robust` handles the tails),
    /// widened for its correlation in time (docs/models.md).
    pub tdoa: f64,
}

impl Default for Noise {
    fn default() -> Self {
        Self {
            uwb_range: 0.05,
            uwb_range_correlated: 0.0,
            uwb_range_correlation_time: 5.0,
            flow: 0.15,
            rangefinder: 0.03,
            baro: 0.5,
            mag: 0.05,
            attitude_roll_pitch: 0.02,
            attitude_yaw: 0.05,
            gyro: 0.005,
            accel: 0.05,
            gyro_bias_rw: 1.0e-4,
            accel_bias_rw: 1.0e-3,
            target_accel: 0.1,
            kinematic_accel: 1.0,
            kinematic_attitude: 0.05,
            baro_offset_rw: 0.01,
            range_bias_rw: 0.0005,
            yaw_offset_rw: 0.002,
            target_velocity_rw: 1.0e-4,
            tdoa: 0.5,
        }
    }
}

/// χ² gate probability per sensor; 1.0 disables the gate.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Gates {
    /// UWB range.
    pub uwb: f64,
    /// Optical flow.
    pub flow: f64,
    /// Rangefinder.
    pub rangefinder: f64,
    /// Barometer.
    pub baro: f64,
    /// Magnetometer.
    pub mag: f64,
    /// External attitude.
    pub attitude: f64,
    /// UWB time difference of arrival.
    pub tdoa: f64,
}

impl Default for Gates {
    fn default() -> Self {
        Self {
            uwb: 0.9999,
            flow: 0.999,
            rangefinder: 0.999,
            baro: 0.999,
            mag: 0.999,
            attitude: 0.9999,
            tdoa: 0.999,
        }
    }
}

/// Filter settings.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FilterSettings {
    /// Reorder window, s: events up to this much older than the newest one
    /// are still fused in time order; older ones are dropped and counted late.
    pub lag: f64,
    /// Estimate rows per second, Hz: one row every `1 / output_rate` from
    /// the first estimate on (at most [`MAX_OUTPUT_RATE`]).
    pub output_rate: f64,
    /// χ² gates.
    pub gate: Gates,
    /// Estimate one range bias per antenna pair online (the paper's Δ).
    /// Absent: estimated whenever the rig gives no calibrated
    /// `range_offsets` (and has at most [`MAX_BIAS_PAIRS`] pairs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub estimate_range_bias: Option<bool>,
    /// Estimate the target's velocity `v_wt_w` (on by default: with the
    /// default random walk `noise.target_velocity_rw` it is a nearly
    /// constant unknown, which costs a static target a few percent and
    /// lets a moving one need no switch).
    pub estimate_target_velocity: bool,
    /// Estimate each sensor's noise scale online from its accepted
    /// innovations, the configured noise as its prior (`adapt`).
    pub estimate_noise: bool,
    /// How optical flow is fused.
    pub flow_model: FlowModel,
    /// Flow samples with a quality below this are invalid.
    pub flow_min_quality: f64,
    /// Flow is skipped below this height above ground, m.
    pub flow_min_height: f64,
    /// The rangefinder is skipped past this tilt, rad.
    pub rangefinder_max_tilt: f64,
    /// Rangefinder readings above this are invalid, m.
    pub rangefinder_max_range: f64,
    /// Extrapolate the target's attitude from its last two messages.
    pub target_extrapolate: bool,
    /// Robust loss of the UWB update (iteratively reweighted).
    pub robust: RobustKind,
    /// Threshold (Huber) or scale (Geman–McClure) of the robust loss, in
    /// units of the innovation's standard deviation.
    pub robust_threshold: f64,
    /// Restart from multilateration when this many of the last 64 UWB
    /// ranges were rejected by the gate (the estimate has diverged, or
    /// started wrong); 0 never restarts. At most 64.
    pub restart_after: u32,
    /// Robust loss of the TDoA update.
    pub tdoa_robust: RobustKind,
    /// Threshold or scale of the TDoA robust loss, in units of the
    /// innovation's standard deviation.
    pub tdoa_robust_threshold: f64,
    /// Estimate one TDoA offset per responder online (a pair's offset is
    /// the difference of its two responders'), in the range-bias slots.
    pub estimate_tdoa_offsets: bool,
}

impl Default for FilterSettings {
    fn default() -> Self {
        Self {
            lag: 0.2,
            output_rate: 100.0,
            gate: Gates::default(),
            estimate_range_bias: None,
            estimate_target_velocity: true,
            estimate_noise: true,
            flow_model: FlowModel::Full,
            flow_min_quality: 0.0,
            flow_min_height: 0.2,
            rangefinder_max_tilt: 0.5,
            rangefinder_max_range: 20.0,
            target_extrapolate: false,
            robust: RobustKind::Huber,
            robust_threshold: 2.5,
            restart_after: 48,
            tdoa_robust: RobustKind::Huber,
            tdoa_robust_threshold: 2.5,
            estimate_tdoa_offsets: false,
        }
    }
}

/// Initial uncertainty (1σ) once the state has been initialised.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Initial {
    /// Position, m.
    pub position_sigma: f64,
    /// Velocity, m/s.
    pub velocity_sigma: f64,
    /// Roll and pitch, rad.
    pub attitude_sigma: f64,
    /// Yaw, rad.
    pub yaw_sigma: f64,
    /// Gyro bias, rad/s.
    pub gyro_bias_sigma: f64,
    /// Accelerometer bias, m/s².
    pub accel_bias_sigma: f64,
    /// Range bias, m.
    pub range_bias_sigma: f64,
    /// Target velocity, m/s.
    pub target_velocity_sigma: f64,
}

impl Default for Initial {
    fn default() -> Self {
        Self {
            position_sigma: 0.5,
            velocity_sigma: 0.5,
            attitude_sigma: 0.1,
            yaw_sigma: 0.2,
            gyro_bias_sigma: 0.01,
            accel_bias_sigma: 0.1,
            range_bias_sigma: 0.3,
            target_velocity_sigma: 1.0,
        }
    }
}

fn default_mag_field() -> [f64; 3] {
    [1.0, 0.0, 0.0]
}

fn one() -> f64 {
    1.0
}

fn error(key: &str, problem: impl Into<String>) -> ConfigError {
    ConfigError {
        key: key.to_string(),
        problem: problem.into(),
    }
}

fn check_positive(key: &str, value: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(error(
            key,
            format!("must be a positive number, got {value}"),
        ))
    }
}

fn check_probability(key: &str, value: f64) -> Result<(), ConfigError> {
    if value > 0.0 && value <= 1.0 {
        Ok(())
    } else {
        Err(error(key, format!("must be in (0, 1], got {value}")))
    }
}

impl Config {
    /// Whether the per-pair range biases are estimated: as configured, or,
    /// with `filter.estimate_range_bias` absent, whenever the rig gives no
    /// `range_offsets` and has at most [`MAX_BIAS_PAIRS`] pairs.
    pub fn range_biases_estimated(&self) -> bool {
        let pairs = self.requesters_b.len() * self.responders_t.len();
        self.filter
            .estimate_range_bias
            .unwrap_or(self.range_offsets.is_empty() && pairs <= MAX_BIAS_PAIRS)
    }

    /// A configuration with default settings for the given antennas.
    pub fn with_antennas(requesters_b: Vec<[f64; 3]>, responders_t: Vec<[f64; 3]>) -> Self {
        Self {
            requesters_b,
            responders_t,
            target_height: 0.0,
            mag_field_w: default_mag_field(),
            range_offsets: Vec::new(),
            flow_scale: 1.0,
            motion_model: MotionModel::default(),
            noise: Noise::default(),
            filter: FilterSettings::default(),
            initial: Initial::default(),
        }
    }

    /// Checks the values that the types cannot.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.requesters_b.is_empty() {
            return Err(error("requesters_b", "needs at least one antenna"));
        }
        if self.responders_t.is_empty() {
            return Err(error("responders_t", "needs at least one antenna"));
        }
        for (key, list) in [
            ("requesters_b", &self.requesters_b),
            ("responders_t", &self.responders_t),
        ] {
            for (k, a) in list.iter().enumerate() {
                if !a.iter().all(|c| c.is_finite()) {
                    return Err(error(&format!("{key}[{k}]"), "must be finite"));
                }
            }
        }
        let pairs = self.requesters_b.len() * self.responders_t.len();
        if self.filter.estimate_range_bias == Some(true) && pairs > MAX_BIAS_PAIRS {
            return Err(error(
                "filter.estimate_range_bias",
                format!("supports at most {MAX_BIAS_PAIRS} antenna pairs, the rig has {pairs}"),
            ));
        }
        let correlated = self.noise.uwb_range_correlated;
        if !(correlated.is_finite() && correlated >= 0.0) {
            return Err(error(
                "noise.uwb_range_correlated",
                format!("must be a non-negative number, got {correlated}"),
            ));
        }
        if correlated > 0.0 && pairs > MAX_BIAS_PAIRS {
            return Err(error(
                "noise.uwb_range_correlated",
                format!("supports at most {MAX_BIAS_PAIRS} antenna pairs, the rig has {pairs}"),
            ));
        }
        if !self.range_offsets.is_empty() {
            if self.range_offsets.len() != self.requesters_b.len() {
                return Err(error(
                    "range_offsets",
                    format!("needs one row per requester ({})", self.requesters_b.len()),
                ));
            }
            for (i, row) in self.range_offsets.iter().enumerate() {
                if row.len() != self.responders_t.len() || !row.iter().all(|c| c.is_finite()) {
                    return Err(error(
                        &format!("range_offsets[{i}]"),
                        format!("needs {} finite values", self.responders_t.len()),
                    ));
                }
            }
        }
        if !self.target_height.is_finite() {
            return Err(error("target_height", "must be finite"));
        }
        let field = nalgebra::Vector3::from(self.mag_field_w);
        if !field.iter().all(|c| c.is_finite()) || field.norm() < 1e-9 {
            return Err(error("mag_field_w", "must be a finite non-zero vector"));
        }
        check_positive("flow_scale", self.flow_scale)?;
        let n = &self.noise;
        for (key, value) in [
            ("noise.uwb_range", n.uwb_range),
            (
                "noise.uwb_range_correlation_time",
                n.uwb_range_correlation_time,
            ),
            ("noise.flow", n.flow),
            ("noise.rangefinder", n.rangefinder),
            ("noise.baro", n.baro),
            ("noise.mag", n.mag),
            ("noise.attitude_roll_pitch", n.attitude_roll_pitch),
            ("noise.attitude_yaw", n.attitude_yaw),
            ("noise.gyro", n.gyro),
            ("noise.accel", n.accel),
            ("noise.gyro_bias_rw", n.gyro_bias_rw),
            ("noise.accel_bias_rw", n.accel_bias_rw),
            ("noise.target_accel", n.target_accel),
            ("noise.kinematic_accel", n.kinematic_accel),
            ("noise.kinematic_attitude", n.kinematic_attitude),
            ("noise.baro_offset_rw", n.baro_offset_rw),
            ("noise.range_bias_rw", n.range_bias_rw),
            ("noise.yaw_offset_rw", n.yaw_offset_rw),
            ("noise.target_velocity_rw", n.target_velocity_rw),
            ("noise.tdoa", n.tdoa),
            (
                "filter.tdoa_robust_threshold",
                self.filter.tdoa_robust_threshold,
            ),
            ("initial.position_sigma", self.initial.position_sigma),
            ("initial.velocity_sigma", self.initial.velocity_sigma),
            ("initial.attitude_sigma", self.initial.attitude_sigma),
            ("initial.yaw_sigma", self.initial.yaw_sigma),
            ("initial.gyro_bias_sigma", self.initial.gyro_bias_sigma),
            ("initial.accel_bias_sigma", self.initial.accel_bias_sigma),
            ("initial.range_bias_sigma", self.initial.range_bias_sigma),
            (
                "initial.target_velocity_sigma",
                self.initial.target_velocity_sigma,
            ),
            ("filter.output_rate", self.filter.output_rate),
            (
                "filter.rangefinder_max_tilt",
                self.filter.rangefinder_max_tilt,
            ),
            (
                "filter.rangefinder_max_range",
                self.filter.rangefinder_max_range,
            ),
        ] {
            check_positive(key, value)?;
        }
        let f = &self.filter;
        if f.output_rate > MAX_OUTPUT_RATE {
            return Err(error(
                "filter.output_rate",
                "at most 1000 Hz (a row per millisecond)",
            ));
        }
        if f.restart_after > 64 {
            return Err(error(
                "filter.restart_after",
                "counts the last 64 ranges: at most 64",
            ));
        }
        if !(f.lag.is_finite() && f.lag >= 0.0) {
            return Err(error("filter.lag", "must be a non-negative number"));
        }
        if !f.flow_min_quality.is_finite() || !f.flow_min_height.is_finite() {
            return Err(error("filter.flow_min_*", "must be finite"));
        }
        for (key, value) in [
            ("filter.gate.uwb", f.gate.uwb),
            ("filter.gate.flow", f.gate.flow),
            ("filter.gate.rangefinder", f.gate.rangefinder),
            ("filter.gate.baro", f.gate.baro),
            ("filter.gate.mag", f.gate.mag),
            ("filter.gate.attitude", f.gate.attitude),
            ("filter.gate.tdoa", f.gate.tdoa),
        ] {
            check_probability(key, value)?;
        }
        Ok(())
    }
}
