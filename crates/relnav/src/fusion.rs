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

use crate::adapt::{self, BiasMode, Learned, NoiseAdapter};
use crate::config::{Config, ConfigError, FlowModel, MotionModel, RobustKind};
use crate::event::{Event, Measurement, Sensor};
use crate::filter::{Ekf, Outcome, RobustLoss};
use crate::gating::chi2_threshold;
use crate::init::{
    multilaterate_all, multilaterate_tdoa, BurstRange, BurstTdoa, HeightPrior, Priors,
    BURST_CAPACITY, MAX_STARTS,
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

/// Column names of an estimate row (the log format's estimate file).
pub const ESTIMATE_COLUMNS: [&str; 22] = [
    "t", "px", "py", "pz", "vx", "vy", "vz", "qw", "qx", "qy", "qz", "var_px", "var_py", "var_pz",
    "var_vx", "var_vy", "var_vz", "cov_pxpy", "cov_pxpz", "cov_pypz", "hpl", "vpl",
];

/// One estimate: see [`ESTIMATE_COLUMNS`]; `p_tb_w` (m), `v_tb_w` (m/s),
/// `q_wb` (w-first), position and velocity covariance terms, then the
/// horizontal and vertical protection levels (m) at [`INTEGRITY_RISK`]
/// together.
pub type EstimateRow = [f64; ESTIMATE_COLUMNS.len()];

/// Probability, per row, that the position error exceeds a protection level
/// (horizontal or vertical) while the covariance is right; allocated half
/// to each direction.
pub const INTEGRITY_RISK: f64 = 1.0e-3;
/// `√(−2 ln (INTEGRITY_RISK / 2))`: a 2D Gaussian error leaves the circle of
/// this many σ of its largest axis with probability at most
/// `INTEGRITY_RISK / 2`.
pub const HPL_SIGMAS: f64 = 3.898_949_207_040_81;
/// `Φ⁻¹(1 − INTEGRITY_RISK / 4)`: a 1D Gaussian error exceeds this many σ
/// in magnitude with probability `INTEGRITY_RISK / 2`.
pub const VPL_SIGMAS: f64 = 3.480_756_404_346_242;

/// A hypothesis of the bank whose likelihood falls this far (natural log)
/// below the best's is decided against...
pub const PRUNE_LOG_RATIO: f64 = 13.8;
/// ... once it has stayed that far below for this long, s: a window of
/// evidence, not one unlucky measurement.
pub const PRUNE_HOLD: f64 = 1.0;
/// Smallest weight of a live hypothesis in the output mixture,
/// `4 / HPL_SIGMAS²`: after normalisation the weaker of two far-apart
/// hypotheses keeps `w = 1 / (1 + HPL_SIGMAS² / 4)`, at which the
/// moment-matched mean and covariance hold its mean at `√((1 − w) / w) =
/// HPL_SIGMAS / 2` σ: half the protection level, the other half left for
/// its own error. Likelihood ratios decide the pruning; until they do, no
/// live hypothesis is left outside the output.
const MIXTURE_WEIGHT_FLOOR: f64 = 4.0 / (HPL_SIGMAS * HPL_SIGMAS);
/// Two hypotheses whose positions are closer than this are one, m.
const MERGE_DISTANCE: f64 = 0.1;
/// Span of one window of the fault monitor, s.
pub const MONITOR_WINDOW: f64 = 2.0;
/// False-alarm probability of the fault monitor's χ² test per window.
pub const MONITOR_FALSE_ALARM: f64 = 1.0e-3;
/// A window holding fewer degrees of freedom than this is not tested.
const MONITOR_MIN_DOF: f64 = 10.0;
/// The monitor inflates the covariance at most this many times per alarm;
/// a window whose innovations are larger still (relative to their
/// covariance) says the state is lost, not mis-weighted: the filter restarts.
pub const MONITOR_MAX_INFLATION: f64 = 100.0;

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

/// What the start's hypothesis bank and the fault monitor did in a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct IntegrityCounters {
    /// Starts (and restarts) that found more than one well-supported
    /// position and ran a bank of hypotheses.
    pub ambiguous_starts: u64,
    /// Hypotheses dropped because the evidence decided against them (or
    /// their ranges kept failing the gate, or they merged with another).
    pub hypotheses_pruned: u64,
    /// Windows whose innovations failed the monitor's χ² test.
    pub monitor_alarms: u64,
    /// Covariance inflations made by the monitor.
    pub monitor_inflations: u64,
    /// Restarts ordered by the monitor.
    pub monitor_restarts: u64,
}

