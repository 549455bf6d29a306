//! A burst of time differences far outside their model: the state or the
//! differences are wrong, and nothing in the differences says which. The
//! filter splits in two, one hypothesis fusing the differences as before,
//! the other coasting without them (on the IMU and the other sensors) from
//! where it was before the burst pulled it, and the output covers both
//! until the coasting one's differences are consistent again
//! (docs/models.md, "A burst of time differences: the split").
//!
//! The case this is for: a Crazyflie that lands beside anchors on the
//! floor loses their direct paths (its antenna a few centimetres above the
//! floor), and every difference with such an anchor jumps by metres, the
//! ceiling's echo instead of the direct path. The jumped differences agree
//! with each other on a place near the ceiling, the filter follows them
//! there, and once it has, its innovations are small again: only the burst
//! itself gives the fault away.

use crate::filter::Outcome;
use crate::state::ErrVec;

use super::Engine;

/// Differences (fused or gated) in the burst test's window.
pub const BURST_WINDOW: usize = 32;
/// The window's statistic: its [`BURST_RANK`]-th smallest normalised
/// innovation squared (0-based), about the 75th percentile, so that 7
/// outliers of 32 (the heavy tails, which the robust loss takes) make no
/// burst, and the jumped differences of a few links (a third to all of
/// them on the UTIL landings) do.
pub const BURST_RANK: usize = 24;
/// The statistic's limit for a burst. Were the window's 32 innovations
/// independent, 8 or more of them would exceed 4.48 with probability 10⁻⁵
/// under the model (`tests::limits_have_their_false_alarms`). They are not:
/// a link's error is correlated over about a second and every difference
/// shares its links with the next, so a window holds fewer independent
/// samples, and on the simulated flights of `tests/tdoa_burst.rs` (`cargo test
/// -p relnav-sim --test tdoa_burst -- --nocapture` prints them), whose
/// model is right, the model's own differences make 0, 1 and 4 bursts in
/// 40 s (splits that change neither the RMSE nor the NEES there).
pub const BURST_LIMIT: f64 = 4.48;
/// Where a burst began: the blocks of [`BURST_WINDOW`] differences before
/// the burst whose statistic exceeds the 10⁻³ point of independent samples
/// (8 of 32 χ²₁ variables beyond 3.36); their pull is taken back from the
/// coasting hypothesis, and that of the last block before them.
pub const ONSET_LIMIT: f64 = 3.36;
/// Blocks of [`BURST_WINDOW`] differences whose pull is kept, for the onset.
pub const ONSET_BLOCKS: usize = 8;

/// One hypothesis's burst test: the latest normalised innovations squared
/// of its time differences, the pull its fused differences gave its state
/// (per block of [`BURST_WINDOW`] differences, with the block's statistic,
/// the latest [`ONSET_BLOCKS`]), and whether it coasts without them.
#[derive(Clone, Copy, Debug)]
pub(super) struct BurstTest {
    nis: [f64; BURST_WINDOW],
    len: usize,
    next: usize,
    /// The pull of the block being filled, and its differences so far.
    pull: ErrVec,
    in_block: usize,
    /// Completed blocks (pull, statistic), the newest at `newest`.
    blocks: [(ErrVec, f64); ONSET_BLOCKS],
    n_blocks: usize,
    newest: usize,
    /// The hypothesis coasts: its time differences are tested, not fused.
    pub suspended: bool,
    /// A coasting hypothesis's latest window was consistent: the bank ends
    /// the split.
    pub consistent: bool,
}

impl Default for BurstTest {
    fn default() -> Self {
        Self {
            nis: [0.0; BURST_WINDOW],
            len: 0,
            next: 0,
            pull: ErrVec::zeros(),
            in_block: 0,
            blocks: [(ErrVec::zeros(), 0.0); ONSET_BLOCKS],
            n_blocks: 0,
            newest: 0,
            suspended: false,
            consistent: false,
        }
    }
}

impl BurstTest {
    /// Adds a difference's normalised innovation squared and the correction
    /// `dx` it made to the state (zero unless fused); with a full window,
    /// its statistic (the [`BURST_RANK`]-th smallest).
    fn push(&mut self, nis: f64, dx: &ErrVec) -> Option<f64> {
        self.nis[self.next] = nis;
        self.next = (self.next + 1) % BURST_WINDOW;
        self.len = (self.len + 1).min(BURST_WINDOW);
        self.pull += dx;
        self.in_block += 1;
        if self.len < BURST_WINDOW {
            return None;
        }
        let mut sorted = self.nis;
        sorted.sort_unstable_by(|a, b| a.total_cmp(b));
        let statistic = sorted[BURST_RANK];
        if self.in_block >= BURST_WINDOW {
            // The window is this block's differences: the block closes.
            self.newest = (self.newest + 1) % ONSET_BLOCKS;
            self.blocks[self.newest] = (self.pull, statistic);
            self.n_blocks = (self.n_blocks + 1).min(ONSET_BLOCKS);
            self.pull = ErrVec::zeros();
            self.in_block = 0;
        }
        Some(statistic)
    }

    /// Empties the window (a decision was made on it); the block being
    /// filled goes on into the next window's.
    fn clear_window(&mut self) {
        self.len = 0;
        self.next = 0;
        self.in_block = 0;
    }

    /// Fuses the time differences again.
    pub fn resume(&mut self) {
        self.suspended = false;
        self.consistent = false;
        self.clear_window();
    }

