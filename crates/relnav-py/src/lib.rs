//! Thin PyO3 bindings of the relnav engine: numpy in, numpy out.
//! The module is private (`relnav._core`); `relnav/__init__.py` re-exports it.
#![forbid(unsafe_code)]
// The pyo3 0.22 macros expand to a conversion newer clippy calls useless.
#![allow(clippy::useless_conversion)]

mod constants; // constants defined once in Rust, shared with Python
mod csv;
mod flow;
mod json;
mod live; // relnav live: the relnav-live crate's command line
mod metrics; // relnav::metrics: the one scoring path
mod schema; // the configuration schema and its one check
mod sweep; // Monte Carlo runs and the Cramér–Rao bound

use std::collections::HashMap;

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use json::{parse_config, parse_sim};
use relnav::batch::Grid;
use relnav::event::{Event, Sensor};
use relnav::fusion::{Counters, Engine, IntegrityCounters, ESTIMATE_COLUMNS};
use relnav::Config;

/// Per-sensor counters, and under `"integrity"` what the hypothesis bank and
/// the fault monitor did.
fn counters_dict<'py>(
    py: Python<'py>,
    counters: &Counters,
    integrity: &IntegrityCounters,
) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new_bound(py);
    let i = PyDict::new_bound(py);
    i.set_item("ambiguous_starts", integrity.ambiguous_starts)?;
    i.set_item("hypotheses_pruned", integrity.hypotheses_pruned)?;
    i.set_item("monitor_alarms", integrity.monitor_alarms)?;
    i.set_item("monitor_inflations", integrity.monitor_inflations)?;
    i.set_item("monitor_restarts", integrity.monitor_restarts)?;
    i.set_item("monitor_exclusions", integrity.monitor_exclusions)?;
    i.set_item(
        "monitor_excluded_measurements",
        integrity.monitor_excluded_measurements,
    )?;
    i.set_item("tdoa_bursts", integrity.tdoa_bursts)?;
    i.set_item("tdoa_resumed", integrity.tdoa_resumed)?;
    i.set_item("tdoa_screened", integrity.tdoa_screened)?;
    for sensor in Sensor::ALL {
        let c = counters.get(sensor);
        let d = PyDict::new_bound(py);
        d.set_item("fused", c.fused)?;
        d.set_item("gated", c.gated)?;
        d.set_item("late", c.late)?;
        d.set_item("invalid", c.invalid)?;
        d.set_item("skipped", c.skipped)?;
        out.set_item(sensor.name(), d)?;
    }
    out.set_item("integrity", i)?;
    Ok(out)
}

/// What the engine learned (`relnav::adapt::Learned`): how the per-pair
/// range biases were handled and their values with σ, every sensor's
/// noise σ factor with the measurements it rests on, and whether the
/// target's velocity was estimated.
fn learned_dict<'py>(
    py: Python<'py>,
    learned: &relnav::adapt::Learned,
    n_responders: usize,
) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new_bound(py);
    out.set_item("range_bias", learned.bias_mode.name())?;
    let n_responders = n_responders.max(1);
    let pairs = pyo3::types::PyList::empty_bound(py);
    if matches!(
        learned.bias_mode,
        relnav::adapt::BiasMode::Learned | relnav::adapt::BiasMode::Held
    ) {
        for (k, (bias, sigma)) in learned.biases.iter().take(learned.pairs).enumerate() {
            let d = PyDict::new_bound(py);
            d.set_item("requester", k / n_responders)?;
            d.set_item("responder", k % n_responders)?;
            d.set_item("bias", *bias)?;
            d.set_item("sigma", *sigma)?;
            pairs.append(d)?;
        }
    }
    out.set_item("range_biases", pairs)?;
    out.set_item("range_bias_common", learned.common_learned)?;
    out.set_item("noise_estimated", learned.noise_enabled)?;
    let noise = PyDict::new_bound(py);
    for sensor in Sensor::ALL {
        let (factor, count) = learned.noise[sensor.index()];
        if count > 0 {
            let d = PyDict::new_bound(py);
            d.set_item("sigma_factor", factor)?;
            d.set_item("measurements", count)?;
            noise.set_item(sensor.name(), d)?;
        }
    }
    out.set_item("noise", noise)?;
    out.set_item("target_velocity", learned.target_velocity)?;
    if let Some((factor, sigma)) = learned.flow_scale {
        let d = PyDict::new_bound(py);
        d.set_item("factor", factor)?;
        d.set_item("sigma", sigma)?;
        out.set_item("flow_scale", d)?;
    }
    Ok(out)
}

