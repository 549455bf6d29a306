//! A controlled flight: the quadrotor flies setpoints relative to a
//! (possibly moving) target, its sensors are sampled as it goes, and the
//! controller is fed either by truth (open loop) or by relnav's own
//! estimate, the engine running inside the loop on the measurements just
//! taken — the paper's feedback-controlled flight.
//!
//! The loop is event-driven: the vehicle is integrated ([`Quadrotor::step`],
//! RK4 at ≤ 2.5 ms) exactly up to the next sensor sample or control tick,
//! so every sample sees the state at its own timestamp. The flight starts
//! in hover at the first setpoint (take-off is not simulated); until the
//! engine has started (its multilateration needs a few ranging cycles) the
//! autopilot holds position on truth, as the real vehicle sat still on the
//! floor.

use nalgebra::{UnitQuaternion, Vector3};

use super::camera::CameraConfig;
use super::config::SimConfig;
use super::controller::{ControllerGains, Feedback, PositionController, Setpoints};
use super::quadrotor::{Command, Quadrotor, QuadrotorParams};
use super::streaming::{Row, SensorSuite};
use super::target::TargetMotion;
use super::SimLog;
use relnav::config::{Config, ConfigError};
use relnav::event::{Event, Sensor};
use relnav::fusion::Engine;

/// What the position controller is fed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FeedbackSource {
    /// The true relative position and velocity (open loop: the estimator
    /// does not steer).
    Truth,
    /// relnav's estimate, extrapolated from its time to the control tick
    /// with its own velocity (closed loop).
    Estimate,
}

/// Everything a controlled flight needs.
#[derive(Clone, Debug)]
pub struct FlightConfig {
    /// Duration, rig, rates, schedule, noise, faults, streams
    /// (`sim.trajectory` is not used: the controller makes the trajectory).
    pub sim: SimConfig,
    /// The vehicle.
    pub vehicle: QuadrotorParams,
    /// The controller.
    pub gains: ControllerGains,
    /// Control rate, Hz.
    pub control_rate: f64,
    /// The target's motion.
    pub target: TargetMotion,
    /// Setpoints of `p_tb` relative to the target.
    pub setpoints: Setpoints,
    /// Heading held, rad; with `yaw_follows_target` added to the target's yaw.
    pub yaw: f64,
    /// Whether the heading turns with the target.
    pub yaw_follows_target: bool,
    /// The estimator run in the loop (its `filter.lag` should be small:
    /// events arrive in order, and the lag delays the feedback).
    pub estimator: Config,
    /// What the controller is fed.
    pub feedback: FeedbackSource,
    /// A downward camera whose rendered frames, through the correlation
    /// flow, give the flow stream instead of the ideal flow sensor
    /// ([`SensorSuite::with_camera`]); `None`: the ideal sensor.
    pub camera: Option<CameraConfig>,
}

/// A flown flight.
#[derive(Clone, Debug)]
pub struct Flight {
    /// Every stream, as [`crate::simulate`] writes them.
    pub log: SimLog,
    /// The setpoint in `w` at each truth row: `t, p_ref_tb_w xyz` (m).
    pub reference: Vec<[f64; 4]>,
    /// The target at each truth row: `t, p_wt_w xyz (m), yaw (rad)`.
    pub target_path: Vec<[f64; 5]>,
    /// When the estimate took over the feedback, s (`None`: never, or open
    /// loop).
    pub estimate_feedback_from: Option<f64>,
    /// Largest tilt flown, rad.
    pub max_tilt: f64,
}

/// The events of a batch of rows (truth is not an event).
fn push_rows(engine: &mut Engine, rows: &[Row]) {
    for row in rows {
        let event = match row {
            Row::Uwb(r) => Event::from_row(Sensor::Uwb, r),
            Row::Imu(r) => Event::from_row(Sensor::Imu, r),
            Row::Flow(r) => Event::from_row(Sensor::Flow, r),
            Row::Rangefinder(r) => Event::from_row(Sensor::Rangefinder, r),
            Row::Baro(r) => Event::from_row(Sensor::Baro, r),
            Row::Mag(r) => Event::from_row(Sensor::Mag, r),
            Row::Target(r) => Event::from_row(Sensor::Target, r),
            Row::Truth(_) => None,
        };
        if let Some(event) = event {
            engine.push(event);
        }
    }
}

