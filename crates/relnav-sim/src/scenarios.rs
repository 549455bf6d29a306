//! The paper's experiments as simulation scenarios, by name.
//!
//! | name | paper | what flies |
//! |---|---|---|
//! | `static-square-0.6/0.9/1.2` | Table I | the 4 m × 4 m square at 0.6, 0.9, 1.2 m around static responders 1 m apart |
//! | `far-N/T/U/S/G` | Table II | the letter paths at 0.6 m, responders 3.5 m away in y |
//! | `moving-1/2/3` | Table III rows 1–3 | the target is driven about the floor (up to about 0.3–0.6 m/s), the MAV holds a fixed relative position in `w` |
//! | `rotating` | Table III row 4 | the target is driven and turns ±90°, the MAV holds `R_wt · [0, −2, 0.75]` |
//!
//! A moving target's horizontal acceleration is white noise (density
//! [`TargetMotion::random_accel`], drawn per seed): the paper's model of a
//! target whose motion the MAV does not know, its (2)–(4), made the truth.
//! The estimator is configured with that density, and the Cramér–Rao bound
//! of these scenarios ([`crate::crlb::TargetPrior::GroundVehicle`]) is the
//! bound of that very process.
//!
//! Setpoints: the dataset's files (`shared/data/setpoints/`, read by the
//! front end and passed in as points, at [`SETPOINT_FILE_RATE`] Hz, the
//! final landing descent dropped), or, without them, a generated
//! equivalent: the file's path simplified to its vertices (within 2 cm of
//! the file's points; the curved letters S, G, U as dense polylines) and
//! walked at the file's speed. The square files are named `square_<alt
//! cm>_<speed cm/s>`: 20 Hz is the rate at which their 7.5 mm steps make
//! the 15 cm/s of the name. Everything else (rig, rates, noise) is the
//! paper's setup ([`crate::SimConfig`] defaults) with the dataset's MAV
//! antenna positions.

use std::f64::consts::FRAC_PI_2;

use super::config::SimConfig;
use super::controller::{ControllerGains, SetpointFrame, Setpoints};
use super::flight::{FeedbackSource, FlightConfig};
use super::quadrotor::QuadrotorParams;
use super::target::TargetMotion;
use crate::ranging::TwoWayRanging;
use crate::synthetic;
use relnav::config::Config;

/// Rate of the setpoints in the dataset's setpoint files, Hz.
pub const SETPOINT_FILE_RATE: f64 = 20.0;
/// Hover at the first setpoint before the path starts, s.
pub const START_HOVER: f64 = 3.0;
/// Hover at the last setpoint after the path ends, s.
pub const END_HOVER: f64 = 3.0;
/// Seconds at the start that scoring skips (the estimator's convergence).
pub const SETTLE: f64 = 5.0;
/// Speed of the generated square setpoints, m/s (the files' 15 cm/s).
const SQUARE_SPEED: f64 = 0.15;
/// Speed of the generated letter setpoints, m/s (the files' 5 mm per step).
const LETTER_SPEED: f64 = 0.1;
/// Duration of the moving-target flights, s.
const MOVING_DURATION: f64 = 60.0;
/// Duration of the rotating-target flight, s.
const ROTATING_DURATION: f64 = 75.0;

/// Density of the moving targets' white horizontal acceleration, m/s²/√Hz,
/// per Table III row: the paper's third translating run was the fastest
/// (about 0.4 m/s, its Fig. 9); over the 55 s they move these reach about
/// 0.3, 0.4 and 0.6 m/s at most.
const MOVING_TARGET_ACCEL: [f64; 3] = [0.015, 0.02, 0.03];
/// The same for the rotating target, which creeps while it turns.
const ROTATING_TARGET_ACCEL: f64 = 0.015;

