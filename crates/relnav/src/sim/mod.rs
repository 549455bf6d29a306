//! Synthetic flights with known truth: every stream of a relnav log,
//! generated from one smooth trajectory and the paper's sensor setup.
//!
//! Used to check the estimator against exact truth, and to design a rig
//! (antenna placement, rates, noise) before building it.
//! [`simulate`] turns a [`SimConfig`] and a seed into a [`SimLog`], whose
//! rows have exactly the columns of the log format (docs/log-format.md); the front end
//! writes them out as a log folder.
//!
//! Conventions are the crate's: `w` world z-up, `b` body x-forward y-left
//! z-up, `t` target; quaternions Hamilton, logged w-first; `g_w = [0, 0,
//! −9.81]`; the accelerometer reads `f_b = R_wbᵀ (a_w − g_w)`.
//!
//! ```
//! use relnav::sim::{simulate, SimConfig};
//!
//! let config = SimConfig { duration: 1.15, ..SimConfig::default() };
//! let log = simulate(&config, 7);
//! assert_eq!(log.imu.len(), 115); // 100 Hz, t in [0, 1.15)
//! assert_eq!(log.uwb.len(), 8 * 10); // 8 ranges per 0.116 s cycle
//! assert_eq!(log, simulate(&config, 7)); // deterministic per seed
//! ```

pub mod camera;
mod config;
pub mod controller;
pub mod faults;
pub mod flight;
pub mod quadrotor;
pub mod scenarios;
mod sensors;
pub mod streaming;
pub mod target;
mod trajectory;

pub use camera::{simulate_trajectory_with_camera, simulate_with_camera, CameraConfig};
pub use config::{
    NoiseConfig, PathShape, RateConfig, RigConfig, SampleFaults, SensorSwitches, SimConfig,
    SimConfigError, SystematicErrors, TrajectoryConfig, UwbSchedule, UwbStep, FAULT_FLOW_QUALITY,
    PAPER_UWB_CYCLE, PAPER_UWB_STEP_SPACING, RESPONDER_HEIGHT,
};
pub use controller::{ControllerGains, Feedback, PositionController, SetpointFrame, Setpoints};
pub use flight::{fly, FeedbackSource, Flight, FlightConfig};
pub use quadrotor::{Command, Quadrotor, QuadrotorParams};
pub use scenarios::{scenario, Scenario, ScenarioError, ScenarioInfo, SCENARIOS};
pub use sensors::{
    height_above_ground, magnetic_field_b, noise_rng, optical_flow, rangefinder_range,
    specific_force_b, uwb_range, NoiseStream, SimRng, FLOW_MIN_HEIGHT, FLOW_QUALITY,
    RANGEFINDER_MIN_COS_TILT,
};
pub use target::{PathTerm, RealizedTarget, TargetMotion, TargetState};
pub use trajectory::{
    multirotor_attitude, Harmonic, HarmonicTrajectory, StartRamp, Trajectory, TrueState,
    YawProfile, GRAVITY_W,
};

/// Mixed into the seed of the flow's fault generator, so that it differs
/// from the UWB's.
const FLOW_FAULT_SEED: u64 = 0x9e37_79b9_7f4a_7c15;

/// Column names of `uwb.csv`, in order.
pub const UWB_COLUMNS: [&str; 4] = ["t", "requester", "responder", "range"];
/// Column names of `imu.csv`, in order.
pub const IMU_COLUMNS: [&str; 7] = ["t", "gyro_x", "gyro_y", "gyro_z", "acc_x", "acc_y", "acc_z"];
/// Column names of `flow.csv`, in order.
pub const FLOW_COLUMNS: [&str; 4] = ["t", "flow_x", "flow_y", "quality"];
/// Column names of `rangefinder.csv`, in order.
pub const RANGEFINDER_COLUMNS: [&str; 2] = ["t", "range"];
/// Column names of `baro.csv`, in order.
pub const BARO_COLUMNS: [&str; 2] = ["t", "altitude"];
/// Column names of `mag.csv`, in order.
pub const MAG_COLUMNS: [&str; 4] = ["t", "mag_x", "mag_y", "mag_z"];
/// Column names of `target.csv`, in order.
pub const TARGET_COLUMNS: [&str; 5] = ["t", "qw", "qx", "qy", "qz"];
/// Column names of `truth.csv`, in order.
pub const TRUTH_COLUMNS: [&str; 11] = [
    "t", "px", "py", "pz", "vx", "vy", "vz", "qw", "qx", "qy", "qz",
];
/// Column names of the IMU bias truth ([`SimLog::imu_bias`]), in order.
pub const IMU_BIAS_COLUMNS: [&str; 7] = ["t", "bg_x", "bg_y", "bg_z", "ba_x", "ba_y", "ba_z"];