fn sensor_of(name: &str) -> PyResult<Sensor> {
    Sensor::from_name(name).ok_or_else(|| {
        let known: Vec<&str> = Sensor::ALL.iter().map(|s| s.name()).collect();
        PyValueError::new_err(format!(
            "unknown stream '{name}' (known: {})",
            known.join(", ")
        ))
    })
}

/// Runs a whole log: `streams` maps stream names to float64 arrays (n, k)
/// in the log format's columns. Returns (estimate rows (m, len(ESTIMATE_COLUMNS)), counters).
#[pyfunction]
fn run_batch<'py>(
    py: Python<'py>,
    config_json: &str,
    streams: HashMap<String, PyReadonlyArray2<'py, f64>>,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyDict>)> {
    let config = parse_config(config_json)?;
    let n_responders = config.responders_t.len();
    let events = events_of_streams(&streams)?;
    let result = py
        .allow_threads(|| relnav::batch::run(config, events))
        .map_err(|e| PyValueError::new_err(format!("config: {e}")))?;
    let m = result.rows.len();
    let flat: Vec<f64> = result.rows.iter().flatten().copied().collect();
    let rows = PyArray1::from_vec_bound(py, flat).reshape([m, ESTIMATE_COLUMNS.len()])?;
    let counters = counters_dict(py, &result.counters, &result.integrity)?;
    counters.set_item("learned", learned_dict(py, &result.learned, n_responders)?)?;
    Ok((rows.into_any(), counters))
}

/// Engine events of the log streams (`name -> (n, k)` float64 arrays).
fn events_of_streams(streams: &HashMap<String, PyReadonlyArray2<'_, f64>>) -> PyResult<Vec<Event>> {
    let mut events = Vec::new();
    for (name, array) in streams {
        let sensor = sensor_of(name)?;
        let width = sensor.columns().len();
        let shape = array.shape();
        if shape[1] != width {
            return Err(PyValueError::new_err(format!(
                "{name}: expected {width} columns ({}), got {}",
                sensor.columns().join(", "),
                shape[1]
            )));
        }
        events.reserve(shape[0]);
        let mut row = vec![0.0; width];
        for r in array.as_array().rows() {
            for (dst, src) in row.iter_mut().zip(r.iter()) {
                *dst = *src;
            }
            events.push(Event::from_row(sensor, &row).expect("width checked"));
        }
    }
    Ok(events)
}

fn rows_array<'py>(py: Python<'py>, rows: &[relnav::EstimateRow]) -> PyResult<Bound<'py, PyAny>> {
    let flat: Vec<f64> = rows.iter().flatten().copied().collect();
    Ok(PyArray1::from_vec_bound(py, flat)
        .reshape([rows.len(), ESTIMATE_COLUMNS.len()])?
        .into_any())
}

/// Runs a whole log forward through the filter and backward through the RTS
/// smoother (kinematic motion model only; `relnav::smoother`). Returns
/// (filtered rows, smoothed rows at the same times, counters).
#[pyfunction]
fn run_batch_smoothed<'py>(
    py: Python<'py>,
    config_json: &str,
    streams: HashMap<String, PyReadonlyArray2<'py, f64>>,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyDict>)> {
    let config = parse_config(config_json)?;
    let n_responders = config.responders_t.len();
    let events = events_of_streams(&streams)?;
    let result = py
        .allow_threads(|| relnav::smoother::run(config, events))
        .map_err(|e| PyValueError::new_err(format!("config: {e}")))?;
    let counters = counters_dict(py, &result.counters, &result.integrity)?;
    counters.set_item("learned", learned_dict(py, &result.learned, n_responders)?)?;
    Ok((
        rows_array(py, &result.filtered)?,
        rows_array(py, &result.smoothed)?,
        counters,
    ))
}

/// Streaming estimator: one event (or one block of events) at a time;
/// estimate rows on the same regular grid as `run_batch` (`take_rows`).
#[pyclass(module = "relnav._core")]
struct Estimator {
    engine: Engine,
    grid: Grid,
}

#[pymethods]
impl Estimator {
    #[new]
    fn new(config_json: &str) -> PyResult<Self> {
        let config = parse_config(config_json)?;
        let grid = Grid::new(config.filter.output_rate);
        let engine =
            Engine::new(config).map_err(|e| PyValueError::new_err(format!("config: {e}")))?;
        Ok(Self { engine, grid })
    }