/// One hypothesis of the Gaussian-sum bank: every part of the engine's
/// state that the fusion changes per filter. The engine's own fields hold
/// the primary hypothesis; an alternative is swapped in to fuse an event
/// with the same code.
///
/// The smoother's record ([`Engine::transition`], [`Engine::last_prior`])
/// is the primary's alone: alternatives are fused with recording off, and
/// every swap or prune of the bank starts a new smoother segment
/// ([`Engine::starts`]), since the filter the estimate comes from changes
/// there and the RTS recursion must not cross that.
#[derive(Clone, Debug)]
struct Hypothesis {
    ekf: Ekf,
    t_state: f64,
    baro_started: bool,
    yaw_offset_active: bool,
    tdoa_offsets_active: bool,
    carried_offsets: bool,
    bias_hold_from: Option<Vector3<f64>>,
    uwb_gated_history: u64,
    /// Since when its likelihood has been [`PRUNE_LOG_RATIO`] below the best's.
    weak_since: Option<f64>,
    failed: bool,
}

/// The fault monitor's running window: sums of the normalised innovations
/// squared of every fused measurement and of their degrees of freedom.
#[derive(Clone, Copy, Debug)]
struct Monitor {
    from: f64,
    nis: f64,
    dof: f64,
}

impl Default for Monitor {
    fn default() -> Self {
        Self {
            from: f64::NAN,
            nis: 0.0,
            dof: 0.0,
        }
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
    /// Time-correlated range errors `(σ, τ)` per pair, when modelled.
    range_markov: Option<(f64, f64)>,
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
    /// The alternatives to the primary hypothesis (empty unless the start
    /// was ambiguous; capacity reserved when the engine is built).
    bank: Vec<Hypothesis>,
    /// Since when the primary has been decisively weaker than the best.
    primary_weak_since: Option<f64>,
    /// An alternative is swapped in and being fused.
    running_alternative: bool,
    /// The alternative being fused has failed (a restart it asked for).
    alternative_failed: bool,
    monitor: Monitor,
    integrity: IntegrityCounters,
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
    /// The learned noise scales of every sensor (`adapt`).
    noise: NoiseAdapter,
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
            estimate_range_bias: config.range_biases_estimated(),
            range_markov: (n.uwb_range_correlated > 0.0)
                .then_some((n.uwb_range_correlated, n.uwb_range_correlation_time)),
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
        let noise = NoiseAdapter::new(
            config.filter.estimate_noise,
            config.noise.uwb_range_correlated > 0.0,
        );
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
            bank: Vec::with_capacity(MAX_STARTS),
            primary_weak_since: None,
            running_alternative: false,
            alternative_failed: false,
            monitor: Monitor::default(),
            integrity: IntegrityCounters::default(),
            tdoa_burst: Vec::with_capacity(TDOA_BURST_CAPACITY),
            tdoa_offsets_active: false,
            carried_offsets: false,
            transition: ErrCov::identity(),
            starts: 0,
            noise,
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

    /// What the hypothesis bank and the fault monitor did.
    pub fn integrity(&self) -> &IntegrityCounters {
        &self.integrity
    }

    /// How many hypotheses are live: 1 once the start is decided (0 before
    /// the start).
    pub fn hypotheses(&self) -> usize {
        if self.initialized {
            1 + self.bank.len()
        } else {
            0
        }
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
    /// restart), plus every swap or prune of the hypothesis bank (the
    /// filter the estimate comes from changes there): a smoother must not
    /// smooth across a start.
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

    /// The current estimate row, or `None` before initialisation: while
    /// the start is ambiguous, of the bank's moment-matched mixture.
    pub fn estimate(&self) -> Option<EstimateRow> {
        self.initialized.then(|| {
            if self.bank.is_empty() {
                estimate_row(self.t_state, &self.ekf)
            } else {
                estimate_row(self.t_state, &self.mixture())
            }
        })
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
        if self.initialized && !self.bank.is_empty() {
            self.fuse_alternatives(&event);
        }
        let outcome = self.dispatch(&event);
        if self.initialized && !self.filter_is_sane() {
            // The last resort behind every input check: a state or
            // covariance that is no longer finite is thrown away and the
            // filter restarts from the next burst of ranges (or the bank's
            // next hypothesis takes over).
            if self.bank.is_empty() {
                self.restart();
                self.carried = None;
            } else {
                self.reject_primary();
            }
        }
        if self.initialized {
            if let Outcome::Fused(nis) = outcome {
                self.monitor_add(sensor, nis);
            }
            if !self.bank.is_empty() {
                self.review_bank();
            }
        }
        let counter = self.counters.get_mut(sensor);
        match outcome {
            Outcome::Fused(_) => counter.fused += 1,
            Outcome::Gated(_) => counter.gated += 1,
            Outcome::Invalid => counter.invalid += 1,
            Outcome::Skipped => counter.skipped += 1,
        }
        if self.initialized && self.record_priors && !self.bank.is_empty() {
            // The hypotheses' priors have no one Gaussian the mixture came
            // from: a smoother sees the step as carrying no update.
            self.last_prior = Some((self.t_state, self.mixture()));
        }
        if self.initialized && matches!(outcome, Outcome::Fused(_) | Outcome::Gated(_)) {
            if self.bank.is_empty() {
                observer(self.t_state, &self.ekf);
            } else {
                observer(self.t_state, &self.mixture());
            }
        }
    }

    /// Exchanges the primary hypothesis (the engine's own fields) with `h`.
    fn swap_hypothesis(&mut self, h: &mut Hypothesis) {
        std::mem::swap(&mut self.ekf, &mut h.ekf);
        std::mem::swap(&mut self.t_state, &mut h.t_state);
        std::mem::swap(&mut self.baro_started, &mut h.baro_started);
        std::mem::swap(&mut self.yaw_offset_active, &mut h.yaw_offset_active);
        std::mem::swap(&mut self.tdoa_offsets_active, &mut h.tdoa_offsets_active);
        std::mem::swap(&mut self.carried_offsets, &mut h.carried_offsets);
        std::mem::swap(&mut self.bias_hold_from, &mut h.bias_hold_from);
        std::mem::swap(&mut self.uwb_gated_history, &mut h.uwb_gated_history);
        std::mem::swap(&mut self.primary_weak_since, &mut h.weak_since);
    }

    /// Fuses `event` into every alternative of the bank with the primary's
    /// code: each is swapped in, the event dispatched, and swapped out,
    /// with the inputs every hypothesis shares (the latest IMU sample,
    /// target attitude, rangefinder, magnetometer and AHRS readings) put
    /// back as they were, so the primary then sees the event as if it were
    /// alone.
    fn fuse_alternatives(&mut self, event: &Event) {
        let shared = (
            self.target,
            self.last_imu,
            self.latest_rangefinder,
            self.latest_mag,
            self.latest_attitude,
        );
        let mut bank = std::mem::take(&mut self.bank);
        self.running_alternative = true;
        // The smoother's record is the primary's: the alternatives'
        // predictions must not multiply into its transition or prior.
        let record_priors = std::mem::replace(&mut self.record_priors, false);
        for h in bank.iter_mut() {
            self.swap_hypothesis(h);
            self.alternative_failed = false;
            self.dispatch(event);
            let failed = self.alternative_failed || !self.filter_is_sane();
            self.swap_hypothesis(h);
            h.failed = failed;
            (
                self.target,
                self.last_imu,
                self.latest_rangefinder,
                self.latest_mag,
                self.latest_attitude,
            ) = shared;
        }
        self.running_alternative = false;
        self.record_priors = record_priors;
        let before = bank.len();
        bank.retain(|h| !h.failed);
        self.integrity.hypotheses_pruned += (before - bank.len()) as u64;
        if bank.len() != before {
            self.new_segment();
        }
        self.bank = bank;
    }

    /// Starts a new smoother segment: a (re)start, or the bank swapped or
    /// pruned a hypothesis, so the estimate's filter is not the
    /// continuation of the one before and the recorded transition restarts.
    fn new_segment(&mut self) {
        self.starts += 1;
        self.transition = ErrCov::identity();
    }

    /// Drops the primary hypothesis; the most likely alternative takes its
    /// place.
    fn reject_primary(&mut self) {
        let Some(k) = (0..self.bank.len()).max_by(|&a, &b| {
            let (la, lb) = (
                self.bank[a].ekf.log_likelihood,
                self.bank[b].ekf.log_likelihood,
            );
            la.total_cmp(&lb)
        }) else {
            return;
        };
        let mut h = self.bank.swap_remove(k);
        self.swap_hypothesis(&mut h);
        self.integrity.hypotheses_pruned += 1;
        self.new_segment();
    }

    /// Prunes the hypotheses the evidence has decided against (their
    /// likelihood [`PRUNE_LOG_RATIO`] below the best's for [`PRUNE_HOLD`]),
    /// and those that have converged onto a more likely one.
    fn review_bank(&mut self) {
        let t = self.t_state;
        let best = self
            .bank
            .iter()
            .map(|h| h.ekf.log_likelihood)
            .fold(self.ekf.log_likelihood, f64::max);
        let decided = |weak_since: &mut Option<f64>, ll: f64| {
            if best - ll > PRUNE_LOG_RATIO {
                let since = *weak_since.get_or_insert(t);
                t - since >= PRUNE_HOLD
            } else {
                *weak_since = None;
                false
            }
        };
        for h in self.bank.iter_mut() {
            h.failed = decided(&mut h.weak_since, h.ekf.log_likelihood);
        }
        // One place, two filters: keep the more likely.
        for a in 0..self.bank.len() {
            let near_primary =
                (self.bank[a].ekf.x.p_tb_w - self.ekf.x.p_tb_w).norm() < MERGE_DISTANCE;
            if near_primary && self.bank[a].ekf.log_likelihood <= self.ekf.log_likelihood {
                self.bank[a].failed = true;
            }
            for b in 0..self.bank.len() {
                let (ha, hb) = (&self.bank[a], &self.bank[b]);
                if a != b
                    && !hb.failed
                    && (ha.ekf.x.p_tb_w - hb.ekf.x.p_tb_w).norm() < MERGE_DISTANCE
                    && (ha.ekf.log_likelihood, a) < (hb.ekf.log_likelihood, b)
                {
                    self.bank[a].failed = true;
                }
            }
        }
        let before = self.bank.len();
        self.bank.retain(|h| !h.failed);
        self.integrity.hypotheses_pruned += (before - self.bank.len()) as u64;
        if self.bank.len() != before {
            self.new_segment();
        }
        let mut weak_since = self.primary_weak_since;
        let primary_decided = decided(&mut weak_since, self.ekf.log_likelihood);
        self.primary_weak_since = weak_since;
        let primary_merged = self.bank.iter().any(|h| {
            (h.ekf.x.p_tb_w - self.ekf.x.p_tb_w).norm() < MERGE_DISTANCE
                && h.ekf.log_likelihood > self.ekf.log_likelihood
        });
        if primary_decided || primary_merged {
            self.reject_primary();
        }
    }

    /// The bank's Gaussian sum collapsed to one Gaussian with the same mean
    /// and covariance (moment matching), the weights normalised from the
    /// hypotheses' likelihoods; the error states measured from the primary.
    fn mixture(&self) -> Ekf {
        let best = self
            .bank
            .iter()
            .map(|h| h.ekf.log_likelihood)
            .fold(self.ekf.log_likelihood, f64::max);
        let members = std::iter::once(&self.ekf).chain(self.bank.iter().map(|h| &h.ekf));
        let mut weights = [0.0f64; MAX_STARTS + 1];
        let mut deltas = [crate::state::ErrVec::zeros(); MAX_STARTS + 1];
        let mut total = 0.0;
        let mut dim = 0;
        for (k, ekf) in members.clone().enumerate().take(MAX_STARTS + 1) {
            weights[k] = (ekf.log_likelihood - best).exp();
            total += weights[k];
            deltas[k] = crate::smoother::difference(&ekf.x, &self.ekf.x);
            dim = dim.max(ekf.active_dim);
        }
        let count = (1 + self.bank.len()).min(MAX_STARTS + 1);
        // A live hypothesis is not yet decided against: its weight is kept
        // at a floor that keeps its mean inside the output's protection
        // level (and 99.9% ellipsoid), so the output never picks one.
        let mut floored = 0.0;
        for w in weights.iter_mut().take(count) {
            *w = (*w / total).max(MIXTURE_WEIGHT_FLOOR);
            floored += *w;
        }
        let mut mean = crate::state::ErrVec::zeros();
        for k in 0..count {
            weights[k] /= floored;
            mean += deltas[k] * weights[k];
        }
        let mut p = ErrCov::zeros();
        for (k, ekf) in members.enumerate().take(count) {
            let d = deltas[k] - mean;
            p += (ekf.p + d * d.transpose()) * weights[k];
        }
        let mut x = self.ekf.x.clone();
        x.inject(&mean);
        let mut out = Ekf::new(x, p);
        out.active_dim = dim;
        out.log_likelihood = best;
        out
    }

    /// Adds a fused measurement's normalised innovation squared to the
    /// monitor's window; at the window's end, tests the window's sum
    /// against the χ² quantile of its degrees of freedom at
    /// [`MONITOR_FALSE_ALARM`]. On an alarm the covariance is inflated by
    /// the window's ratio of the sum to its degrees of freedom (the factor
    /// that would have made it consistent); a ratio beyond
    /// [`MONITOR_MAX_INFLATION`] restarts the filter instead.
    fn monitor_add(&mut self, sensor: Sensor, nis: f64) {
        let dof = match sensor {
            Sensor::Uwb | Sensor::Tdoa | Sensor::Rangefinder | Sensor::Baro => 1.0,
            Sensor::Flow => match self.settings.flow_model {
                FlowModel::Full => 2.0,
                FlowModel::Augmented => 3.0,
            },
            Sensor::Mag | Sensor::Attitude => 3.0,
            _ => return,
        };
        let t = self.t_state;
        if !(self.monitor.from.is_finite() && t >= self.monitor.from) {
            self.monitor = Monitor {
                from: t,
                ..Monitor::default()
            };
        }
        self.monitor.nis += nis;
        self.monitor.dof += dof;
        if t - self.monitor.from < MONITOR_WINDOW {
            return;
        }
        let (sum, dof) = (self.monitor.nis, self.monitor.dof);
        if dof >= MONITOR_MIN_DOF
            && sum > chi2_threshold(dof.round() as usize, 1.0 - MONITOR_FALSE_ALARM)
        {
            self.integrity.monitor_alarms += 1;
            let factor = sum / dof;
            if factor > MONITOR_MAX_INFLATION && self.bank.is_empty() {
                self.integrity.monitor_restarts += 1;
                self.restart();
                self.monitor = Monitor::default();
                return;
            }
            let factor = factor.min(MONITOR_MAX_INFLATION);
            let dim = self.ekf.active_dim;
            for r in 0..dim {
                for c in 0..dim {
                    self.ekf.p[(r, c)] *= factor;
                }
            }
            self.integrity.monitor_inflations += 1;
        }
        self.monitor = Monitor {
            from: t,
            ..Monitor::default()
        };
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
        if self.uses_pair_slots() || self.tdoa_offsets_active {
            idx::RANGE_BIAS + self.rig.pair_count()
        } else if self.yaw_offset_active {
            idx::YAW_OFFSET + 1
        } else if self.settings.estimate_target_velocity {
            idx::TARGET_VEL + 3
        } else {
            idx::BARO_OFFSET + 1
        }
    }

    /// The per-pair slots hold something: learned biases, or the
    /// time-correlated range errors.
    fn uses_pair_slots(&self) -> bool {
        self.settings.estimate_range_bias || self.settings.range_markov.is_some()
    }

    /// The time-correlated range errors `(σ, τ)` when the pair slots hold
    /// them as Gauss–Markov consider states (`noise.uwb_range_correlated`
    /// without `filter.estimate_range_bias`); `None` otherwise.
    pub fn range_markov_considered(&self) -> Option<(f64, f64)> {
        self.settings
            .range_markov
            .filter(|_| !self.settings.estimate_range_bias)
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
            // A learned bias also carries the correlated error: the
            // Gauss–Markov process's short-lag growth 2σ²/τ.
            range_bias: if self.settings.estimate_range_bias {
                let markov = self
                    .settings
                    .range_markov
                    .map_or(0.0, |(sigma, tau)| 2.0 * sigma * sigma / tau);
                (n.range_bias_rw * n.range_bias_rw + markov).sqrt()
            } else if self.tdoa_offsets_active {
                n.range_bias_rw
            } else {
                0.0
            },
            range_bias_slots: if self.uses_pair_slots() || self.tdoa_offsets_active {
                self.rig.pair_count()
            } else {
                0
            },
            range_markov: self.range_markov_considered(),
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
                                self.adapted_update(Sensor::Flow, &nu, &h, &r, gate)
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
                                self.adapted_update(Sensor::Flow, &nu, &h, &r, gate)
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
                        let gate = self.settings.gate_1d[Sensor::Rangefinder.index()];
                        self.adapted_update(Sensor::Rangefinder, &nu, &h, &r, gate)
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
                let gate = self.settings.gate_1d[Sensor::Baro.index()];
                self.adapted_update(Sensor::Baro, &nu, &h, &r, gate)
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
                        let gate = self.settings.gate_3d[Sensor::Mag.index()];
                        self.adapted_update(Sensor::Mag, &nu, &h, &r, gate)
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
                let gate = self.settings.gate_3d[Sensor::Attitude.index()];
                self.adapted_update(Sensor::Attitude, &nu, &h, &r, gate)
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
            bias_slot: self.uses_pair_slots().then_some(pair),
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
                let r = SMatrix::<f64, 1, 1>::new(sigma * sigma);
                let mut extra = SMatrix::<f64, 1, 1>::zeros();
                if let Some((excess, variance)) =
                    uwb_range::second_order(&self.ekf.x, &geometry, &self.ekf.p)
                {
                    nu[0] -= excess;
                    extra[(0, 0)] = variance;
                }
                let gate = self.settings.gate_1d[Sensor::Uwb.index()];
                let held = self.held_biases();
                let learn = self.learning_noise();
                let loss = self.settings.uwb_loss;
                adapt::update(
                    &mut self.ekf,
                    &mut self.noise,
                    learn,
                    Sensor::Uwb,
                    &nu,
                    &h,
                    &r,
                    &extra,
                    gate,
                    loss,
                    held,
                )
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
        if self.running_alternative {
            // An alternative of the bank asks to restart: it is dropped.
            self.alternative_failed = true;
            return;
        }
        self.bank.clear();
        self.primary_weak_since = None;
        self.monitor = Monitor::default();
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
        let starts = multilaterate_all(&ranges, &q_ref, &priors);
        let Some(best) = starts.first() else {
            return;
        };
        if best.rms_residual > INIT_MAX_RMS || best.inlier_fraction < INIT_MIN_INLIERS {
            return;
        }
        // Every other well-supported minimum becomes a hypothesis of the
        // bank, started exactly as the best is (each from the same carried
        // biases), then swapped out; the best starts last, as the primary.
        let carried = self.carried.clone();
        let (baro_started, yaw_offset_active) = (self.baro_started, self.yaw_offset_active);
        let (tdoa_offsets_active, carried_offsets) =
            (self.tdoa_offsets_active, self.carried_offsets);
        self.bank.clear();
        for alternative in starts.iter().skip(1).take(MAX_STARTS - 1) {
            if alternative.rms_residual > INIT_MAX_RMS
                || alternative.inlier_fraction < INIT_MIN_INLIERS
            {
                continue;
            }
            self.carried = carried.clone();
            self.start(t, alternative, q_ref);
            let mut h = Hypothesis {
                ekf: Ekf::new(NominalState::default(), ErrCov::zeros()),
                t_state: t,
                baro_started,
                yaw_offset_active,
                tdoa_offsets_active,
                carried_offsets,
                bias_hold_from: None,
                uwb_gated_history: 0,
                weak_since: None,
                failed: false,
            };
            self.swap_hypothesis(&mut h);
            self.bank.push(h);
        }
        if !self.bank.is_empty() {
            self.integrity.ambiguous_starts += 1;
        }
        self.carried = carried;
        self.start(t, best, q_ref);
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
            bias_slots: (self.settings.estimate_tdoa_offsets || self.tdoa_uses_range_biases())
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
                let learn = self.learning_noise();
                let loss = self.settings.tdoa_loss;
                adapt::update(
                    &mut self.ekf,
                    &mut self.noise,
                    learn,
                    Sensor::Tdoa,
                    &nu,
                    &h,
                    &r,
                    &SMatrix::zeros(),
                    gate,
                    loss,
                    held,
                )
            }
            None => Outcome::Invalid,
        };
        self.count_for_restart(outcome);
        outcome
    }