/// The MAV's requester antennas in `b`, m: the dataset's
/// (`shared/data/icra2018/MANIFEST.yaml`, `rig.requesters_b`).
pub const REQUESTERS_B: [[f64; 3]; 4] = [
    [0.172, 0.283, 0.004],
    [0.182, -0.280, -0.006],
    [-0.376, -0.293, 0.003],
    [-0.386, 0.262, 0.000],
];
/// Table I's static responders, in `w`, m.
pub const NEAR_RESPONDERS_W: [[f64; 3]; 2] = [[0.57, 0.04, 1.753], [-0.424, 0.035, 1.778]];
/// Table II's static responders, 3.5 m along y, in `w`, m.
pub const FAR_RESPONDERS_W: [[f64; 3]; 2] = [[0.369, 3.474, 1.733], [-0.625, 3.461, 1.770]];
/// Table III's responders on the moving target, in `t`, m.
pub const MOVING_RESPONDERS_T: [[f64; 3]; 2] = [[-0.700, -0.019, 1.428], [0.338, -0.012, 1.419]];

/// One scenario of the registry.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ScenarioInfo {
    /// Name, as `relnav simulate` takes it.
    pub name: &'static str,
    /// The paper's table: "I", "II" or "III".
    pub table: &'static str,
    /// The row of that table: an altitude, a letter or an experiment number.
    pub row: &'static str,
    /// The dataset setpoint file it flies, if any.
    pub setpoint_file: Option<&'static str>,
    /// One line on what flies.
    pub description: &'static str,
}

/// Every scenario, in the order of the paper's tables.
pub const SCENARIOS: [ScenarioInfo; 12] = [
    info(
        "static-square-0.6",
        "I",
        "0.6 m",
        Some("square_90_15.csv"),
        "4 m square at 0.6 m around static responders",
    ),
    info(
        "static-square-0.9",
        "I",
        "0.9 m",
        Some("square_90_15.csv"),
        "4 m square at 0.9 m around static responders",
    ),
    info(
        "static-square-1.2",
        "I",
        "1.2 m",
        Some("square_120_15.csv"),
        "4 m square at 1.2 m around static responders",
    ),
    info(
        "far-N",
        "II",
        "N",
        Some("pathN.csv"),
        "letter N at 0.6 m, responders 3.5 m away",
    ),
    info(
        "far-T",
        "II",
        "T",
        Some("pathT.csv"),
        "letter T at 0.6 m, responders 3.5 m away",
    ),
    info(
        "far-U",
        "II",
        "U",
        Some("pathU.csv"),
        "letter U at 0.6 m, responders 3.5 m away",
    ),
    info(
        "far-S",
        "II",
        "S",
        Some("pathS.csv"),
        "letter S at 0.6 m, responders 3.5 m away",
    ),
    info(
        "far-G",
        "II",
        "G",
        Some("pathG.csv"),
        "letter G at 0.6 m, responders 3.5 m away",
    ),
    info(
        "moving-1",
        "III",
        "1",
        None,
        "target driven at random (0.015 m/s^2/sqrt(Hz)), MAV holds (0, -1.5, 0.8)",
    ),
    info(
        "moving-2",
        "III",
        "2",
        None,
        "target driven at random (0.02 m/s^2/sqrt(Hz)), MAV holds (1.5, -1, 1.0)",
    ),
    info(
        "moving-3",
        "III",
        "3",
        None,
        "target driven at random (0.03 m/s^2/sqrt(Hz)), MAV holds (-1, -2, 0.9)",
    ),
    info(
        "rotating",
        "III",
        "4",
        None,
        "target turns +-90 deg while driven slowly, MAV holds R_wt [0, -2, 0.75]",
    ),
];

const fn info(
    name: &'static str,
    table: &'static str,
    row: &'static str,
    setpoint_file: Option<&'static str>,
    description: &'static str,
) -> ScenarioInfo {
    ScenarioInfo {
        name,
        table,
        row,
        setpoint_file,
        description,
    }
}

/// The registry entry of `name`.
pub fn info_of(name: &str) -> Option<&'static ScenarioInfo> {
    SCENARIOS.iter().find(|s| s.name == name)
}

