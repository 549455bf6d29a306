//! The integrity monitor: a χ² test of the normalised innovations over
//! windows of [`MONITOR_WINDOW`]. On an alarm it first asks whether one UWB
//! pair explains it, as RAIM's fault exclusion does, and excludes that pair
//! for [`MONITOR_EXCLUSION`] (inflating the covariance once for what the
//! pair's measurements in the window did to the state); otherwise it
//! inflates a covariance that the innovations say is too small, or
//! restarts a filter that is lost.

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
/// explains another alarm: for twice as long when that comes within this
/// time of its readmission, up to [`MONITOR_MAX_EXCLUSION`] (a pair that
/// stays faulty costs one window of its measurements per readmission).
pub const MONITOR_EXCLUSION: f64 = 5.0 * MONITOR_WINDOW;
/// The longest exclusion, s: eight times [`MONITOR_EXCLUSION`].
pub const MONITOR_MAX_EXCLUSION: f64 = 8.0 * MONITOR_EXCLUSION;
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

/// A pair excluded until `until`, or readmitted then (on probation for
/// [`MONITOR_EXCLUSION`] after it: excluded again in that time, for twice
/// as long as the last time, `length`).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Exclusion {
    pair: UwbPair,
    until: f64,
    length: f64,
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
/// and the pairs excluded (or recently readmitted).
#[derive(Clone, Copy, Debug)]
pub(super) struct Monitor {
    from: f64,
    nis: f64,
    dof: f64,
    pairs: [PairSums; MONITOR_PAIRS],
    n_pairs: usize,
    excluded: [Option<Exclusion>; MONITOR_MAX_EXCLUDED],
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

    /// True while `pair` is excluded at `t`; a pair readmitted longer
    /// than its probation ago is forgotten.
    pub(super) fn excludes(&mut self, pair: UwbPair, t: f64) -> bool {
        for slot in self.excluded.iter_mut() {
            if let Some(e) = *slot {
                if e.pair == pair {
                    if t < e.until {
                        return true;
                    }
                    if t >= e.until + MONITOR_EXCLUSION {
                        *slot = None;
                    }
                }
            }
        }
        false
    }

