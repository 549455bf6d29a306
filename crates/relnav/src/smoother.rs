//! Rauch–Tung–Striebel (RTS) smoother, in error-state form, for both motion
//! models: a whole log is filtered forward, then every fused step is
//! corrected backwards with the information of the measurements after it.
//!
//! The forward pass records, per filter step `k` (one prediction, then every
//! measurement update at that time): the time `t_k`, the prior `(x̂⁻_k, P⁻_k)`
//! right after the prediction ([`Engine::last_prior`]), the posterior
//! `(x̂⁺_k, P⁺_k)` after the last update at `t_k`, and the error-state
//! transition `F_{k−1}` from the previous step's posterior to this prior
//! ([`Engine::transition`]): the product of every prediction in between —
//! for the inertial model one strapdown step per IMU sample
//! ([`crate::models::imu::transition`]: attitude, velocity and position
//! driven by the attitude and bias errors), for the kinematic model
//! `I + E_p E_vᵀ Δt`. IMU samples are inputs, not steps: between two
//! updates a step's transition is the product over all of them. The
//! recursion does not cross a (re)start of the filter: each run between
//! starts is smoothed on its own.
//!
//! Backward pass, from `x̂ˢ_N = x̂⁺_N`, `Pˢ_N = P⁺_N`, for `k = N−1 … 0`:
//!
//! ```text
//! C_k   = P⁺_k F_kᵀ (P⁻_{k+1})⁻¹
//! δ_k   = x̂ˢ_{k+1} ⊖ x̂⁻_{k+1}                (error-state difference)
//! x̂ˢ_k  = x̂⁺_k ⊕ C_k δ_k
//! Pˢ_k  = P⁺_k + C_k (Pˢ_{k+1} − P⁻_{k+1}) C_kᵀ
//! ```
//!
//! `⊖` and `⊕` are those of the error state ([`crate::state`]): the attitude
//! part of `δ` is the local rotation vector `Log(q̂⁻ᵀ ⊗ q̂ˢ)` (right-multiplied,
//! as the filter injects it), every other block a plain difference. The
//! inverse is taken on the error states whose prior variance is non-zero
//! (switched-off blocks, e.g. the IMU biases in the kinematic model, have
//! zero rows and columns and take no part). The reset Jacobian of the
//! injection is taken as identity, as in the filter ([`crate::filter`]).
//!
//! Memory: two covariances of the active error states per step (≈ 2 kB for
//! the 10–13 states of the kinematic model), so a 160 s log at ≈ 120
//! steps/s needs ≈ 40 MB. This is an offline tool; the engine itself stays
//! allocation-free.

use alloc::vec::Vec;
use nalgebra::{DMatrix, DVector};
#[cfg(not(feature = "std"))]
use num_traits::Float;

use crate::config::{Config, ConfigError};
use crate::event::{Event, Sensor};
use crate::filter::{Ekf, Held};
use crate::fusion::{Counters, Engine, EstimateRow, IntegrityCounters};
use crate::math::log_so3;
use crate::state::{idx, ErrCov, ErrVec, NominalState, ERR_DIM, MAX_BIAS_PAIRS};

/// A prior variance at or below this marks an error state as switched off.
const INACTIVE_VARIANCE: f64 = 1e-18;

/// One filter step: prior and posterior at one time.
#[derive(Clone, Debug)]
struct Step {
    t: f64,
    /// The filter's start this step belongs to ([`Engine::starts`]).
    segment: u32,
    /// Transition from the previous step's posterior to this prior, on `active`.
    transition: DMatrix<f64>,
    x_prior: NominalState,
    x_post: NominalState,
    /// Error-state indices kept (non-zero variance in the prior or posterior).
    active: Vec<usize>,
    p_prior: DMatrix<f64>,
    p_post: DMatrix<f64>,
    /// The slots the filter held in this step's update (its bias hold):
    /// the backward pass holds them too.
    held: Held,
}

fn active_indices(prior: &ErrCov, post: &ErrCov) -> Vec<usize> {
    (0..ERR_DIM)
        .filter(|&i| prior[(i, i)] > INACTIVE_VARIANCE || post[(i, i)] > INACTIVE_VARIANCE)
        .collect()
}

fn compact(p: &ErrCov, active: &[usize]) -> DMatrix<f64> {
    DMatrix::from_fn(active.len(), active.len(), |r, c| p[(active[r], active[c])])
}

