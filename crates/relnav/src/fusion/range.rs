//! The UWB range aid source: before the start its ranges feed the start's
//! burst; after it each is fused with the second-order correction of
//! [`uwb_range`], the pair slots held as consider states until the MAV has
//! moved, and a run of gated ranges restarts the filter.

use nalgebra::{SMatrix, Vector3};

use super::monitor::UwbPair;
use super::Engine;
use crate::event::Sensor;
use crate::filter::{Held, Outcome};
use crate::init::BurstRange;
use crate::models::uwb_range::{self, PairGeometry};
use crate::state::idx;

/// Ranges longer than this are invalid, m.
pub const MAX_RANGE: f64 = 1000.0;
/// Distance the MAV must travel from its start before the per-pair range
/// biases are learned, m. Until then they are consider states (their
/// uncertainty is in every range update, the gain on them is zero): in a
/// hover the pairs' geometry does not change, so biases and position are
/// not separable — with two responders and the MAV near their axis the
/// crossing position is only bounded through the biases' prior — and an
/// EKF that estimates them there linearises its way to an overconfident,
/// wrong split between the two.
pub const BIAS_LEARNING_TRAVEL: f64 = 1.0;

impl Engine {
    /// The UWB range aid: an unknown pair or an impossible range is
    /// invalid; before the start the range joins the start's burst
    /// (skipped); after it the range is fused (robust loss, χ² gate).
    pub(super) fn fuse_range(
        &mut self,
        t: f64,
        requester: usize,
        responder: usize,
        range: f64,
    ) -> Outcome {
        let Some(pair) = self.rig.pair(requester, responder) else {
            return Outcome::Invalid;
        };
        if !range.is_finite() || range <= 0.0 || range > MAX_RANGE {
            return Outcome::Invalid;
        }
        self.uwb_tdoa.get_or_insert(false);
        let geometry = self.pair_geometry(t, pair, requester, responder);
        if !self.initialized {
            let burst_range = BurstRange {
                pair: geometry,
                pair_index: pair,
                range,
            };
            self.range_burst.push(t, burst_range);
            self.try_range_start(t);
            return Outcome::Skipped;
        }
        if self.monitor_excludes(UwbPair::Range(pair), t) {
            return Outcome::Skipped;
        }
        self.predict_to(t);
        let ekf = &self.primary.ekf;
        let outcome = match uwb_range::innovation(&ekf.x, &geometry, range) {
            Some((mut nu, h)) => {
                let sigma = self.config.noise.uwb_range;
                let r = SMatrix::<f64, 1, 1>::new(sigma * sigma);
                let mut extra = SMatrix::<f64, 1, 1>::zeros();
                if let Some((excess, variance)) = uwb_range::second_order(&ekf.x, &geometry, &ekf.p)
                {
                    nu[0] -= excess;
                    extra[(0, 0)] = variance;
                }
                let gate = self.gates.get(Sensor::Uwb, 1);
                let loss = super::robust_loss(
                    self.config.filter.robust,
                    self.config.filter.robust_threshold,
                );
                let held = self.held_biases();
                self.adapted_update_with(Sensor::Uwb, &nu, &h, &r, &extra, gate, loss, held)
            }
            None => Outcome::Invalid,
        };
        self.count_for_restart(outcome);
        outcome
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
            q_wt: self.target_attitude(t),
            offset: self.rig.range_offset(pair),
            bias_slot: self.layout().uses_pair_slots().then_some(pair),
        }
    }

    /// The bias slots held as consider states (the MAV has not yet moved
    /// [`BIAS_LEARNING_TRAVEL`] from where it was first known to better
    /// than that distance), or an empty range. While the position's σ (on
    /// its widest axis) is the travel or more, the estimate's moves are its
    /// own convergence, not travel: a start a few metres uncertain that
    /// settles more than a metre away must not release the biases of a
    /// MAV that never moved.
    pub(super) fn held_biases(&mut self) -> Held {
        let layout = self.layout();
        let considered = layout.considered_by_every_update(self.uwb_tdoa == Some(true));
        if !considered.is_empty() {
            // The time differences' link errors and offsets are never
            // learned: consider states keep their uncertainty in every update.
            return Held::slots(considered);
        }
        if layout.range_markov_considered().is_some() {
            // Correlated range errors are never learned: a consider state
            // keeps their uncertainty in every update.
            return Held::slots(layout.pair_slots());
        }
        let Some(from) = self.primary.bias_hold_from else {
            return Held::none();
        };
        let p = &self.primary.ekf.p;
        let widest = (0..3)
            .map(|i| p[(idx::POS + i, idx::POS + i)])
            .fold(0.0, f64::max);
        let here = self.primary.ekf.x.p_tb_w;
        if widest >= BIAS_LEARNING_TRAVEL * BIAS_LEARNING_TRAVEL {
            self.primary.bias_hold_from = Some(Vector3::repeat(f64::NAN));
        } else if from.iter().any(|c| c.is_nan()) {
            self.primary.bias_hold_from = Some(here);
        } else if (here - from).norm() >= BIAS_LEARNING_TRAVEL {
            self.primary.bias_hold_from = None;
            return Held::none();
        }
        layout.held_pair_slots()
    }

    /// Counts a UWB outcome (a range or a time difference) towards a
    /// restart (`filter.restart_after`): with too many of the latest gated
    /// the filter restarts; while the start is ambiguous the primary
    /// hypothesis is dropped instead and the most likely alternative takes
    /// over (an alternative being fused that fails so is dropped itself,
    /// see [`Engine::restart`]).
    pub(super) fn count_for_restart(&mut self, outcome: Outcome) {
        if self.bank.split && !self.bank.alternatives.is_empty() {
            // A burst's split: differences that keep failing the gate are
            // the burst the coasting hypothesis is there for, not a lost
            // filter.
            return;
        }
        if matches!(outcome, Outcome::Fused(_) | Outcome::Gated(_)) {
            let gated = matches!(outcome, Outcome::Gated(_));
            let history = &mut self.primary.uwb_gated_history;
            *history = (*history << 1) | u64::from(gated);
            let limit = self.config.filter.restart_after;
            if limit > 0 && history.count_ones() >= limit {
                if self.bank.alternatives.is_empty() || self.bank.running_alternative {
                    self.restart();
                } else {
                    self.reject_primary();
                }
            }
        }
    }
}
