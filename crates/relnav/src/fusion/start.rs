//! The engine's side of a start (and restart): when a burst of ranges or
//! time differences can determine one ([`crate::init`]), the filter begins
//! from it; an ambiguous range burst begins a hypothesis per
//! well-supported minimum.

use nalgebra::UnitQuaternion;

use super::bank::Hypothesis;
use super::Engine;
use crate::config::MotionModel;
use crate::init::{
    height_prior, multilaterate_all, multilaterate_tdoa, reference_attitude, start_filter, Priors,
    Start, INIT_WINDOW, MAX_STARTS,
};
use crate::state_helper::StateHelper;

/// A TDoA start must explain at least this share of its burst within
/// [`crate::init::INLIER_THRESHOLD`]. Time differences heard through
/// reflections agree with one another: a tag on the floor among floor
/// anchors hears most of them so, and a wrong position then explains more
/// of them than the true one does, well above the 60% a range start needs.
const TDOA_START_MIN_INLIERS: f64 = 0.75;

impl Engine {
    /// The attitude to start from at `t`, and whether its yaw is known
    /// ([`reference_attitude`], with a magnetometer reading of the burst's
    /// window).
    fn start_reference(&self, t: f64) -> (UnitQuaternion<f64>, bool) {
        let since = t - INIT_WINDOW;
        let mag_b = self.inputs.mag.filter(|(t_mag, _)| *t_mag >= since);
        reference_attitude(
            self.config.motion_model,
            self.inputs.attitude,
            self.inputs.last_imu.map(|(_, _, accel_b)| accel_b),
            mag_b.map(|(_, mag_b)| mag_b),
            &self.mag_field_w(),
        )
    }

    /// Starts from the range burst at `t` if it can determine a start.
    pub(super) fn try_range_start(&mut self, t: f64) {
        if !self.range_burst.is_ready(t, self.rig.pair_count()) {
            return;
        }
        let ranges = self.range_burst.ranges();
        let (q_ref, heading_known) = self.start_reference(t);
        // With a magnetometer heading, yaw is known to the configured σ:
        // left free, two responders and small lever arms determine it so
        // poorly (σ ~ 1 rad) that unknown range biases move the start by
        // far more than their linearised effect, and the filter starts
        // inconsistent. An AHRS's heading (the kinematic model) stays free:
        // before take-off it can be tenths of a radian off (seen on the
        // paper's logs), enough to pull the start into the mirror image of
        // two distant responders.
        let priors = Priors {
            height: height_prior(t, self.inputs.rangefinder, &q_ref, self.rig.target_height),
            yaw_sigma: heading_known.then_some(self.config.initial.yaw_sigma),
        };
        let starts = multilaterate_all(&ranges, &q_ref, &priors);
        let Some(best) = starts.first() else {
            return;
        };
        if !best.is_acceptable() {
            return;
        }
        // Every other well-supported minimum becomes a hypothesis of the
        // bank, started exactly as the best is (each from the same carried
        // biases), then swapped out; the best starts last, as the primary.
        let carried = self.carried.clone();
        let (blocks, carried_offsets) = (self.primary.blocks, self.primary.carried_offsets);
        self.bank.alternatives.clear();
        self.bank.split = false;
        for alternative in starts.iter().skip(1).take(MAX_STARTS - 1) {
            if !alternative.is_acceptable() {
                continue;
            }
            self.carried = carried.clone();
            self.begin(t, alternative, q_ref);
            let mut h = Hypothesis::empty(t, blocks, carried_offsets);
            core::mem::swap(&mut self.primary, &mut h);
            self.bank.alternatives.push(h);
        }
        if !self.bank.alternatives.is_empty() {
            self.integrity.ambiguous_starts += 1;
        }
        self.carried = carried;
        self.begin(t, best, q_ref);
    }

    /// Starts from the TDoA burst at `t` if it can determine a start.
    pub(super) fn try_tdoa_start(&mut self, t: f64) {
        if !self.tdoa_burst.is_ready(t) {
            return;
        }
        let burst = self.tdoa_burst.diffs();
        // Time differences from one antenna near the body origin say nothing
        // of the heading: the start's yaw is the reference's (the
        // magnetometer's, else zero), uncertain by `initial.yaw_sigma`, as
        // for a range start whose lever arms do not determine it.
        let (q_ref, _) = self.start_reference(t);
        let height = height_prior(t, self.inputs.rangefinder, &q_ref, self.rig.target_height);
        let Some(start) = multilaterate_tdoa(&burst, &q_ref, height) else {
            return;
        };
        if !start.is_acceptable() || start.inlier_fraction < TDOA_START_MIN_INLIERS {
            return;
        }
        self.begin(t, &start, q_ref);
    }

    /// The primary filter begins at `t` from `start` ([`start_filter`]),
    /// with the slow states of the filter carried over a restart.
    fn begin(&mut self, t: f64, start: &Start, q_ref: UnitQuaternion<f64>) {
        let layout = self.layout();
        let carried = self.carried.take();
        let h = &mut self.primary;
        h.ekf = start_filter(&self.config, &layout, start, &q_ref, carried.as_ref());
        if self.config.motion_model == MotionModel::Kinematic && self.inputs.attitude.is_some() {
            // q_ahrs = Rz(ψ_off) q_wb and q_wb = Rz(yaw) q_ahrs give ψ_off = −yaw.
            let sigma = self.config.initial.yaw_sigma;
            StateHelper::switch_on_yaw_offset(
                &mut h.ekf,
                &layout,
                &mut h.blocks,
                -start.yaw,
                sigma * sigma,
            );
        }
        // Biases learned before a restart stay learned; fresh ones are held
        // until the MAV has moved.
        h.bias_hold_from = (layout.range_bias && carried.is_none()).then_some(start.p_tb_w);
        h.carried_offsets = carried.is_some() && h.blocks.tdoa_offsets;
        if !h.carried_offsets {
            h.blocks.tdoa_offsets = false;
        }
        StateHelper::update_active_dim(&mut h.ekf, &layout, &h.blocks);
        h.t_state = t;
        h.uwb_gated_history = 0;
        h.weak_since = None;
        h.burst = Default::default();
        self.initialized = true;
        self.noise.started(t);
        self.monitor.reset();
        self.new_segment();
        self.range_burst.clear();
        if let Some((_, gyro_b, accel_b)) = self.inputs.last_imu {
            self.inputs.last_imu = Some((t, gyro_b, accel_b));
        }
    }

    /// Drops the diverged position, velocity and attitude and starts again
    /// from multilateration on the next burst of ranges; sensor biases and
    /// offsets are carried over (they change slowly and are still good).
    pub(super) fn restart(&mut self) {
        if self.bank.running_alternative {
            // An alternative of the bank asks to restart: it is dropped.
            self.bank.alternative_failed = true;
            return;
        }
        self.bank.alternatives.clear();
        self.primary.weak_since = None;
        self.monitor.reset();
        self.restarts += 1;
        self.primary.uwb_gated_history = 0;
        self.carried = Some(self.primary.ekf.clone());
        self.initialized = false;
        self.range_burst.clear();
        self.tdoa_burst.clear();
    }
}
