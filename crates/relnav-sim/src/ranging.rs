//! The two-way time-of-flight ranging of the paper's UWB radios, eq. (6):
//! how a range comes out of a requester's two clock stamps, and what clock
//! drift, reply delay and antenna delays do to it.
//!
//! One exchange: the requester i sends a poll and stamps its departure
//! `t1` on its own clock; responder j receives it, waits its nominal reply
//! delay `δ` on *its* clock and answers; the requester stamps the reply's
//! arrival `t2`. The requester then reports (paper eq. (6))
//!
//! ```text
//! d = c (t2 − t1 − δ) / 2 − Δ
//! ```
//!
//! with `c` the speed of light and `Δ` the pair's calibrated delay
//! correction (antenna and electronics delays expressed as a distance, m).
//! The errors of a real exchange follow from the true timeline: with clock
//! rates `1 + ε_i` (requester) and `1 + ε_j` (responder) relative to true
//! time, true pair delay `τ_ij` and time of flight `d_true / c`,
//! `t2 − t1 = (1 + ε_i) (2 d_true / c + τ_ij + δ / (1 + ε_j)) + n`, so
//! `d − d_true ≈ c δ (ε_i − ε_j) / 2 + d_true ε_i + (c τ_ij / 2 − Δ) + c n / 2`:
//! drift times the reply delay is a bias per pair, a mis-calibrated `Δ` is
//! a bias per pair, and the timestamp noise `n` (the difference of two
//! stamps' errors) is the white range noise.
//!
//! The antenna *schedule* (which pairs range when) is
//! [`crate::UwbSchedule`], the recorded pattern of the paper's logs.
//!
//! Times in s, distances in m, drifts dimensionless (1 ppm = 1e-6).

use serde::{Deserialize, Serialize};

/// Speed of light in vacuum (and, to 3e-4, in air), m/s.
pub const SPEED_OF_LIGHT: f64 = 299_792_458.0;

/// Timing parameters of two-way ranging, shared by every pair of a rig.
///
/// `Default` is the ideal exchange (no reply delay, no drift, no delay
/// error), for which (6) returns the geometric range plus noise exactly;
/// the scenarios of [`crate::scenarios`] use the paper's radios'
/// order of magnitude instead ([`TwoWayRanging::dw1000`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self", default, deny_unknown_fields)]
pub struct TwoWayRanging {
    /// The responder's nominal reply delay `δ`, s, measured on its own
    /// clock and subtracted by the requester. Default 0.
    pub reply_delay: f64,
    /// Clock rate error of each requester radio, `ε_i`, dimensionless (ppm ×
    /// 1e-6), indexed like `requesters_b`; missing entries are 0. The
    /// paper's two radios each drive two antennas: give antennas of one
    /// radio the same value. Default empty (no drift).
    pub requester_drift: Vec<f64>,
    /// Clock rate error of each responder, `ε_j`, indexed like
    /// `responders_t`; missing entries are 0. Default empty.
    pub responder_drift: Vec<f64>,
    /// The pair delay correction `Δ` the requester subtracts, m (the same
    /// for every pair: a per-pair *error* is `systematic.range_bias`).
    /// Default 0.
    pub delay_correction: f64,
}

impl Default for TwoWayRanging {
    fn default() -> Self {
        Self {
            reply_delay: 0.0,
            requester_drift: Vec::new(),
            responder_drift: Vec::new(),
            delay_correction: 0.0,
        }
    }
}

impl TwoWayRanging {
    /// Decawave DW1000-like timing: a 300 µs reply delay, a 0.5 m antenna
    /// delay correction, and the given residual drifts (after the radios'
    /// carrier-offset correction; tenths of a ppm are typical).
    pub fn dw1000(requester_drift: Vec<f64>, responder_drift: Vec<f64>) -> Self {
        Self {
            reply_delay: 300e-6,
            requester_drift,
            responder_drift,
            delay_correction: 0.5,
        }
    }

    fn drift(values: &[f64], index: usize) -> f64 {
        values.get(index).copied().unwrap_or(0.0)
    }

