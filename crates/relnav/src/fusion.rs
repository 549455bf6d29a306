//! The asynchronous fusion engine, the paper's Algorithm 1.
//!
//! Events arrive in any order. Each is held in a time-sorted buffer until it
//! is older than the newest event by the lag window; then it is fused at its
//! own timestamp: the state is predicted to that time (splitting the IMU
//! interval: the last IMU sample is held up to the measurement, and the
//! prediction continues from there when the next sample arrives) and the
//! measurement's model is dispatched by sensor. Events older than the last
//! fused one are dropped and counted late. Every event ends in exactly one
//! counter per sensor: fused, gated (χ²), late, invalid (unusable value or
//! singular model) or skipped (a model's validity condition, or waiting for
//! initialisation).
//!
//! The engine allocates only when it is built: its buffer has a fixed capacity
//! set from the lag, growing (rarely) only if a burst overfills it.

use std::collections::VecDeque;

use nalgebra::{Matrix3, SMatrix, UnitQuaternion, Vector3};

use crate::config::{Config, ConfigError, FlowModel, MotionModel, RobustKind};
use crate::event::{Event, Measurement, Sensor};
use crate::filter::{Ekf, Outcome, RobustLoss};
use crate::gating::chi2_threshold;
use crate::init::{
    multilaterate, multilaterate_tdoa, BurstRange, BurstTdoa, HeightPrior, Priors, BURST_CAPACITY,
};
use crate::math::{exp_so3, log_so3, quat_from_wxyz, yaw_rotation};
use crate::models::imu::{ImuNoise, RandomWalks};
use crate::models::kinematic::KinematicNoise;
use crate::models::optical_flow::FlowParams;
use crate::models::rangefinder::RangefinderParams;
use crate::models::tdoa::TdoaGeometry;
use crate::models::uwb_range::PairGeometry;
use crate::models::{
    attitude, barometer, imu, kinematic, magnetometer, optical_flow, rangefinder, tdoa, uwb_range,
};
use crate::rig::Rig;
use crate::state::{idx, ErrCov, NominalState, ERR_DIM};

/// Column names of an estimate row (DESIGN.md's estimate file).
pub const ESTIMATE_COLUMNS: [&str; 20] = [
    "t", "px", "py", "pz", "vx", "vy", "vz", "qw", "qx", "qy", "qz", "var_px", "var_py", "var_pz",
    "var_vx", "var_vy", "var_vz", "cov_pxpy", "cov_pxpz", "cov_pypz",
];

/// One estimate: see [`ESTIMATE_COLUMNS`]; `p_tb_w` (m), `v_tb_w` (m/s),
/// `q_wb` (w-first), then position and velocity covariance terms.
pub type EstimateRow = [f64; 20];

/// Ranges longer than this are invalid, m.
pub const MAX_RANGE: f64 = 1000.0;
/// The multilateration burst spans at most this long, s.
const INIT_WINDOW: f64 = 0.3;
/// A start whose inlier range residual is larger than this is not accepted, m.
const INIT_MAX_RMS: f64 = 0.25;
/// A start must explain at least this fraction of its burst's ranges.
const INIT_MIN_INLIERS: f64 = 0.6;
/// The start's covariance is inflated by this factor for the motion during
/// its burst.
const START_COVARIANCE_INFLATION: f64 = 4.0;
/// Position σ of a start is at least this, m (the MAV moves during the
/// 0.3 s burst at a velocity not yet known).
const START_POSITION_SIGMA_FLOOR: f64 = 0.1;
/// Largest start position variance when range biases are estimated, m².
const START_UNBOUNDED_VARIANCE: f64 = 25.0;
/// Yaw σ of a start is at least this, rad.
const START_YAW_SIGMA_FLOOR: f64 = 0.02;
/// σ of the rangefinder-derived height used by the start, m.
const INIT_HEIGHT_SIGMA: f64 = 0.05;
/// Distance the MAV must travel from its start before the per-pair range
/// biases are learned, m. Until then they are consider states (their
/// uncertainty is in every range update, the gain on them is zero): in a
/// hover the pairs' geometry does not change, so biases and position are
/// not separable — with two responders and the MAV near their axis the
/// crossing position is only bounded through the biases' prior — and an
/// EKF that estimates them there linearises its way to an overconfident,
/// wrong split between the two.
pub const BIAS_LEARNING_TRAVEL: f64 = 1.0;
/// Target attitude is not extrapolated further than this past its last message, s.
const TARGET_EXTRAPOLATION_LIMIT: f64 = 0.5;
/// Gyro readings beyond this are not a multirotor's, rad/s (≈ 5700°/s).
const MAX_GYRO_RATE: f64 = 100.0;
/// Specific force beyond this is not a flight's, m/s² (≈ 100 g).
const MAX_SPECIFIC_FORCE: f64 = 1000.0;
/// Flow beyond this is not a camera's, 1/s.
const MAX_FLOW: f64 = 1000.0;
/// Barometric altitude beyond this is not the Earth's, m.
const MAX_ALTITUDE: f64 = 1.0e5;
/// A gap with no event longer than this restarts the filter, s.
const MAX_COAST: f64 = 10.0;
/// A variance beyond this means the filter has lost the state (m², ...).
const MAX_VARIANCE: f64 = 1.0e12;
/// The reorder window's front is the median time of this many latest arrivals.
const RECENT_TIMES: usize = 15;
/// The IMU is not held longer than this over a gap; the prediction waits, s.
const IMU_HOLD_LIMIT: f64 = 0.1;
/// Most time differences one TDoA start burst holds.
const TDOA_BURST_CAPACITY: usize = 128;
/// Largest position variance of an accepted TDoA start, m² (σ 0.3 m).
const TDOA_START_MAX_VARIANCE: f64 = 0.09;
/// Distinct responder pairs a TDoA start needs.
const TDOA_START_PAIRS: usize = 4;

/// What happened to one sensor's events.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SensorCounters {
    /// Fused into the estimate (for IMU and target: used).
    pub fused: u64,
    /// Rejected by the χ² gate.
    pub gated: u64,
    /// Older than the lag window allows.
    pub late: u64,
    /// Unusable values (non-finite, unknown antenna, impossible range) or a
    /// singular model.
    pub invalid: u64,
    /// Not used by design: validity condition of the model, or before the
    /// filter was initialised.
    pub skipped: u64,
}

/// Counters of every sensor, indexed by [`Sensor::index`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters(pub [SensorCounters; Sensor::COUNT]);

impl Counters {
    /// Counters of one sensor.
    pub fn get(&self, sensor: Sensor) -> &SensorCounters {
        &self.0[sensor.index()]
    }

