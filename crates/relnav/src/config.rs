//! The estimator's configuration: the rig file's keys (docs/log-format.md).
//!
//! Deserialised with serde from whatever the front end read (YAML converted
//! to JSON); unknown keys are rejected so a misspelt setting never passes
//! silently. [`Config::validate`] checks values that types cannot.

use alloc::format;
use alloc::string::String;
use alloc::string::ToString;
use alloc::vec::Vec;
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

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}: {}", self.key, self.problem)
    }
}

impl core::error::Error for ConfigError {}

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

impl MotionModel {
    /// The configuration's spellings, in declaration order.
    pub const NAMES: &'static [&'static str] = &["inertial", "kinematic"];

    /// This model's spelling in the configuration.
    pub fn name(self) -> &'static str {
        match self {
            Self::Inertial => "inertial",
            Self::Kinematic => "kinematic",
        }
    }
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

impl FlowModel {
    /// The configuration's spellings, in declaration order.
    pub const NAMES: &'static [&'static str] = &["full", "augmented"];

    /// This model's spelling in the configuration.
    pub fn name(self) -> &'static str {
        match self {
            Self::Full => "full",
            Self::Augmented => "augmented",
        }
    }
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

impl RobustKind {
    /// The configuration's spellings, in declaration order.
    pub const NAMES: &'static [&'static str] = &["none", "huber", "geman_mcclure", "cauchy"];

    /// This loss's spelling in the configuration.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Huber => "huber",
            Self::GemanMcclure => "geman_mcclure",
            Self::Cauchy => "cauchy",
        }
    }
}

/// The whole configuration.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(remote = "Self", deny_unknown_fields)]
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
#[serde(remote = "Self", deny_unknown_fields, default)]
pub struct Noise {
    /// UWB range, m: the white part of the range error.
    pub uwb_range: f64,
    /// UWB range, the time-correlated part of the error (multipath, antenna
    /// pattern), m: one first-order Gauss–Markov error per antenna pair,
    /// held as a consider state (0 = none); two-way ranges only (a rig of
    /// time differences takes [`Noise::tdoa_link_correlated`]).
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
    /// Measure the accelerometer's slow noise in body x and y online and
    /// use it where it exceeds [`Noise::accel`]: on a multirotor the
    /// specific force there is rotor drag alone, so what else the readings
    /// do at low frequency is their own error (docs/models.md).
    pub accel_measured: bool,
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
    /// Roughness of the terrain under the MAV: the terrain height is a
    /// random walk in the distance flown over the ground, m/√m.
    pub terrain_roughness: f64,
    /// Random walk of the flow sensor's scale factor (with
    /// `filter.estimate_flow_scale`), 1/√s.
    pub flow_scale_rw: f64,
    /// UWB time difference of arrival, m: the core of a heavy-tailed
    /// noise (the robust loss `filter.tdoa_robust` handles the tails),
    /// widened for its correlation in time (docs/models.md).
    pub tdoa: f64,
    /// UWB time differences, the time-correlated part of each tag–anchor
    /// link's error (multipath that follows the tag), m: one first-order
    /// Gauss–Markov error per link in the pair slots, held as a consider
    /// state, when the rig ranges by time differences; a difference of
    /// anchors (a, b) carries link b's error minus link a's (0 = none).
    pub tdoa_link_correlated: f64,
    /// Correlation time of [`Noise::tdoa_link_correlated`], s.
    pub tdoa_link_correlation_time: f64,
    /// UWB time differences, the constant part of each tag–anchor link's
    /// error (the anchor's survey and antenna delay), m: one offset per
    /// link held as a consider state, when the rig ranges by time
    /// differences; a difference of anchors (a, b) carries link b's offset
    /// minus link a's (0 = none).
    pub tdoa_anchor_offset: f64,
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
            accel_measured: false,
            gyro_bias_rw: 1.0e-4,
            accel_bias_rw: 1.0e-3,
            target_accel: 0.1,
            kinematic_accel: 1.0,
            kinematic_attitude: 0.05,
            baro_offset_rw: 0.01,
            range_bias_rw: 0.0005,
            yaw_offset_rw: 0.002,
            target_velocity_rw: 1.0e-4,
            terrain_roughness: 0.005,
            flow_scale_rw: 0.001,
            tdoa: 0.5,
            tdoa_link_correlated: 0.0,
            tdoa_link_correlation_time: 1.0,
            tdoa_anchor_offset: 0.0,
        }
    }
}

/// χ² gate probability per sensor; 1.0 disables the gate.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(remote = "Self", deny_unknown_fields, default)]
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
#[serde(remote = "Self", deny_unknown_fields, default)]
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
    /// `range_offsets` (and has at most [`MAX_BIAS_PAIRS`] pairs), unless
    /// its UWB is time differences.
    pub estimate_range_bias: Option<bool>,
    /// Estimate the target's velocity `v_wt_w` (on by default: with the
    /// default random walk `noise.target_velocity_rw` it is a nearly
    /// constant unknown, which costs a static target a few percent and
    /// lets a moving one need no switch).
    pub estimate_target_velocity: bool,
    /// Estimate each sensor's noise scale online from its accepted
    /// innovations, the configured noise as its prior (`adapt`).
    pub estimate_noise: bool,
    /// Estimate the height of the terrain under the MAV relative to the
    /// target's ground (the surface the rangefinder and the flow see), from
    /// the first rangefinder reading on.
    pub estimate_terrain: bool,
    /// Estimate a factor on the rig's flow scale online (the flow sensor's
    /// scale against the true flow, from the first flow reading on).
    pub estimate_flow_scale: bool,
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
    /// The link screen of time differences, m: a link whose error, fitted
    /// to the last tenth of a second of the differences' innovations, is
    /// this much above the median link's has lost its direct path, and
    /// the differences it takes part in are skipped while it is (0 = no
    /// screen).
    pub tdoa_link_screen: f64,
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
            estimate_terrain: true,
            estimate_flow_scale: false,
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
            tdoa_link_screen: 0.0,
        }
    }
}

