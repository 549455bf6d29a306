//! Bindings for rig studies: one Monte Carlo run — simulate,
//! estimate, score, optionally bound — in a single call, so that a sweep of
//! a thousand runs spends its time in Rust, not in Python or Dask; and the
//! posterior Cramér–Rao bound of a flight simulated elsewhere.

use std::collections::HashMap;
use std::time::Instant;

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use relnav::{batch, metrics, Config};
use relnav_sim::crlb::{
    position_variance, window_bound, BoundModel, ConstantVelocityTarget, SampledTrajectory,
    TargetPrior,
};
use relnav_sim::{simulate_trajectory, synthetic, HarmonicTrajectory, SimConfig, Trajectory};

/// Random walk of the target-velocity state when the target drives at
/// constant velocity, m/s/√s: small (it does not accelerate), not zero.
const CONSTANT_TARGET_VELOCITY_RW: f64 = 0.001;

/// The estimator configuration of a run: `config_json` when given, else the
/// one matched to the simulation, with the target-velocity state switched
/// on when the target drives.
fn run_config(sim: &SimConfig, config_json: Option<&str>, moving: bool) -> PyResult<Config> {
    if let Some(text) = config_json {
        return crate::json::parse_config(text);
    }
    let mut config = synthetic::estimator_config(sim);
    if moving {
        config.filter.estimate_target_velocity = true;
        config.noise.target_velocity_rw = CONSTANT_TARGET_VELOCITY_RW;
    }
    Ok(config)
}

/// One Monte Carlo run of a rig study: simulates the open-loop flight of
/// `sim_json` (a `relnav_sim::SimConfig`, every key optional) with noise
/// `seed` around a target driving along w's x at `target_speed` (m/s; 0 a
/// static target), runs the estimator (`config_json`, or the configuration
/// matched to the simulation), and scores `p_tb_w` from `settle` s to the
/// end. With `bound`, also the posterior Cramér–Rao bound of the same
/// flight (`relnav_sim::crlb`) over the same window.
///
/// Returns a dict: `rmse`, `sd` ([x, y, z], m), `rmse_3d` (m), `nees_mean`,
/// `n` (truth rows scored), `events`, `gated` (measurements rejected by the
/// gates), `seconds` (wall time of the run), and `bound` ([x, y, z], m, or
/// None). Raises ValueError on a bad configuration, or when nothing could
/// be scored (the estimator never started).
#[pyfunction]
#[pyo3(signature = (sim_json, seed, config_json=None, target_speed=0.0, bound=false, settle=relnav_sim::scenarios::SETTLE))]
pub fn simulate_and_score<'py>(
    py: Python<'py>,
    sim_json: &str,
    seed: u64,
    config_json: Option<&str>,
    target_speed: f64,
    bound: bool,
    settle: f64,
) -> PyResult<Bound<'py, PyDict>> {
    if !target_speed.is_finite() {
        return Err(PyValueError::new_err(format!(
            "target_speed: must be finite, got {target_speed}"
        )));
    }
    let sim = crate::json::parse_sim(sim_json)?;
    let moving = target_speed != 0.0;
    let config = run_config(&sim, config_json, moving)?;
    let inner = HarmonicTrajectory::from_config(&sim.trajectory);
    let trajectory = ConstantVelocityTarget::new(inner, [target_speed, 0.0, 0.0]);
    let outcome = py.allow_threads(|| {
        let start = Instant::now();
        let log = simulate_trajectory(&sim, &trajectory, seed);
        let events = synthetic::events(&log);
        let n_events = events.len();
        let result =
            batch::run(config.clone(), events.clone()).map_err(|e| format!("config: {e}"))?;
        let scores = metrics::score(&result.rows, &log.truth, settle, sim.duration)
            .ok_or_else(|| "nothing to score: the estimator never started".to_string())?;
        let bound = if bound {
            let times: Vec<f64> = log.truth.iter().map(|r| r[0]).collect();
            let prior = if moving {
                TargetPrior::ConstantVelocity
            } else {
                TargetPrior::Static
            };
            let model = BoundModel::new(&config, prior);
            let variances = position_variance(&model, &events, &trajectory, &times)
                .map_err(|e| e.to_string())?;
            window_bound(&times, &variances, settle, sim.duration)
        } else {
            None
        };
        let gated: u64 = relnav::Sensor::ALL
            .iter()
            .map(|s| result.counters.get(*s).gated)
            .sum();
        Ok::<_, String>((
            scores,
            bound,
            n_events,
            gated,
            start.elapsed().as_secs_f64(),
        ))
    });
    let (scores, bound, n_events, gated, seconds) = outcome.map_err(PyValueError::new_err)?;
    let out = PyDict::new_bound(py);
    out.set_item("rmse", scores.rmse.to_vec())?;
    out.set_item("sd", scores.sd.to_vec())?;
    out.set_item("rmse_3d", scores.rmse_3d)?;
    out.set_item("nees_mean", scores.nees_mean)?;
    out.set_item("n", scores.n)?;
    out.set_item("events", n_events)?;
    out.set_item("gated", gated)?;
    out.set_item("seconds", seconds)?;
    out.set_item("bound", bound.map(|b| b.to_vec()))?;
    Ok(out)
}