    /// Offers one row of stream `stream` (columns of the log format).
    fn push(&mut self, stream: &str, row: Vec<f64>) -> PyResult<()> {
        let sensor = sensor_of(stream)?;
        let event = Event::from_row(sensor, &row).ok_or_else(|| {
            PyValueError::new_err(format!(
                "{stream}: expected {} values ({}), got {}",
                sensor.columns().len(),
                sensor.columns().join(", "),
                row.len()
            ))
        })?;
        let grid = &mut self.grid;
        self.engine
            .push_observed(event, |t, ekf| grid.observe(t, ekf));
        Ok(())
    }

    /// Offers a block of rows in one call: `sensors[i]` is the index of row
    /// `i`'s stream in `STREAMS` (the engine's sensor order) and `rows[i]`
    /// holds that stream's columns first (further columns are ignored).
    fn push_block(
        &mut self,
        py: Python<'_>,
        sensors: PyReadonlyArray1<'_, i64>,
        rows: PyReadonlyArray2<'_, f64>,
    ) -> PyResult<()> {
        let sensors = sensors.as_array();
        let rows = rows.as_array();
        if sensors.len() != rows.nrows() {
            return Err(PyValueError::new_err(format!(
                "push_block: {} sensor indices for {} rows",
                sensors.len(),
                rows.nrows()
            )));
        }
        let mut values = Vec::with_capacity(rows.ncols());
        for (k, (&code, row)) in sensors.iter().zip(rows.rows()).enumerate() {
            let sensor = usize::try_from(code)
                .ok()
                .and_then(|c| Sensor::ALL.get(c).copied())
                .ok_or_else(|| {
                    PyValueError::new_err(format!(
                        "push_block: row {k}: sensor index {code} is not in 0..{}",
                        Sensor::COUNT
                    ))
                })?;
            let width = sensor.columns().len();
            if row.len() < width {
                return Err(PyValueError::new_err(format!(
                    "push_block: row {k}: {} needs {width} values, the block has {}",
                    sensor.name(),
                    row.len()
                )));
            }
            values.clear();
            values.extend(row.iter().take(width).copied());
            let event = Event::from_row(sensor, &values).expect("width checked");
            let grid = &mut self.grid;
            self.engine
                .push_observed(event, |t, ekf| grid.observe(t, ekf));
            if k % 65_536 == 65_535 {
                py.check_signals()?;
            }
        }
        Ok(())
    }

    /// Fuses everything held in the lag window and ends the grid at the
    /// last state: call once, at the end of the log.
    fn flush(&mut self) {
        let grid = &mut self.grid;
        self.engine.flush_observed(|t, ekf| grid.observe(t, ekf));
        self.grid.finish();
    }

    /// The grid's estimate rows produced since the last call, (m, k) with
    /// the columns of `ESTIMATE_COLUMNS`.
    fn take_rows<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        rows_array(py, &self.grid.take())
    }

    /// The latest estimate row (`ESTIMATE_COLUMNS`), or None before initialisation.
    fn estimate<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.engine
            .estimate()
            .map(|row| PyArray1::from_vec_bound(py, row.to_vec()))
    }

    /// Per-sensor counters, as run_batch's (with "integrity" and "learned").
    fn counters<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let counters = counters_dict(py, self.engine.counters(), self.engine.integrity())?;
        counters.set_item("learned", self.learned(py)?)?;
        Ok(counters)
    }

    /// What the engine learned so far: per-pair range biases (with σ) and
    /// how they were handled, noise σ factors per sensor, whether the
    /// target velocity was estimated.
    fn learned<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let n_responders = self.engine.config().responders_t.len();
        learned_dict(py, &self.engine.learned(), n_responders)
    }

    /// True once the filter has started.
    #[getter]
    fn initialized(&self) -> bool {
        self.engine.is_initialized()
    }
}

/// Simulates a flight: `sim_json` is a simulation configuration (JSON of
/// `relnav_sim::SimConfig`, every key optional, `{}` for the paper's
/// default). Returns (streams, estimator configuration JSON): streams maps
/// each log stream and "truth" to a float64 array in the log format's columns;
/// the configuration is the rig with noise matched to the simulation.
#[pyfunction]
fn simulate_flight<'py>(
    py: Python<'py>,
    sim_json: &str,
    seed: u64,
) -> PyResult<(Bound<'py, PyDict>, String)> {
    let sim = parse_sim(sim_json)?;
    let log = py.allow_threads(|| relnav_sim::simulate(&sim, seed));
    let out = log_streams(py, &log)?;
    let config = relnav_sim::synthetic::estimator_config(&sim);
    let config_json = serde_json::to_string(&config).expect("a config serialises");
    Ok((out, config_json))
}