/// Initial uncertainty (1σ) once the state has been initialised.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(remote = "Self", deny_unknown_fields, default)]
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
    /// Range bias, m: of each pair, or, with
    /// [`Initial::range_bias_common_sigma`], of each pair's own part.
    pub range_bias_sigma: f64,
    /// Range biases, the part common to every range of one requester
    /// antenna (its antenna delay), m (0 = none: the pairs' biases are
    /// independent). Learned from the start, while the pairs' own parts
    /// wait for the MAV to move.
    pub range_bias_common_sigma: f64,
    /// Target velocity, m/s.
    pub target_velocity_sigma: f64,
    /// Terrain height under the MAV at its first rangefinder reading, m: how
    /// well `target_height` and the flatness of the ground are known.
    pub terrain_sigma: f64,
    /// The flow scale factor at the first flow reading (around 1: the rig's
    /// `flow_scale`), 1σ.
    pub flow_scale_sigma: f64,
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
            range_bias_common_sigma: 0.0,
            target_velocity_sigma: 1.0,
            terrain_sigma: 0.05,
            flow_scale_sigma: 0.2,
        }
    }
}

// A list where one of these belongs would be read field by field, in order.
crate::mapping_only!(Config, Noise, Gates, FilterSettings, Initial);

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

// ---------------------------------------------------------------------------
// The schema: every key once, with what it holds, its unit and its meaning.
// Defaults are the `Default` impls above, read through each key's getter;
// the front end's checks, the docs' key tables and the error messages all
// come from this table.
// ---------------------------------------------------------------------------

/// The numbers a [`Kind::Number`] key accepts (always finite).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    /// Lower bound, if any.
    pub min: Option<f64>,
    /// Whether the lower bound itself is excluded (`> min` rather than `>= min`).
    pub min_exclusive: bool,
    /// Upper bound (inclusive), if any.
    pub max: Option<f64>,
}

/// Any finite number.
pub const ANY: Bounds = Bounds {
    min: None,
    min_exclusive: false,
    max: None,
};
/// A number > 0.
pub const POSITIVE: Bounds = Bounds {
    min: Some(0.0),
    min_exclusive: true,
    max: None,
};
/// A number >= 0.
pub const NON_NEGATIVE: Bounds = Bounds {
    min: Some(0.0),
    min_exclusive: false,
    max: None,
};
/// A probability in (0, 1].
pub const PROBABILITY: Bounds = Bounds {
    min: Some(0.0),
    min_exclusive: true,
    max: Some(1.0),
};

// Physical bounds of the noise settings: a σ (or a density, or a random
// walk) beyond the largest value its quantity takes in a log (the log
// format's bounds of the same columns, docs/log-format.md) describes no
// sensor; it is a unit slip or a corrupt value, and squared into the
// covariance it overflows (1e308² is infinite).

/// Largest noise of a range or a range difference, m (m/√s for a walk):
/// the longest range the log format accepts.
pub const MAX_NOISE_RANGE: f64 = 1.0e3;
/// Largest noise of a height (rangefinder, barometer, terrain), m (m/√s,
/// m/√m for a walk): the bound of the barometer's altitude column, the
/// larger of the two altimeters'.
pub const MAX_NOISE_HEIGHT: f64 = 1.0e5;
/// Largest noise of optical flow, 1/s: the flow columns' bound.
pub const MAX_NOISE_FLOW: f64 = 1.0e4;
/// Largest noise of a ratio or a component of a unit vector (magnetometer,
/// flow scale): the quaternion columns' bound.
pub const MAX_NOISE_RATIO: f64 = 1.0e3;
/// Largest noise of an angle or an angular rate, rad, rad/s (per √Hz, √s):
/// the gyro columns' bound.
pub const MAX_NOISE_ANGLE: f64 = 1.0e3;
/// Largest noise of an acceleration, m/s² (per √Hz, √s): the
/// accelerometer columns' bound.
pub const MAX_NOISE_ACCEL: f64 = 1.0e4;
/// Largest noise of a velocity, m/s (per √s): the velocity columns' bound.
pub const MAX_NOISE_VELOCITY: f64 = 1.0e4;
/// Longest correlation time, s: the log format's longest time.
pub const MAX_NOISE_TIME: f64 = 1.0e10;

/// A σ in `(0, max]`.
const fn sigma(max: f64) -> Bounds {
    Bounds {
        min: Some(0.0),
        min_exclusive: true,
        max: Some(max),
    }
}

/// A σ in `[0, max]` (0 turns the error off).
const fn sigma_or_zero(max: f64) -> Bounds {
    Bounds {
        min: Some(0.0),
        min_exclusive: false,
        max: Some(max),
    }
}

/// Most antennas in one list.
pub const MAX_ANTENNAS: usize = 256;
/// Two antennas of one list closer than this, m, are the same antenna
/// listed twice.
pub const DUPLICATE_ANTENNA_M: f64 = 1e-3;
/// The ranges `filter.restart_after` counts over.
pub const RESTART_WINDOW: u32 = 64;