/// A scenario ready to fly.
#[derive(Clone, Debug)]
pub struct Scenario {
    /// Its registry entry.
    pub info: ScenarioInfo,
    /// The flight (feedback, estimator in the loop, setpoints, target).
    pub flight: FlightConfig,
    /// The estimator configuration for replaying the log (the in-loop one
    /// with the default reorder lag).
    pub estimator: Config,
    /// Whether the setpoints came from a file (else: generated).
    pub from_file: bool,
}

/// Why a scenario cannot be built.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenarioError(pub String);

impl std::fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ScenarioError {}

/// The generated equivalents of the letter files: their vertices in `w`
/// (m, x y), within 2 cm of the files' paths.
fn letter_vertices(letter: &str) -> &'static [[f64; 2]] {
    match letter {
        "N" => &[[-1.5, -1.5], [-1.5, 1.5], [1.5, -1.5], [1.5, 1.5]],
        "T" => &[[-1.5, 1.5], [1.5, 1.5], [0.0, 1.5], [0.0, -1.5]],
        "U" => &[
            [-1.5, 1.5],
            [-1.496, -0.11],
            [-1.446, -0.4],
            [-1.342, -0.67],
            [-1.111, -1.008],
            [-0.785, -1.278],
            [-0.416, -1.441],
            [-0.011, -1.5],
            [0.409, -1.443],
            [0.792, -1.274],
            [1.11, -1.01],
            [1.341, -0.673],
            [1.446, -0.398],
            [1.496, -0.107],
            [1.5, 1.5],
        ],
        "S" => &[
            [0.53, 1.28],
            [0.385, 1.394],
            [0.214, 1.469],
            [0.039, 1.499],
            [-0.147, 1.485],
            [-0.32, 1.428],
            [-0.476, 1.329],
            [-0.606, 1.192],
            [-0.694, 1.035],
            [-0.745, 0.839],
            [-0.742, 0.638],
            [-0.686, 0.446],
            [-0.578, 0.272],
            [-0.444, 0.146],
            [-0.283, 0.055],
            [0.2, -0.027],
            [0.442, -0.144],
            [0.655, -0.386],
            [0.748, -0.697],
            [0.73, -0.923],
            [0.644, -1.135],
            [0.499, -1.31],
            [0.311, -1.432],
            [0.093, -1.494],
            [-0.128, -1.489],
            [-0.35, -1.414],
            [-0.53, -1.28],
        ],
        "G" => &[
            [1.561, 1.061],
            [1.173, 1.34],
            [0.727, 1.483],
            [0.244, 1.478],
            [-0.185, 1.334],
            [-0.57, 1.051],
            [-0.842, 0.67],
            [-0.984, 0.219],
            [-0.978, -0.254],
            [-0.907, -0.52],
            [-0.786, -0.772],
            [-0.614, -1.005],
            [-0.416, -1.188],
            [-0.184, -1.335],
            [0.075, -1.439],
            [0.335, -1.491],
            [0.604, -1.496],
            [0.995, -1.416],
            [1.371, -1.221],
            [1.672, -0.937],
            [1.879, -0.59],
            [1.969, -0.305],
            [2.0, 0.0],
            [1.25, 0.0],
            [2.75, 0.0],
            [2.0, 0.0],
            [2.0, -1.5],
        ],
        _ => &[],
    }
}

/// The 4 m square of the square files: from (0, −2) counter-clockwise.
const SQUARE_VERTICES: [[f64; 2]; 6] = [
    [0.0, -2.0],
    [2.0, -2.0],
    [2.0, 2.0],
    [-2.0, 2.0],
    [-2.0, -2.0],
    [0.0, -2.0],
];

