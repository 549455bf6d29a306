//! What happened to every event, per sensor, and what the hypothesis bank
//! and the integrity monitor did.

use crate::event::Sensor;

/// What happened to one sensor's events.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SensorCounters {
    /// Fused into the estimate (for IMU and target: used).
    pub fused: u64,
    /// Rejected by the χ² gate.
    pub gated: u64,
    /// Older than the lag window allows.
    pub late: u64,
    /// Unusable values (non-finite, unknown antenna, impossible range) or a
    /// singular model.
    pub invalid: u64,
    /// Not used by design: validity condition of the model, before the
    /// filter was initialised, or a UWB pair the integrity monitor has
    /// excluded.
    pub skipped: u64,
}

/// Counters of every sensor, indexed by [`Sensor::index`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters(pub [SensorCounters; Sensor::COUNT]);

impl Counters {
    /// Counters of one sensor.
    pub fn get(&self, sensor: Sensor) -> &SensorCounters {
        &self.0[sensor.index()]
    }

    pub(super) fn get_mut(&mut self, sensor: Sensor) -> &mut SensorCounters {
        &mut self.0[sensor.index()]
    }
}

/// What the start's hypothesis bank and the fault monitor did in a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct IntegrityCounters {
    /// Starts (and restarts) that found more than one well-supported
    /// position and ran a bank of hypotheses.
    pub ambiguous_starts: u64,
    /// Hypotheses dropped because the evidence decided against them (or
    /// their ranges kept failing the gate, or they merged with another).
    pub hypotheses_pruned: u64,
    /// Windows whose innovations failed the monitor's χ² test.
    pub monitor_alarms: u64,
    /// Covariance inflations made by the monitor.
    pub monitor_inflations: u64,
    /// Restarts ordered by the monitor.
    pub monitor_restarts: u64,
    /// Alarms that one UWB pair explained: the pair was excluded (for
    /// [`super::MONITOR_EXCLUSION`]) instead of the covariance inflated.
    pub monitor_exclusions: u64,
    /// Measurements skipped because their pair was excluded (also counted
    /// as their sensor's `skipped`).
    pub monitor_excluded_measurements: u64,
    /// Bursts of time differences far outside their model that split the
    /// filter: one hypothesis kept fusing them, one coasted without them.
    pub tdoa_bursts: u64,
    /// Coasting filters left alone (the one fusing the time differences
    /// failed) whose differences became consistent again and were fused
    /// from then on.
    pub tdoa_resumed: u64,
    /// Time differences skipped because the link screen took one of their
    /// links as having lost its direct path (also counted as the sensor's
    /// `skipped`).
    pub tdoa_screened: u64,
}