    /// Time differences take the range-bias slots as their offsets only when
    /// `filter.estimate_range_bias` is set explicitly: the automatic range
    /// biases are the two-way ranges' (TDoA offsets learned on the UTIL
    /// flights made the filter worse, docs/models.md).
    fn tdoa_uses_range_biases(&self) -> bool {
        self.settings.estimate_range_bias && self.config.filter.estimate_range_bias == Some(true)
    }

    /// A measurement update with `sensor`'s learned noise scale
    /// (`adapt::update`), the noise learned from it when
    /// [`Engine::learning_noise`], the held range biases (consider states)
    /// held.
    fn adapted_update<const M: usize>(
        &mut self,
        sensor: Sensor,
        nu: &nalgebra::SVector<f64, M>,
        h: &crate::state::ErrJac<M>,
        r: &SMatrix<f64, M, M>,
        gate: f64,
    ) -> Outcome {
        let learn = self.learning_noise();
        // Biases held until the MAV has moved are held in every update, not
        // only the ranges': another sensor correlated with them through the
        // position must not learn them in a hover either. (The correlated
        // range errors' consider states are the ranges' alone.)
        let held = if self.range_markov_considered().is_some() {
            0..0
        } else {
            self.held_biases()
        };
        adapt::update(
            &mut self.ekf,
            &mut self.noise,
            learn,
            sensor,
            nu,
            h,
            r,
            &SMatrix::zeros(),
            gate,
            RobustLoss::None,
            held,
        )
    }