/// A setpoint file's points without the final landing descent: the points
/// up to the last one at (or above) the flight altitude of the first.
pub fn trim_landing(points: &[[f64; 3]]) -> Vec<[f64; 3]> {
    let Some(first) = points.first() else {
        return Vec::new();
    };
    let floor = first[2] - 0.01;
    let end = points.iter().rposition(|p| p[2] >= floor).unwrap_or(0);
    points[..=end].to_vec()
}

fn at_altitude(vertices: &[[f64; 2]], altitude: f64) -> Vec<[f64; 3]> {
    vertices.iter().map(|v| [v[0], v[1], altitude]).collect()
}

/// The paper's sensor setup with the dataset's MAV antennas, responders
/// `responders` and, for a moving target, the target stream on.
fn sensor_setup(responders: &[[f64; 3]], moving: bool, duration: f64) -> SimConfig {
    let mut sim = SimConfig {
        duration,
        ..SimConfig::default()
    };
    sim.rig.requesters_b = REQUESTERS_B.to_vec();
    sim.rig.responders_t = responders.to_vec();
    sim.sensors.target = moving;
    // Residual clock drifts of the two MAV radios (antennas 0, 1 and 2, 3)
    // and the two responders after carrier-offset correction: below 1 mm of
    // range bias through δ (crate::ranging). A drift difference of 0.1 ppm
    // would give 4.5 mm per pair, which skews the bearing of responders
    // 1 m apart seen from 5 m by a centimetre: the scenarios' estimator
    // does not model it, a rig study can (filter.estimate_range_bias).
    sim.ranging = TwoWayRanging::dw1000(
        vec![0.01e-6, 0.01e-6, -0.01e-6, -0.01e-6],
        vec![0.005e-6, -0.005e-6],
    );
    sim.target_latency = 0.03;
    sim
}

/// A target driven with white horizontal acceleration of density
/// `random_accel` after the start hover, its heading a sinusoid.
fn driven(random_accel: f64, yaw_amplitude: f64, yaw_period: f64) -> TargetMotion {
    TargetMotion {
        start_w: [0.0, 0.0],
        yaw_start: 0.0,
        path: Vec::new(),
        yaw_amplitude,
        yaw_period,
        wait: START_HOVER,
        ramp: 5.0,
        random_accel,
    }
}

