//! Whole-log runs: every stream's events in time order through one engine,
//! estimate rows on a regular grid ([`Grid`]).

use alloc::vec::Vec;
use nalgebra::Matrix3;
#[cfg(not(feature = "std"))]
use num_traits::Float;

use crate::config::{Config, ConfigError};
use crate::event::Event;
use crate::filter::Ekf;
use crate::fusion::{
    estimate_row, protection_levels_of, Counters, Engine, EstimateRow, IntegrityCounters,
    ESTIMATE_COLUMNS,
};
use crate::state::idx;

/// The result of a batch run.
#[derive(Clone, Debug)]
pub struct BatchResult {
    /// Estimate rows, one every output period from the first estimate on.
    pub rows: Vec<EstimateRow>,
    /// Per-sensor counters.
    pub counters: Counters,
    /// What the hypothesis bank and the fault monitor did.
    pub integrity: IntegrityCounters,
    /// What the engine learned (range biases, noise scales).
    pub learned: crate::adapt::Learned,
}

/// Longest time a grid row is carried forward from the latest filter state,
/// s. A grid time with no filter state this recent (the filter has not
/// started again after a reset, or nothing arrived) gets no row: the
/// estimate file shows the gap instead of an extrapolation it cannot back.
pub const MAX_GRID_CARRY: f64 = 0.5;

const COL_T: usize = column("t");
const COL_P: usize = column("px");
const COL_VAR_P: usize = column("var_px");
const COL_COV_PXPY: usize = column("cov_pxpy");
const COL_COV_PXPZ: usize = column("cov_pxpz");
const COL_COV_PYPZ: usize = column("cov_pypz");

/// The index of `name` in [`ESTIMATE_COLUMNS`] (a compile error if absent).
const fn column(name: &str) -> usize {
    let wanted = name.as_bytes();
    let mut k = 0;
    while k < ESTIMATE_COLUMNS.len() {
        let have = ESTIMATE_COLUMNS[k].as_bytes();
        if have.len() == wanted.len() {
            let mut i = 0;
            while i < have.len() && have[i] == wanted[i] {
                i += 1;
            }
            if i == have.len() {
                return k;
            }
        }
        k += 1;
    }
    panic!("not an estimate column")
}

/// The regular output grid: exactly one estimate row at every
/// `t0 + k / output_rate`, where `t0` is the time of the first estimate.
///
/// Feed it every filter state the engine reports ([`Grid::observe`], the
/// observer of [`Engine::push_observed`]). The row of a grid time `g` comes
/// from the latest state at or before `g` (causal), its position carried to
/// `g` at the state's velocity and its position covariance propagated with
/// it: `P_pp + dt (P_pv + P_vp) + dt² P_vv`, `dt = g - t_state` (a fraction
/// of the spacing of the events, up to [`MAX_GRID_CARRY`]). Batch and
/// streaming runs share it, so their rows are the same.
#[derive(Clone, Debug)]
pub struct Grid {
    period: f64,
    t0: Option<f64>,
    k: u64,
    latest: Option<(EstimateRow, Matrix3<f64>, Matrix3<f64>)>,
    rows: Vec<EstimateRow>,
}

impl Grid {
    /// A grid at `output_rate` rows per second.
    pub fn new(output_rate: f64) -> Self {
        Self {
            period: 1.0 / output_rate,
            t0: None,
            k: 0,
            latest: None,
            rows: Vec::new(),
        }
    }

    /// Emits the rows of the grid times before `t` from the latest state.
    fn emit_before(&mut self, t: f64) {
        let (Some(t0), Some((row, p_pv, p_vv))) = (self.t0, self.latest.as_ref()) else {
            return;
        };
        let t_state = row[COL_T];
        loop {
            let g = t0 + self.k as f64 * self.period;
            if g >= t {
                break;
            }
            let dt = g - t_state;
            if dt > MAX_GRID_CARRY {
                // No state until `t`: skip to the first grid time at or after it.
                let k = ((t - t0) / self.period).ceil().max(self.k as f64 + 1.0);
                self.k = k as u64; // saturating
                break;
            }
            if dt >= 0.0 {
                self.rows.push(carried(row, p_pv, p_vv, dt, g));
            }
            self.k += 1;
        }
    }

    /// Takes the filter state at time `t` (called after each fused event):
    /// the grid times before `t` get their rows from the state before it.
    pub fn observe(&mut self, t: f64, ekf: &Ekf) {
        if !t.is_finite() {
            return;
        }
        if self.t0.is_none() {
            self.t0 = Some(t);
        }
        self.emit_before(t);
        let (pi, vi) = (idx::POS, idx::VEL);
        let p_pv: Matrix3<f64> = ekf.p.fixed_view::<3, 3>(pi, vi).into_owned();
        let p_vv: Matrix3<f64> = ekf.p.fixed_view::<3, 3>(vi, vi).into_owned();
        self.latest = Some((estimate_row(t, ekf), p_pv, p_vv));
    }

