//! The integrity monitor: a χ² test of the normalised innovations over
//! windows of [`MONITOR_WINDOW`]. On an alarm it first asks whether one UWB
//! pair explains it, as RAIM's fault exclusion does, and excludes that pair
//! for [`MONITOR_EXCLUSION`]; otherwise it inflates a covariance that the
//! innovations say is too small, or restarts a filter that is lost.

use super::Engine;
use crate::config::FlowModel;
use crate::event::{Measurement, Sensor};
use crate::gating::chi2_threshold;
use crate::state_helper::StateHelper;
#[cfg(not(feature = "std"))]
use num_traits::Float;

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
/// How long the measurements of an excluded UWB pair are skipped, s (five
/// windows). Then the pair is readmitted, and excluded again when it
/// explains another alarm.
pub const MONITOR_EXCLUSION: f64 = 5.0 * MONITOR_WINDOW;
/// UWB pairs whose sums a window keeps; a window with more pairs than
/// this keeps the others in its total only, and cannot exclude them.
pub const MONITOR_PAIRS: usize = 16;
/// Pairs excluded at once at most; an alarm explained by a further pair
/// inflates instead.
pub const MONITOR_MAX_EXCLUDED: usize = 2;

/// A UWB pair the monitor tests and can exclude: the antenna pair of a
/// range ([`crate::rig::Rig::pair`]), or the two antenna pairs of a time
/// difference (the requester with each responder), lower index first, so
/// that a difference and its negative are one pair.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UwbPair {
    /// A two-way range's antenna pair.
    Range(usize),
    /// A time difference's antenna pairs.
    Tdoa(usize, usize),
}

/// One pair's sums over a window.
#[derive(Clone, Copy, Debug)]
struct PairSums {
    pair: UwbPair,
    nis: f64,
    dof: f64,
}

const NO_PAIR: PairSums = PairSums {
    pair: UwbPair::Range(usize::MAX),
    nis: 0.0,
    dof: 0.0,
};

/// The monitor's running window: sums of the normalised innovations
/// squared of every fused measurement and of their degrees of freedom,
/// the same per UWB pair (the first [`MONITOR_PAIRS`] seen in the window),
/// and the pairs excluded with the time they are readmitted.
#[derive(Clone, Copy, Debug)]
pub(super) struct Monitor {
    from: f64,
    nis: f64,
    dof: f64,
    pairs: [PairSums; MONITOR_PAIRS],
    n_pairs: usize,
    excluded: [Option<(UwbPair, f64)>; MONITOR_MAX_EXCLUDED],
    /// Exclusion is tried on an alarm (a switch for tests only).
    pub(super) excluding: bool,
}

impl Default for Monitor {
    fn default() -> Self {
        Self {
            from: f64::NAN,
            nis: 0.0,
            dof: 0.0,
            pairs: [NO_PAIR; MONITOR_PAIRS],
            n_pairs: 0,
            excluded: [None; MONITOR_MAX_EXCLUDED],
            excluding: true,
        }
    }
}

impl Monitor {
    /// A fresh window from `t`; the exclusions stand.
    fn next_window(&mut self, t: f64) {
        self.from = t;
        self.nis = 0.0;
        self.dof = 0.0;
        self.n_pairs = 0;
    }

    /// A fresh monitor (a start): no window, nothing excluded.
    pub(super) fn reset(&mut self) {
        *self = Self {
            excluding: self.excluding,
            ..Self::default()
        };
    }

    fn add(&mut self, pair: Option<UwbPair>, nis: f64, dof: f64) {
        self.nis += nis;
        self.dof += dof;
        let Some(pair) = pair else {
            return;
        };
        let used = &mut self.pairs[..self.n_pairs];
        if let Some(sums) = used.iter_mut().find(|s| s.pair == pair) {
            sums.nis += nis;
            sums.dof += dof;
        } else if self.n_pairs < MONITOR_PAIRS {
            self.pairs[self.n_pairs] = PairSums { pair, nis, dof };
            self.n_pairs += 1;
        }
    }

    /// True while `pair` is excluded at `t`; an exclusion that has run out
    /// is dropped (the pair is readmitted).
    pub(super) fn excludes(&mut self, pair: UwbPair, t: f64) -> bool {
        for slot in self.excluded.iter_mut() {
            if let Some((excluded, until)) = *slot {
                if excluded == pair {
                    if t < until {
                        return true;
                    }
                    *slot = None;
                }
            }
        }
        false
    }