/// What a key holds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Kind {
    /// A finite number within bounds.
    Number(Bounds),
    /// A whole number in `[0, max]`.
    Count {
        /// Largest value.
        max: u32,
    },
    /// `true` or `false`.
    Bool,
    /// `true` or `false`, or absent: the engine decides from the rest of
    /// the configuration.
    Auto,
    /// One of these words.
    Choice(&'static [&'static str]),
    /// A non-zero 3-vector `[x, y, z]`.
    Vector3,
    /// A non-empty list of distinct 3-vectors (antenna positions).
    Antennas,
    /// One row per requester of one number per responder; empty = all zero.
    PairMatrix,
}

impl Kind {
    /// The schema's name of the type (`number`, `count`, ...).
    pub fn name(&self) -> &'static str {
        match self {
            Kind::Number(_) => "number",
            Kind::Count { .. } => "count",
            Kind::Bool => "bool",
            Kind::Auto => "auto_bool",
            Kind::Choice(_) => "choice",
            Kind::Vector3 => "vector3",
            Kind::Antennas => "antennas",
            Kind::PairMatrix => "pair_matrix",
        }
    }

    /// What a value of this kind looks like, for "expected ..., got ...".
    pub fn expected(&self) -> String {
        match self {
            Kind::Number(_) => "a number".to_string(),
            Kind::Count { .. } => "a whole number".to_string(),
            Kind::Bool => "true or false".to_string(),
            Kind::Auto => "true or false".to_string(),
            Kind::Choice(options) => options.join(" or "),
            Kind::Vector3 => "a 3-vector [x, y, z]".to_string(),
            Kind::Antennas => "a non-empty list of [x, y, z] in metres".to_string(),
            Kind::PairMatrix => "a list of rows of numbers".to_string(),
        }
    }
}

/// A key's value in a configuration.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// [`Kind::Number`].
    Number(f64),
    /// [`Kind::Count`].
    Count(u32),
    /// [`Kind::Bool`].
    Bool(bool),
    /// [`Kind::Auto`]: None when left to the engine.
    Auto(Option<bool>),
    /// [`Kind::Choice`].
    Choice(&'static str),
    /// [`Kind::Vector3`].
    Vector3([f64; 3]),
    /// [`Kind::Antennas`].
    Antennas(Vec<[f64; 3]>),
    /// [`Kind::PairMatrix`].
    PairMatrix(Vec<Vec<f64>>),
}

/// One key of the configuration.
#[derive(Clone, Copy, Debug)]
pub struct Key {
    /// Dotted path, e.g. `noise.uwb_range`.
    pub path: &'static str,
    /// What it holds and the values it accepts.
    pub kind: Kind,
    /// Unit (empty when it has none).
    pub unit: &'static str,
    /// Whether the key must be given (it has no default).
    pub required: bool,
    /// One line on what it means.
    pub description: &'static str,
    /// Reads the key's value.
    pub get: fn(&Config) -> Value,
}

impl Key {
    /// The mapping the key sits in (`""` at the top level, else e.g.
    /// `filter.gate`).
    pub fn section(&self) -> &'static str {
        self.path
            .rsplit_once('.')
            .map_or("", |(section, _)| section)
    }

    /// The key's name within its section.
    pub fn name(&self) -> &'static str {
        self.path
            .rsplit_once('.')
            .map_or(self.path, |(_, name)| name)
    }

    /// The value the key takes when absent (the `Default` impls').
    pub fn default_value(&self) -> Value {
        (self.get)(&Config::with_antennas(Vec::new(), Vec::new()))
    }

    /// Checks this key's value in `config` against its kind.
    pub fn check(&self, config: &Config) -> Result<(), ConfigError> {
        let path = self.path;
        match ((self.get)(config), self.kind) {
            (Value::Number(value), Kind::Number(bounds)) => check_number(path, value, bounds),
            (Value::Count(value), Kind::Count { max }) if value > max => {
                Err(error(path, format!("must be in [0, {max}], got {value}")))
            }
            (Value::Vector3(v), Kind::Vector3) => {
                if !v.iter().all(|c| c.is_finite()) {
                    Err(error(path, "expected a finite number in every component"))
                } else if nalgebra::Vector3::from(v).norm() < 1e-9 {
                    Err(error(path, "must not be the zero vector"))
                } else {
                    Ok(())
                }
            }
            (Value::Antennas(list), Kind::Antennas) => check_antennas(path, &list),
            (Value::PairMatrix(rows), Kind::PairMatrix) => {
                for (i, row) in rows.iter().enumerate() {
                    for (j, value) in row.iter().enumerate() {
                        check_number(&format!("{path}[{i}][{j}]"), *value, ANY)?;
                    }
                }
                Ok(())
            }
            _ => Ok(()),
        }
    }
}

/// A number as C's `%g` writes it (six significant digits, an exponent
/// below 1e-4 and from 1e6 on): `-1`, `1.5`, `1e+06`, the form the front
/// end's own messages use.
fn show(value: f64) -> String {
    if value == 0.0 || !value.is_finite() {
        return format!("{value}");
    }
    let scientific = format!("{value:.5e}");
    let (mantissa, exponent) = scientific.split_once('e').expect("{:e} has an exponent");
    let exponent: i32 = exponent.parse().expect("an integer exponent");
    let trim = |text: &str| -> String {
        if text.contains('.') {
            text.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            text.to_string()
        }
    };
    if !(-4..6).contains(&exponent) {
        let sign = if exponent < 0 { '-' } else { '+' };
        format!("{}e{sign}{:02}", trim(mantissa), exponent.abs())
    } else {
        let decimals = usize::try_from(5 - exponent).unwrap_or(0);
        trim(&format!("{value:.decimals$}"))
    }
}

