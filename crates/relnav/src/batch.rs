//! Whole-log runs: every stream's events in time order through one engine,
//! estimate rows sampled at a fixed rate.

use crate::config::{Config, ConfigError};
use crate::event::Event;
use crate::fusion::{estimate_row, Counters, Engine, EstimateRow, IntegrityCounters};

/// The result of a batch run.
#[derive(Clone, Debug)]
pub struct BatchResult {
    /// Estimate rows, at most one per output period.
    pub rows: Vec<EstimateRow>,
    /// Per-sensor counters.
    pub counters: Counters,
    /// What the hypothesis bank and the fault monitor did.
    pub integrity: IntegrityCounters,
}

/// Runs `events` (any order; sorted here) through a fresh engine and samples
/// the estimate at `config.filter.output_rate` (the first fused event at or
/// after each output time).
pub fn run(config: Config, mut events: Vec<Event>) -> Result<BatchResult, ConfigError> {
    let period = 1.0 / config.filter.output_rate;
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
    let mut next_output = f64::NEG_INFINITY;
    let mut observer = |t: f64, ekf: &crate::filter::Ekf| {
        if t >= next_output {
            rows.push(estimate_row(t, ekf));
            // The next slot of the output grid strictly after t.
            next_output = ((t / period).floor() + 1.0) * period;
            if next_output <= t {
                next_output = t + period;
            }
        }
    };
    for event in events {
        engine.push_observed(event, &mut observer);
    }
    engine.flush_observed(&mut observer);
    Ok(BatchResult {
        rows,
        counters: *engine.counters(),
        integrity: *engine.integrity(),
    })
}