    /// The noise scales learn from this update: past the start's settling,
    /// with one hypothesis (an ambiguous start's innovations say more about
    /// the hypotheses than about the noise).
    fn learning_noise(&self) -> bool {
        self.bank.is_empty() && !self.running_alternative && self.t_state >= self.noise.frozen_until
    }

    /// What the engine has learned so far: the per-pair range biases (with
    /// their σ) and how they were handled, and every sensor's noise scale.
    pub fn learned(&self) -> Learned {
        let pairs = self.rig.pair_count();
        let ranged = self.counters.get(Sensor::Uwb).fused > 0;
        let bias_mode = if self.settings.estimate_range_bias && ranged {
            if self.bias_hold_from.is_some() {
                BiasMode::Held
            } else {
                BiasMode::Learned
            }
        } else if self.config.range_offsets.is_empty() {
            BiasMode::Off
        } else {
            BiasMode::Calibrated
        };
        let mut biases = [(0.0, 0.0); crate::state::MAX_BIAS_PAIRS];
        if self.settings.estimate_range_bias && ranged {
            for (k, b) in biases.iter_mut().enumerate().take(pairs) {
                let i = idx::RANGE_BIAS + k;
                *b = (self.ekf.x.range_bias[k], self.ekf.p[(i, i)].max(0.0).sqrt());
            }
        }
        let mut noise = [(1.0, 0); Sensor::COUNT];
        for sensor in Sensor::ALL {
            let e = self.noise.estimate(sensor);
            noise[sensor.index()] = (e.scale.sqrt(), e.count);
        }
        Learned {
            bias_mode,
            pairs,
            biases,
            noise_enabled: self.noise.enabled,
            noise,
            target_velocity: self.settings.estimate_target_velocity,
        }
    }