fn check_number(key: &str, value: f64, bounds: Bounds) -> Result<(), ConfigError> {
    if !value.is_finite() {
        return Err(error(key, format!("expected a finite number, got {value}")));
    }
    if let Some(min) = bounds.min {
        let (low, op) = if bounds.min_exclusive {
            (value <= min, ">")
        } else {
            (value < min, ">=")
        };
        if low {
            return Err(error(
                key,
                format!("must be {op} {}, got {}", show(min), show(value)),
            ));
        }
    }
    if let Some(max) = bounds.max {
        if value > max {
            return Err(error(
                key,
                format!("must be <= {}, got {}", show(max), show(value)),
            ));
        }
    }
    Ok(())
}

fn check_antennas(key: &str, list: &[[f64; 3]]) -> Result<(), ConfigError> {
    if list.is_empty() {
        return Err(error(
            key,
            format!("expected {}, got a list of 0", Kind::Antennas.expected()),
        ));
    }
    if list.len() > MAX_ANTENNAS {
        return Err(error(
            key,
            format!(
                "expected at most {MAX_ANTENNAS} antennas, got {}",
                list.len()
            ),
        ));
    }
    for (k, a) in list.iter().enumerate() {
        for (c, value) in a.iter().enumerate() {
            check_number(&format!("{key}[{k}][{c}]"), *value, ANY)?;
        }
        let here = nalgebra::Vector3::from(*a);
        if let Some((other, earlier)) = list[..k]
            .iter()
            .enumerate()
            .find(|(_, b)| (nalgebra::Vector3::from(**b) - here).norm() < DUPLICATE_ANTENNA_M)
        {
            let shown: Vec<String> = earlier.iter().map(|c| show(*c)).collect();
            return Err(error(
                &format!("{key}[{k}]"),
                format!(
                    "the same antenna as [{other}] ([{}]): an antenna listed twice makes \
                     every range of one of them look wrong",
                    shown.join(", ")
                ),
            ));
        }
    }
    Ok(())
}

macro_rules! number {
    ($first:ident $(. $rest:ident)*, $bounds:expr, $unit:expr, $description:expr) => {
        Key {
            path: concat!(stringify!($first) $(, ".", stringify!($rest))*),
            kind: Kind::Number($bounds),
            unit: $unit,
            required: false,
            description: $description,
            get: |c| Value::Number(c.$first $(.$rest)*),
        }
    };
}

macro_rules! flag {
    ($first:ident $(. $rest:ident)*, $description:expr) => {
        Key {
            path: concat!(stringify!($first) $(, ".", stringify!($rest))*),
            kind: Kind::Bool,
            unit: "",
            required: false,
            description: $description,
            get: |c| Value::Bool(c.$first $(.$rest)*),
        }
    };
}

macro_rules! auto_flag {
    ($first:ident $(. $rest:ident)*, $description:expr) => {
        Key {
            path: concat!(stringify!($first) $(, ".", stringify!($rest))*),
            kind: Kind::Auto,
            unit: "",
            required: false,
            description: $description,
            get: |c| Value::Auto(c.$first $(.$rest)*),
        }
    };
}

macro_rules! choice {
    ($first:ident $(. $rest:ident)*, $choices:ty, $description:expr) => {
        Key {
            path: concat!(stringify!($first) $(, ".", stringify!($rest))*),
            kind: Kind::Choice(<$choices>::NAMES),
            unit: "",
            required: false,
            description: $description,
            get: |c| Value::Choice(c.$first $(.$rest)*.name()),
        }
    };
}