fn expand(p: &DMatrix<f64>, active: &[usize]) -> ErrCov {
    let mut out = ErrCov::zeros();
    for (r, &i) in active.iter().enumerate() {
        for (c, &j) in active.iter().enumerate() {
            out[(i, j)] = p[(r, c)];
        }
    }
    out
}

/// `a ⊖ b`: the error state that takes `b` to `a` (`a = b ⊕ δ`).
pub fn difference(a: &NominalState, b: &NominalState) -> ErrVec {
    let mut d = ErrVec::zeros();
    let dtheta = log_so3(&(b.q_wb.inverse() * a.q_wb));
    d.fixed_rows_mut::<3>(idx::ATT).copy_from(&dtheta);
    d.fixed_rows_mut::<3>(idx::VEL)
        .copy_from(&(a.v_tb_w - b.v_tb_w));
    d.fixed_rows_mut::<3>(idx::POS)
        .copy_from(&(a.p_tb_w - b.p_tb_w));
    d.fixed_rows_mut::<3>(idx::GYRO_BIAS)
        .copy_from(&(a.b_g - b.b_g));
    d.fixed_rows_mut::<3>(idx::ACCEL_BIAS)
        .copy_from(&(a.b_a - b.b_a));
    d[idx::BARO_OFFSET] = a.b0 - b.b0;
    d[idx::TERRAIN] = a.terrain - b.terrain;
    d[idx::FLOW_SCALE] = a.flow_scale - b.flow_scale;
    d.fixed_rows_mut::<3>(idx::TARGET_VEL)
        .copy_from(&(a.v_wt_w - b.v_wt_w));
    d[idx::YAW_OFFSET] = a.yaw_offset - b.yaw_offset;
    for k in 0..MAX_BIAS_PAIRS {
        d[idx::RANGE_BIAS + k] = a.range_bias[k] - b.range_bias[k];
        d[idx::ANCHOR_OFFSET + k] = a.anchor_offset[k] - b.anchor_offset[k];
    }
    d
}

/// Records the filter steps of a forward run for the backward pass.
#[derive(Clone, Debug, Default)]
pub struct Recorder {
    steps: Vec<Step>,
    /// Correlation time of the Gauss–Markov range errors in the pair slots
    /// (their transition is `e^(−Δt/τ)`), when the filter holds them.
    markov_time: Option<f64>,
    /// The smoothed covariance carries [`considered_part`] on top: the
    /// consider states are the two-way ranges' errors, which the other
    /// sensors move (not the time differences' links, held by every update,
    /// whose RTS covariance stands).
    add_considered: bool,
    /// The time differences' constant link offsets are consider states: the
    /// smoothed covariance carries the part of the filter's they explain
    /// (a constant error is in the information before and after a time).
    anchor_offsets: bool,
    /// What the filter holds now ([`Engine::held_now`]), for the steps
    /// recorded next.
    held: Held,
}

impl Recorder {
    /// An empty recorder with room for `capacity` steps.
    pub fn with_capacity(capacity: usize) -> Self {
        Self {
            steps: Vec::with_capacity(capacity),
            markov_time: None,
            add_considered: false,
            anchor_offsets: false,
            held: Held::none(),
        }
    }

    /// Number of steps recorded.
    pub fn len(&self) -> usize {
        self.steps.len()
    }

    /// True when nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }

    /// Records the posterior `ekf` at time `t` after an update, with the
    /// engine's latest prior: a new step when the prior is newer than the
    /// last step, else the last step's posterior is replaced (a further
    /// update at the same time).
    pub fn observe(&mut self, t: f64, ekf: &Ekf, last_prior: Option<&(f64, Ekf)>) {
        self.observe_with(t, ekf, last_prior, &ErrCov::identity(), 0);
    }

    /// As [`Recorder::observe`], with the transition `transition` from the
    /// previous step's posterior to this step's prior and the filter's
    /// start `segment` ([`Engine::transition`], [`Engine::starts`]). Returns
    /// true when a new step was made (the caller then restarts the
    /// transition's product).
    pub fn observe_with(
        &mut self,
        t: f64,
        ekf: &Ekf,
        last_prior: Option<&(f64, Ekf)>,
        transition: &ErrCov,
        segment: u32,
    ) -> bool {
        if let Some(last) = self.steps.last_mut() {
            if t <= last.t && segment == last.segment {
                last.x_post = ekf.x.clone();
                let active = active_indices(&expand(&last.p_prior, &last.active), &ekf.p);
                if active != last.active {
                    last.p_prior = compact(&expand(&last.p_prior, &last.active), &active);
                    last.transition = compact(&expand(&last.transition, &last.active), &active);
                    last.active = active;
                }
                last.p_post = compact(&ekf.p, &last.active);
                return false;
            }
        }
        // The first update after the start has no prediction before it: its
        // prior is the start, taken as the posterior's own time.
        let (x_prior, p_prior) = match last_prior {
            Some((t_prior, prior)) if *t_prior == t => (prior.x.clone(), prior.p),
            _ => (ekf.x.clone(), ekf.p),
        };
        let active = active_indices(&p_prior, &ekf.p);
        self.steps.push(Step {
            t,
            segment,
            transition: compact(transition, &active),
            p_prior: compact(&p_prior, &active),
            p_post: compact(&ekf.p, &active),
            active,
            x_prior,
            x_post: ekf.x.clone(),
            held: self.held.clone(),
        });
        true
    }