    /// The pairs excluded now, with the time each is readmitted, s.
    fn exclusions(&self) -> impl Iterator<Item = (UwbPair, f64)> + '_ {
        self.excluded.iter().flatten().copied()
    }

    /// Excludes `pair` until `until`, if there is room.
    fn exclude(&mut self, pair: UwbPair, until: f64) -> bool {
        match self.excluded.iter_mut().find(|s| s.is_none()) {
            Some(slot) => {
                *slot = Some((pair, until));
                true
            }
            None => false,
        }
    }

    /// The one pair that explains the window's alarm ([`isolate`]).
    fn isolate(&self) -> Option<UwbPair> {
        let sums = self.pairs[..self.n_pairs].iter().map(|s| (s.nis, s.dof));
        isolate((self.nis, self.dof), sums).map(|k| self.pairs[k].pair)
    }
}

/// The index of the one pair whose sums explain an alarm of the window's
/// `total` (NIS sum, degrees of freedom): the window without it passes the
/// monitor's χ² test, and its own sum fails its own test at the same
/// false-alarm probability [`MONITOR_FALSE_ALARM`]. The rest must hold at
/// least the degrees of freedom a window needs to be tested. `None` when no
/// pair does, or when more than one does (the alarm does not say which).
pub fn isolate(total: (f64, f64), pairs: impl Iterator<Item = (f64, f64)>) -> Option<usize> {
    let passes = |nis: f64, dof: f64| {
        nis <= chi2_threshold(dof.round().max(1.0) as usize, 1.0 - MONITOR_FALSE_ALARM)
    };
    let mut found = None;
    for (k, (nis, dof)) in pairs.enumerate() {
        let (rest_nis, rest_dof) = (total.0 - nis, total.1 - dof);
        if dof > 0.0
            && rest_dof >= MONITOR_MIN_DOF
            && passes(rest_nis, rest_dof)
            && !passes(nis, dof)
        {
            if found.is_some() {
                return None;
            }
            found = Some(k);
        }
    }
    found
}

impl Engine {
    /// The UWB pair of a range or time difference, or `None` for any other
    /// measurement or an unknown antenna.
    pub(super) fn uwb_pair(&self, measurement: &Measurement) -> Option<UwbPair> {
        match *measurement {
            Measurement::Uwb {
                requester,
                responder,
                ..
            } => self.rig.pair(requester, responder).map(UwbPair::Range),
            Measurement::Tdoa {
                requester,
                responder_a,
                responder_b,
                ..
            } => {
                let a = self.rig.pair(requester, responder_a)?;
                let b = self.rig.pair(requester, responder_b)?;
                Some(UwbPair::Tdoa(a.min(b), a.max(b)))
            }
            _ => None,
        }
    }

    /// True when the monitor has excluded `pair` at `t`: its measurement
    /// is skipped (and counted as such, and in
    /// [`super::IntegrityCounters::monitor_excluded`]).
    pub(super) fn monitor_excludes(&mut self, pair: UwbPair, t: f64) -> bool {
        let excluded = self.monitor.excludes(pair, t);
        if excluded && !self.bank.running_alternative {
            self.integrity.monitor_excluded += 1;
        }
        excluded
    }