    fn get_mut(&mut self, sensor: Sensor) -> &mut SensorCounters {
        &mut self.0[sensor.index()]
    }
}

/// The fixed parameters the engine derives from its configuration.
#[derive(Clone, Debug)]
struct Settings {
    motion_model: MotionModel,
    lag: f64,
    imu_noise: ImuNoise,
    kinematic_noise: KinematicNoise,
    flow: FlowParams,
    flow_model: FlowModel,
    flow_min_quality: f64,
    rangefinder: RangefinderParams,
    rangefinder_max_range: f64,
    mag_field_w: Vector3<f64>,
    target_extrapolate: bool,
    estimate_range_bias: bool,
    estimate_target_velocity: bool,
    gate_1d: [f64; Sensor::COUNT],
    gate_2d: [f64; Sensor::COUNT],
    gate_3d: [f64; Sensor::COUNT],
    uwb_loss: RobustLoss,
    tdoa_loss: RobustLoss,
    estimate_tdoa_offsets: bool,
    restart_after: u32,
}

/// Received target attitude messages.
#[derive(Clone, Copy, Debug)]
struct TargetAttitude {
    latest: Option<(f64, UnitQuaternion<f64>)>,
    previous: Option<(f64, UnitQuaternion<f64>)>,
}

impl TargetAttitude {
    /// `q_wt` at time `t`: the last message held, or extrapolated from the
    /// last two at their rate of turn; identity before any message.
    fn at(&self, t: f64, extrapolate: bool) -> UnitQuaternion<f64> {
        match (self.latest, self.previous) {
            (Some((t2, q2)), Some((t1, q1))) if extrapolate && t2 > t1 => {
                let omega_t = log_so3(&(q1.inverse() * q2)) / (t2 - t1);
                let horizon = (t - t2).clamp(0.0, TARGET_EXTRAPOLATION_LIMIT);
                q2 * exp_so3(&(omega_t * horizon))
            }
            (Some((_, q)), _) => q,
            _ => UnitQuaternion::identity(),
        }
    }
}

/// The estimator: filter, reorder buffer, start-up and counters.
#[derive(Clone, Debug)]
pub struct Engine {
    config: Config,
    settings: Settings,
    rig: Rig,
    ekf: Ekf,
    initialized: bool,
    t_state: f64,
    buffer: VecDeque<(u64, Event)>,
    sequence: u64,
    newest_t: f64,
    fused_until: f64,
    last_imu: Option<(f64, Vector3<f64>, Vector3<f64>)>,
    target: TargetAttitude,
    burst: [(f64, BurstRange); BURST_CAPACITY],
    burst_len: usize,
    latest_rangefinder: Option<(f64, f64)>,
    /// The last valid magnetometer reading, `(t, m_b)`: the heading of the
    /// start.
    latest_mag: Option<(f64, Vector3<f64>)>,
    latest_attitude: Option<UnitQuaternion<f64>>,
    baro_started: bool,
    yaw_offset_active: bool,
    counters: Counters,
    recent_times: [f64; RECENT_TIMES],
    recent_next: usize,
    recent_count: usize,
    /// Bit k set: the k-th latest UWB range offered to the filter was gated.
    uwb_gated_history: u64,
    restarts: u32,
    carried: Option<Ekf>,
    /// Where the MAV started while the range biases are still held (a
    /// consider state), `None` once they are learned: see
    /// [`BIAS_LEARNING_TRAVEL`].
    bias_hold_from: Option<Vector3<f64>>,
    /// Keep [`Engine::last_prior`] up to date (for smoothers; off by default).
    record_priors: bool,
    last_prior: Option<(f64, Ekf)>,
    /// The time differences of the TDoA start, `(t, difference)`, oldest first.
    tdoa_burst: Vec<(f64, BurstTdoa)>,
    /// The per-responder TDoA offsets are states (since the first time
    /// difference after the start).
    tdoa_offsets_active: bool,
    /// The TDoA offsets were carried over a restart (already learned).
    carried_offsets: bool,
    /// With [`Engine::record_priors`]: the product of the error-state
    /// transitions of every prediction since [`Engine::reset_transition`].
    transition: ErrCov,
    /// Starts (the first and every restart) so far.
    starts: u32,
}

fn gates(config: &Config, dof: usize) -> [f64; Sensor::COUNT] {
    let g = &config.filter.gate;
    let mut out = [f64::INFINITY; Sensor::COUNT];
    out[Sensor::Uwb.index()] = chi2_threshold(dof, g.uwb);
    out[Sensor::Flow.index()] = chi2_threshold(dof, g.flow);
    out[Sensor::Rangefinder.index()] = chi2_threshold(dof, g.rangefinder);
    out[Sensor::Baro.index()] = chi2_threshold(dof, g.baro);
    out[Sensor::Mag.index()] = chi2_threshold(dof, g.mag);
    out[Sensor::Attitude.index()] = chi2_threshold(dof, g.attitude);
    out[Sensor::Tdoa.index()] = chi2_threshold(dof, g.tdoa);
    out
}

fn is_finite3(v: &Vector3<f64>) -> bool {
    v.iter().all(|c| c.is_finite())
}