    /// Runs the backward pass; returns `(t, x̂ˢ, Pˢ)` per step, in time order.
    pub fn smooth(self) -> Vec<(f64, NominalState, ErrCov)> {
        let n = self.steps.len();
        let mut out: Vec<(f64, NominalState, ErrCov)> = Vec::with_capacity(n);
        let Some(last) = self.steps.last() else {
            return out;
        };
        let mut x_next = last.x_post.clone();
        let mut p_next = expand(&last.p_post, &last.active);
        out.push((last.t, x_next.clone(), p_next));
        for k in (0..n.saturating_sub(1)).rev() {
            let step = &self.steps[k];
            let next = &self.steps[k + 1];
            let dt = next.t - step.t;
            let decay = self.markov_time.map(|tau| (-dt / tau).exp());
            let considered = decay.is_some() || self.anchor_offsets;
            let (x_s, p_s) = if next.segment == step.segment {
                backward_step(step, next, decay, considered, &x_next, &p_next)
            } else {
                // A new start: the run before it is smoothed from its own end.
                (step.x_post.clone(), expand(&step.p_post, &step.active))
            };
            let reported = if self.add_considered {
                p_s + considered_part(
                    &expand(&step.p_post, &step.active),
                    idx::RANGE_BIAS..ERR_DIM,
                )
            } else if self.anchor_offsets {
                p_s + considered_part(
                    &expand(&step.p_post, &step.active),
                    idx::ANCHOR_OFFSET..ERR_DIM,
                )
            } else if !step.held.slots.is_empty() {
                // Slots the filter held are as constant an error as the
                // anchors' offsets: their part is reported on top.
                p_s + considered_part(&expand(&step.p_post, &step.active), step.held.slots.clone())
            } else {
                p_s
            };
            out.push((step.t, x_s.clone(), reported));
            x_next = x_s;
            p_next = p_s;
        }
        out.reverse();
        out
    }
}

/// The part of the filter's covariance of the estimated states that the
/// consider states in `considered` explain, `P_xc P_cc⁻¹ P_cx` (zero
/// outside the estimated block). The two-way ranges' errors vary slowly
/// (τ of seconds) and the time differences' link offsets not at all, so
/// the information before and after a time carries the same error:
/// smoothing cannot average it away, and the smoother reports it on top
/// of its own covariance. The time differences' changing link errors are
/// held by every update and change within a second; their smoothed
/// covariance is the RTS one (`tdoa_links` and `tdoa_anchor_offsets` in
/// relnav-sim's tests: NEES in band).
fn considered_part(p: &ErrCov, considered: core::ops::Range<usize>) -> ErrCov {
    let c0 = idx::RANGE_BIAS;
    let slots: Vec<usize> = considered
        .filter(|&i| p[(i, i)] > INACTIVE_VARIANCE)
        .collect();
    let mut out = ErrCov::zeros();
    if slots.is_empty() {
        return out;
    }
    let p_cc = DMatrix::from_fn(slots.len(), slots.len(), |r, c| p[(slots[r], slots[c])]);
    let p_cx = DMatrix::from_fn(slots.len(), c0, |r, c| p[(slots[r], c)]);
    let Some(chol) = p_cc.cholesky() else {
        return out;
    };
    let explained = p_cx.transpose() * chol.solve(&p_cx);
    for r in 0..c0 {
        for c in 0..c0 {
            out[(r, c)] = 0.5 * (explained[(r, c)] + explained[(c, r)]);
        }
    }
    out
}