/// Every key of the configuration, in the order of the documentation.
pub static SCHEMA: &[Key] = &[
    Key {
        path: "requesters_b",
        kind: Kind::Antennas,
        unit: "m",
        required: true,
        description: "MAV (requester) antennas `[x, y, z]` in the body frame b",
        get: |c| Value::Antennas(c.requesters_b.clone()),
    },
    Key {
        path: "responders_t",
        kind: Kind::Antennas,
        unit: "m",
        required: true,
        description: "target (responder) antennas `[x, y, z]` in the target frame t",
        get: |c| Value::Antennas(c.responders_t.clone()),
    },
    number!(
        target_height,
        ANY,
        "m",
        "height of the target frame's origin above the ground"
    ),
    Key {
        path: "mag_field_w",
        kind: Kind::Vector3,
        unit: "",
        required: false,
        description: "direction of the Earth's magnetic field in the world frame, normalised by the engine",
        get: |c| Value::Vector3(c.mag_field_w),
    },
    Key {
        path: "range_offsets",
        kind: Kind::PairMatrix,
        unit: "m",
        required: false,
        description: "known range offset per pair, `[requester][responder]`, `measured = true + offset`; `[]` means all zero",
        get: |c| Value::PairMatrix(c.range_offsets.clone()),
    },
    number!(
        flow_scale,
        POSITIVE,
        "",
        "scale of the flow sensor: `measured flow = flow_scale × model flow`"
    ),
    choice!(
        motion_model,
        MotionModel,
        "strapdown IMU prediction, or constant velocity with an external attitude for logs without `imu.csv` (the front end picks `kinematic` when a log has no `imu.csv` and the key is absent)"
    ),
    number!(
        noise.uwb_range,
        sigma(MAX_NOISE_RANGE),
        "m",
        "UWB range, 1σ of its white part"
    ),
    number!(
        noise.uwb_range_correlated,
        sigma_or_zero(MAX_NOISE_RANGE),
        "m",
        "UWB range, 1σ of its time-correlated part per antenna pair (multipath, antenna pattern), held as Gauss–Markov consider states; two-way ranges only (time differences take `noise.tdoa_link_correlated`); at most 8 pairs; 0 = none"
    ),
    number!(
        noise.uwb_range_correlation_time,
        sigma(MAX_NOISE_TIME),
        "s",
        "correlation time of `noise.uwb_range_correlated`"
    ),
    number!(noise.flow, sigma(MAX_NOISE_FLOW), "1/s", "optical flow"),
    number!(noise.rangefinder, sigma(MAX_NOISE_HEIGHT), "m", "rangefinder"),
    number!(noise.baro, sigma(MAX_NOISE_HEIGHT), "m", "barometer"),
    number!(
        noise.mag,
        sigma(MAX_NOISE_RATIO),
        "",
        "magnetometer, in components of the unit field vector"
    ),
    number!(
        noise.attitude_roll_pitch,
        sigma(MAX_NOISE_ANGLE),
        "rad",
        "external attitude, roll and pitch"
    ),
    number!(noise.attitude_yaw, sigma(MAX_NOISE_ANGLE), "rad", "external attitude, yaw"),
    number!(noise.gyro, sigma(MAX_NOISE_ANGLE), "rad/s/√Hz", "gyro white noise"),
    number!(
        noise.accel,
        sigma(MAX_NOISE_ACCEL),
        "m/s²/√Hz",
        "accelerometer white noise"
    ),
    flag!(
        noise.accel_measured,
        "measure the accelerometer's noise below 1 Hz in body x and y online (its velocity change over 0.5 s about its 2-s mean) and use it where it exceeds `noise.accel`: on a multirotor the specific force there is rotor drag alone, so the rest is the accelerometer's own error (vibration moves its offset)"
    ),
    number!(
        noise.gyro_bias_rw,
        sigma(MAX_NOISE_ANGLE),
        "rad/s²/√Hz",
        "gyro bias random walk"
    ),
    number!(
        noise.accel_bias_rw,
        sigma(MAX_NOISE_ACCEL),
        "m/s³/√Hz",
        "accelerometer bias random walk"
    ),
    number!(
        noise.target_accel,
        sigma(MAX_NOISE_ACCEL),
        "m/s²/√Hz",
        "target acceleration, as process noise on the relative velocity"
    ),
    number!(
        noise.kinematic_accel,
        sigma(MAX_NOISE_ACCEL),
        "m/s²/√Hz",
        "white acceleration of the kinematic model"
    ),
    number!(
        noise.kinematic_attitude,
        sigma(MAX_NOISE_ANGLE),
        "rad/√s",
        "attitude random walk of the kinematic model"
    ),
    number!(
        noise.baro_offset_rw,
        sigma(MAX_NOISE_HEIGHT),
        "m/√s",
        "barometer offset random walk"
    ),
    number!(
        noise.range_bias_rw,
        sigma(MAX_NOISE_RANGE),
        "m/√s",
        "range bias random walk"
    ),
    number!(
        noise.yaw_offset_rw,
        sigma(MAX_NOISE_ANGLE),
        "rad/√s",
        "yaw offset random walk"
    ),
    number!(
        noise.target_velocity_rw,
        sigma(MAX_NOISE_VELOCITY),
        "m/s/√s",
        "target velocity random walk"
    ),
    number!(
        noise.terrain_roughness,
        sigma_or_zero(MAX_NOISE_HEIGHT),
        "m/√m",
        "terrain height random walk per distance flown over the ground (with `filter.estimate_terrain`)"
    ),
    number!(
        noise.flow_scale_rw,
        sigma_or_zero(MAX_NOISE_RATIO),
        "1/√s",
        "random walk of the learned flow scale factor (with `filter.estimate_flow_scale`)"
    ),
    number!(
        noise.tdoa,
        sigma(MAX_NOISE_RANGE),
        "m",
        "UWB time difference, 1σ of its core widened for its correlation in time; the robust loss takes the tails"
    ),
    number!(
        noise.tdoa_link_correlated,
        sigma_or_zero(MAX_NOISE_RANGE),
        "m",
        "UWB time differences, 1σ of each tag–anchor link's time-correlated error (multipath), held as Gauss–Markov consider states in the pair slots when the first UWB measurement is a time difference; a difference takes link b's minus link a's; needs at most 8 pairs and no learned TDoA offsets; 0 = none"
    ),
    number!(
        noise.tdoa_link_correlation_time,
        sigma(MAX_NOISE_TIME),
        "s",
        "correlation time of `noise.tdoa_link_correlated`"
    ),
    number!(
        noise.tdoa_anchor_offset,
        sigma_or_zero(MAX_NOISE_RANGE),
        "m",
        "UWB time differences, 1σ of each tag–anchor link's constant offset (the anchor's survey and antenna delay), held as consider states when the first UWB measurement is a time difference; a difference takes link b's minus link a's; needs at most 8 pairs and no learned TDoA offsets; 0 = none"
    ),
    number!(
        filter.lag,
        NON_NEGATIVE,
        "s",
        "reorder window: events up to this much older than the newest are still fused in time order, older ones are counted late"
    ),
    number!(
        filter.output_rate,
        Bounds {
            min: Some(0.0),
            min_exclusive: true,
            max: Some(MAX_OUTPUT_RATE),
        },
        "Hz",
        "estimate rows per second, one every `1 / output_rate` from the first estimate"
    ),
    number!(
        filter.gate.uwb,
        PROBABILITY,
        "",
        "χ² gate probability of the UWB range; 1 disables the gate"
    ),
    number!(
        filter.gate.flow,
        PROBABILITY,
        "",
        "χ² gate probability of optical flow"
    ),
    number!(
        filter.gate.rangefinder,
        PROBABILITY,
        "",
        "χ² gate probability of the rangefinder"
    ),
    number!(
        filter.gate.baro,
        PROBABILITY,
        "",
        "χ² gate probability of the barometer"
    ),
    number!(
        filter.gate.mag,
        PROBABILITY,
        "",
        "χ² gate probability of the magnetometer"
    ),
    number!(
        filter.gate.attitude,
        PROBABILITY,
        "",
        "χ² gate probability of the external attitude"
    ),
    number!(
        filter.gate.tdoa,
        PROBABILITY,
        "",
        "χ² gate probability of the UWB time difference"
    ),
    auto_flag!(
        filter.estimate_range_bias,
        "estimate one range bias per antenna pair online (the paper's Δ), at most 8 pairs; left out: whenever the rig gives no `range_offsets` and ranges two-way (not by time differences)"
    ),
    flag!(
        filter.estimate_target_velocity,
        "estimate the target's velocity `v_wt_w` (with the default `noise.target_velocity_rw` a nearly constant unknown)"
    ),
    flag!(
        filter.estimate_noise,
        "learn each sensor's noise scale online from its accepted innovations, the configured noise as its prior"
    ),
    flag!(
        filter.estimate_terrain,
        "estimate the height of the ground under the MAV relative to the target's (what the rangefinder and the flow see) from the first rangefinder reading"
    ),
    flag!(
        filter.estimate_flow_scale,
        "estimate a factor on `flow_scale` online from the first flow reading: the flow sensor's scale against the true flow, when the rig's is not calibrated"
    ),
    choice!(
        filter.flow_model,
        FlowModel,
        "the flow model (8) with its Jacobian, or the paper's Algorithm 1 shortcut (flow as a velocity)"
    ),
    number!(
        filter.flow_min_quality,
        ANY,
        "",
        "flow rows with a quality below this are invalid"
    ),
    number!(
        filter.flow_min_height,
        ANY,
        "m",
        "flow is skipped below this height above ground"
    ),
    number!(
        filter.rangefinder_max_tilt,
        POSITIVE,
        "rad",
        "the rangefinder is skipped past this tilt"
    ),
    number!(
        filter.rangefinder_max_range,
        POSITIVE,
        "m",
        "rangefinder readings above this are invalid"
    ),
    flag!(
        filter.target_extrapolate,
        "extrapolate the target's attitude from its last two messages"
    ),
    choice!(
        filter.robust,
        RobustKind,
        "robust loss of the UWB update, iteratively reweighted"
    ),
    number!(
        filter.robust_threshold,
        POSITIVE,
        "σ",
        "threshold (Huber) or scale (Geman–McClure, Cauchy) of the robust loss, in innovation standard deviations"
    ),
    Key {
        path: "filter.restart_after",
        kind: Kind::Count {
            max: RESTART_WINDOW,
        },
        unit: "",
        required: false,
        description: "restart from multilateration when this many of the last 64 ranges (or time differences) failed the gate; 0 never",
        get: |c| Value::Count(c.filter.restart_after),
    },
    choice!(
        filter.tdoa_robust,
        RobustKind,
        "robust loss of the TDoA update"
    ),
    number!(
        filter.tdoa_robust_threshold,
        POSITIVE,
        "σ",
        "threshold or scale of the TDoA robust loss, in innovation standard deviations"
    ),
    flag!(
        filter.estimate_tdoa_offsets,
        "estimate one TDoA offset per responder online (a pair's offset is the difference of its two)"
    ),
    number!(
        filter.tdoa_link_screen,
        NON_NEGATIVE,
        "m",
        "skip the time differences of a link whose error, fitted to the last 0.1 s of innovations, is this much above the median link's (a lost direct path); 0 = none"
    ),
    number!(
        initial.position_sigma,
        POSITIVE,
        "m",
        "position, 1σ after the multilateration start"
    ),
    number!(initial.velocity_sigma, POSITIVE, "m/s", "velocity, 1σ"),
    number!(
        initial.attitude_sigma,
        POSITIVE,
        "rad",
        "roll and pitch, 1σ"
    ),
    number!(initial.yaw_sigma, POSITIVE, "rad", "yaw, 1σ"),
    number!(
        initial.gyro_bias_sigma,
        POSITIVE,
        "rad/s",
        "gyro bias, 1σ"
    ),
    number!(
        initial.accel_bias_sigma,
        POSITIVE,
        "m/s²",
        "accelerometer bias, 1σ"
    ),
    number!(
        initial.range_bias_sigma,
        POSITIVE,
        "m",
        "range bias, 1σ (with `filter.estimate_range_bias`): of each pair, or of each pair's own part with `initial.range_bias_common_sigma`"
    ),
    number!(
        initial.range_bias_common_sigma,
        NON_NEGATIVE,
        "m",
        "range biases (two-way ranges, learned), 1σ of the part common to every range of one requester antenna (its antenna delay), learned from the start like a receiver's clock bias while the pairs' own parts are held until the MAV has moved; 0 = independent biases"
    ),
    number!(
        initial.target_velocity_sigma,
        POSITIVE,
        "m/s",
        "target velocity, 1σ (with `filter.estimate_target_velocity`)"
    ),
    number!(
        initial.terrain_sigma,
        POSITIVE,
        "m",
        "terrain height under the MAV at its first rangefinder reading, 1σ (with `filter.estimate_terrain`)"
    ),
    number!(
        initial.flow_scale_sigma,
        POSITIVE,
        "",
        "factor on `flow_scale` at the first flow reading (prior 1), 1σ (with `filter.estimate_flow_scale`)"
    ),
];

