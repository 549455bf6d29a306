//! Thin PyO3 bindings of the relnav engine: numpy in, numpy out.
//! The module is private (`relnav._core`); `relnav/__init__.py` re-exports it.
#![forbid(unsafe_code)]
// The pyo3 0.22 macros expand to a conversion newer clippy calls useless.
#![allow(clippy::useless_conversion)]

use std::collections::HashMap;

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use relnav::event::{Event, Sensor};
use relnav::fusion::{Counters, Engine, ESTIMATE_COLUMNS};
use relnav::sim::SimConfig;
use relnav::Config;

fn parse_config(config_json: &str) -> PyResult<Config> {
    let deserializer = &mut serde_json::Deserializer::from_str(config_json);
    let config: Config = serde_path_to_error::deserialize(deserializer).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner().to_string();
        // serde_json appends " at line L column C" of the JSON text, which
        // means nothing to a user who wrote YAML: cut it.
        let problem = inner
            .split(" at line ")
            .next()
            .unwrap_or(&inner)
            .to_string();
        if path == "." {
            PyValueError::new_err(format!("config: {problem}"))
        } else {
            PyValueError::new_err(format!("config: {path}: {problem}"))
        }
    })?;
    config
        .validate()
        .map_err(|e| PyValueError::new_err(format!("config: {e}")))?;
    Ok(config)
}

fn counters_dict<'py>(py: Python<'py>, counters: &Counters) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new_bound(py);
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
/// in the log format's columns. Returns (estimate rows (m, 20), counters).
#[pyfunction]
fn run_batch<'py>(
    py: Python<'py>,
    config_json: &str,
    streams: HashMap<String, PyReadonlyArray2<'py, f64>>,
) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyDict>)> {
    let config = parse_config(config_json)?;
    let mut events = Vec::new();
    for (name, array) in &streams {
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
        let view = array.as_array();
        events.reserve(shape[0]);
        let mut row = vec![0.0; width];
        for r in view.rows() {
            for (dst, src) in row.iter_mut().zip(r.iter()) {
                *dst = *src;
            }
            events.push(Event::from_row(sensor, &row).expect("width checked"));
        }
    }
    let result = py
        .allow_threads(|| relnav::batch::run(config, events))
        .map_err(|e| PyValueError::new_err(format!("config: {e}")))?;
    let m = result.rows.len();
    let flat: Vec<f64> = result.rows.iter().flatten().copied().collect();
    let rows = PyArray1::from_vec_bound(py, flat).reshape([m, ESTIMATE_COLUMNS.len()])?;
    Ok((rows.into_any(), counters_dict(py, &result.counters)?))
}

/// Streaming estimator: one event at a time.
#[pyclass(module = "relnav._core")]
struct Estimator {
    engine: Engine,
}

#[pymethods]
impl Estimator {
    #[new]
    fn new(config_json: &str) -> PyResult<Self> {
        let config = parse_config(config_json)?;
        let engine =
            Engine::new(config).map_err(|e| PyValueError::new_err(format!("config: {e}")))?;
        Ok(Self { engine })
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
        self.engine.push(event);
        Ok(())
    }

    /// Fuses everything held in the lag window.
    fn flush(&mut self) {
        self.engine.flush();
    }

    /// The latest estimate row (20 values), or None before initialisation.
    fn estimate<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.engine
            .estimate()
            .map(|row| PyArray1::from_vec_bound(py, row.to_vec()))
    }

    /// Per-sensor counters.
    fn counters<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        counters_dict(py, self.engine.counters())
    }

    /// True once the filter has started.
    #[getter]
    fn initialized(&self) -> bool {
        self.engine.is_initialized()
    }
}

/// Simulates a flight: `sim_json` is a simulation configuration (JSON of
/// `relnav::sim::SimConfig`, every key optional, `{}` for the paper's
/// default). Returns (streams, estimator configuration JSON): streams maps
/// each log stream and "truth" to a float64 array in the log format's columns;
/// the configuration is the rig with noise matched to the simulation.
#[pyfunction]
fn simulate_flight<'py>(
    py: Python<'py>,
    sim_json: &str,
    seed: u64,
) -> PyResult<(Bound<'py, PyDict>, String)> {
    let deserializer = &mut serde_json::Deserializer::from_str(sim_json);
    let sim: SimConfig = serde_path_to_error::deserialize(deserializer).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner().to_string();
        let problem = inner
            .split(" at line ")
            .next()
            .unwrap_or(&inner)
            .to_string();
        PyValueError::new_err(format!("simulation: {path}: {problem}"))
    })?;
    sim.validate()
        .map_err(|e| PyValueError::new_err(format!("simulation: {e}")))?;
    let log = py.allow_threads(|| relnav::sim::simulate(&sim, seed));
    let out = PyDict::new_bound(py);
    fn add<'py, const K: usize>(
        py: Python<'py>,
        out: &Bound<'py, PyDict>,
        name: &str,
        rows: &[[f64; K]],
    ) -> PyResult<()> {
        if rows.is_empty() {
            return Ok(());
        }
        let flat: Vec<f64> = rows.iter().flatten().copied().collect();
        let array = PyArray1::from_vec_bound(py, flat).reshape([rows.len(), K])?;
        out.set_item(name, array)
    }
    add(py, &out, "uwb", &log.uwb)?;
    add(py, &out, "imu", &log.imu)?;
    add(py, &out, "flow", &log.flow)?;
    add(py, &out, "rangefinder", &log.rangefinder)?;
    add(py, &out, "baro", &log.baro)?;
    add(py, &out, "mag", &log.mag)?;
    add(py, &out, "target", &log.target)?;
    add(py, &out, "truth", &log.truth)?;
    let config = relnav::synthetic::estimator_config(&sim);
    let config_json = serde_json::to_string(&config).expect("a config serialises");
    Ok((out, config_json))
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
    m.add_function(wrap_pyfunction!(simulate_flight, m)?)?;
    m.add_class::<Estimator>()?;
    Ok(())
}