    /// The requester's clock stamps of one exchange over `distance` (m, the
    /// true antenna distance) with range bias `bias` (m: the pair's true
    /// delay is `2 (Δ + bias) / c`, so that (6) over-reads by `bias`) and
    /// timestamp-difference noise `stamp_noise` (s).
    ///
    /// The requester's clock is read relative to the poll's departure, so
    /// `t1 = 0`: the stamps keep full precision whatever the time of day.
    pub fn exchange(
        &self,
        requester: usize,
        responder: usize,
        distance: f64,
        bias: f64,
        stamp_noise: f64,
    ) -> Exchange {
        let epsilon_i = Self::drift(&self.requester_drift, requester);
        let epsilon_j = Self::drift(&self.responder_drift, responder);
        let pair_delay = 2.0 * (self.delay_correction + bias) / SPEED_OF_LIGHT;
        let flight = 2.0 * distance / SPEED_OF_LIGHT;
        let reply = self.reply_delay / (1.0 + epsilon_j);
        // Elapsed true time, read on the requester's clock, split so that
        // the nanosecond part keeps its precision next to a 300 µs reply.
        let elapsed_fast = (flight + pair_delay) * (1.0 + epsilon_i) + stamp_noise;
        let elapsed_reply = reply * (1.0 + epsilon_i);
        Exchange {
            t1: 0.0,
            t2_minus_reply: elapsed_fast + (elapsed_reply - self.reply_delay),
            reply_delay: self.reply_delay,
        }
    }

    /// Paper eq. (6): `d = c (t2 − t1 − δ) / 2 − Δ`, m.
    pub fn range(&self, exchange: &Exchange) -> f64 {
        SPEED_OF_LIGHT * (exchange.t2_minus_reply - exchange.t1) / 2.0 - self.delay_correction
    }

    /// The σ of the stamp-difference noise (s) that gives a range noise σ
    /// of `range_sigma` (m) through (6): `σ_n = 2 σ_d / c`.
    pub fn stamp_sigma(range_sigma: f64) -> f64 {
        2.0 * range_sigma / SPEED_OF_LIGHT
    }
}

/// The requester's record of one two-way exchange.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Exchange {
    /// Departure of the poll, requester clock, s (0: the exchange's epoch).
    pub t1: f64,
    /// `t2 − δ`: the reply's arrival on the requester's clock minus the
    /// nominal reply delay, s. Stored as one number because `t2 ≈ δ` and
    /// forming `t2` first would round the nanoseconds of flight away.
    pub t2_minus_reply: f64,
    /// The nominal reply delay `δ` it was computed with, s.
    pub reply_delay: f64,
}

impl Exchange {
    /// The reply's arrival stamp `t2` on the requester's clock, s.
    pub fn t2(&self) -> f64 {
        self.t2_minus_reply + self.reply_delay
    }
}

// A list where one of these belongs would be read field by field, in order.
relnav::mapping_only!(TwoWayRanging);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ideal_exchange_returns_distance_plus_bias() {
        let ranging = TwoWayRanging::default();
        let exchange = ranging.exchange(0, 1, 3.2, 0.05, 0.0);
        assert!((ranging.range(&exchange) - 3.25).abs() < 1e-12);
        assert!((exchange.t2() - exchange.t1 - 2.0 * 3.25 / SPEED_OF_LIGHT).abs() < 1e-20);
    }

    #[test]
    fn drift_times_reply_delay_is_a_range_bias() {
        // ε_i − ε_j = 1 ppm over δ = 300 µs: c δ (ε_i − ε_j) / 2 ≈ 4.5 cm.
        let ranging = TwoWayRanging::dw1000(vec![0.5e-6], vec![0.0, -0.5e-6]);
        let exchange = ranging.exchange(0, 1, 2.0, 0.0, 0.0);
        let expected_bias = SPEED_OF_LIGHT * 300e-6 * 1e-6 / 2.0 + 2.0 * 0.5e-6;
        let error = ranging.range(&exchange) - 2.0;
        // The antenna delay correction Δ also runs on the drifting clock.
        let delay_term = 0.5 * 0.5e-6;
        assert!(
            (error - expected_bias - delay_term).abs() < 1e-6,
            "{error} vs {expected_bias}"
        );
    }

    #[test]
    fn stamp_noise_maps_to_range_noise() {
        let ranging = TwoWayRanging::dw1000(Vec::new(), Vec::new());
        let sigma = TwoWayRanging::stamp_sigma(0.03);
        let clean = ranging.range(&ranging.exchange(0, 0, 1.0, 0.0, 0.0));
        let noisy = ranging.range(&ranging.exchange(0, 0, 1.0, 0.0, sigma));
        assert!((noisy - clean - 0.03).abs() < 1e-9);
    }
}
