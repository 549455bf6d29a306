//! The Gaussian-sum bank of an ambiguous start: every well-supported
//! multilateration minimum runs as a hypothesis with the primary's code,
//! until the evidence decides between them; meanwhile the output is the
//! bank's moment-matched mixture.

use alloc::vec::Vec;
use core::mem;

use nalgebra::Vector3;

#[cfg(not(feature = "std"))]
use num_traits::Float;

use super::link_screen::LinkScreen;
use super::tdoa_fault::BurstTest;
use super::Engine;
use crate::event::Event;
use crate::filter::Ekf;
use crate::fusion::output::HPL_SIGMAS;
use crate::init::MAX_STARTS;
use crate::state::{ErrCov, ErrVec};
use crate::state_helper::Blocks;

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

/// One hypothesis: every part of the engine's state that the fusion
/// changes per filter. The engine's [`Engine::primary`] is the primary
/// hypothesis; an alternative is swapped in to fuse an event with the same
/// code.
///
/// The smoother's record ([`Engine::transition`], [`Engine::last_prior`])
/// is the primary's alone: alternatives are fused with recording off, and
/// every swap or prune of the bank starts a new smoother segment
/// ([`Engine::starts`]), since the filter the estimate comes from changes
/// there and the RTS recursion must not cross that.
#[derive(Clone, Debug)]
pub(super) struct Hypothesis {
    pub ekf: Ekf,
    /// Time of the state, s.
    pub t_state: f64,
    /// The optional blocks switched on.
    pub blocks: Blocks,
    /// The TDoA offsets were carried over a restart (already learned).
    pub carried_offsets: bool,
    /// Where the MAV was first known to better than
    /// [`super::BIAS_LEARNING_TRAVEL`] while the range biases are still
    /// held (a consider state; NaN while its position is not yet known that
    /// well), `None` once they are learned.
    pub bias_hold_from: Option<Vector3<f64>>,
    /// Bit k set: the k-th latest UWB measurement offered was gated.
    pub uwb_gated_history: u64,
    /// Since when its likelihood has been [`PRUNE_LOG_RATIO`] below the best's.
    pub weak_since: Option<f64>,
    pub failed: bool,
    /// The burst test of its time differences, and whether it coasts
    /// without them ([`super::tdoa_fault`]).
    pub burst: BurstTest,
    /// The link screen of its time differences ([`super::link_screen`]).
    pub links: LinkScreen,
}

impl Hypothesis {
    /// A hypothesis at `t` with no filter yet and the given blocks.
    pub fn empty(t: f64, blocks: Blocks, carried_offsets: bool) -> Self {
        Self {
            ekf: Ekf::new(Default::default(), ErrCov::zeros()),
            t_state: t,
            blocks,
            carried_offsets,
            bias_hold_from: None,
            uwb_gated_history: 0,
            weak_since: None,
            failed: false,
            burst: BurstTest::default(),
            links: LinkScreen::default(),
        }
    }
}

/// The alternatives to the primary and what the fusion of one reports.
#[derive(Clone, Debug)]
pub(super) struct Bank {
    /// Empty unless the start was ambiguous (capacity reserved when built).
    pub alternatives: Vec<Hypothesis>,
    /// An alternative is swapped in and being fused.
    pub running_alternative: bool,
    /// The alternative being fused has failed (a restart it asked for).
    pub alternative_failed: bool,
    /// The bank is a burst's split (a filter fusing the time differences
    /// and one coasting without them), not an ambiguous start's: the two
    /// weigh equally and neither is decided against by its likelihood.
    pub split: bool,
    /// A burst of time differences may split the filter (a switch for
    /// tests only).
    pub splitting: bool,
}

impl Default for Bank {
    fn default() -> Self {
        Self {
            alternatives: Vec::with_capacity(MAX_STARTS),
            running_alternative: false,
            alternative_failed: false,
            split: false,
            splitting: true,
        }
    }
}

impl Engine {
    /// Fuses `event` into every alternative of the bank with the primary's
    /// code: each is swapped in, the event dispatched, and swapped out,
    /// with the inputs every hypothesis shares (the latest IMU sample,
    /// target attitude, rangefinder, magnetometer and AHRS readings) put
    /// back as they were, so the primary then sees the event as if it were
    /// alone.
    pub(super) fn fuse_alternatives(&mut self, event: &Event) {
        let shared = self.inputs;
        let mut alternatives = mem::take(&mut self.bank.alternatives);
        self.bank.running_alternative = true;
        // The smoother's record is the primary's: the alternatives'
        // predictions must not multiply into its transition or prior.
        let record_priors = mem::replace(&mut self.record.on, false);
        for h in alternatives.iter_mut() {
            mem::swap(&mut self.primary, h);
            self.bank.alternative_failed = false;
            self.dispatch(event);
            let failed = self.bank.alternative_failed || !self.filter_is_sane();
            mem::swap(&mut self.primary, h);
            h.failed = failed;
            self.inputs = shared;
        }
        self.bank.running_alternative = false;
        self.record.on = record_priors;
        let before = alternatives.len();
        alternatives.retain(|h| !h.failed);
        self.integrity.hypotheses_pruned += (before - alternatives.len()) as u64;
        if alternatives.len() != before {
            self.new_segment();
        }
        self.bank.alternatives = alternatives;
    }

