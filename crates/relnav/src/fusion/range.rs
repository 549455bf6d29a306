//! The UWB range aid source: before the start its ranges feed the start's
//! burst; after it each is fused with the second-order correction of
//! [`uwb_range`], the pair slots held as consider states until the MAV has
//! moved, and a run of gated ranges restarts the filter.

use core::ops::Range;

use nalgebra::{SMatrix, Vector3};

use super::monitor::UwbPair;
use super::Engine;
use crate::event::Sensor;
use crate::filter::Outcome;
use crate::init::BurstRange;
use crate::models::uwb_range::{self, PairGeometry};

/// Ranges longer than this are invalid, m.
pub const MAX_RANGE: f64 = 1000.0;
/// Least distance the MAV must travel from its start before the per-pair
/// range biases are learned, m (see [`BiasHold`]).
pub const BIAS_LEARNING_TRAVEL: f64 = 1.0;

/// The per-pair biases (range biases, TDoA offsets) held as consider
/// states from a start until the MAV has moved far enough for them to
/// separate from its position: their uncertainty is in every update, the
/// gain on them is zero. In a hover the pairs' geometry does not change,
/// so biases and position are not separable (with two responders and the
/// MAV near their axis the crossing position is only bounded through the
/// biases' prior), and an EKF that estimates them there linearises its
/// way to an overconfident, wrong split between the two.
///
/// They separate as the MAV's motion changes the ranges differently from
/// a bias: a move of the MAV's distance `d` from the responders' centroid
/// turns their bearings by up to a radian, or changes every range by `d`.
/// So the hold lasts until the MAV has moved `d` from where it started
/// (at least [`BIAS_LEARNING_TRAVEL`]), relative to the target and over
/// the ground alike: 2 m for a target's cluster of responders 2 m away,
/// the floor in a room of anchors around the MAV. Over the ground too,
/// because in a hover with unknown biases a drift of the relative
/// position along its poorly determined direction is explained as well
/// by a slowly moving target as by a moving MAV; the flow and the IMU
/// say the MAV has not moved.
/// Simulated flights with per-pair biases of ±0.3 m on the paper's rig
/// (`relnav-sim`'s self-calibration tests), twenty seeds: held for 1 m of
/// the estimate's movement, three scored 3–5 cm RMSE with NEES 9–26;
/// held as here, none.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct BiasHold {
    /// The MAV's displacement relative to the target by the motion model
    /// since the start, w, m. The filter's corrections are not travel: a
    /// start that converges along a poorly determined direction has not
    /// moved.
    pub travel: Vector3<f64>,
    /// The same over the ground: with the target's estimated velocity
    /// added back, w, m.
    pub ground: Vector3<f64>,
    /// How far the MAV must move before the biases are learned, m.
    pub needed: f64,
}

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

    /// A hold of the per-pair biases starting at `t` from the primary's
    /// position ([`BiasHold`]).
    pub(super) fn bias_hold(&self, t: f64) -> BiasHold {
        let responders = &self.rig.responders_t;
        let centroid_t = responders.iter().sum::<Vector3<f64>>() / responders.len().max(1) as f64;
        let p_cb_w = self.primary.ekf.x.p_tb_w - self.target_attitude(t) * centroid_t;
        BiasHold {
            travel: Vector3::zeros(),
            ground: Vector3::zeros(),
            needed: p_cb_w.norm().max(BIAS_LEARNING_TRAVEL),
        }
    }

    /// The bias slots held as consider states (the MAV has not yet moved
    /// as far as its [`BiasHold`] asks), or an empty range.
    pub(super) fn held_biases(&mut self) -> Range<usize> {
        let layout = self.layout();
        match self.primary.bias_hold {
            // Correlated range errors are never learned: a consider state
            // keeps their uncertainty in every update.
            _ if layout.range_markov_considered().is_some() => layout.pair_slots(),
            Some(hold) if hold.travel.norm().min(hold.ground.norm()) < hold.needed => {
                layout.pair_slots()
            }
            _ => {
                self.primary.bias_hold = None;
                0..0
            }
        }
    }

    /// Counts a UWB outcome (a range or a time difference) towards a
    /// restart (`filter.restart_after`): with too many of the latest gated
    /// the filter restarts; while the start is ambiguous the primary
    /// hypothesis is dropped instead and the most likely alternative takes
    /// over (an alternative being fused that fails so is dropped itself,
    /// see [`Engine::restart`]).
    pub(super) fn count_for_restart(&mut self, outcome: Outcome) {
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