    /// The bias slots held as consider states (the MAV has not yet moved
    /// [`BIAS_LEARNING_TRAVEL`] from its start), or an empty range.
    fn held_biases(&mut self) -> std::ops::Range<usize> {
        match self.bias_hold_from {
            // Correlated range errors are never learned: a consider state
            // keeps their uncertainty in every update.
            _ if self.range_markov_considered().is_some() => {
                idx::RANGE_BIAS..idx::RANGE_BIAS + self.rig.pair_count()
            }
            Some(from) if (self.ekf.x.p_tb_w - from).norm() < BIAS_LEARNING_TRAVEL => {
                idx::RANGE_BIAS..idx::RANGE_BIAS + self.rig.pair_count()
            }
            _ => {
                self.bias_hold_from = None;
                0..0
            }
        }
    }

    /// Counts a UWB outcome (a range or a time difference) towards a
    /// restart ([`FilterSettings::restart_after`]): with too many of the
    /// latest gated the filter restarts; while the start is ambiguous the
    /// primary hypothesis is dropped instead and the most likely
    /// alternative takes over (an alternative being fused that fails so is
    /// dropped itself, see [`Engine::restart`]).
    fn count_for_restart(&mut self, outcome: Outcome) {
        if matches!(outcome, Outcome::Fused(_) | Outcome::Gated(_)) {
            let gated = matches!(outcome, Outcome::Gated(_));
            self.uwb_gated_history = (self.uwb_gated_history << 1) | u64::from(gated);
            let limit = self.settings.restart_after;
            if limit > 0 && self.uwb_gated_history.count_ones() >= limit {
                if self.bank.is_empty() || self.running_alternative {
                    self.restart();
                } else {
                    self.reject_primary();
                }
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
        let markov_var = self
            .settings
            .range_markov
            .map_or(0.0, |(sigma, _)| sigma * sigma);
        let slot_var = if self.settings.estimate_range_bias {
            s.range_bias_sigma.powi(2) + markov_var
        } else {
            markov_var
        };
        if self.settings.estimate_range_bias && start.bias_sensitivity.iter().any(|a| *a != 0.0) {
            // Unknown per-pair biases moved the start by A Δ: its error is
            // −A Δ, correlated with the bias states (Cov = −A Σ_Δ), and its
            // variance grows by A Σ_Δ Aᵀ.
            let a = start.bias_sensitivity;
            inflated += a * a.transpose() * slot_var;
            bias_coupling = Some(-a * slot_var);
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
        if let Some(coupling) = bias_coupling.as_mut() {
            adapt::scale_start_block(&mut inflated, coupling, &p);
        }
        for k in 0..3 {
            set(&mut p, idx::VEL + k, s.velocity_sigma);
            if self.settings.motion_model == MotionModel::Inertial {
                set(&mut p, idx::GYRO_BIAS + k, s.gyro_bias_sigma);
                set(&mut p, idx::ACCEL_BIAS + k, s.accel_bias_sigma);
            }
            if self.settings.estimate_target_velocity {
                let sigma = s.target_velocity_sigma * adapt::target_velocity_prior_fraction(k);
                set(&mut p, idx::TARGET_VEL + k, sigma);
            }
        }
        if self.uses_pair_slots() {
            for k in 0..self.rig.pair_count() {
                p[(idx::RANGE_BIAS + k, idx::RANGE_BIAS + k)] = slot_var;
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
        self.noise.started(t);
        self.uwb_gated_history = 0;
        self.primary_weak_since = None;
        self.monitor = Monitor::default();
        self.new_segment();
        self.burst_len = 0;
        if let Some((_, gyro_b, accel_b)) = self.last_imu {
            self.last_imu = Some((t, gyro_b, accel_b));
        }
    }
}

/// Horizontal and vertical protection levels of a position covariance
/// (m): [`HPL_SIGMAS`] times the σ of the horizontal covariance's major
/// axis, [`VPL_SIGMAS`] times the vertical σ.
pub fn protection_levels(p: &ErrCov) -> (f64, f64) {
    protection_levels_of(
        p[(idx::POS, idx::POS)],
        p[(idx::POS, idx::POS + 1)],
        p[(idx::POS + 1, idx::POS + 1)],
        p[(idx::POS + 2, idx::POS + 2)],
    )
}

/// [`protection_levels`] from the position covariance's terms (m²): the
/// horizontal block `[[var_x, cov_xy], [cov_xy, var_y]]` and `var_z`.
pub fn protection_levels_of(var_x: f64, cov_xy: f64, var_y: f64, var_z: f64) -> (f64, f64) {
    let (a, b, c) = (var_x, cov_xy, var_y);
    let major = 0.5 * (a + c) + (0.25 * (a - c) * (a - c) + b * b).sqrt();
    (
        HPL_SIGMAS * major.max(0.0).sqrt(),
        VPL_SIGMAS * var_z.max(0.0).sqrt(),
    )
}

/// The estimate row of a filter at time `t`.
pub fn estimate_row(t: f64, ekf: &Ekf) -> EstimateRow {
    let x = &ekf.x;
    let p = &ekf.p;
    let (pi, vi) = (idx::POS, idx::VEL);
    let (hpl, vpl) = protection_levels(p);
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
        hpl,
        vpl,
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
