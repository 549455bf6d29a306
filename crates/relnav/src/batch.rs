//! Whole-log runs: every stream's events in time order through one engine,
//! estimate rows sampled at a fixed rate.

use crate::config::{Config, ConfigError};
use crate::event::Event;
use crate::fusion::{estimate_row, Counters, Engine, EstimateRow};

/// The result of a batch run.
#[derive(Clone, Debug)]
pub struct BatchResult {
    /// Estimate rows, at most one per output period.
    pub rows: Vec<EstimateRow>,
    /// Per-sensor counters.
    pub counters: Counters,
}

/// Runs `events` (any order; sorted here) through a fresh engine and samples
/// the estimate at `config.filter.output_rate` (the first fused event at or
/// after each output time).
pub fn run(config: Config, mut events: Vec<Event>) -> Result<BatchResult, ConfigError> {
    let rate = config.filter.output_rate;
    let period = 1.0 / rate;
    let mut engine = Engine::new(config)?;
    events.sort_by(|a, b| {
        a.order_key()
            .partial_cmp(&b.order_key())
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let duration = match (events.first(), events.last()) {
        (Some(a), Some(b)) if (b.t - a.t).is_finite() => b.t - a.t,
        _ => 0.0,
    };
    let mut rows = Vec::with_capacity((duration / period).min(1.0e8) as usize + 16);
    let mut grid = OutputGrid::new(rate);
    let mut observer = |t: f64, ekf: &crate::filter::Ekf| {
        if grid.due(t) {
            rows.push(estimate_row(t, ekf));
        }
    };
    for event in events {
        engine.push_observed(event, &mut observer);
    }
    engine.flush_observed(&mut observer);
    Ok(BatchResult {
        rows,
        counters: *engine.counters(),
    })
}

/// The output grid of a run: at most one estimate per period, the first
/// fused event at or after each grid time `k / rate`. Batch runs and the
/// live path (crate `relnav-live`) sample through it, so both write the
/// same rows from the same events.
#[derive(Clone, Copy, Debug)]
pub struct OutputGrid {
    period: f64,
    next: f64,
}

impl OutputGrid {
    /// A grid of `rate` rows per second (`rate` > 0).
    pub fn new(rate: f64) -> Self {
        Self {
            period: 1.0 / rate,
            next: f64::NEG_INFINITY,
        }
    }

    /// True when the estimate at `t` (non-decreasing over calls) is the
    /// next row; the grid then moves to its next slot strictly after `t`.
    pub fn due(&mut self, t: f64) -> bool {
        if t < self.next {
            return false;
        }
        self.next = ((t / self.period).floor() + 1.0) * self.period;
        if self.next <= t {
            self.next = t + self.period;
        }
        true
    }
}