/// Builds scenario `name`. `setpoint_points` are the rows of its setpoint
/// file (`x, y, z` in `w`, m, at [`SETPOINT_FILE_RATE`] Hz) when the caller
/// has them; without, the generated equivalent flies. `feedback` picks
/// open or closed loop; `duration` (s) cuts the flight short.
///
/// # Errors
/// An unknown name, or setpoints given to a scenario that has no file.
pub fn scenario(
    name: &str,
    setpoint_points: Option<&[[f64; 3]]>,
    feedback: FeedbackSource,
    duration: Option<f64>,
) -> Result<Scenario, ScenarioError> {
    let info = *info_of(name).ok_or_else(|| {
        let names: Vec<&str> = SCENARIOS.iter().map(|s| s.name).collect();
        ScenarioError(format!(
            "unknown scenario {name:?}; known: {}",
            names.join(", ")
        ))
    })?;
    if setpoint_points.is_some() && info.setpoint_file.is_none() {
        return Err(ScenarioError(format!(
            "scenario {name} flies generated setpoints and takes no setpoint file"
        )));
    }
    let from_file = setpoint_points.is_some();
    let file_setpoints = |altitude: Option<f64>| -> Result<Setpoints, ScenarioError> {
        let mut points = trim_landing(setpoint_points.unwrap_or(&[]));
        if points.len() < 2 {
            return Err(ScenarioError(format!(
                "scenario {name}: the setpoint file holds fewer than 2 points before landing"
            )));
        }
        if let Some(z) = altitude {
            points.iter_mut().for_each(|p| p[2] = z);
        }
        Ok(Setpoints {
            points,
            rate: SETPOINT_FILE_RATE,
            start: START_HOVER,
            frame: SetpointFrame::World,
        })
    };
    let generated = |vertices: Vec<[f64; 3]>, speed: f64| {
        Setpoints::polyline(
            &vertices,
            speed,
            SETPOINT_FILE_RATE,
            START_HOVER,
            SetpointFrame::World,
        )
    };

    let (responders, setpoints, target, moving, yaw_follows) = match name {
        "static-square-0.6" | "static-square-0.9" | "static-square-1.2" => {
            let altitude: f64 = name["static-square-".len()..]
                .parse()
                .expect("registry altitude");
            let setpoints = if from_file {
                file_setpoints(Some(altitude))?
            } else {
                generated(at_altitude(&SQUARE_VERTICES, altitude), SQUARE_SPEED)
            };
            (
                &NEAR_RESPONDERS_W,
                setpoints,
                TargetMotion::stationary(),
                false,
                false,
            )
        }
        _ if name.starts_with("far-") => {
            let setpoints = if from_file {
                file_setpoints(Some(0.6))?
            } else {
                generated(at_altitude(letter_vertices(&name[4..]), 0.6), LETTER_SPEED)
            };
            (
                &FAR_RESPONDERS_W,
                setpoints,
                TargetMotion::stationary(),
                false,
                false,
            )
        }
        "moving-1" | "moving-2" | "moving-3" => {
            let (offset, q) = match name {
                "moving-1" => ([0.0, -1.5, 0.8], MOVING_TARGET_ACCEL[0]),
                "moving-2" => ([1.5, -1.0, 1.0], MOVING_TARGET_ACCEL[1]),
                _ => ([-1.0, -2.0, 0.9], MOVING_TARGET_ACCEL[2]),
            };
            let target = driven(q, 0.05, 20.0);
            let setpoints = Setpoints {
                points: vec![offset],
                rate: 1.0,
                start: 0.0,
                frame: SetpointFrame::World,
            };
            (&MOVING_RESPONDERS_T, setpoints, target, true, false)
        }
        "rotating" => {
            let mut target = driven(ROTATING_TARGET_ACCEL, FRAC_PI_2, 60.0);
            target.ramp = 8.0;
            let setpoints = Setpoints {
                points: vec![[0.0, -2.0, 0.75]],
                rate: 1.0,
                start: 0.0,
                frame: SetpointFrame::Target,
            };
            (&MOVING_RESPONDERS_T, setpoints, target, true, true)
        }
        _ => unreachable!("every registry name is handled"),
    };
    let natural = if moving {
        if name == "rotating" {
            ROTATING_DURATION
        } else {
            MOVING_DURATION
        }
    } else {
        setpoints.end() + END_HOVER
    };
    let duration = duration.map_or(natural, |d| d.min(natural));
    let sim = sensor_setup(responders, moving, duration);
    let mut estimator = synthetic::estimator_config(&sim);
    if moving {
        // The target's motion is unknown to the MAV: its acceleration is
        // process noise of the density it is drawn with, and its velocity
        // a state so that flow (velocity over the ground) stays usable.
        estimator.noise.target_accel = target.random_accel;
        estimator.filter.estimate_target_velocity = true;
        // Target attitude arrives at 10 Hz: between messages, extrapolate at
        // the target's rate of turn rather than hold (a held attitude lags
        // by up to 0.13 s, ~1.5 cm at the responders of a turning target).
        estimator.filter.target_extrapolate = true;
        estimator.noise.target_velocity_rw = target.random_accel;
    }
    let mut in_loop = estimator.clone();
    in_loop.filter.lag = 0.0;
    Ok(Scenario {
        info,
        flight: FlightConfig {
            sim,
            vehicle: QuadrotorParams::default(),
            gains: ControllerGains::default(),
            control_rate: 100.0,
            target,
            setpoints,
            yaw: if yaw_follows { FRAC_PI_2 } else { 0.0 },
            yaw_follows_target: yaw_follows,
            estimator: in_loop,
            feedback,
            camera: None,
        },
        estimator,
        from_file,
    })
}
