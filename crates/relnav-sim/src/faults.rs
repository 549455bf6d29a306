//! What real flights throw at the estimator, injected into a simulated log:
//! non-line-of-sight (NLOS) ranges, a responder blocked for seconds,
//! outages of any stream, and bursts of events that arrive late.
//!
//! Faults are applied to a finished [`SimLog`], so every fault-free stream
//! stays bit-identical to the clean flight and the two can be compared.

use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::SimLog;
use relnav::event::Event;

/// A stream interval in which a fault applies.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Interval {
    /// Start, s (the log's clock).
    pub start: f64,
    /// Length, s.
    pub duration: f64,
}

impl Interval {
    fn contains(&self, t: f64) -> bool {
        t >= self.start && t < self.start + self.duration
    }
}

/// A responder whose line of sight is blocked: its ranges carry NLOS errors.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Blockage {
    /// Responder index.
    pub responder: usize,
    /// When.
    pub interval: Interval,
}

/// A stream that goes silent.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Outage {
    /// Stream name of the log format (`uwb`, `flow`, `rangefinder`, `baro`,
    /// `mag`, `imu`, `target`).
    pub stream: String,
    /// When.
    pub interval: Interval,
}

/// Events that arrive late: during each burst every event arrives `delay`
/// seconds after its timestamp.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LateBursts {
    /// Time between burst starts, s.
    pub period: f64,
    /// Length of each burst, s.
    pub duration: f64,
    /// Arrival delay within a burst, s.
    pub delay: f64,
}

/// Every fault to inject. `Default` is none.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FaultConfig {
    /// Fraction of all ranges given an NLOS error, 0..1.
    pub nlos_fraction: f64,
    /// Range of the NLOS error (uniform, always positive: the direct path is
    /// the shortest), m. Default [0.3, 3.0] when empty.
    pub nlos_error: Vec<f64>,
    /// Responders blocked for a while (all their ranges NLOS).
    pub blocked: Vec<Blockage>,
    /// Stream outages.
    pub outages: Vec<Outage>,
    /// Late arrival bursts.
    pub late_bursts: Option<LateBursts>,
}

/// Default NLOS error bounds, m: positive errors of 0.3–3 m, the excess path of a blocked line of sight indoors.
const DEFAULT_NLOS_ERROR: [f64; 2] = [0.3, 3.0];
/// Key of the fault generator, distinct from every sensor stream's.
const FAULT_STREAM: u64 = 0xFA17;

impl FaultConfig {
    fn nlos_bounds(&self) -> (f64, f64) {
        match self.nlos_error.as_slice() {
            [lo, hi] => (*lo, *hi),
            _ => (DEFAULT_NLOS_ERROR[0], DEFAULT_NLOS_ERROR[1]),
        }
    }

    /// Checks values; the message names the key.
    pub fn validate(&self) -> Result<(), String> {
        if !(0.0..=1.0).contains(&self.nlos_fraction) {
            return Err(format!(
                "nlos_fraction: must be in [0, 1], got {}",
                self.nlos_fraction
            ));
        }
        let (lo, hi) = self.nlos_bounds();
        let bounds_ok = lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo <= hi;
        if !bounds_ok || !matches!(self.nlos_error.len(), 0 | 2) {
            return Err("nlos_error: needs [min, max] with 0 <= min <= max".into());
        }
        let streams = ["uwb", "imu", "flow", "rangefinder", "baro", "mag", "target"];
        for o in &self.outages {
            if !streams.contains(&o.stream.as_str()) {
                return Err(format!("outages.stream: unknown stream '{}'", o.stream));
            }
        }
        if let Some(b) = &self.late_bursts {
            if !(b.period > 0.0 && b.duration >= 0.0 && b.delay >= 0.0) {
                return Err(
                    "late_bursts: period must be positive, duration and delay non-negative".into(),
                );
            }
        }
        Ok(())
    }
}

fn drop_interval<const K: usize>(rows: &mut Vec<[f64; K]>, interval: &Interval) {
    rows.retain(|r| !interval.contains(r[0]));
}

/// Applies the data faults (NLOS, blockages, outages) to `log`, drawing from
/// `seed`. Late bursts change arrival, not data: see [`arrival_order`].
pub fn apply(log: &mut SimLog, faults: &FaultConfig, seed: u64) {
    let mut key = [0_u8; 32];
    key[..8].copy_from_slice(&seed.to_le_bytes());
    key[8..16].copy_from_slice(&FAULT_STREAM.to_le_bytes());
    let mut rng = rand::rngs::StdRng::from_seed(key);
    let (lo, hi) = faults.nlos_bounds();
    for row in log.uwb.iter_mut() {
        let blocked = faults
            .blocked
            .iter()
            .any(|b| b.responder as f64 == row[2] && b.interval.contains(row[0]));
        let draw: f64 = rng.gen();
        if blocked || draw < faults.nlos_fraction {
            row[3] += if hi > lo { rng.gen_range(lo..hi) } else { lo };
        }
    }
    for outage in &faults.outages {
        let i = &outage.interval;
        match outage.stream.as_str() {
            "uwb" => drop_interval(&mut log.uwb, i),
            "imu" => drop_interval(&mut log.imu, i),
            "flow" => drop_interval(&mut log.flow, i),
            "rangefinder" => drop_interval(&mut log.rangefinder, i),
            "baro" => drop_interval(&mut log.baro, i),
            "mag" => drop_interval(&mut log.mag, i),
            "target" => drop_interval(&mut log.target, i),
            _ => {}
        }
    }
}

/// The arrival time of an event under the late bursts, s.
pub fn arrival_time(t: f64, faults: &FaultConfig) -> f64 {
    match &faults.late_bursts {
        Some(b) if (t % b.period) < b.duration => t + b.delay,
        _ => t,
    }
}

/// `events` (time-ordered) reordered as they would arrive under the late
/// bursts: stable by arrival time.
pub fn arrival_order(events: &[Event], faults: &FaultConfig) -> Vec<Event> {
    let mut arrival: Vec<(f64, Event)> = events
        .iter()
        .map(|e| (arrival_time(e.t, faults), *e))
        .collect();
    arrival.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap_or(std::cmp::Ordering::Equal));
    arrival.into_iter().map(|(_, e)| e).collect()
}
