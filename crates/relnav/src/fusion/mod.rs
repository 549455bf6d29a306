//! The asynchronous fusion engine, the paper's Algorithm 1.
//!
//! Events arrive in any order. Each is held in a time-sorted buffer
//! ([`reorder`]) until it is older than the newest event by the lag window;
//! then it is fused at its own timestamp: the state is predicted to that
//! time (splitting the IMU interval: the last IMU sample is held up to the
//! measurement, and the prediction continues from there when the next
//! sample arrives) and the event goes to its sensor's aid source. Events
//! older than the last fused one are dropped and counted late. Every event
//! ends in exactly one counter per sensor: fused, gated (χ²), late, invalid
//! (unusable value or singular model) or skipped (a model's validity
//! condition, waiting for initialisation, or a UWB pair the integrity
//! monitor has excluded).
//!
//! One file per aid source decides when its sensor's measurements are
//! fused, skipped or start something, and calls the model's maths in
//! [`crate::models`]: `range.rs`, `tdoa.rs`, `flow.rs`, `rangefinder.rs`,
//! `baro.rs`, `mag.rs`, `attitude.rs` (the AHRS and the target's attitude)
//! and `predict.rs` (the IMU and the motion models). The start lives in
//! [`crate::init`] (the engine's side in `start.rs`), the hypothesis bank
//! of an ambiguous start in `bank.rs`, the integrity monitor in
//! `monitor.rs`. Every change to the covariance's structure goes through
//! [`crate::state_helper`].
//!
//! The engine allocates only when it is built: its reorder buffer has a
//! fixed capacity set from the lag ([`reorder::capacity_for_lag`]).

mod attitude;
mod bank;
mod baro;
mod counters;
mod flow;
mod learn;
mod link_screen;
mod mag;
mod monitor;
mod output;
mod predict;
mod range;
mod rangefinder;
pub mod reorder;
mod start;
mod tdoa;
mod tdoa_fault;

use nalgebra::{UnitQuaternion, Vector3};

pub use bank::{PRUNE_HOLD, PRUNE_LOG_RATIO};
pub use counters::{Counters, IntegrityCounters, SensorCounters};
pub use monitor::{
    isolate, UwbPair, MONITOR_EXCLUSION, MONITOR_FALSE_ALARM, MONITOR_MAX_EXCLUDED,
    MONITOR_MAX_EXCLUSION, MONITOR_MAX_INFLATION, MONITOR_PAIRS, MONITOR_WINDOW,
};
pub use output::{
    estimate_row, protection_levels, protection_levels_of, EstimateRow, ESTIMATE_COLUMNS,
    HPL_SIGMAS, INTEGRITY_RISK, VPL_SIGMAS,
};
pub use range::{BIAS_LEARNING_TRAVEL, MAX_RANGE};

use crate::adapt::NoiseAdapter;
use crate::config::{Config, ConfigError, RobustKind};
use crate::event::{Event, Measurement, Sensor};
use crate::filter::{Ekf, Held, Outcome, RobustLoss};
use crate::gating::chi2_threshold;
use crate::init::{RangeBurst, TdoaBurst};
use crate::rig::Rig;
use crate::state::{ErrCov, NominalState};
use crate::state_helper::{Blocks, Layout};
use attitude::TargetAttitude;
use bank::{Bank, Hypothesis};
use monitor::Monitor;
use predict::Record;
use reorder::ReorderWindow;

/// A gap with no event longer than this restarts the filter, s.
const MAX_COAST: f64 = 10.0;
/// A variance beyond this means the filter has lost the state (m², ...).
const MAX_VARIANCE: f64 = 1.0e12;

/// The χ² gate thresholds of every sensor for 1, 2 and 3 degrees of
/// freedom, computed once from `filter.gate`.
#[derive(Clone, Debug)]
struct Gates([[f64; Sensor::COUNT]; 3]);

impl Gates {
    fn of(config: &Config) -> Self {
        let g = &config.filter.gate;
        let mut out = [[f64::INFINITY; Sensor::COUNT]; 3];
        for (k, row) in out.iter_mut().enumerate() {
            let dof = k + 1;
            row[Sensor::Uwb.index()] = chi2_threshold(dof, g.uwb);
            row[Sensor::Flow.index()] = chi2_threshold(dof, g.flow);
            row[Sensor::Rangefinder.index()] = chi2_threshold(dof, g.rangefinder);
            row[Sensor::Baro.index()] = chi2_threshold(dof, g.baro);
            row[Sensor::Mag.index()] = chi2_threshold(dof, g.mag);
            row[Sensor::Attitude.index()] = chi2_threshold(dof, g.attitude);
            row[Sensor::Tdoa.index()] = chi2_threshold(dof, g.tdoa);
        }
        Self(out)
    }