fn rows_of<const K: usize>(
    name: &str,
    array: &PyReadonlyArray2<'_, f64>,
) -> PyResult<Vec<[f64; K]>> {
    let shape = array.shape();
    if shape[1] != K {
        return Err(PyValueError::new_err(format!(
            "{name}: expected {K} columns, got {}",
            shape[1]
        )));
    }
    Ok(array
        .as_array()
        .rows()
        .into_iter()
        .map(|r| std::array::from_fn(|k| r[k]))
        .collect())
}

/// The posterior Cramér–Rao bound of a simulated flight (`relnav_sim::crlb`):
/// `config_json` its estimator configuration (the simulation's noise),
/// `streams` its log streams (only the times and antenna pairs are used),
/// `truth` its (n, 11) truth rows, `target_path` the (m, 5) rows `t, p_wt_w,
/// yaw` of a moving target (None: static, the bound then has no target
/// acceleration noise; given: a ground vehicle whose horizontal
/// acceleration is white noise of the configured `noise.target_accel`,
/// `relnav_sim::crlb::TargetPrior::GroundVehicle`). Returns (times (n,), position variance (n, 3), m²)
/// at the truth rows.
#[pyfunction]
#[pyo3(signature = (config_json, streams, truth, target_path=None, target_prior="known_path"))]
pub fn flight_position_bound<'py>(
    py: Python<'py>,
    config_json: &str,
    streams: HashMap<String, PyReadonlyArray2<'py, f64>>,
    truth: PyReadonlyArray2<'py, f64>,
    target_path: Option<PyReadonlyArray2<'py, f64>>,
    target_prior: &str,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
    let config = crate::json::parse_config(config_json)?;
    let mut events = super::events_of_streams(&streams)?;
    events.sort_by(|a, b| {
        a.order_key()
            .partial_cmp(&b.order_key())
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let truth_rows: Vec<[f64; 11]> = rows_of("truth", &truth)?;
    let path_rows: Option<Vec<[f64; 5]>> = match &target_path {
        Some(array) => Some(rows_of("target_path", array)?),
        None => None,
    };
    let moving = path_rows.is_some();
    let sampled = SampledTrajectory::new(&truth_rows, path_rows.as_deref())
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let times: Vec<f64> = truth_rows.iter().map(|r| r[0]).collect();
    let prior = match (moving, target_prior) {
        (false, _) => TargetPrior::Static,
        (true, "known_path") => TargetPrior::KnownPath,
        (true, "ground_vehicle") => TargetPrior::GroundVehicle {
            accel: config.noise.target_accel,
        },
        (true, other) => {
            return Err(PyValueError::new_err(format!(
                "target_prior: {other:?}: expected \"known_path\" or \"ground_vehicle\""
            )))
        }
    };
    let model = BoundModel::new(&config, prior);
    let variances = py
        .allow_threads(|| {
            let trajectory: &dyn Trajectory = &sampled;
            position_variance(&model, &events, trajectory, &times)
        })
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let n = variances.len();
    let flat: Vec<f64> = variances.iter().flatten().copied().collect();
    Ok((
        PyArray1::from_vec_bound(py, times).into_any(),
        PyArray1::from_vec_bound(py, flat)
            .reshape([n, 3])?
            .into_any(),
    ))
}

/// Adds this file's functions to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(simulate_and_score, m)?)?;
    m.add_function(wrap_pyfunction!(flight_position_bound, m)?)?;
    Ok(())
}
