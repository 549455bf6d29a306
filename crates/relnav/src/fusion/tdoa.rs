//! The UWB time-difference (TDoA) aid source: before the start its
//! differences feed the TDoA start's burst; after it each is fused with
//! [`tdoa`]'s model, the per-responder offsets switched on at the first
//! difference and held until the MAV has moved, as the range biases are.

use nalgebra::SMatrix;

use super::link_screen::ScreenSettings;
use super::monitor::UwbPair;
use super::{Engine, MAX_RANGE};
use crate::event::Sensor;
use crate::filter::Outcome;
use crate::init::BurstTdoa;
use crate::models::tdoa::{self, TdoaGeometry};
use crate::state::idx;
use crate::state_helper::{Layout, StateHelper};

impl Engine {
    /// The TDoA aid: the same responder twice, an unknown antenna or an
    /// impossible difference is invalid; before the start the difference
    /// joins the start's burst (skipped); after it the difference is fused
    /// (robust loss, χ² gate).
    pub(super) fn fuse_tdoa(
        &mut self,
        t: f64,
        requester: usize,
        responders: (usize, usize),
        diff: f64,
    ) -> Outcome {
        let (responder_a, responder_b) = responders;
        if responder_a == responder_b || !diff.is_finite() || diff.abs() > MAX_RANGE {
            return Outcome::Invalid;
        }
        if self.rig.pair(requester, responder_a).is_some()
            && self.rig.pair(requester, responder_b).is_some()
        {
            self.uwb_tdoa.get_or_insert(true);
        }
        let Some(geometry) = self.tdoa_geometry(t, requester, responder_a, responder_b) else {
            return Outcome::Invalid;
        };
        if !self.initialized {
            let burst_diff = BurstTdoa {
                geometry,
                responders,
                diff,
            };
            self.tdoa_burst.push(t, burst_diff);
            self.try_tdoa_start(t);
            return Outcome::Skipped;
        }
        if let (Some(a), Some(b)) = (
            self.rig.pair(requester, responder_a),
            self.rig.pair(requester, responder_b),
        ) {
            if self.monitor_excludes(UwbPair::Tdoa(a.min(b), a.max(b)), t) {
                return Outcome::Skipped;
            }
        }
        self.predict_to(t);
        let layout = self.layout();
        if geometry.bias_slots.is_some()
            && !self.primary.blocks.tdoa_offsets
            && !layout.uses_pair_slots()
        {
            // The offsets become states with their prior at the first
            // difference; they are held (consider states) until the MAV has
            // moved, as the range biases are.
            let sigma = self.config.initial.range_bias_sigma;
            let h = &mut self.primary;
            StateHelper::switch_on_tdoa_offsets(&mut h.ekf, &layout, &mut h.blocks, sigma * sigma);
            if h.bias_hold_from.is_none() && !h.carried_offsets {
                h.bias_hold_from = Some(h.ekf.x.p_tb_w);
            }
        }
        let geometry_links = (
            self.rig.pair(requester, responder_a),
            self.rig.pair(requester, responder_b),
        );
        let Some((nu, h)) = tdoa::innovation(&self.primary.ekf.x, &geometry, diff) else {
            return Outcome::Invalid;
        };
        let sigma = self.config.noise.tdoa;
        let r = SMatrix::<f64, 1, 1>::new(sigma * sigma);
        if self.link_screened(t, geometry_links, &geometry, nu[0]) || self.tdoa_suspended() {
            // A screened link, or coasting: the difference is tested
            // against the state (the burst test sees it as a gated one),
            // not fused.
            let s = (h * self.primary.ekf.p_ht(&h))[(0, 0)] + r[(0, 0)];
            self.tdoa_burst_test(nu[0] * nu[0] / s, &crate::state::ErrVec::zeros());
            return Outcome::Skipped;
        }
        let gate = self.gates.get(Sensor::Tdoa, 1);
        let f = &self.config.filter;
        let loss = super::robust_loss(f.tdoa_robust, f.tdoa_robust_threshold);
        let held = self.held_biases();
        let extra = SMatrix::zeros();
        let before = self.primary.ekf.x.clone();
        let outcome = self.adapted_update_with(Sensor::Tdoa, &nu, &h, &r, &extra, gate, loss, held);
        self.tdoa_updated(outcome, &before);
        self.count_for_restart(outcome);
        outcome
    }

    /// The link screen ([`super::link_screen`]) takes the difference's
    /// innovation `nu` against the state; true when it skips the
    /// difference, one of whose links has lost its direct path.
    fn link_screened(
        &mut self,
        t: f64,
        links: (Option<usize>, Option<usize>),
        geometry: &TdoaGeometry,
        nu: f64,
    ) -> bool {
        let limit = self.config.filter.tdoa_link_screen;
        let (Some(a), Some(b)) = links else {
            return false;
        };
        if limit <= 0.0 {
            return false;
        }
        let Some((_, u_a, u_b)) = tdoa::predict(&self.primary.ekf.x, geometry) else {
            return false;
        };
        let settings = ScreenSettings {
            limit,
            link_sigma: self.config.noise.tdoa_link_correlated,
            position_cov: self
                .primary
                .ekf
                .p
                .fixed_view::<3, 3>(idx::POS, idx::POS)
                .into_owned(),
        };
        let screen = &mut self.primary.links;
        screen.observe(t, (a, u_a), (b, u_b), nu, &settings);
        let screened = screen.screens(a, b);
        if screened && !self.bank.running_alternative {
            self.integrity.tdoa_screened += 1;
        }
        screened
    }

    /// Time differences take the range-bias slots as their offsets only when
    /// `filter.estimate_range_bias` is set explicitly: the automatic range
    /// biases are the two-way ranges' (TDoA offsets learned on the UTIL
    /// flights made the filter worse, docs/models.md).
    fn tdoa_uses_range_biases(&self, layout: &Layout) -> bool {
        layout.range_bias && self.config.filter.estimate_range_bias == Some(true)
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
        let layout = self.layout();
        Some(TdoaGeometry {
            a_i_b: self.rig.requesters_b[requester],
            a_a_t: self.rig.responders_t[responder_a],
            a_b_t: self.rig.responders_t[responder_b],
            q_wt: self.target_attitude(t),
            offset: self.rig.range_offset(pair_b) - self.rig.range_offset(pair_a),
            bias_slots: (layout.tdoa_offsets
                || layout.range_markov_considered().is_some()
                || self.tdoa_uses_range_biases(&layout))
            .then_some((pair_a, pair_b)),
            anchor_slots: layout.anchor_offset.map(|_| (pair_a, pair_b)),
        })
    }
}