    /// Emits the remaining grid rows up to the latest state's time (call
    /// once the engine is flushed).
    pub fn finish(&mut self) {
        if let Some((row, _, _)) = self.latest.as_ref() {
            let t_last = row[COL_T];
            self.emit_before(t_last + self.period * 1e-6);
        }
    }

    /// The rows emitted so far, leaving the grid empty of them.
    pub fn take(&mut self) -> Vec<EstimateRow> {
        core::mem::take(&mut self.rows)
    }

    /// Number of rows waiting to be taken.
    pub fn pending(&self) -> usize {
        self.rows.len()
    }
}

/// `row` carried `dt` forward to time `g` (see [`Grid`]).
fn carried(
    row: &EstimateRow,
    p_pv: &Matrix3<f64>,
    p_vv: &Matrix3<f64>,
    dt: f64,
    g: f64,
) -> EstimateRow {
    let mut out = *row;
    out[COL_T] = g;
    if dt == 0.0 {
        return out;
    }
    let vel = column("vx");
    for a in 0..3 {
        out[COL_P + a] = row[COL_P + a] + dt * row[vel + a];
    }
    // P_pp + dt (P_pv + P_vp) + dt^2 P_vv, on the terms an estimate row holds.
    let grow = |a: usize, b: usize| dt * (p_pv[(a, b)] + p_pv[(b, a)]) + dt * dt * p_vv[(a, b)];
    for a in 0..3 {
        out[COL_VAR_P + a] = row[COL_VAR_P + a] + grow(a, a);
    }
    out[COL_COV_PXPY] = row[COL_COV_PXPY] + grow(0, 1);
    out[COL_COV_PXPZ] = row[COL_COV_PXPZ] + grow(0, 2);
    out[COL_COV_PYPZ] = row[COL_COV_PYPZ] + grow(1, 2);
    // The protection levels of the carried covariance.
    let (hpl, vpl) = protection_levels_of(
        out[COL_VAR_P],
        out[COL_COV_PXPY],
        out[COL_VAR_P + 1],
        out[COL_VAR_P + 2],
    );
    out[column("hpl")] = hpl;
    out[column("vpl")] = vpl;
    out
}

/// Runs `events` (any order; sorted here) through a fresh engine; the rows
/// are on the regular grid of `config.filter.output_rate` ([`Grid`]).
pub fn run(config: Config, mut events: Vec<Event>) -> Result<BatchResult, ConfigError> {
    let mut grid = Grid::new(config.filter.output_rate);
    let mut engine = Engine::new(config)?;
    events.sort_by(|a, b| {
        a.order_key()
            .partial_cmp(&b.order_key())
            .unwrap_or(core::cmp::Ordering::Equal)
    });
    let mut observer = |t: f64, ekf: &Ekf| grid.observe(t, ekf);
    for event in events {
        engine.push_observed(event, &mut observer);
    }
    engine.flush_observed(&mut observer);
    grid.finish();
    Ok(BatchResult {
        rows: grid.take(),
        counters: *engine.counters(),
        integrity: *engine.integrity(),
        learned: engine.learned(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_named_columns_are_where_the_row_has_them() {
        assert_eq!(ESTIMATE_COLUMNS[COL_T], "t");
        assert_eq!(ESTIMATE_COLUMNS[COL_P + 2], "pz");
        assert_eq!(ESTIMATE_COLUMNS[column("vx") + 2], "vz");
        assert_eq!(ESTIMATE_COLUMNS[COL_VAR_P + 2], "var_pz");
        assert_eq!(ESTIMATE_COLUMNS[COL_COV_PYPZ], "cov_pypz");
    }

    #[test]
    fn carrying_moves_the_position_at_the_velocity_and_grows_its_variance() {
        let mut row: EstimateRow = [0.0; ESTIMATE_COLUMNS.len()];
        row[column("vx")] = 2.0;
        row[column("vy")] = -1.0;
        row[COL_VAR_P] = 0.01;
        let p_pv = Matrix3::from_diagonal_element(0.001);
        let p_vv = Matrix3::from_diagonal_element(0.04);
        let out = carried(&row, &p_pv, &p_vv, 0.1, 0.1);
        assert_eq!(out[COL_T], 0.1);
        assert!((out[COL_P] - 0.2).abs() < 1e-12);
        assert!((out[COL_P + 1] + 0.1).abs() < 1e-12);
        let expected = 0.01 + 0.1 * 0.002 + 0.01 * 0.04;
        assert!((out[COL_VAR_P] - expected).abs() < 1e-12);
        assert!(out[COL_COV_PXPY].abs() < 1e-15);
    }
}