    /// Drops the primary hypothesis; the most likely alternative takes its
    /// place.
    pub(super) fn reject_primary(&mut self) {
        let bank = &mut self.bank.alternatives;
        let Some(k) = (0..bank.len()).max_by(|&a, &b| {
            let (la, lb) = (bank[a].ekf.log_likelihood, bank[b].ekf.log_likelihood);
            la.total_cmp(&lb)
        }) else {
            return;
        };
        let mut h = bank.swap_remove(k);
        // The dropped primary's `failed` flag is of no further use.
        mem::swap(&mut self.primary, &mut h);
        self.integrity.hypotheses_pruned += 1;
        self.new_segment();
    }

    /// Prunes the hypotheses the evidence has decided against (their
    /// likelihood [`PRUNE_LOG_RATIO`] below the best's for [`PRUNE_HOLD`]),
    /// and those that have converged onto a more likely one.
    pub(super) fn review_bank(&mut self) {
        let t = self.primary.t_state;
        let split = self.bank.split;
        let primary = &self.primary.ekf;
        let bank = &mut self.bank.alternatives;
        let best = bank
            .iter()
            .map(|h| h.ekf.log_likelihood)
            .fold(primary.log_likelihood, f64::max);
        let decided = |weak_since: &mut Option<f64>, ll: f64| {
            if split {
                // Nothing both of a split's hypotheses saw can tell that the
                // differences are at fault: the split ends only when the
                // coasting one's differences are consistent again.
                false
            } else if best - ll > PRUNE_LOG_RATIO {
                let since = *weak_since.get_or_insert(t);
                t - since >= PRUNE_HOLD
            } else {
                *weak_since = None;
                false
            }
        };
        for h in bank.iter_mut() {
            h.failed = decided(&mut h.weak_since, h.ekf.log_likelihood);
        }
        // A coasting hypothesis whose time differences are consistent
        // again ends the split: they no longer dispute the filter that kept
        // fusing them.
        for h in bank.iter_mut() {
            if h.burst.suspended && h.burst.consistent {
                h.failed = true;
            }
        }
        // One place, two filters: keep the more likely.
        for a in 0..bank.len() {
            let near_primary = (bank[a].ekf.x.p_tb_w - primary.x.p_tb_w).norm() < MERGE_DISTANCE;
            // A split ends where its two agree: the filter that kept
            // fusing stays.
            if near_primary && (split || bank[a].ekf.log_likelihood <= primary.log_likelihood) {
                bank[a].failed = true;
            }
            for b in 0..bank.len() {
                let (ha, hb) = (&bank[a], &bank[b]);
                if a != b
                    && !hb.failed
                    && (ha.ekf.x.p_tb_w - hb.ekf.x.p_tb_w).norm() < MERGE_DISTANCE
                    && (ha.ekf.log_likelihood, a) < (hb.ekf.log_likelihood, b)
                {
                    bank[a].failed = true;
                }
            }
        }
        let before = bank.len();
        bank.retain(|h| !h.failed);
        let pruned = before - bank.len();
        let mut weak_since = self.primary.weak_since;
        let primary_decided = decided(&mut weak_since, primary.log_likelihood);
        let primary_merged = !split
            && bank.iter().any(|h| {
                (h.ekf.x.p_tb_w - primary.x.p_tb_w).norm() < MERGE_DISTANCE
                    && h.ekf.log_likelihood > primary.log_likelihood
            });
        self.integrity.hypotheses_pruned += pruned as u64;
        if pruned != 0 {
            self.new_segment();
        }
        self.primary.weak_since = weak_since;
        if primary_decided || primary_merged {
            self.reject_primary();
        }
    }

    /// The bank's Gaussian sum collapsed to one Gaussian with the same mean
    /// and covariance (moment matching), the weights normalised from the
    /// hypotheses' likelihoods; the error states measured from the primary.
    pub(super) fn mixture(&self) -> Ekf {
        let primary = &self.primary.ekf;
        let bank = &self.bank.alternatives;
        let best = bank
            .iter()
            .map(|h| h.ekf.log_likelihood)
            .fold(primary.log_likelihood, f64::max);
        let members = core::iter::once(primary).chain(bank.iter().map(|h| &h.ekf));
        let mut weights = [0.0f64; MAX_STARTS + 1];
        let mut deltas = [ErrVec::zeros(); MAX_STARTS + 1];
        let mut total = 0.0;
        let mut dim = 0;
        for (k, ekf) in members.clone().enumerate().take(MAX_STARTS + 1) {
            // A burst's split weighs its two equally: one fused the time
            // differences, the other only tested them, and what both saw
            // cannot tell whether the differences are at fault.
            weights[k] = if self.bank.split {
                1.0
            } else {
                (ekf.log_likelihood - best).exp()
            };
            total += weights[k];
            deltas[k] = crate::smoother::difference(&ekf.x, &primary.x);
            dim = dim.max(ekf.active_dim);
        }
        let count = (1 + bank.len()).min(MAX_STARTS + 1);
        // A live hypothesis is not yet decided against: its weight is kept
        // at a floor that keeps its mean inside the output's protection
        // level (and 99.9% ellipsoid), so the output never picks one.
        let mut floored = 0.0;
        for w in weights.iter_mut().take(count) {
            *w = (*w / total).max(MIXTURE_WEIGHT_FLOOR);
            floored += *w;
        }
        let mut mean = ErrVec::zeros();
        for k in 0..count {
            weights[k] /= floored;
            mean += deltas[k] * weights[k];
        }
        let mut p = ErrCov::zeros();
        for (k, ekf) in members.enumerate().take(count) {
            let d = deltas[k] - mean;
            p += (ekf.p + d * d.transpose()) * weights[k];
        }
        let mut x = primary.x.clone();
        x.inject(&mean);
        let mut out = Ekf::new(x, p);
        out.active_dim = dim;
        out.log_likelihood = best;
        out
    }
}