    /// The UWB pairs the fault monitor has excluded now, each with the
    /// time it is readmitted, s.
    pub fn monitor_exclusions(&self) -> impl Iterator<Item = (UwbPair, f64)> + '_ {
        self.monitor.exclusions()
    }

    /// Switches the monitor's pair exclusion off (or on again): an alarm
    /// then only inflates or restarts. For tests that compare the two.
    #[doc(hidden)]
    pub fn set_monitor_exclusion(&mut self, on: bool) {
        self.monitor.excluding = on;
    }

    /// Adds a fused measurement's normalised innovation squared to the
    /// monitor's window (and to its UWB pair's sums); at the window's end,
    /// tests the window's sum against the χ² quantile of its degrees of
    /// freedom at [`MONITOR_FALSE_ALARM`]. On an alarm that one UWB pair
    /// explains ([`isolate`]) the pair is excluded for
    /// [`MONITOR_EXCLUSION`]: the rest of the window is consistent, so the
    /// covariance stays. Otherwise the covariance is inflated by the
    /// window's ratio of the sum to its degrees of freedom (the factor
    /// that would have made it consistent); a ratio beyond
    /// [`MONITOR_MAX_INFLATION`] restarts the filter instead.
    pub(super) fn monitor_add(&mut self, sensor: Sensor, pair: Option<UwbPair>, nis: f64) {
        let dof = match sensor {
            Sensor::Uwb | Sensor::Tdoa | Sensor::Rangefinder | Sensor::Baro => 1.0,
            Sensor::Flow => match self.config.filter.flow_model {
                FlowModel::Full => 2.0,
                FlowModel::Augmented => 3.0,
            },
            Sensor::Mag | Sensor::Attitude => 3.0,
            _ => return,
        };
        let t = self.primary.t_state;
        if !(self.monitor.from.is_finite() && t >= self.monitor.from) {
            self.monitor.next_window(t);
        }
        self.monitor.add(pair, nis, dof);
        if t - self.monitor.from < MONITOR_WINDOW {
            return;
        }
        let (sum, dof) = (self.monitor.nis, self.monitor.dof);
        if dof >= MONITOR_MIN_DOF
            && sum > chi2_threshold(dof.round() as usize, 1.0 - MONITOR_FALSE_ALARM)
        {
            self.integrity.monitor_alarms += 1;
            if self.monitor.excluding {
                if let Some(pair) = self.monitor.isolate() {
                    if self.monitor.exclude(pair, t + MONITOR_EXCLUSION) {
                        self.integrity.monitor_exclusions += 1;
                        self.monitor.next_window(t);
                        return;
                    }
                }
            }
            let factor = sum / dof;
            if factor > MONITOR_MAX_INFLATION && self.bank.alternatives.is_empty() {
                self.integrity.monitor_restarts += 1;
                self.restart();
                return;
            }
            StateHelper::inflate(&mut self.primary.ekf, factor.min(MONITOR_MAX_INFLATION));
            self.integrity.monitor_inflations += 1;
        }
        self.monitor.next_window(t);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The χ² quantile of the monitor's test.
    fn limit(dof: usize) -> f64 {
        chi2_threshold(dof, 1.0 - MONITOR_FALSE_ALARM)
    }

    #[test]
    fn one_pair_that_explains_the_alarm_is_isolated() {
        // Eight pairs of 17 ranges each, seven consistent (NIS sum = dof),
        // one with a 3σ bias: 17 · 10.
        let mut pairs = [(17.0, 17.0); 8];
        pairs[5] = (170.0, 17.0);
        let total = pairs.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
        assert!(total.0 > limit(136), "the window must alarm");
        assert_eq!(isolate(total, pairs.iter().copied()), Some(5));
    }

    #[test]
    fn an_alarm_no_single_pair_explains_is_not_isolated() {
        // Every pair a little too large (a covariance too small): no pair
        // fails its own test, and none removed lets the rest pass.
        let pairs = [(34.0, 17.0); 8];
        let total = pairs.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
        assert!(total.0 > limit(136));
        assert_eq!(isolate(total, pairs.iter().copied()), None);
        // Two faulty pairs: removing either leaves the other failing.
        let mut pairs = [(17.0, 17.0); 8];
        pairs[1] = (170.0, 17.0);
        pairs[6] = (170.0, 17.0);
        let total = pairs.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
        assert_eq!(isolate(total, pairs.iter().copied()), None);
        // The faulty pair is the alarm, but the other sensors' share of it
        // (flow, say, 200 dof at twice their σ) fails without the pair.
        let mut pairs = [(17.0, 17.0); 8];
        pairs[2] = (170.0, 17.0);
        let total = (136.0 + 153.0 + 400.0, 136.0 + 200.0);
        assert_eq!(isolate(total, pairs.iter().copied()), None);
    }

    #[test]
    fn a_pair_is_not_isolated_when_the_rest_is_too_small_to_test() {
        // One other measurement only: the rest says nothing.
        let pairs = [(170.0, 17.0), (1.0, 1.0)];
        assert_eq!(isolate((171.0, 18.0), pairs.iter().copied()), None);
    }

    #[test]
    fn exclusions_run_out_and_the_window_keeps_a_bounded_table() {
        let mut m = Monitor::default();
        assert!(m.exclude(UwbPair::Range(3), 10.0));
        assert!(m.exclude(UwbPair::Tdoa(0, 2), 12.0));
        assert!(!m.exclude(UwbPair::Range(1), 12.0), "room for two only");
        assert!(m.excludes(UwbPair::Range(3), 9.9));
        assert!(!m.excludes(UwbPair::Range(1), 9.9));
        assert!(!m.excludes(UwbPair::Range(3), 10.0), "readmitted");
        assert!(!m.excludes(UwbPair::Range(3), 9.0), "dropped once run out");
        assert_eq!(m.exclusions().count(), 1);
        m.next_window(0.0);
        assert_eq!(m.exclusions().count(), 1, "a window keeps the exclusions");
        for k in 0..MONITOR_PAIRS + 4 {
            m.add(Some(UwbPair::Range(k)), 2.0, 1.0);
            m.add(Some(UwbPair::Range(k)), 2.0, 1.0);
        }
        assert_eq!(m.n_pairs, MONITOR_PAIRS);
        assert_eq!(m.dof, 2.0 * (MONITOR_PAIRS + 4) as f64);
        assert!(m.pairs.iter().all(|s| s.dof == 2.0 && s.nis == 4.0));
        m.reset();
        assert_eq!(m.exclusions().count(), 0);
    }
}