/// A simulated flight: one row vector per stream, each row in the column
/// order of the log format (the `*_COLUMNS` constants), times in s
/// from 0, rows in time order. A stream that is switched off is empty.
#[derive(Clone, Debug, PartialEq)]
pub struct SimLog {
    /// `t, requester, responder, range`: indices into `rig`, range in m.
    pub uwb: Vec<[f64; 4]>,
    /// `t, gyro_x, gyro_y, gyro_z, acc_x, acc_y, acc_z`: rad/s and specific
    /// force in m/s², body frame.
    pub imu: Vec<[f64; 7]>,
    /// `t, flow_x, flow_y, quality`: body velocity over ground / height, 1/s.
    pub flow: Vec<[f64; 4]>,
    /// `t, range`: m, along body −z.
    pub rangefinder: Vec<[f64; 2]>,
    /// `t, altitude`: m, with the barometer offset.
    pub baro: Vec<[f64; 2]>,
    /// `t, mag_x, mag_y, mag_z`: body frame, unit of `rig.mag_field_w`.
    pub mag: Vec<[f64; 4]>,
    /// `t, qw, qx, qy, qz`: target attitude `q_wt`, w-first.
    pub target: Vec<[f64; 5]>,
    /// `t, px, py, pz, vx, vy, vz, qw, qx, qy, qz`: `p_tb_w` (m), `v_tb_w`
    /// (m/s), `q_wb` w-first.
    pub truth: Vec<[f64; 11]>,
    /// Not a log file: the IMU biases added to each `imu` row, `t, b_g
    /// (rad/s), b_a (m/s²)`, body frame, to score bias estimation.
    pub imu_bias: Vec<[f64; 7]>,
    /// The rig the ranges were taken with (`requesters_b`, `responders_t`,
    /// `target_height`, `mag_field_w`): the content of `rig.yaml`.
    pub rig: RigConfig,
}

/// Simulates the flight `config` describes, its noise drawn from `seed`.
///
/// The same `(config, seed)` gives the same log, bit for bit.
///
/// # Panics
/// If `config` is invalid; call [`SimConfig::validate`] first to get the
/// reason as an error instead.
pub fn simulate(config: &SimConfig, seed: u64) -> SimLog {
    if let Err(reason) = config.validate() {
        panic!("simulate: {reason}");
    }
    simulate_trajectory(
        config,
        &HarmonicTrajectory::from_config(&config.trajectory),
        seed,
    )
}

/// Simulates the sensors of `config` along any `trajectory` (e.g. a
/// closed-loop vehicle's), ignoring `config.trajectory`.
///
/// # Panics
/// If the sensor part of `config` is invalid (see
/// [`SimConfig::validate_sensors`]).
pub fn simulate_trajectory(config: &SimConfig, trajectory: &dyn Trajectory, seed: u64) -> SimLog {
    if let Err(reason) = config.validate_sensors() {
        panic!("simulate: {reason}");
    }
    let on = &config.sensors;
    let rng = |stream| noise_rng(seed, stream);
    let (imu, imu_bias) = if on.imu {
        sensors::imu_rows(trajectory, config, &mut rng(NoiseStream::Imu))
    } else {
        (Vec::new(), Vec::new())
    };
    SimLog {
        uwb: when(on.uwb, || {
            sensors::uwb_rows(
                trajectory,
                config,
                &mut rng(NoiseStream::Uwb),
                &mut rng(NoiseStream::Faults),
                &mut sensors::CorrelatedRangeErrors::new(config, seed),
            )
        }),
        imu,
        flow: when(on.flow, || {
            // Flow faults draw from a generator of their own (the UWB's
            // would shift with the number of ranges).
            let mut fault_rng = noise_rng(seed ^ FLOW_FAULT_SEED, NoiseStream::Faults);
            sensors::flow_rows(
                trajectory,
                config,
                &mut rng(NoiseStream::Flow),
                &mut fault_rng,
            )
        }),
        rangefinder: when(on.rangefinder, || {
            sensors::rangefinder_rows(trajectory, config, &mut rng(NoiseStream::Rangefinder))
        }),
        baro: when(on.baro, || {
            sensors::baro_rows(trajectory, config, &mut rng(NoiseStream::Baro))
        }),
        mag: when(on.mag, || {
            sensors::mag_rows(trajectory, config, &mut rng(NoiseStream::Mag))
        }),
        target: when(on.target, || sensors::target_rows(trajectory, config)),
        truth: when(on.truth, || sensors::truth_rows(trajectory, config)),
        imu_bias,
        rig: config.rig.clone(),
    }
}

/// The rows of a stream if it is switched on, else none.
fn when<const K: usize>(enabled: bool, rows: impl FnOnce() -> Vec<[f64; K]>) -> Vec<[f64; K]> {
    if enabled {
        rows()
    } else {
        Vec::new()
    }
}