    /// The threshold of `sensor`'s gate for `dof` (1 to 3) degrees of freedom.
    fn get(&self, sensor: Sensor, dof: usize) -> f64 {
        self.0[dof - 1][sensor.index()]
    }
}

/// The robust loss of a configured kind and threshold.
fn robust_loss(kind: RobustKind, threshold: f64) -> RobustLoss {
    match kind {
        RobustKind::None => RobustLoss::None,
        RobustKind::Huber => RobustLoss::Huber(threshold),
        RobustKind::GemanMcclure => RobustLoss::GemanMcClure(threshold),
        RobustKind::Cauchy => RobustLoss::Cauchy(threshold),
    }
}

fn is_finite3(v: &Vector3<f64>) -> bool {
    crate::filter::all_finite(v.as_slice())
}

/// The latest readings every hypothesis shares: the IMU sample held for
/// the prediction and the accelerometer's noise measured from the samples,
/// the target's attitude, and the rangefinder, magnetometer and AHRS
/// readings a start uses.
#[derive(Clone, Copy, Debug, Default)]
struct Inputs {
    last_imu: Option<(f64, Vector3<f64>, Vector3<f64>)>,
    accel_noise: predict::AccelNoise,
    target: TargetAttitude,
    rangefinder: Option<(f64, f64)>,
    mag: Option<(f64, Vector3<f64>)>,
    attitude: Option<UnitQuaternion<f64>>,
}

/// The estimator: filter, reorder buffer, start-up and counters.
#[derive(Clone, Debug)]
pub struct Engine {
    config: Config,
    rig: Rig,
    gates: Gates,
    /// The primary hypothesis: the filter the estimate comes from.
    primary: Hypothesis,
    initialized: bool,
    reorder: ReorderWindow,
    inputs: Inputs,
    range_burst: RangeBurst,
    tdoa_burst: TdoaBurst,
    /// The filter before a restart, whose slow states the next start keeps.
    carried: Option<Ekf>,
    bank: Bank,
    monitor: Monitor,
    record: Record,
    counters: Counters,
    integrity: IntegrityCounters,
    restarts: u32,
    starts: u32,
    /// Whether the rig's UWB is time differences (`Some(true)`) or two-way
    /// ranges, from the first valid UWB measurement; `None` before it.
    uwb_tdoa: Option<bool>,
    /// The learned noise scales of every sensor (`adapt`).
    noise: NoiseAdapter,
}