/// The schema's entry for a dotted key path.
pub fn key(path: &str) -> Option<&'static Key> {
    SCHEMA.iter().find(|k| k.path == path)
}

/// The sections of the configuration (`noise`, `filter`, `filter.gate`,
/// `initial`): the mappings that hold keys, in schema order.
pub fn sections() -> Vec<&'static str> {
    let mut out: Vec<&'static str> = Vec::new();
    for k in SCHEMA {
        let mut section = k.section();
        let mut chain = Vec::new();
        while !section.is_empty() {
            chain.push(section);
            section = section.rsplit_once('.').map_or("", |(parent, _)| parent);
        }
        for s in chain.into_iter().rev() {
            if !out.contains(&s) {
                out.push(s);
            }
        }
    }
    out
}

/// The names allowed directly inside `section` (`""`: the top level), in
/// schema order: its keys and its sub-sections.
pub fn names_in(section: &str) -> Vec<&'static str> {
    let mut out: Vec<&'static str> = Vec::new();
    let children = SCHEMA
        .iter()
        .map(|k| k.path)
        .chain(sections())
        .filter_map(|path| {
            let (parent, name) = path.rsplit_once('.').unwrap_or(("", path));
            (parent == section).then_some((path, name))
        });
    // keys and sections interleaved in the order their first key appears
    let mut order: Vec<(usize, &'static str)> = children
        .map(|(path, name)| {
            let first = SCHEMA
                .iter()
                .position(|k| k.path == path || k.path.starts_with(&format!("{path}.")))
                .unwrap_or(usize::MAX);
            (first, name)
        })
        .collect();
    order.sort_by_key(|(first, _)| *first);
    for (_, name) in order {
        if !out.contains(&name) {
            out.push(name);
        }
    }
    out
}