// ---------------------------------------------------------------- scenarios
// (the paper's experiments, flown open or closed loop)

/// Rows as an (n, K) float64 array in `out[name]`; nothing when empty.
fn add_rows<'py, const K: usize>(
    py: Python<'py>,
    out: &Bound<'py, PyDict>,
    name: &str,
    rows: &[[f64; K]],
) -> PyResult<()> {
    if rows.is_empty() {
        return Ok(());
    }
    let flat: Vec<f64> = rows.iter().flatten().copied().collect();
    out.set_item(
        name,
        PyArray1::from_vec_bound(py, flat).reshape([rows.len(), K])?,
    )
}

/// Every stream of a simulated log, and its truth, as arrays in the log
/// format's columns (`simulate_flight` and friends return this).
pub(crate) fn log_streams<'py>(
    py: Python<'py>,
    log: &relnav_sim::SimLog,
) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new_bound(py);
    add_rows(py, &out, "uwb", &log.uwb)?;
    add_rows(py, &out, "imu", &log.imu)?;
    add_rows(py, &out, "flow", &log.flow)?;
    add_rows(py, &out, "rangefinder", &log.rangefinder)?;
    add_rows(py, &out, "baro", &log.baro)?;
    add_rows(py, &out, "mag", &log.mag)?;
    add_rows(py, &out, "target", &log.target)?;
    add_rows(py, &out, "truth", &log.truth)?;
    Ok(out)
}

/// Flies scenario `name` of `relnav_sim::scenarios` with noise from
/// `seed`: closed loop on relnav's estimate unless `closed_loop` is false.
/// `setpoints` are the rows (x, y, z in w, m, at 20 Hz) of the scenario's
/// setpoint file; None flies the generated equivalent. `duration` (s) cuts
/// the flight short. `camera_json` (JSON of
/// `relnav_sim::camera::CameraConfig`, every key optional): the flow stream
/// comes from that camera's rendered frames through the correlation flow
/// instead of the ideal flow sensor. Returns the streams plus "truth",
/// "reference" (t, the setpoint p_ref_tb_w) and "target_path" (t, p_wt_w,
/// yaw), and the estimator configuration JSON for replaying the log; with a
/// camera, that JSON also holds the rig file's front-end key "camera"
/// (focal_px, q_bc: the mounting `relnav flow` reads, docs/flow.md).
#[pyfunction]
#[pyo3(signature = (name, seed, setpoints=None, closed_loop=true, duration=None, camera_json=None))]
fn simulate_scenario<'py>(
    py: Python<'py>,
    name: &str,
    seed: u64,
    setpoints: Option<PyReadonlyArray2<'py, f64>>,
    closed_loop: bool,
    duration: Option<f64>,
    camera_json: Option<&str>,
) -> PyResult<(Bound<'py, PyDict>, String)> {
    use relnav_sim::{fly, scenario, FeedbackSource};
    let points: Option<Vec<[f64; 3]>> = match &setpoints {
        None => None,
        Some(array) => {
            let shape = array.shape();
            if shape.len() != 2 || shape[1] != 3 {
                return Err(PyValueError::new_err(format!(
                    "setpoints: expected (n, 3) rows of x, y, z, got shape {shape:?}"
                )));
            }
            let view = array.as_array();
            Some(
                view.rows()
                    .into_iter()
                    .map(|r| [r[0], r[1], r[2]])
                    .collect(),
            )
        }
    };
    if let Some(d) = duration {
        if !(d.is_finite() && d > 0.0) {
            return Err(PyValueError::new_err(format!(
                "duration: must be > 0, got {d}"
            )));
        }
    }
    let feedback = if closed_loop {
        FeedbackSource::Estimate
    } else {
        FeedbackSource::Truth
    };
    let camera = camera_json.map(flow::parse_camera).transpose()?;
    let mut built = scenario(name, points.as_deref(), feedback, duration)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    built.flight.camera = camera.clone();
    let flight = py
        .allow_threads(|| fly(&built.flight, seed))
        .map_err(|e| PyValueError::new_err(format!("scenario {name}: {e}")))?;
    let log = &flight.log;
    let out = log_streams(py, log)?;
    add_rows(py, &out, "reference", &flight.reference)?;
    add_rows(py, &out, "target_path", &flight.target_path)?;
    /// `rig.yaml` with the camera's mounting after the engine's keys.
    #[derive(serde::Serialize)]
    struct RigWithCamera<'a> {
        #[serde(flatten)]
        config: &'a Config,
        camera: relnav_flow::CameraMount,
    }
    let config_json = match &camera {
        None => serde_json::to_string(&built.estimator),
        Some(camera) => serde_json::to_string(&RigWithCamera {
            config: &built.estimator,
            camera: camera.mount(),
        }),
    }
    .expect("a config serialises");
    Ok((out, config_json))
}