/// The smoother's gain `gain_t` (one column per error state) with the
/// columns of `held` as the filter's update made them ([`Held`]): zero, or
/// each group's mean.
fn hold_gain(gain_t: &mut DMatrix<f64>, held: &Held) {
    for group in held.groups(ERR_DIM) {
        let mut mean = DVector::zeros(gain_t.nrows());
        if held.common_group > 0 {
            for c in group.clone() {
                mean += gain_t.column(c);
            }
            mean /= group.len() as f64;
        }
        for c in group {
            gain_t.set_column(c, &mean);
        }
    }
}

/// One RTS step: the smoothed state at `step` from the smoothed state of
/// `next` (`x_next`, `p_next`), with the kinematic transition over `dt`
/// and, with `decay = Some(φ)`, the pair slots' Gauss–Markov transition φ.
fn backward_step(
    step: &Step,
    next: &Step,
    decay: Option<f64>,
    considered: bool,
    x_next: &NominalState,
    p_next: &ErrCov,
) -> (NominalState, ErrCov) {
    let p_post = expand(&step.p_post, &step.active);
    // P⁺ Fᵀ with F the recorded transition from this posterior to the next prior.
    let phi = expand(&next.transition, &next.active);
    let mut p_post_ft: ErrCov = p_post * phi.transpose();
    // The pair slots' Gauss–Markov decay φ over the step (the recorded
    // transition holds them constant; the filter decays them in P).
    if let Some(phi) = decay {
        for c in idx::RANGE_BIAS..idx::ANCHOR_OFFSET {
            for r in 0..ERR_DIM {
                p_post_ft[(r, c)] *= phi;
            }
        }
    }
    let active = &next.active;
    let m = active.len();
    let p_prior_next = &next.p_prior;
    // C = P⁺ Fᵀ (P⁻_{k+1})⁻¹ on the active states: solve P⁻ Cᵀ = (P⁺ Fᵀ)ᵀ.
    let rhs = DMatrix::from_fn(m, ERR_DIM, |r, c| p_post_ft[(c, active[r])]);
    let gain_t = match p_prior_next.clone().cholesky() {
        Some(chol) => chol.solve(&rhs),
        None => {
            // A prior that is not positive definite: no smoothing at this step.
            return (step.x_post.clone(), p_post);
        }
    };
    // δ = x̂ˢ_{k+1} ⊖ x̂⁻_{k+1}, and Pˢ_{k+1} − P⁻_{k+1}, on the active states.
    let delta_full = difference(x_next, &next.x_prior);
    let delta = DVector::from_fn(m, |r, _| delta_full[active[r]]);
    let p_diff = DMatrix::from_fn(m, m, |r, c| {
        p_next[(active[r], active[c])] - p_prior_next[(r, c)]
    });
    let mut gain_t = gain_t;
    if considered {
        // Consider states: the filter never estimated them (their mean is
        // zero throughout), so the smoother does not either.
        for c in idx::RANGE_BIAS..ERR_DIM {
            for r in 0..m {
                gain_t[(r, c)] = 0.0;
            }
        }
    } else {
        // What the filter held until the MAV moved the smoother holds too:
        // from a MAV that had not moved, the slots cannot be told from the
        // position in either direction of time.
        hold_gain(&mut gain_t, &step.held);
    }
    let correction = gain_t.transpose() * &delta; // ERR_DIM
    let mut dx = ErrVec::zeros();
    for r in 0..ERR_DIM {
        dx[r] = correction[r];
    }
    let mut x_s = step.x_post.clone();
    x_s.inject(&dx);
    let p_add = gain_t.transpose() * p_diff * &gain_t; // ERR_DIM × ERR_DIM
    let mut p_s = p_post;
    for r in 0..ERR_DIM {
        for c in 0..ERR_DIM {
            p_s[(r, c)] += 0.5 * (p_add[(r, c)] + p_add[(c, r)]);
        }
    }
    if !x_s.is_finite() || !p_s.iter().all(|v| v.is_finite()) {
        return (step.x_post.clone(), p_post);
    }
    (x_s, p_s)
}

/// The result of a smoothed batch run.
#[derive(Clone, Debug)]
pub struct SmoothedResult {
    /// Causal filter estimate rows, sampled as [`crate::batch::run`] does.
    pub filtered: Vec<EstimateRow>,
    /// Smoothed estimate rows at the same times.
    pub smoothed: Vec<EstimateRow>,
    /// Per-sensor counters of the forward pass.
    pub counters: Counters,
    /// What the forward pass's hypothesis bank and fault monitor did.
    pub integrity: IntegrityCounters,
    /// What the forward pass learned (range biases, noise scales).
    pub learned: crate::adapt::Learned,
}