impl Engine {
    /// An engine for `config`, or the first problem with it.
    pub fn new(config: Config) -> Result<Self, ConfigError> {
        config.validate()?;
        Ok(Self {
            rig: Rig::from_config(&config),
            gates: Gates::of(&config),
            primary: Hypothesis::empty(f64::NEG_INFINITY, Blocks::default(), false),
            initialized: false,
            reorder: ReorderWindow::new(config.filter.lag),
            inputs: Inputs::default(),
            range_burst: RangeBurst::default(),
            tdoa_burst: TdoaBurst::default(),
            carried: None,
            bank: Bank::default(),
            monitor: Monitor::default(),
            record: Record::default(),
            counters: Counters::default(),
            integrity: IntegrityCounters::default(),
            restarts: 0,
            starts: 0,
            uwb_tdoa: None,
            noise: NoiseAdapter::new(
                config.filter.estimate_noise,
                config.noise.uwb_range_correlated > 0.0,
            ),
            config,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The filter (nominal state and covariance).
    pub fn filter(&self) -> &Ekf {
        &self.primary.ekf
    }

    /// True once the start-up multilateration has succeeded.
    pub fn is_initialized(&self) -> bool {
        self.initialized
    }

    /// Time of the state, s (−∞ before the first fused event).
    pub fn time(&self) -> f64 {
        self.primary.t_state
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
            1 + self.bank.alternatives.len()
        } else {
            0
        }
    }

    /// The nominal state, for an embedding that must correct it from outside
    /// (and for tests that make the filter diverge on purpose).
    pub fn state_mut(&mut self) -> &mut NominalState {
        &mut self.primary.ekf.x
    }

    /// Switches on (or off) keeping a copy of the filter right after each
    /// prediction, [`Engine::last_prior`]: the prior of the updates that
    /// follow at that time, which a smoother needs ([`crate::smoother`]).
    /// Costs one copy of the filter per prediction; off by default.
    pub fn record_priors(&mut self, on: bool) {
        self.record.on = on;
        if !on {
            self.record.last_prior = None;
        }
    }

    /// With [`Engine::record_priors`]: the time (s) of the latest prediction
    /// and the filter right after it, before any update at that time.
    pub fn last_prior(&self) -> Option<&(f64, Ekf)> {
        self.record.last_prior.as_ref()
    }

    /// With [`Engine::record_priors`]: the error-state transition `Φ` from
    /// the last [`Engine::reset_transition`] (or start) to the current
    /// state, the product of every prediction's `F` (IMU steps, kinematic
    /// steps over IMU gaps): `δx_now = Φ δx_then + noise`.
    pub fn transition(&self) -> &ErrCov {
        &self.record.transition
    }

    /// Restarts the product of [`Engine::transition`] at the identity.
    pub fn reset_transition(&mut self) {
        self.record.transition = ErrCov::identity();
    }

    /// How many times the filter has started (the first start and every
    /// restart), plus every swap or prune of the hypothesis bank (the
    /// filter the estimate comes from changes there): a smoother must not
    /// smooth across a start.
    pub fn starts(&self) -> u32 {
        self.starts
    }

    /// The time-correlated range errors `(σ, τ)` when the pair slots hold
    /// them as Gauss–Markov consider states (`noise.uwb_range_correlated`
    /// without `filter.estimate_range_bias`); `None` otherwise.
    pub fn range_markov_considered(&self) -> Option<(f64, f64)> {
        self.layout().range_markov_considered()
    }

    /// The pair slots the primary filter holds at this moment because the
    /// MAV has not yet moved ([`Held`]: the learned range biases or TDoA
    /// offsets, a requester's common part learned when modelled); nothing
    /// once they are learned, and nothing for the slots every update holds
    /// as consider states (the links' errors and offsets, the ranges'
    /// Gauss–Markov errors), which the caller knows from the layout.
    pub fn held_now(&self) -> Held {
        let layout = self.layout();
        let tdoa = self.uwb_tdoa == Some(true);
        if self.primary.bias_hold_from.is_none()
            || !layout.considered_by_every_update(tdoa).is_empty()
            || layout.range_markov_considered().is_some()
        {
            return Held::none();
        }
        layout.held_pair_slots()
    }

    /// True when the time differences' constant link offsets are held as
    /// consider states (`noise.tdoa_anchor_offset`).
    pub fn anchor_offsets_considered(&self) -> bool {
        self.layout().anchor_offset.is_some()
    }

    /// True when consider states hold the time differences' link errors or
    /// their constant offsets, held by the update of every sensor; false for
    /// the two-way ranges' errors, which the other sensors move, and when
    /// nothing is considered.
    pub fn considered_by_every_update(&self) -> bool {
        !self
            .layout()
            .considered_by_every_update(self.uwb_tdoa == Some(true))
            .is_empty()
    }

    /// Offers an event; fuses every buffered event that has left the lag
    /// window. When the reorder buffer is full
    /// ([`reorder::capacity_for_lag`]), its oldest event is fused first,
    /// before its lag has passed, to make room: an event that then arrives
    /// older than that one is counted late.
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
        if event.t < self.reorder.fused_until {
            self.counters.get_mut(sensor).late += 1;
            return;
        }
        if self.reorder.buffer.is_full() {
            let oldest = self
                .reorder
                .buffer
                .pop_front()
                .expect("a full buffer holds events");
            self.process(oldest, &mut observer);
            if event.t < self.reorder.fused_until {
                self.counters.get_mut(sensor).late += 1;
                return;
            }
        }
        self.reorder
            .buffer
            .insert(event)
            .expect("the buffer has room");
        self.reorder.arrived(event.t);
        while let Some(ready) = self.reorder.pop_released(self.config.filter.lag) {
            self.process(ready, &mut observer);
        }
    }

    /// Fuses everything still held in the lag window.
    pub fn flush(&mut self) {
        self.flush_observed(|_, _| {});
    }

    /// As [`Engine::flush`], with an observer as in [`Engine::push_observed`].
    pub fn flush_observed(&mut self, mut observer: impl FnMut(f64, &Ekf)) {
        while let Some(ready) = self.reorder.buffer.pop_front() {
            self.process(ready, &mut observer);
        }
    }

    /// The current estimate row, or `None` before initialisation: while
    /// the start is ambiguous, of the bank's moment-matched mixture.
    pub fn estimate(&self) -> Option<EstimateRow> {
        self.initialized.then(|| {
            if self.bank.alternatives.is_empty() {
                estimate_row(self.primary.t_state, &self.primary.ekf)
            } else {
                estimate_row(self.primary.t_state, &self.mixture())
            }
        })
    }

    /// The optional blocks the configuration decides.
    fn layout(&self) -> Layout {
        Layout::of(&self.config, &self.rig, self.uwb_tdoa == Some(true))
    }

    fn process(&mut self, event: Event, observer: &mut impl FnMut(f64, &Ekf)) {
        self.reorder.fused_until = event.t;
        if self.initialized && event.t - self.primary.t_state > MAX_COAST {
            // Nothing for longer than any motion model can bridge: start
            // afresh rather than predict across the gap.
            self.restart();
        }
        let sensor = event.measurement.sensor();
        if self.initialized && !self.bank.alternatives.is_empty() {
            self.fuse_alternatives(&event);
        }
        let outcome = self.dispatch(&event);
        if self.initialized && !self.filter_is_sane() {
            // The last resort behind every input check: a state or
            // covariance that is no longer finite is thrown away and the
            // filter restarts from the next burst of ranges (or the bank's
            // next hypothesis takes over).
            if self.bank.alternatives.is_empty() {
                self.restart();
                self.carried = None;
            } else {
                self.reject_primary();
            }
        }
        if self.initialized {
            if let Outcome::Fused(nis) = outcome {
                let pair = self.uwb_pair(&event.measurement);
                self.monitor_add(sensor, pair, nis);
            }
            if !self.bank.alternatives.is_empty() {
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
        let ambiguous = !self.bank.alternatives.is_empty();
        if self.initialized && self.record.on && ambiguous {
            // The hypotheses' priors have no one Gaussian the mixture came
            // from: a smoother sees the step as carrying no update.
            self.record.last_prior = Some((self.primary.t_state, self.mixture()));
        }
        if self.initialized && matches!(outcome, Outcome::Fused(_) | Outcome::Gated(_)) {
            if ambiguous {
                observer(self.primary.t_state, &self.mixture());
            } else {
                observer(self.primary.t_state, &self.primary.ekf);
            }
        }
    }

    /// Hands the event to its sensor's aid source.
    fn dispatch(&mut self, event: &Event) -> Outcome {
        let t = event.t;
        match event.measurement {
            Measurement::Target { q_wt } => self.use_target_attitude(t, q_wt),
            Measurement::Imu { gyro_b, accel_b } => self.fuse_imu(t, gyro_b, accel_b),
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
            } => self.fuse_tdoa(t, requester, (responder_a, responder_b), diff),
            Measurement::Flow { flow_b, quality } => self.fuse_flow(t, flow_b, quality),
            Measurement::Rangefinder { range } => self.fuse_rangefinder(t, range),
            Measurement::Baro { altitude } => self.fuse_baro(t, altitude),
            Measurement::Mag { mag_b } => self.fuse_mag(t, mag_b),
            Measurement::Attitude { q_wb } => self.fuse_attitude(t, q_wb),
        }
    }

    /// The primary's state is finite and every active variance is below
    /// [`MAX_VARIANCE`].
    fn filter_is_sane(&self) -> bool {
        let ekf = &self.primary.ekf;
        ekf.x.is_finite()
            && (0..ekf.active_dim).all(|i| {
                let v = ekf.p[(i, i)];
                (0.0..MAX_VARIANCE).contains(&v)
            })
    }

    /// Starts a new smoother segment: a (re)start, or the bank swapped or
    /// pruned a hypothesis, so the estimate's filter is not the
    /// continuation of the one before and the recorded transition restarts.
    fn new_segment(&mut self) {
        self.starts += 1;
        self.record.transition = ErrCov::identity();
    }
}