impl Engine {
    /// An engine for `config`, or the first problem with it.
    pub fn new(config: Config) -> Result<Self, ConfigError> {
        config.validate()?;
        let n = &config.noise;
        let f = &config.filter;
        let settings = Settings {
            motion_model: config.motion_model,
            lag: f.lag,
            imu_noise: ImuNoise {
                gyro: n.gyro,
                accel: n.accel,
                gyro_bias_rw: n.gyro_bias_rw,
                accel_bias_rw: n.accel_bias_rw,
                target_accel: n.target_accel,
            },
            kinematic_noise: KinematicNoise {
                accel: n.kinematic_accel,
                attitude: n.kinematic_attitude,
            },
            flow: FlowParams {
                target_height: config.target_height,
                scale: config.flow_scale,
                min_height: f.flow_min_height,
            },
            flow_model: f.flow_model,
            flow_min_quality: f.flow_min_quality,
            rangefinder: RangefinderParams {
                target_height: config.target_height,
                max_tilt: f.rangefinder_max_tilt,
            },
            rangefinder_max_range: f.rangefinder_max_range,
            mag_field_w: Vector3::from(config.mag_field_w).normalize(),
            target_extrapolate: f.target_extrapolate,
            estimate_range_bias: f.estimate_range_bias,
            estimate_target_velocity: f.estimate_target_velocity,
            gate_1d: gates(&config, 1),
            gate_2d: gates(&config, 2),
            gate_3d: gates(&config, 3),
            uwb_loss: match f.robust {
                RobustKind::None => RobustLoss::None,
                RobustKind::Huber => RobustLoss::Huber(f.robust_threshold),
                RobustKind::GemanMcclure => RobustLoss::GemanMcClure(f.robust_threshold),
                RobustKind::Cauchy => RobustLoss::Cauchy(f.robust_threshold),
            },
            tdoa_loss: match f.tdoa_robust {
                RobustKind::None => RobustLoss::None,
                RobustKind::Huber => RobustLoss::Huber(f.tdoa_robust_threshold),
                RobustKind::GemanMcclure => RobustLoss::GemanMcClure(f.tdoa_robust_threshold),
                RobustKind::Cauchy => RobustLoss::Cauchy(f.tdoa_robust_threshold),
            },
            estimate_tdoa_offsets: f.estimate_tdoa_offsets
                && config.requesters_b.len() * config.responders_t.len()
                    <= crate::state::MAX_BIAS_PAIRS,
            restart_after: f.restart_after,
        };
        let rig = Rig::from_config(&config);
        let capacity = 64 + (f.lag * 2000.0).min(1.0e6) as usize;
        let empty_range = BurstRange {
            pair: PairGeometry {
                a_i_b: Vector3::zeros(),
                a_j_t: Vector3::zeros(),
                q_wt: UnitQuaternion::identity(),
                offset: 0.0,
                bias_slot: None,
            },
            range: 0.0,
        };
        Ok(Self {
            config,
            settings,
            rig,
            ekf: Ekf::new(NominalState::default(), ErrCov::zeros()),
            initialized: false,
            t_state: f64::NEG_INFINITY,
            buffer: VecDeque::with_capacity(capacity),
            sequence: 0,
            newest_t: f64::NEG_INFINITY,
            fused_until: f64::NEG_INFINITY,
            last_imu: None,
            target: TargetAttitude {
                latest: None,
                previous: None,
            },
            burst: [(0.0, empty_range); BURST_CAPACITY],
            burst_len: 0,
            latest_rangefinder: None,
            latest_mag: None,
            latest_attitude: None,
            baro_started: false,
            yaw_offset_active: false,
            counters: Counters::default(),
            recent_times: [0.0; RECENT_TIMES],
            recent_next: 0,
            recent_count: 0,
            uwb_gated_history: 0,
            restarts: 0,
            carried: None,
            bias_hold_from: None,
            record_priors: false,
            last_prior: None,
            tdoa_burst: Vec::with_capacity(TDOA_BURST_CAPACITY),
            tdoa_offsets_active: false,
            carried_offsets: false,
            transition: ErrCov::identity(),
            starts: 0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The filter (nominal state and covariance).
    pub fn filter(&self) -> &Ekf {
        &self.ekf
    }

    /// True once the start-up multilateration has succeeded.
    pub fn is_initialized(&self) -> bool {
        self.initialized
    }

    /// Time of the state, s (−∞ before the first fused event).
    pub fn time(&self) -> f64 {
        self.t_state
    }

    /// Per-sensor counters.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// How often the filter has restarted from multilateration after its
    /// ranges kept failing the gate.
    pub fn restarts(&self) -> u32 {
        self.restarts
    }

    /// The nominal state, for an embedding that must correct it from outside
    /// (and for tests that make the filter diverge on purpose).
    pub fn state_mut(&mut self) -> &mut NominalState {
        &mut self.ekf.x
    }

    /// Switches on (or off) keeping a copy of the filter right after each
    /// prediction, [`Engine::last_prior`]: the prior of the updates that
    /// follow at that time, which a smoother needs ([`crate::smoother`]).
    /// Costs one copy of the filter per prediction; off by default.
    pub fn record_priors(&mut self, on: bool) {
        self.record_priors = on;
        if !on {
            self.last_prior = None;
        }
    }

    /// With [`Engine::record_priors`]: the time (s) of the latest prediction
    /// and the filter right after it, before any update at that time.
    pub fn last_prior(&self) -> Option<&(f64, Ekf)> {
        self.last_prior.as_ref()
    }

    /// With [`Engine::record_priors`]: the error-state transition `Φ` from
    /// the last [`Engine::reset_transition`] (or start) to the current
    /// state, the product of every prediction's `F` (IMU steps, kinematic
    /// steps over IMU gaps): `δx_now = Φ δx_then + noise`.
    pub fn transition(&self) -> &ErrCov {
        &self.transition
    }

    /// Restarts the product of [`Engine::transition`] at the identity.
    pub fn reset_transition(&mut self) {
        self.transition = ErrCov::identity();
    }

    /// How many times the filter has started (the first start and every
    /// restart): a smoother must not smooth across a start.
    pub fn starts(&self) -> u32 {
        self.starts
    }

    /// Offers an event; fuses every buffered event that has left the lag window.
    pub fn push(&mut self, event: Event) {
        self.push_observed(event, |_, _| {});
    }

    /// As [`Engine::push`], calling `observer(t, filter)` after each event
    /// fused (or used) while the filter is initialised.
    pub fn push_observed(&mut self, event: Event, mut observer: impl FnMut(f64, &Ekf)) {
        let sensor = event.measurement.sensor();
        if !event.t.is_finite() {
            self.counters.get_mut(sensor).invalid += 1;
            return;
        }
        if event.t < self.fused_until {
            self.counters.get_mut(sensor).late += 1;
            return;
        }
        self.insert_sorted(event);
        // The window's front is the median of the latest arrivals' times, so
        // a timestamp far ahead of the rest (a clock glitch) cannot make
        // every later event late: it waits in the buffer for its time.
        self.recent_times[self.recent_next] = event.t;
        self.recent_next = (self.recent_next + 1) % RECENT_TIMES;
        self.recent_count = (self.recent_count + 1).min(RECENT_TIMES);
        let mut recent = self.recent_times;
        let recent = &mut recent[..self.recent_count];
        // Until that window is full the front does not move (events wait).
        if self.recent_count == RECENT_TIMES {
            let (_, front, _) =
                recent.select_nth_unstable_by(RECENT_TIMES / 2, |a, b| a.total_cmp(b));
            self.newest_t = self.newest_t.max(*front);
        }
        let release_before = self.newest_t - self.settings.lag;
        while let Some((_, front)) = self.buffer.front() {
            if front.t > release_before {
                break;
            }
            let (_, ready) = self.buffer.pop_front().expect("front exists");
            self.process(ready, &mut observer);
        }
    }

    /// Fuses everything still held in the lag window.
    pub fn flush(&mut self) {
        self.flush_observed(|_, _| {});
    }

    /// As [`Engine::flush`], with an observer as in [`Engine::push_observed`].
    pub fn flush_observed(&mut self, mut observer: impl FnMut(f64, &Ekf)) {
        while let Some((_, ready)) = self.buffer.pop_front() {
            self.process(ready, &mut observer);
        }
    }

    /// The current estimate row, or `None` before initialisation.
    pub fn estimate(&self) -> Option<EstimateRow> {
        self.initialized
            .then(|| estimate_row(self.t_state, &self.ekf))
    }

    fn insert_sorted(&mut self, event: Event) {
        let key = event.order_key();
        let sequence = self.sequence;
        self.sequence += 1;
        // Events mostly arrive in order: search from the back.
        let mut position = self.buffer.len();
        while position > 0 {
            let (other_seq, other) = &self.buffer[position - 1];
            let other_key = other.order_key();
            if other_key < key || (other_key == key && *other_seq < sequence) {
                break;
            }
            position -= 1;
        }
        self.buffer.insert(position, (sequence, event));
    }

    fn process(&mut self, event: Event, observer: &mut impl FnMut(f64, &Ekf)) {
        self.fused_until = event.t;
        if self.initialized && event.t - self.t_state > MAX_COAST {
            // Nothing for longer than any motion model can bridge: start
            // afresh rather than predict across the gap.
            self.restart();
        }
        let sensor = event.measurement.sensor();
        let outcome = self.dispatch(&event);
        if self.initialized && !self.filter_is_sane() {
            // The last resort behind every input check: a state or
            // covariance that is no longer finite is thrown away and the
            // filter restarts from the next burst of ranges.
            self.restart();
            self.carried = None;
        }
        let counter = self.counters.get_mut(sensor);
        match outcome {
            Outcome::Fused(_) => counter.fused += 1,
            Outcome::Gated(_) => counter.gated += 1,
            Outcome::Invalid => counter.invalid += 1,
            Outcome::Skipped => counter.skipped += 1,
        }
        if self.initialized && matches!(outcome, Outcome::Fused(_) | Outcome::Gated(_)) {
            observer(self.t_state, &self.ekf);
        }
    }

    fn filter_is_sane(&self) -> bool {
        let dim = self.ekf.active_dim;
        self.ekf.x.is_finite()
            && (0..dim).all(|i| {
                let v = self.ekf.p[(i, i)];
                (0.0..MAX_VARIANCE).contains(&v)
            })
    }

    /// One past the last error state in use: the optional blocks sit at the
    /// end of the layout, so everything beyond is zero and can be skipped.
    fn active_dim(&self) -> usize {
        if self.settings.estimate_range_bias || self.tdoa_offsets_active {
            idx::RANGE_BIAS + self.rig.pair_count()
        } else if self.yaw_offset_active {
            idx::YAW_OFFSET + 1
        } else if self.settings.estimate_target_velocity {
            idx::TARGET_VEL + 3
        } else {
            idx::BARO_OFFSET + 1
        }
    }

    fn random_walks(&self) -> RandomWalks {
        let n = &self.config.noise;
        RandomWalks {
            baro_offset: if self.baro_started {
                n.baro_offset_rw
            } else {
                0.0
            },
            target_velocity: if self.settings.estimate_target_velocity {
                n.target_velocity_rw
            } else {
                0.0
            },
            yaw_offset: if self.yaw_offset_active {
                n.yaw_offset_rw
            } else {
                0.0
            },
            range_bias: if self.settings.estimate_range_bias || self.tdoa_offsets_active {
                n.range_bias_rw
            } else {
                0.0
            },
            range_bias_slots: if self.settings.estimate_range_bias || self.tdoa_offsets_active {
                self.rig.pair_count()
            } else {
                0
            },
        }
    }

    /// Predicts the state to `t` with the motion model.
    fn predict_to(&mut self, t: f64) {
        if !self.initialized || t <= self.t_state {
            return;
        }
        let walks = self.random_walks();
        match self.settings.motion_model {
            MotionModel::Kinematic => {
                self.record_kinematic_transition(t - self.t_state);
                kinematic::propagate(
                    &mut self.ekf,
                    t - self.t_state,
                    &self.settings.kinematic_noise,
                    &walks,
                );
                self.t_state = t;
            }
            MotionModel::Inertial => {
                let mut from = self.t_state;
                if let Some((t_imu, gyro_b, accel_b)) = self.last_imu {
                    // Hold the last sample over at most IMU_HOLD_LIMIT past it.
                    let until = t.min(t_imu + IMU_HOLD_LIMIT);
                    if until > from {
                        if self.record_priors {
                            let f = imu::transition(&self.ekf.x, &gyro_b, &accel_b, until - from);
                            f.apply_left(&mut self.transition, ERR_DIM);
                        }
                        imu::propagate(
                            &mut self.ekf,
                            &gyro_b,
                            &accel_b,
                            until - from,
                            &self.settings.imu_noise,
                            &walks,
                        );
                        from = until;
                    }
                }
                if t > from {
                    // An IMU gap (lost or late samples): coast at constant
                    // velocity, the covariance growing as the kinematic
                    // model's, so the estimate stays honest until it returns.
                    self.record_kinematic_transition(t - from);
                    kinematic::propagate(
                        &mut self.ekf,
                        t - from,
                        &self.settings.kinematic_noise,
                        &walks,
                    );
                }
                self.t_state = t;
            }
        }
        if self.record_priors {
            self.last_prior = Some((t, self.ekf.clone()));
        }
    }

    /// With [`Engine::record_priors`]: multiplies the kinematic step's
    /// transition (`δp += δv dt`) into [`Engine::transition`].
    fn record_kinematic_transition(&mut self, dt: f64) {
        if self.record_priors && dt > 0.0 {
            let mut f = crate::filter::BlockTransition::default();
            f.add(idx::POS, idx::VEL, Matrix3::identity() * dt);
            f.apply_left(&mut self.transition, ERR_DIM);
        }
    }

    fn dispatch(&mut self, event: &Event) -> Outcome {
        let t = event.t;
        match event.measurement {
            Measurement::Target { q_wt } => {
                let Some(q_wt) = quat_from_wxyz(q_wt) else {
                    return Outcome::Invalid;
                };
                self.target.previous = self.target.latest;
                self.target.latest = Some((t, q_wt));
                Outcome::Fused(0.0)
            }
            Measurement::Imu { gyro_b, accel_b } => {
                if !is_finite3(&gyro_b)
                    || !is_finite3(&accel_b)
                    || gyro_b.amax() > MAX_GYRO_RATE
                    || accel_b.amax() > MAX_SPECIFIC_FORCE
                {
                    return Outcome::Invalid;
                }
                if self.settings.motion_model == MotionModel::Kinematic {
                    return Outcome::Skipped;
                }
                self.predict_to(t);
                self.last_imu = Some((t, gyro_b, accel_b));
                Outcome::Fused(0.0)
            }
            Measurement::Uwb {
                requester,
                responder,
                range,
            } => self.fuse_range(t, requester, responder, range),
            Measurement::Tdoa {
                requester,
                responder_a,
                responder_b,
                diff,
            } => self.fuse_tdoa(t, requester, responder_a, responder_b, diff),
            Measurement::Flow { flow_b, quality } => {
                if !flow_b.iter().all(|c| c.is_finite() && c.abs() <= MAX_FLOW)
                    || !quality.is_finite()
                {
                    return Outcome::Invalid;
                }
                if quality < self.settings.flow_min_quality {
                    return Outcome::Skipped;
                }
                if !self.initialized {
                    return Outcome::Skipped;
                }
                self.predict_to(t);
                let gate = self.settings.gate_2d[Sensor::Flow.index()];
                let sigma = self.config.noise.flow;
                match self.settings.flow_model {
                    FlowModel::Full => {
                        match optical_flow::innovation(&self.ekf.x, &self.settings.flow, flow_b) {
                            Some((nu, h)) => {
                                let r = SMatrix::<f64, 2, 2>::identity() * (sigma * sigma);
                                self.ekf.update(&nu, &h, &r, gate)
                            }
                            None => Outcome::Skipped,
                        }
                    }
                    FlowModel::Augmented => {
                        match optical_flow::augmented_velocity(
                            &self.ekf.x,
                            &self.settings.flow,
                            flow_b,
                            sigma,
                        ) {
                            Some((nu, h, r)) => {
                                let gate = self.settings.gate_3d[Sensor::Flow.index()];
                                self.ekf.update(&nu, &h, &r, gate)
                            }
                            None => Outcome::Skipped,
                        }
                    }
                }
            }
            Measurement::Rangefinder { range } => {
                if !range.is_finite() || range <= 0.0 || range > self.settings.rangefinder_max_range
                {
                    return Outcome::Invalid;
                }
                self.latest_rangefinder = Some((t, range));
                if !self.initialized {
                    return Outcome::Skipped;
                }
                self.predict_to(t);
                match rangefinder::innovation(&self.ekf.x, &self.settings.rangefinder, range) {
                    Some((nu, h)) => {
                        let sigma = self.config.noise.rangefinder;
                        let r = SMatrix::<f64, 1, 1>::new(sigma * sigma);
                        self.ekf.update(
                            &nu,
                            &h,
                            &r,
                            self.settings.gate_1d[Sensor::Rangefinder.index()],
                        )
                    }
                    None => Outcome::Skipped,
                }
            }
            Measurement::Baro { altitude } => {
                if !altitude.is_finite() || altitude.abs() > MAX_ALTITUDE {
                    return Outcome::Invalid;
                }
                if !self.initialized {
                    return Outcome::Skipped;
                }
                self.predict_to(t);
                let sigma = self.config.noise.baro;
                if !self.baro_started {
                    // The offset is unknown until the first reading: start it
                    // there, as uncertain as the height and the reading.
                    self.baro_started = true;
                    self.ekf.x.b0 = altitude - self.ekf.x.p_tb_w.z;
                    let p_zz = self.ekf.p[(idx::POS + 2, idx::POS + 2)];
                    self.ekf.p[(idx::BARO_OFFSET, idx::BARO_OFFSET)] = p_zz + sigma * sigma;
                    self.ekf.p[(idx::BARO_OFFSET, idx::POS + 2)] = -p_zz;
                    self.ekf.p[(idx::POS + 2, idx::BARO_OFFSET)] = -p_zz;
                    return Outcome::Fused(0.0);
                }
                let (nu, h) = barometer::innovation(&self.ekf.x, altitude);
                let r = SMatrix::<f64, 1, 1>::new(sigma * sigma);
                self.ekf
                    .update(&nu, &h, &r, self.settings.gate_1d[Sensor::Baro.index()])
            }
            Measurement::Mag { mag_b } => {
                if !is_finite3(&mag_b) {
                    return Outcome::Invalid;
                }
                self.latest_mag = Some((t, mag_b));
                if !self.initialized {
                    return Outcome::Skipped;
                }
                self.predict_to(t);
                match magnetometer::innovation(&self.ekf.x, &self.settings.mag_field_w, &mag_b) {
                    Some((nu, h)) => {
                        let sigma = self.config.noise.mag;
                        let r = Matrix3::identity() * (sigma * sigma);
                        self.ekf
                            .update(&nu, &h, &r, self.settings.gate_3d[Sensor::Mag.index()])
                    }
                    None => Outcome::Invalid,
                }
            }
            Measurement::Attitude { q_wb } => {
                let Some(q_ahrs) = quat_from_wxyz(q_wb) else {
                    return Outcome::Invalid;
                };
                self.latest_attitude = Some(q_ahrs);
                if !self.initialized {
                    return Outcome::Skipped;
                }
                self.predict_to(t);
                if !self.yaw_offset_active {
                    // First message after the start: the offset is whatever
                    // rotates our yaw onto the source's.
                    let offset = q_ahrs * self.ekf.x.q_wb.inverse();
                    self.ekf.x.yaw_offset = offset.euler_angles().2;
                    let sigma = self.config.initial.yaw_sigma;
                    self.ekf.p[(idx::YAW_OFFSET, idx::YAW_OFFSET)] = sigma * sigma;
                    self.yaw_offset_active = true;
                    self.ekf.active_dim = self.active_dim();
                }
                let (nu, h) = attitude::innovation(&self.ekf.x, &q_ahrs);
                let n = &self.config.noise;
                let r = attitude::noise(n.attitude_roll_pitch, n.attitude_yaw);
                self.ekf
                    .update(&nu, &h, &r, self.settings.gate_3d[Sensor::Attitude.index()])
            }
        }
    }

    fn pair_geometry(
        &self,
        t: f64,
        pair: usize,
        requester: usize,
        responder: usize,
    ) -> PairGeometry {
        PairGeometry {
            a_i_b: self.rig.requesters_b[requester],
            a_j_t: self.rig.responders_t[responder],
            q_wt: self.target.at(t, self.settings.target_extrapolate),
            offset: self.rig.range_offset(pair),
            bias_slot: self.settings.estimate_range_bias.then_some(pair),
        }
    }

    fn fuse_range(&mut self, t: f64, requester: usize, responder: usize, range: f64) -> Outcome {
        let Some(pair) = self.rig.pair(requester, responder) else {
            return Outcome::Invalid;
        };
        if !range.is_finite() || range <= 0.0 || range > MAX_RANGE {
            return Outcome::Invalid;
        }
        let geometry = self.pair_geometry(t, pair, requester, responder);
        if !self.initialized {
            self.collect_for_start(t, geometry, range);
            return Outcome::Skipped;
        }
        self.predict_to(t);
        let outcome = match uwb_range::innovation(&self.ekf.x, &geometry, range) {
            Some((mut nu, h)) => {
                let sigma = self.config.noise.uwb_range;
                let mut r = SMatrix::<f64, 1, 1>::new(sigma * sigma);
                if let Some((excess, variance)) =
                    uwb_range::second_order(&self.ekf.x, &geometry, &self.ekf.p)
                {
                    nu[0] -= excess;
                    r[(0, 0)] += variance;
                }
                let gate = self.settings.gate_1d[Sensor::Uwb.index()];
                let held = self.held_biases();
                self.ekf
                    .update_considering(&nu, &h, &r, gate, self.settings.uwb_loss, held)
            }
            None => Outcome::Invalid,
        };
        self.count_for_restart(outcome);
        outcome
    }

    /// Drops the diverged position, velocity and attitude and starts again
    /// from multilateration on the next burst of ranges; sensor biases and
    /// offsets are carried over (they change slowly and are still good).
    fn restart(&mut self) {
        self.restarts += 1;
        self.uwb_gated_history = 0;
        self.carried = Some(self.ekf.clone());
        self.initialized = false;
        self.burst_len = 0;
        self.tdoa_burst.clear();
    }

    /// The attitude to start from, and whether its yaw is known: roll and
    /// pitch from gravity in the specific force, the heading from a
    /// magnetometer reading taken since `since` (the inertial model; the
    /// kinematic model's AHRS heading may be far off, so its yaw stays
    /// free).
    fn reference_attitude_and_heading(&self, since: f64) -> (UnitQuaternion<f64>, bool) {
        match (
            self.settings.motion_model,
            self.latest_attitude,
            self.last_imu,
        ) {
            (MotionModel::Kinematic, Some(q), _) => (q, false),
            (_, _, Some((_, _, f_b))) if f_b.norm() > 1.0 => {
                let roll = f_b.y.atan2(f_b.z);
                let pitch = (-f_b.x).atan2((f_b.y * f_b.y + f_b.z * f_b.z).sqrt());
                let level = UnitQuaternion::from_euler_angles(roll, pitch, 0.0);
                match self.heading_from_mag(&level, since) {
                    Some(yaw) => (yaw_rotation(yaw) * level, true),
                    None => (level, false),
                }
            }
            (_, Some(q), _) => (q, false),
            _ => (UnitQuaternion::identity(), false),
        }
    }

    /// The start's heading from the last magnetometer reading since
    /// `since` ([`magnetometer::heading`]), or `None`.
    fn heading_from_mag(&self, level: &UnitQuaternion<f64>, since: f64) -> Option<f64> {
        let (_, mag_b) = self.latest_mag.filter(|(t, _)| *t >= since)?;
        magnetometer::heading(level, &mag_b, &self.settings.mag_field_w)
    }

    fn collect_for_start(&mut self, t: f64, pair: PairGeometry, range: f64) {
        // Slide the window: drop ranges older than INIT_WINDOW, and the
        // oldest when full.
        let keep_from = self.burst[..self.burst_len]
            .iter()
            .position(|(tb, _)| *tb >= t - INIT_WINDOW)
            .unwrap_or(self.burst_len);
        let drop = if self.burst_len - keep_from == BURST_CAPACITY {
            keep_from + 1
        } else {
            keep_from
        };
        self.burst.copy_within(drop..self.burst_len, 0);
        self.burst_len -= drop;
        self.burst[self.burst_len] = (t, BurstRange { pair, range });
        self.burst_len += 1;

        let ranges: Vec<BurstRange> = self.burst[..self.burst_len]
            .iter()
            .map(|(_, b)| *b)
            .collect();
        let span = t - self.burst[0].0;
        let distinct = {
            let mut seen = [false; 64];
            let mut count = 0;
            for b in &ranges {
                let key = self
                    .rig
                    .requesters_b
                    .iter()
                    .position(|a| *a == b.pair.a_i_b)
                    .unwrap_or(0)
                    * 8
                    + self
                        .rig
                        .responders_t
                        .iter()
                        .position(|a| *a == b.pair.a_j_t)
                        .unwrap_or(0);
                if key < seen.len() && !seen[key] {
                    seen[key] = true;
                    count += 1;
                }
            }
            count
        };
        let pairs = self.rig.pair_count();
        let enough =
            distinct >= pairs.min(8) || (distinct >= pairs.min(4) && span >= 0.8 * INIT_WINDOW);
        if !enough {
            return;
        }
        let (q_ref, heading_known) = self.reference_attitude_and_heading(t - INIT_WINDOW);
        let height = self.latest_rangefinder.and_then(|(t_rf, l)| {
            let cos_tilt = q_ref.to_rotation_matrix().matrix()[(2, 2)];
            (t - t_rf < INIT_WINDOW && cos_tilt > 0.5).then_some(HeightPrior {
                z: l * cos_tilt - self.rig.target_height,
                sigma: INIT_HEIGHT_SIGMA,
            })
        });
        // With a magnetometer heading, yaw is known to the configured σ:
        // left free, two responders and small lever arms determine it so
        // poorly (σ ~ 1 rad) that unknown range biases move the start by
        // far more than their linearised effect, and the filter starts
        // inconsistent. An AHRS's heading (the kinematic model) stays free:
        // before take-off it can be tenths of a radian off (seen on the
        // paper's logs), enough to pull the start into the mirror image of
        // two distant responders.
        let priors = Priors {
            height,
            yaw_sigma: heading_known.then_some(self.config.initial.yaw_sigma),
        };
        let Some(start) = multilaterate(&ranges, &q_ref, &priors) else {
            return;
        };
        // Outliers (and responders all to one side) can make a consistent
        // start of a poorly determined position, metres off: a start must
        // pin the position down.
        let poorly_determined = (0..3).any(|k| start.covariance[(k, k)] > TDOA_START_MAX_VARIANCE);
        if start.rms_residual > INIT_MAX_RMS
            || start.inlier_fraction < INIT_MIN_INLIERS
            || poorly_determined
        {
            return;
        }
        self.start(t, &start, q_ref);
    }

    fn tdoa_geometry(
        &self,
        t: f64,
        requester: usize,
        responder_a: usize,
        responder_b: usize,
    ) -> Option<TdoaGeometry> {
        let pair_a = self.rig.pair(requester, responder_a)?;
        let pair_b = self.rig.pair(requester, responder_b)?;
        Some(TdoaGeometry {
            a_i_b: self.rig.requesters_b[requester],
            a_a_t: self.rig.responders_t[responder_a],
            a_b_t: self.rig.responders_t[responder_b],
            q_wt: self.target.at(t, self.settings.target_extrapolate),
            offset: self.rig.range_offset(pair_b) - self.rig.range_offset(pair_a),
            bias_slots: (self.settings.estimate_tdoa_offsets || self.settings.estimate_range_bias)
                .then_some((pair_a, pair_b)),
        })
    }

    fn fuse_tdoa(
        &mut self,
        t: f64,
        requester: usize,
        responder_a: usize,
        responder_b: usize,
        diff: f64,
    ) -> Outcome {
        if responder_a == responder_b || !diff.is_finite() || diff.abs() > MAX_RANGE {
            return Outcome::Invalid;
        }
        let Some(geometry) = self.tdoa_geometry(t, requester, responder_a, responder_b) else {
            return Outcome::Invalid;
        };
        if !self.initialized {
            self.collect_tdoa_for_start(t, geometry, diff);
            return Outcome::Skipped;
        }
        self.predict_to(t);
        if geometry.bias_slots.is_some()
            && !self.tdoa_offsets_active
            && !self.settings.estimate_range_bias
        {
            // The offsets become states with their prior at the first
            // difference; they are held (consider states) until the MAV has
            // moved, as the range biases are.
            self.tdoa_offsets_active = true;
            let sigma = self.config.initial.range_bias_sigma;
            for k in 0..self.rig.pair_count() {
                let i = idx::RANGE_BIAS + k;
                if self.ekf.p[(i, i)] == 0.0 {
                    self.ekf.p[(i, i)] = sigma * sigma;
                }
            }
            self.ekf.active_dim = self.active_dim();
            if self.bias_hold_from.is_none() && !self.carried_offsets {
                self.bias_hold_from = Some(self.ekf.x.p_tb_w);
            }
        }
        let outcome = match tdoa::innovation(&self.ekf.x, &geometry, diff) {
            Some((nu, h)) => {
                let sigma = self.config.noise.tdoa;
                let r = SMatrix::<f64, 1, 1>::new(sigma * sigma);
                let gate = self.settings.gate_1d[Sensor::Tdoa.index()];
                let held = self.held_biases();
                self.ekf
                    .update_considering(&nu, &h, &r, gate, self.settings.tdoa_loss, held)
            }
            None => Outcome::Invalid,
        };
        self.count_for_restart(outcome);
        outcome
    }

    /// The bias slots held as consider states (the MAV has not yet moved
    /// [`BIAS_LEARNING_TRAVEL`] from its start), or an empty range.
    fn held_biases(&mut self) -> std::ops::Range<usize> {
        match self.bias_hold_from {
            Some(from) if (self.ekf.x.p_tb_w - from).norm() < BIAS_LEARNING_TRAVEL => {
                idx::RANGE_BIAS..idx::RANGE_BIAS + self.rig.pair_count()
            }
            _ => {
                self.bias_hold_from = None;
                0..0
            }
        }
    }

    /// Counts a UWB outcome towards a restart ([`FilterSettings::restart_after`]).
    fn count_for_restart(&mut self, outcome: Outcome) {
        if matches!(outcome, Outcome::Fused(_) | Outcome::Gated(_)) {
            let gated = matches!(outcome, Outcome::Gated(_));
            self.uwb_gated_history = (self.uwb_gated_history << 1) | u64::from(gated);
            let limit = self.settings.restart_after;
            if limit > 0 && self.uwb_gated_history.count_ones() >= limit {
                self.restart();
            }
        }
    }

    fn collect_tdoa_for_start(&mut self, t: f64, geometry: TdoaGeometry, diff: f64) {
        let keep_from = self
            .tdoa_burst
            .iter()
            .position(|(tb, _)| *tb >= t - INIT_WINDOW)
            .unwrap_or(self.tdoa_burst.len());
        let mut drop = keep_from;
        if self.tdoa_burst.len() - drop >= TDOA_BURST_CAPACITY {
            drop += 1;
        }
        self.tdoa_burst.drain(..drop);
        self.tdoa_burst.push((t, BurstTdoa { geometry, diff }));
        let span = t - self.tdoa_burst[0].0;
        if span < 0.8 * INIT_WINDOW {
            return;
        }
        let burst: Vec<BurstTdoa> = self.tdoa_burst.iter().map(|(_, b)| *b).collect();
        let mut pairs: Vec<(usize, usize)> = Vec::new();
        for b in &burst {
            let key = (
                self.rig
                    .responders_t
                    .iter()
                    .position(|a| *a == b.geometry.a_a_t)
                    .unwrap_or(0),
                self.rig
                    .responders_t
                    .iter()
                    .position(|a| *a == b.geometry.a_b_t)
                    .unwrap_or(0),
            );
            if !pairs.contains(&key) {
                pairs.push(key);
            }
        }
        if pairs.len() < TDOA_START_PAIRS {
            return;
        }
        // Time differences from one antenna near the body origin say nothing
        // of the heading: the start's yaw is the reference's (the
        // magnetometer's, else zero), uncertain by `initial.yaw_sigma`, as
        // for a range start whose lever arms do not determine it.
        let (q_ref, _) = self.reference_attitude_and_heading(t - INIT_WINDOW);
        let height = self.latest_rangefinder.and_then(|(t_rf, l)| {
            let cos_tilt = q_ref.to_rotation_matrix().matrix()[(2, 2)];
            (t - t_rf < INIT_WINDOW && cos_tilt > 0.5).then_some(HeightPrior {
                z: l * cos_tilt - self.rig.target_height,
                sigma: INIT_HEIGHT_SIGMA,
            })
        });
        let Some(start) = multilaterate_tdoa(&burst, &q_ref, height) else {
            return;
        };
        if start.rms_residual > INIT_MAX_RMS || start.inlier_fraction < INIT_MIN_INLIERS {
            return;
        }
        self.start(t, &start, q_ref);
    }

    fn start(&mut self, t: f64, start: &crate::init::Start, q_ref: UnitQuaternion<f64>) {
        let mut x = NominalState {
            q_wb: yaw_rotation(start.yaw) * q_ref,
            p_tb_w: start.p_tb_w,
            ..NominalState::default()
        };
        let s = &self.config.initial;
        let mut p = ErrCov::zeros();
        let set = |p: &mut ErrCov, i: usize, sigma: f64| p[(i, i)] = sigma * sigma;
        set(&mut p, idx::ATT, s.attitude_sigma);
        set(&mut p, idx::ATT + 1, s.attitude_sigma);
        set(&mut p, idx::ATT + 2, s.yaw_sigma);
        // Position and yaw as certain as the burst made them (inflated for
        // the motion during the burst), never more uncertain than the
        // configured start.
        let mut inflated = start.covariance * START_COVARIANCE_INFLATION;
        let (mut position_cap, mut yaw_cap) = (s.position_sigma.powi(2), s.yaw_sigma.powi(2));
        let mut bias_coupling = None;
        if self.settings.estimate_range_bias {
            // Unknown per-pair biases moved the start by A Δ: its error is
            // −A Δ, correlated with the bias states (Cov = −A Σ_Δ), and its
            // variance grows by A Σ_Δ Aᵀ.
            let a = start.bias_sensitivity;
            let var_bias = s.range_bias_sigma.powi(2);
            inflated += a * a.transpose() * var_bias;
            bias_coupling = Some(-a * var_bias);
            position_cap = START_UNBOUNDED_VARIANCE;
            yaw_cap = std::f64::consts::PI.powi(2);
        }
        for k in 0..3 {
            let floor = START_POSITION_SIGMA_FLOOR.powi(2);
            let var = inflated[(k, k)].clamp(floor, position_cap.max(floor));
            p[(idx::POS + k, idx::POS + k)] = var;
        }
        let yaw_floor = START_YAW_SIGMA_FLOOR.powi(2);
        let yaw_var = inflated[(3, 3)].clamp(yaw_floor, yaw_cap.max(yaw_floor));
        p[(idx::ATT + 2, idx::ATT + 2)] = yaw_var;
        for k in 0..3 {
            set(&mut p, idx::VEL + k, s.velocity_sigma);
            if self.settings.motion_model == MotionModel::Inertial {
                set(&mut p, idx::GYRO_BIAS + k, s.gyro_bias_sigma);
                set(&mut p, idx::ACCEL_BIAS + k, s.accel_bias_sigma);
            }
            if self.settings.estimate_target_velocity {
                set(&mut p, idx::TARGET_VEL + k, s.target_velocity_sigma);
            }
        }
        if self.settings.estimate_range_bias {
            for k in 0..self.rig.pair_count() {
                set(&mut p, idx::RANGE_BIAS + k, s.range_bias_sigma);
            }
        }
        if let Some(coupling) = bias_coupling {
            // Rows: p_x, p_y, p_z, yaw of the start; columns: bias slots.
            let rows = [idx::POS, idx::POS + 1, idx::POS + 2, idx::ATT + 2];
            for (r, &i) in rows.iter().enumerate() {
                for k in 0..self.rig.pair_count() {
                    let j = idx::RANGE_BIAS + k;
                    p[(i, j)] = coupling[(r, k)];
                    p[(j, i)] = coupling[(r, k)];
                }
            }
            // And the (p, yaw) block itself, off-diagonals included.
            for (r, &i) in rows.iter().enumerate() {
                for (c, &j) in rows.iter().enumerate() {
                    if r != c {
                        p[(i, j)] = inflated[(r, c)];
                    }
                }
            }
        }
        if self.settings.motion_model == MotionModel::Kinematic && self.latest_attitude.is_some() {
            // q_ahrs = Rz(ψ_off) q_wb and q_wb = Rz(yaw) q_ahrs give ψ_off = −yaw.
            x.yaw_offset = -start.yaw;
            set(&mut p, idx::YAW_OFFSET, s.yaw_sigma);
            self.yaw_offset_active = true;
        }
        // Biases learned before a restart stay learned; fresh ones are held
        // until the MAV has moved.
        self.bias_hold_from =
            (self.settings.estimate_range_bias && self.carried.is_none()).then_some(start.p_tb_w);
        self.carried_offsets = self.carried.is_some() && self.tdoa_offsets_active;
        if !self.carried_offsets {
            self.tdoa_offsets_active = false;
        }
        if let Some(previous) = self.carried.take() {
            x.b_g = previous.x.b_g;
            x.b_a = previous.x.b_a;
            x.b0 = previous.x.b0;
            x.range_bias = previous.x.range_bias;
            let slow = [
                idx::GYRO_BIAS..idx::BARO_OFFSET + 1,
                idx::RANGE_BIAS..crate::state::ERR_DIM,
            ];
            for range in slow {
                for k in range {
                    p[(k, k)] = previous.p[(k, k)];
                }
            }
        }
        self.ekf = Ekf::new(x, p);
        self.ekf.active_dim = self.active_dim();
        self.t_state = t;
        self.initialized = true;
        self.starts += 1;
        self.transition = ErrCov::identity();
        self.burst_len = 0;
        if let Some((_, gyro_b, accel_b)) = self.last_imu {
            self.last_imu = Some((t, gyro_b, accel_b));
        }
    }
}

/// The estimate row of a filter at time `t`.
pub fn estimate_row(t: f64, ekf: &Ekf) -> EstimateRow {
    let x = &ekf.x;
    let p = &ekf.p;
    let (pi, vi) = (idx::POS, idx::VEL);
    [
        t,
        x.p_tb_w.x,
        x.p_tb_w.y,
        x.p_tb_w.z,
        x.v_tb_w.x,
        x.v_tb_w.y,
        x.v_tb_w.z,
        x.q_wb.w,
        x.q_wb.i,
        x.q_wb.j,
        x.q_wb.k,
        p[(pi, pi)],
        p[(pi + 1, pi + 1)],
        p[(pi + 2, pi + 2)],
        p[(vi, vi)],
        p[(vi + 1, vi + 1)],
        p[(vi + 2, vi + 2)],
        p[(pi, pi + 1)],
        p[(pi, pi + 2)],
        p[(pi + 1, pi + 2)],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn target_attitude_is_held_or_extrapolated() {
        let yaw = |a: f64| yaw_rotation(a);
        let mut target = TargetAttitude {
            latest: None,
            previous: None,
        };
        assert_eq!(target.at(1.0, true), UnitQuaternion::identity());
        target.latest = Some((0.0, yaw(0.0)));
        target.previous = None;
        assert!(target.at(0.05, true).angle_to(&yaw(0.0)) < 1e-12);
        // Turning at 0.5 rad/s: messages at 0 and 0.1 s.
        target.previous = target.latest;
        target.latest = Some((0.1, yaw(0.05)));
        assert!(target.at(0.15, false).angle_to(&yaw(0.05)) < 1e-12, "held");
        assert!(
            target.at(0.15, true).angle_to(&yaw(0.075)) < 1e-12,
            "extrapolated"
        );
        // Never further than the limit past the last message.
        let far = target.at(10.0, true);
        assert!(far.angle_to(&yaw(0.05 + 0.5 * TARGET_EXTRAPOLATION_LIMIT)) < 1e-12);
    }
}