/// Why a smoothed run cannot be made.
#[derive(Clone, Debug, PartialEq)]
pub enum SmootherError {
    /// The configuration is invalid.
    Config(ConfigError),
}

impl core::fmt::Display for SmootherError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Config(e) => write!(f, "{e}"),
        }
    }
}

impl core::error::Error for SmootherError {}

/// Runs `events` (any order; sorted here) through the filter, then the RTS
/// backward pass; both estimates are sampled at `config.filter.output_rate`
/// (the first step at or after each output time).
///
/// The events are sorted before the forward pass, so the reorder window is
/// not needed: it is set to zero, which releases every event as it is pushed
/// and lets the recorder pair each update with the prediction before it.
pub fn run(mut config: Config, mut events: Vec<Event>) -> Result<SmoothedResult, SmootherError> {
    config.filter.lag = 0.0;
    let output_rate = config.filter.output_rate;
    let mut engine = Engine::new(config).map_err(SmootherError::Config)?;
    engine.record_priors(true);
    events.sort_by(|a, b| {
        a.order_key()
            .partial_cmp(&b.order_key())
            .unwrap_or(core::cmp::Ordering::Equal)
    });
    let mut recorder = Recorder::with_capacity(events.len() / 4);
    let mut updates: Vec<(f64, Ekf)> = Vec::new();
    for event in events {
        // IMU samples and target messages are inputs of the prediction, not
        // steps: their transitions accumulate into the next step's.
        let is_step = !matches!(event.measurement.sensor(), Sensor::Imu | Sensor::Target);
        let mut keep = |t: f64, ekf: &Ekf| {
            if is_step {
                updates.push((t, ekf.clone()));
            }
        };
        // Sorted events, each fused as it is pushed (the flush empties the
        // zero-lag window), so the engine's prior and transition belong to it.
        engine.push_observed(event, &mut keep);
        engine.flush_observed(&mut keep);
        // What the pair slots hold is known from the first UWB measurement
        // (ranges or time differences), before any state is in them.
        recorder.markov_time = engine.range_markov_considered().map(|(_, tau)| tau);
        recorder.add_considered =
            recorder.markov_time.is_some() && !engine.considered_by_every_update();
        recorder.anchor_offsets = engine.anchor_offsets_considered();
        recorder.held = engine.held_now();
        for (t, ekf) in updates.drain(..) {
            let made = recorder.observe_with(
                t,
                &ekf,
                engine.last_prior(),
                engine.transition(),
                engine.starts(),
            );
            if made {
                engine.reset_transition();
            }
        }
    }

    let counters = *engine.counters();
    let integrity = *engine.integrity();
    let learned = engine.learned();
    let filtered = sample(
        recorder
            .steps
            .iter()
            .map(|s| (s.t, s.x_post.clone(), expand(&s.p_post, &s.active))),
        output_rate,
    );
    let smoothed = sample(recorder.smooth().into_iter(), output_rate);
    Ok(SmoothedResult {
        filtered,
        smoothed,
        counters,
        integrity,
        learned,
    })
}

/// Estimate rows of `steps` on the regular output grid of `output_rate`
/// ([`crate::batch::Grid`], as a filter run's rows): one row every
/// `1 / output_rate` from the first step on, each from the latest step
/// before it.
fn sample(
    steps: impl Iterator<Item = (f64, NominalState, ErrCov)>,
    output_rate: f64,
) -> Vec<EstimateRow> {
    let mut grid = crate::batch::Grid::new(output_rate);
    for (t, x, p) in steps {
        grid.observe(t, &Ekf::new(x, p));
    }
    grid.finish();
    grid.take()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn difference_inverts_injection() {
        let a = NominalState {
            q_wb: crate::math::exp_so3(&nalgebra::Vector3::new(0.1, -0.2, 0.3)),
            p_tb_w: nalgebra::Vector3::new(1.0, 2.0, 3.0),
            yaw_offset: 0.4,
            ..NominalState::default()
        };
        let mut dx = ErrVec::zeros();
        dx[idx::ATT] = 0.01;
        dx[idx::ATT + 2] = -0.02;
        dx[idx::VEL + 1] = 0.5;
        dx[idx::POS + 2] = -0.3;
        dx[idx::YAW_OFFSET] = 0.05;
        dx[idx::FLOW_SCALE] = -0.07;
        dx[idx::ANCHOR_OFFSET + 3] = 0.04;
        let mut b = a.clone();
        b.inject(&dx);
        assert!((difference(&b, &a) - dx).norm() < 1e-12);
    }
}