impl Config {
    /// Whether the per-pair range biases are estimated: as configured, or,
    /// with `filter.estimate_range_bias` absent, whenever the rig gives no
    /// `range_offsets` and has at most [`MAX_BIAS_PAIRS`] pairs. A rig whose
    /// UWB is time differences learns none unless asked (`Layout::of`).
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

    /// Checks the values that the types cannot: every key against its
    /// [`SCHEMA`] entry, then the rules that tie keys together.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for key in SCHEMA {
            key.check(self)?;
        }
        let (n_req, n_resp) = (self.requesters_b.len(), self.responders_t.len());
        let pairs = n_req * n_resp;
        if self.filter.estimate_range_bias == Some(true) && pairs > MAX_BIAS_PAIRS {
            return Err(error(
                "filter.estimate_range_bias",
                format!("supports at most {MAX_BIAS_PAIRS} antenna pairs, the rig has {pairs}"),
            ));
        }
        if self.noise.uwb_range_correlated > 0.0 && pairs > MAX_BIAS_PAIRS {
            return Err(error(
                "noise.uwb_range_correlated",
                format!("supports at most {MAX_BIAS_PAIRS} antenna pairs, the rig has {pairs}"),
            ));
        }
        // An empty list means "all zero", as when the key is absent.
        let rows = &self.range_offsets;
        if !rows.is_empty() && (rows.len() != n_req || rows.iter().any(|r| r.len() != n_resp)) {
            let mut widths: Vec<usize> = rows.iter().map(Vec::len).collect();
            widths.sort_unstable();
            widths.dedup();
            let widths: Vec<String> = widths.iter().map(|w| w.to_string()).collect();
            return Err(error(
                "range_offsets",
                format!(
                    "expected {n_req} rows (requesters_b) of {n_resp} numbers (responders_t), \
                     got {} rows of {}",
                    rows.len(),
                    widths.join("/")
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::vec;

    /// Every key the configuration serialises to is in the schema, and every
    /// schema key is one the configuration has: the schema cannot miss a
    /// field or name one that is not there.
    #[test]
    fn the_schema_lists_every_key_of_the_configuration() {
        fn leaves(value: &serde_json::Value, at: &str, out: &mut Vec<String>) {
            if let serde_json::Value::Object(map) = value {
                for (name, inner) in map {
                    let path = if at.is_empty() {
                        name.clone()
                    } else {
                        format!("{at}.{name}")
                    };
                    if inner.is_object() {
                        leaves(inner, &path, out);
                    } else {
                        out.push(path);
                    }
                }
            }
        }
        let config = Config::with_antennas(vec![[0.0; 3]], vec![[1.0, 0.0, 0.0]]);
        let mut serialised = Vec::new();
        leaves(&serde_json::to_value(&config).unwrap(), "", &mut serialised);
        let mut schema: Vec<String> = SCHEMA.iter().map(|k| k.path.to_string()).collect();
        serialised.sort();
        schema.sort();
        assert_eq!(serialised, schema);
    }

    /// A key's getter reads its own field: a changed value shows in exactly
    /// that key, and its default is what serde fills in when it is absent.
    #[test]
    fn each_getter_reads_its_own_key() {
        let config = Config::with_antennas(vec![[0.0; 3]], vec![[1.0, 0.0, 0.0]]);
        let json = serde_json::to_value(&config).unwrap();
        for key in SCHEMA {
            let mut at = &json;
            for part in key.path.split('.') {
                at = &at[part];
            }
            let from_serde = match (key.default_value(), at) {
                (Value::Number(v), j) => j.as_f64() == Some(v),
                (Value::Count(v), j) => j.as_u64() == Some(u64::from(v)),
                (Value::Bool(v), j) => j.as_bool() == Some(v),
                (Value::Auto(v), j) => j.as_bool() == v,
                (Value::Choice(v), j) => j.as_str() == Some(v),
                (Value::Vector3(v), j) => serde_json::to_value(v).unwrap() == *j,
                (Value::Antennas(_), _) | (Value::PairMatrix(_), _) => true,
            };
            assert!(from_serde, "{}: getter and serde disagree", key.path);
            let mut changed = json.clone();
            let mut slot = &mut changed;
            for part in key.path.split('.') {
                slot = &mut slot[part];
            }
            *slot = match key.kind {
                Kind::Number(_) => serde_json::json!(0.123_456),
                Kind::Count { .. } => serde_json::json!(7),
                Kind::Bool => serde_json::json!(!slot.as_bool().unwrap()),
                Kind::Auto => serde_json::json!(!slot.as_bool().unwrap_or(false)),
                Kind::Choice(options) => {
                    serde_json::json!(options.iter().find(|o| Some(**o) != slot.as_str()).unwrap())
                }
                Kind::Vector3 => serde_json::json!([0.0, 0.0, 2.0]),
                Kind::Antennas => serde_json::json!([[0.5, 0.5, 0.5]]),
                Kind::PairMatrix => serde_json::json!([[0.25]]),
            };
            let changed: Config = serde_json::from_value(changed).unwrap();
            for other in SCHEMA {
                let moved = (other.get)(&changed) != (other.get)(&config);
                assert_eq!(
                    moved,
                    other.path == key.path,
                    "{} vs {}",
                    key.path,
                    other.path
                );
            }
        }
    }

    #[test]
    fn names_and_sections_follow_the_schema() {
        assert_eq!(sections(), ["noise", "filter", "filter.gate", "initial"]);
        let top = names_in("");
        assert_eq!(top[..2], ["requesters_b", "responders_t"]);
        assert!(top.contains(&"noise") && top.contains(&"initial"));
        assert!(names_in("filter").contains(&"gate"));
        assert_eq!(names_in("filter.gate").len(), 7);
    }

    #[test]
    fn numbers_are_shown_as_percent_g() {
        for (value, text) in [
            (-1.0, "-1"),
            (1.5, "1.5"),
            (1e6, "1e+06"),
            (123_456.0, "123456"),
            (0.123_456_789, "0.123457"),
            (1e-5, "1e-05"),
            (0.0001, "0.0001"),
            (2.5e-300, "2.5e-300"),
        ] {
            assert_eq!(show(value), text);
        }
    }

    #[test]
    fn range_errors_name_the_key_and_the_bound() {
        let mut config = Config::with_antennas(vec![[0.0; 3]], vec![[1.0, 0.0, 0.0]]);
        config.noise.gyro = -1.0;
        let e = config.validate().unwrap_err();
        assert_eq!(e.to_string(), "noise.gyro: must be > 0, got -1");
        config.noise.gyro = 0.005;
        config.noise.accel = 1e308;
        assert_eq!(
            config.validate().unwrap_err().to_string(),
            "noise.accel: must be <= 10000, got 1e+308"
        );
        config.noise.accel = 0.05;
        config.filter.gate.uwb = 1.5;
        assert_eq!(
            config.validate().unwrap_err().to_string(),
            "filter.gate.uwb: must be <= 1, got 1.5"
        );
        config.filter.gate.uwb = 0.9999;
        config.filter.restart_after = 65;
        assert_eq!(
            config.validate().unwrap_err().to_string(),
            "filter.restart_after: must be in [0, 64], got 65"
        );
        config.filter.restart_after = 48;
        config.responders_t.push([1.0, 0.0, 0.0005]);
        let e = config.validate().unwrap_err();
        assert_eq!(e.key, "responders_t[1]");
        assert!(e.problem.starts_with("the same antenna as [0] ([1, 0, 0])"));
        assert!(Config::with_antennas(vec![[0.0; 3]], vec![[1.0, 0.0, 0.0]])
            .validate()
            .is_ok());
    }

    #[test]
    fn a_list_where_a_section_belongs_is_refused_naming_the_section() {
        let rig = r#""requesters_b": [[0, 0, 0]], "responders_t": [[1, 0, 0]]"#;
        for (section, value, problem) in [
            (
                "filter",
                "[1, 2]",
                "expected a mapping of keys, got a list of 2",
            ),
            ("noise", "[]", "expected a mapping of keys, got a list of 0"),
            (
                "initial",
                "[0.5]",
                "expected a mapping of keys, got a list of 1",
            ),
            (
                "filter.gate",
                "[0.9, 0.9]",
                "expected a mapping of keys, got a list of 2",
            ),
            (
                "noise",
                "3",
                "invalid type: integer `3`, expected a mapping of keys",
            ),
        ] {
            let json = match section.split_once('.') {
                Some((outer, inner)) => format!(r#"{{{rig}, "{outer}": {{"{inner}": {value}}}}}"#),
                None => format!(r#"{{{rig}, "{section}": {value}}}"#),
            };
            let deserializer = &mut serde_json::Deserializer::from_str(&json);
            let e = serde_path_to_error::deserialize::<_, Config>(deserializer).unwrap_err();
            assert_eq!(e.path().to_string(), section, "{json}");
            assert!(
                e.inner().to_string().starts_with(problem),
                "{json}: {}",
                e.inner()
            );
        }
        let whole = serde_json::from_str::<Config>("[[[0, 0, 0]], [[1, 0, 0]]]").unwrap_err();
        assert!(whole
            .to_string()
            .starts_with("expected a mapping of keys, got a list of 2"));
        let config: Config = serde_json::from_str(&format!(
            r#"{{{rig}, "filter": {{"lag": 0.2, "gate": {{"uwb": 0.99}}}}}}"#
        ))
        .unwrap();
        assert_eq!((config.filter.lag, config.filter.gate.uwb), (0.2, 0.99));
        let round: Config = serde_json::from_str(&serde_json::to_string(&config).unwrap()).unwrap();
        assert_eq!(round, config);
    }
}