    /// The pairs excluded at `t`, with the time each is readmitted, s.
    fn exclusions(&self, t: f64) -> impl Iterator<Item = (UwbPair, f64)> + '_ {
        self.excluded
            .iter()
            .flatten()
            .filter(move |e| t < e.until)
            .map(|e| (e.pair, e.until))
    }

    /// Excludes `pair` from `t`: for [`MONITOR_EXCLUSION`], or for twice
    /// its last exclusion while it is on probation (at most
    /// [`MONITOR_MAX_EXCLUSION`]). A new pair takes a free slot, or one
    /// whose pair is readmitted; false when every slot's pair is excluded.
    fn exclude(&mut self, pair: UwbPair, t: f64) -> bool {
        let probation = |e: &Exclusion| t >= e.until && t < e.until + MONITOR_EXCLUSION;
        if let Some(e) = self.excluded.iter_mut().flatten().find(|e| e.pair == pair) {
            let length = if probation(e) {
                (2.0 * e.length).min(MONITOR_MAX_EXCLUSION)
            } else {
                MONITOR_EXCLUSION
            };
            *e = Exclusion {
                pair,
                until: t + length,
                length,
            };
            return true;
        }
        let free = self.excluded.iter().position(|s| s.is_none()).or_else(|| {
            self.excluded
                .iter()
                .position(|s| s.is_some_and(|e| t >= e.until))
        });
        match free {
            Some(k) => {
                self.excluded[k] = Some(Exclusion {
                    pair,
                    until: t + MONITOR_EXCLUSION,
                    length: MONITOR_EXCLUSION,
                });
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
    /// [`super::IntegrityCounters::monitor_excluded_measurements`]).
    pub(super) fn monitor_excludes(&mut self, pair: UwbPair, t: f64) -> bool {
        let excluded = self.monitor.excludes(pair, t);
        if excluded && !self.bank.running_alternative {
            self.integrity.monitor_excluded_measurements += 1;
        }
        excluded
    }

    /// The UWB pairs the fault monitor has excluded now, each with the
    /// time it is readmitted, s.
    pub fn monitor_exclusions(&self) -> impl Iterator<Item = (UwbPair, f64)> + '_ {
        self.monitor.exclusions(self.primary.t_state)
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
    /// [`MONITOR_EXCLUSION`] (longer when it fails again soon after its
    /// readmission), and the covariance inflated by the window's ratio of
    /// the sum to its degrees of freedom (the factor that would have made
    /// it consistent), at most [`MONITOR_MAX_INFLATION`], never a restart:
    /// the rest of the window is consistent. Otherwise the covariance is
    /// inflated by that ratio; a ratio beyond [`MONITOR_MAX_INFLATION`]
    /// restarts the filter instead.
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
                    if self.monitor.exclude(pair, t) {
                        self.integrity.monitor_exclusions += 1;
                        // The window fused the pair's measurements before
                        // it was found out: the state has absorbed part of
                        // their pull, which the covariance does not hold.
                        let factor = (sum / dof).min(MONITOR_MAX_INFLATION);
                        StateHelper::inflate(&mut self.primary.ekf, factor);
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
    fn exclusions_run_out_and_a_pair_that_fails_again_is_excluded_longer() {
        let x = MONITOR_EXCLUSION;
        let mut m = Monitor::default();
        assert!(m.exclude(UwbPair::Range(3), 0.0));
        assert!(m.exclude(UwbPair::Tdoa(0, 2), 2.0));
        assert!(!m.exclude(UwbPair::Range(1), 2.0), "room for two only");
        assert!(m.excludes(UwbPair::Range(3), x - 0.1));
        assert!(!m.excludes(UwbPair::Range(1), x - 0.1));
        assert_eq!(m.exclusions(x - 0.1).count(), 2);
        assert!(!m.excludes(UwbPair::Range(3), x), "readmitted");
        assert_eq!(m.exclusions(x).count(), 1);
        // Failing again on probation: twice as long, then four times.
        assert!(m.exclude(UwbPair::Range(3), x + 1.0));
        assert!(m.excludes(UwbPair::Range(3), 3.0 * x));
        assert!(!m.excludes(UwbPair::Range(3), 3.0 * x + 1.0));
        assert!(m.exclude(UwbPair::Range(3), 3.0 * x + 2.0));
        assert!(m.excludes(UwbPair::Range(3), 7.0 * x + 1.9));
        assert!(!m.excludes(UwbPair::Range(3), 7.0 * x + 2.0));
        // Past its probation a pair is forgotten: the next exclusion is
        // the shortest again, and a readmitted pair's slot can be taken.
        assert!(!m.excludes(UwbPair::Range(3), 8.0 * x + 2.0));
        assert!(m.exclude(UwbPair::Range(3), 9.0 * x));
        assert!(!m.excludes(UwbPair::Range(3), 10.0 * x));
        assert!(
            m.exclude(UwbPair::Range(1), 10.0 * x),
            "the readmitted pair's slot"
        );
        assert!(m.excludes(UwbPair::Range(1), 10.0 * x));
        // Each failure on probation doubles, up to the longest exclusion.
        let mut m = Monitor::default();
        let mut t = 0.0;
        let mut lengths = [0.0; 6];
        for length in lengths.iter_mut() {
            assert!(m.exclude(UwbPair::Range(0), t));
            let until = m.exclusions(t).next().unwrap().1;
            *length = until - t;
            t = until + 0.5;
        }
        assert_eq!(lengths, [x, 2.0 * x, 4.0 * x, 8.0 * x, 8.0 * x, 8.0 * x]);
        assert_eq!(MONITOR_MAX_EXCLUSION, 8.0 * x);
        m.next_window(t);
        assert_eq!(
            m.exclusions(t - 1.0).count(),
            1,
            "a window keeps the exclusions"
        );
        for k in 0..MONITOR_PAIRS + 4 {
            m.add(Some(UwbPair::Range(k)), 2.0, 1.0);
            m.add(Some(UwbPair::Range(k)), 2.0, 1.0);
        }
        assert_eq!(m.n_pairs, MONITOR_PAIRS);
        assert_eq!(m.dof, 2.0 * (MONITOR_PAIRS + 4) as f64);
        assert!(m.pairs.iter().all(|s| s.dof == 2.0 && s.nis == 4.0));
        m.reset();
        assert_eq!(m.exclusions(t - 1.0).count(), 0);
    }
}
