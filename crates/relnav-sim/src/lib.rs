//! Synthetic flights with known truth: every stream of a relnav log,
//! generated from one smooth trajectory and the paper's sensor setup.
//!
//! Used to check the estimator against exact truth, and to design a rig
//! (antenna placement, rates, noise) before building it.
//! [`simulate`] turns a [`SimConfig`] and a seed into a [`SimLog`], whose
//! rows have exactly the columns of the log format (docs/log-format.md); the front end
//! writes them out as a log folder.
//!
//! Conventions are the estimator's (`relnav`): `w` world z-up, `b` body x-forward y-left
//! z-up, `t` target; quaternions Hamilton, logged w-first; `g_w = [0, 0,
//! −9.81]`; the accelerometer reads `f_b = R_wbᵀ (a_w − g_w)`.
//!
//! ```
//! use relnav_sim::{simulate, SimConfig};
//!
//! let config = SimConfig { duration: 1.15, ..SimConfig::default() };
//! let log = simulate(&config, 7);
//! assert_eq!(log.imu.len(), 115); // 100 Hz, t in [0, 1.15)
//! assert_eq!(log.uwb.len(), 8 * 10); // 8 ranges per 0.116 s cycle
//! assert_eq!(log, simulate(&config, 7)); // deterministic per seed
//! ```
//!
//! Layers, lowest first. In this order each module uses only modules
//! before it (and the crates `relnav` and `relnav_flow`), so the simulator
//! has no cycles:
//!
//! 1. motion and radio: [`ranging`] (two-way ranging, eq. (6)),
//!    `trajectory` (the true motion and its configuration), [`target`],
//!    [`quadrotor`], [`controller`];
//! 2. the flight's description: `config` ([`SimConfig`]);
//! 3. sensors: `sensors` (each stream a function of the true state);
//! 4. the log: `simulate` ([`SimLog`], [`simulate`]);
//! 5. the camera, then the streaming sensor suite: [`camera`] (rendered
//!    images through the correlation flow), [`streaming`];
//! 6. from a log to the estimator: [`faults`] (faults injected into
//!    events), [`synthetic`] (a log's events and the matching engine
//!    configuration);
//! 7. experiments: [`flight`] (closed loop, the controller flying on the
//!    estimate), [`crlb`] (the Cramér–Rao bound), [`scenarios`] (the named
//!    flights of the paper's experiments), [`robustness`] (the fault
//!    scenarios, run and scored).
#![deny(missing_docs)]
#![forbid(unsafe_code)]

pub mod camera;
mod config;
pub mod controller;
pub mod crlb;
pub mod faults;
pub mod flight;
pub mod quadrotor;
pub mod ranging;
pub mod robustness;
pub mod scenarios;
mod sensors;
mod simulate;
pub mod streaming;
pub mod synthetic;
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
pub use simulate::{
    simulate, simulate_trajectory, SimLog, BARO_COLUMNS, FLOW_COLUMNS, IMU_BIAS_COLUMNS,
    IMU_COLUMNS, MAG_COLUMNS, RANGEFINDER_COLUMNS, TARGET_COLUMNS, TRUTH_COLUMNS, UWB_COLUMNS,
};
pub use target::{PathTerm, RealizedTarget, TargetMotion, TargetState};
pub use trajectory::{
    multirotor_attitude, Harmonic, HarmonicTrajectory, StartRamp, Trajectory, TrueState,
    YawProfile, GRAVITY_W,
};