/// Flies `config` with noise from `seed`. Deterministic per seed.
///
/// # Errors
/// When `config.estimator` is not a valid engine configuration,
/// `config.sim`'s sensor part is invalid (key `simulation`), or the camera
/// is (key `camera`).
pub fn fly(config: &FlightConfig, seed: u64) -> Result<Flight, ConfigError> {
    config.sim.validate_sensors().map_err(|e| ConfigError {
        key: format!("simulation.{}", e.key),
        problem: e.problem,
    })?;
    if let Some(camera) = &config.camera {
        camera.validate().map_err(|e| ConfigError {
            key: e.key,
            problem: e.problem,
        })?;
    }
    let mut engine = Engine::new(config.estimator.clone())?;
    let mut sensors = SensorSuite::with_camera(&config.sim, config.camera.as_ref(), seed);
    let mut controller = PositionController::new(config.gains.clone());
    let params = &config.vehicle;

    let target_motion = config.target.realize(config.sim.duration, seed);
    let target0 = target_motion.state(0.0);
    let (p_ref0, _) = config.setpoints.world_at(0.0, &target0.q_wt, 0.0);
    let yaw_of = |target_yaw: f64| {
        config.yaw
            + if config.yaw_follows_target {
                target_yaw
            } else {
                0.0
            }
    };
    let target_yaw = |q_wt: &UnitQuaternion<f64>| q_wt.euler_angles().2;
    let mut vehicle =
        Quadrotor::hovering(target0.p_wt_w + p_ref0, yaw_of(target_yaw(&target0.q_wt)));
    let mut command = Command {
        thrust: vehicle.thrust,
        omega_b: Vector3::zeros(),
    };

    let control_period = 1.0 / config.control_rate;
    let mut control_k: u32 = 0;
    let mut t = 0.0;
    let mut rows = Vec::new();
    let mut reference = Vec::new();
    let mut target_path = Vec::new();
    let mut estimate_feedback_from = None;
    let mut max_tilt: f64 = 0.0;
    let duration = config.sim.duration;
    loop {
        let t_control = f64::from(control_k) * control_period;
        let t_next = sensors.next_time().min(t_control);
        if t_next >= duration {
            break;
        }
        vehicle.step(params, &command, t_next - t);
        t = t_next;
        max_tilt = max_tilt.max(vehicle.tilt());
        let target = target_motion.state(t);
        let state = vehicle.true_state(params, &target);
        if sensors.next_time() == t {
            let q_wt_measured = target_motion
                .state((t - config.sim.target_latency).max(0.0))
                .q_wt;
            rows.clear();
            sensors.sample(t, &state, &target.p_wt_w, &q_wt_measured, &mut rows);
            push_rows(&mut engine, &rows);
            for row in &rows {
                if let Row::Truth(_) = row {
                    let (p_ref, _) = config.setpoints.world_at(t, &target.q_wt, target.yaw_rate);
                    reference.push([t, p_ref.x, p_ref.y, p_ref.z]);
                    let p = target.p_wt_w;
                    target_path.push([t, p.x, p.y, p.z, target_yaw(&target.q_wt)]);
                }
            }
        }
        if t_control == t {
            let truth = Feedback {
                p_tb_w: state.p_tb_w,
                v_tb_w: state.v_tb_w,
            };
            let feedback = match (config.feedback, engine.estimate()) {
                (FeedbackSource::Estimate, Some(row)) => {
                    estimate_feedback_from.get_or_insert(t);
                    let v = Vector3::new(row[4], row[5], row[6]);
                    let p = Vector3::new(row[1], row[2], row[3]) + v * (t - row[0]).max(0.0);
                    Feedback {
                        p_tb_w: p,
                        v_tb_w: v,
                    }
                }
                _ => truth,
            };
            let (p_ref, v_ref) = config.setpoints.world_at(t, &target.q_wt, target.yaw_rate);
            command = controller.command(
                &p_ref,
                &v_ref,
                yaw_of(target_yaw(&target.q_wt)),
                &feedback,
                &vehicle.q_wb,
                control_period,
            );
            control_k += 1;
        }
    }
    Ok(Flight {
        log: sensors.into_log(),
        reference,
        target_path,
        estimate_feedback_from,
        max_tilt,
    })
}