    /// The pull since the burst began: the block being filled, the
    /// completed blocks back to the newest whose statistic is within
    /// [`ONSET_LIMIT`], and that one.
    fn pull_since_onset(&self) -> ErrVec {
        let mut pull = self.pull;
        for k in 0..self.n_blocks {
            let (block, statistic) = self.blocks[(self.newest + ONSET_BLOCKS - k) % ONSET_BLOCKS];
            pull += block;
            if statistic <= ONSET_LIMIT {
                break;
            }
        }
        pull
    }
}

impl Engine {
    /// Switches the split on a burst of time differences off (or on
    /// again). For tests that compare the two.
    #[doc(hidden)]
    pub fn set_tdoa_split(&mut self, on: bool) {
        self.bank.splitting = on;
    }

    /// True while the hypothesis being fused coasts without its time
    /// differences.
    pub(super) fn tdoa_suspended(&self) -> bool {
        self.primary.burst.suspended
    }

    /// After a difference's update from the state `before`: the burst test
    /// on its normalised innovation squared with the correction it made.
    pub(super) fn tdoa_updated(&mut self, outcome: Outcome, before: &crate::state::NominalState) {
        match outcome {
            Outcome::Fused(nis) => {
                let dx = crate::smoother::difference(&self.primary.ekf.x, before);
                self.tdoa_burst_test(nis, &dx);
            }
            Outcome::Gated(nis) => self.tdoa_burst_test(nis, &ErrVec::zeros()),
            _ => {}
        }
    }

    /// The burst test of the hypothesis being fused, on a difference's
    /// normalised innovation squared `nis` (fused, gated, or only tested
    /// while it coasts) and the correction `dx` it made. A burst splits a
    /// lone filter: the new hypothesis coasts from its state with the pull
    /// of the differences since the burst began taken back; a coasting
    /// hypothesis whose differences are consistent again ends the split
    /// ([`Engine::review_bank`]), or, left alone (the filter fusing them
    /// failed), fuses them again.
    pub(super) fn tdoa_burst_test(&mut self, nis: f64, dx: &ErrVec) {
        let Some(statistic) = self.primary.burst.push(nis, dx) else {
            return;
        };
        let burst = statistic > BURST_LIMIT;
        let test = &mut self.primary.burst;
        if test.suspended {
            if burst {
                test.consistent = false;
            } else if self.bank.alternatives.is_empty() && !self.bank.running_alternative {
                // Alone: the filter that kept fusing failed.
                test.resume();
                self.integrity.tdoa_resumed += 1;
            } else {
                test.consistent = true;
            }
            return;
        }
        if !burst {
            return;
        }
        test.clear_window();
        if self.primary.t_state < self.noise.frozen_until {
            // A start's first seconds are no state to coast from.
            return;
        }
        if !self.bank.splitting
            || self.bank.running_alternative
            || !self.bank.alternatives.is_empty()
        {
            // One split at a time: a bank (an ambiguous start, or a burst
            // already split) holds its hypotheses until they are decided.
            return;
        }
        let mut coasting = self.primary.clone();
        let pull = coasting.burst.pull_since_onset();
        coasting.ekf.x.inject(&(-pull));
        coasting.burst = BurstTest {
            suspended: true,
            ..BurstTest::default()
        };
        coasting.weak_since = None;
        self.primary.burst = BurstTest::default();
        self.primary.weak_since = None;
        self.bank.alternatives.push(coasting);
        self.bank.split = true;
        self.integrity.tdoa_bursts += 1;
        self.new_segment();
    }
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use super::*;
    use statrs::distribution::{Binomial, ChiSquared, ContinuousCDF, DiscreteCDF};

    /// The chance that the statistic of 32 independent χ²₁ variables
    /// exceeds `limit`: that 32 − 24 = 8 or more of them do.
    fn false_alarm(limit: f64) -> f64 {
        let exceed = 1.0 - ChiSquared::new(1.0).unwrap().cdf(limit);
        let at_least = (BURST_WINDOW - BURST_RANK) as u64;
        1.0 - Binomial::new(exceed, BURST_WINDOW as u64)
            .unwrap()
            .cdf(at_least - 1)
    }

    #[test]
    fn limits_have_their_false_alarms() {
        let onset = false_alarm(ONSET_LIMIT);
        assert!((0.8e-3..1.0e-3).contains(&onset), "{onset}");
        let burst = false_alarm(BURST_LIMIT);
        assert!((0.8e-5..1.0e-5).contains(&burst), "{burst}");
    }

    #[test]
    fn seven_outliers_of_32_are_no_burst_and_eight_are() {
        let window = |outliers: usize| {
            let mut test = BurstTest::default();
            let mut last = None;
            for k in 0..BURST_WINDOW {
                last = test.push(if k < outliers { 100.0 } else { 0.5 }, &ErrVec::zeros());
            }
            last.unwrap()
        };
        assert!(window(BURST_WINDOW - BURST_RANK - 1) <= BURST_LIMIT);
        assert!(window(BURST_WINDOW - BURST_RANK) > BURST_LIMIT);
    }

    #[test]
    fn the_pull_since_onset_goes_back_to_the_last_quiet_block() {
        let mut test = BurstTest::default();
        let mut dx = ErrVec::zeros();
        dx[6] = 1.0;
        // Three quiet blocks, two loud ones, and 5 differences of a sixth.
        for block in 0..5 {
            let nis = if block < 3 { 0.5 } else { 50.0 };
            for _ in 0..BURST_WINDOW {
                test.push(nis, &dx);
            }
        }
        for _ in 0..5 {
            test.push(50.0, &dx);
        }
        // The partial block, the two loud ones and the last quiet one.
        let expected = 5.0 + 3.0 * BURST_WINDOW as f64;
        assert_eq!(test.pull_since_onset()[6], expected);
    }
}