/// The scenario registry: one dict per scenario with "name", "table"
/// ("I", "II", "III"), "row", "setpoint_file" (or None) and "description".
#[pyfunction]
fn list_scenarios<'py>(py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
    relnav_sim::SCENARIOS
        .iter()
        .map(|info| {
            let d = PyDict::new_bound(py);
            d.set_item("name", info.name)?;
            d.set_item("table", info.table)?;
            d.set_item("row", info.row)?;
            d.set_item("setpoint_file", info.setpoint_file)?;
            d.set_item("description", info.description)?;
            Ok(d)
        })
        .collect()
}

/// The fault scenarios of the robustness study (relnav_sim::robustness):
/// a list of {"name", "description"}.
#[pyfunction]
fn fault_scenarios<'py>(py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
    relnav_sim::robustness::scenarios()
        .iter()
        .map(|s| {
            let d = PyDict::new_bound(py);
            d.set_item("name", s.name)?;
            d.set_item("description", s.description)?;
            d.set_item("duration", s.sim.duration)?;
            Ok(d)
        })
        .collect()
}

/// Simulates fault scenario `name` with `seed`, runs the estimator on its
/// events in arrival order; returns (estimate rows (m, len(ESTIMATE_COLUMNS)), truth (n, 11),
/// counters, restarts).
/// (estimate rows, truth rows, counters, restarts) of a fault run.
type FaultRun<'py> = (
    Bound<'py, PyAny>,
    Bound<'py, PyAny>,
    Bound<'py, PyDict>,
    u32,
);

#[pyfunction]
fn run_fault_scenario<'py>(py: Python<'py>, name: &str, seed: u64) -> PyResult<FaultRun<'py>> {
    let scenario = relnav_sim::robustness::scenarios()
        .into_iter()
        .find(|s| s.name == name)
        .ok_or_else(|| {
            let known: Vec<&str> = relnav_sim::robustness::scenarios()
                .iter()
                .map(|s| s.name)
                .collect();
            PyValueError::new_err(format!(
                "unknown fault scenario '{name}' (known: {})",
                known.join(", ")
            ))
        })?;
    let (log, result, restarts) =
        py.allow_threads(|| relnav_sim::robustness::run_with_restarts(&scenario, seed));
    let rows = rows_array(py, &result.rows)?;
    let flat: Vec<f64> = log.truth.iter().flatten().copied().collect();
    let truth = PyArray1::from_vec_bound(py, flat).reshape([log.truth.len(), 11])?;
    Ok((
        rows,
        truth.into_any(),
        counters_dict(py, &result.counters, &result.integrity)?,
        restarts,
    ))
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("ESTIMATE_COLUMNS", ESTIMATE_COLUMNS.to_vec())?;
    let streams = PyDict::new_bound(m.py());
    for sensor in Sensor::ALL {
        streams.set_item(sensor.name(), sensor.columns().to_vec())?;
    }
    m.add("STREAMS", streams)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(run_batch, m)?)?;
    m.add_function(wrap_pyfunction!(fault_scenarios, m)?)?;
    m.add_function(wrap_pyfunction!(run_fault_scenario, m)?)?;
    m.add_function(wrap_pyfunction!(run_batch_smoothed, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_flight, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_scenario, m)?)?;
    m.add_function(wrap_pyfunction!(list_scenarios, m)?)?;
    m.add_class::<Estimator>()?;
    csv::register(m)?;
    flow::register(m)?;
    sweep::register(m)?;
    live::register(m)?;
    schema::register(m)?;
    metrics::register(m)?;
    constants::register(m)?;
    Ok(())
}
