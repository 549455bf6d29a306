//! Bindings of the correlation flow (issue 5, docs/flow.md): frames in,
//! flow rows out, and the simulated downward camera.

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::json::{parse, parse_sim};
use pyo3::types::PyDict;
use serde::Deserialize;

use relnav::flow::{
    CameraMount, FlowConfig, FlowSensor, Frame, GyroTrack, FLOW_OUTPUT_COLUMNS, PSR_VALID,
    ROTATION_SCALE_COLUMNS,
};
use relnav::sim::camera::{render_frames, simulate_with_camera, CameraConfig};
use relnav::sim::{HarmonicTrajectory, SimConfig};

/// The options of [`CorrelationFlow`]: the correlator's settings and the
/// camera's focal length and mounting (`rig.yaml`'s `camera:` keys).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FlowOptions {
    #[serde(default)]
    flow: FlowConfig,
    camera: CameraMount,
}

/// Correlation flow of a frame sequence, one frame at a time.
///
/// `options_json`: `{"flow": {crop, sigma, lambda, label_sigma, window,
/// subpixel, rotation_scale}, "camera": {"focal_px", "q_bc"}}`, every flow
/// key optional. `gyro`: optional (n, >= 4) float64 rows `t, gyro_x,
/// gyro_y, gyro_z` (imu.csv's first columns) to de-rotate with.
#[pyclass(module = "relnav._core")]
struct CorrelationFlow {
    sensor: FlowSensor,
    width: usize,
    height: usize,
    rotation_scale: bool,
}

#[pymethods]
impl CorrelationFlow {
    #[new]
    #[pyo3(signature = (options_json, width, height, gyro=None))]
    fn new(
        options_json: &str,
        width: usize,
        height: usize,
        gyro: Option<PyReadonlyArray2<'_, f64>>,
    ) -> PyResult<Self> {
        let options: FlowOptions = parse("flow options", options_json)?;
        let gyro = match gyro {
            None => None,
            Some(array) => {
                let shape = array.shape();
                if shape[1] < 4 {
                    return Err(PyValueError::new_err(format!(
                        "gyro: expected (n, >= 4) rows of t, gyro_x, gyro_y, gyro_z, got shape {shape:?}"
                    )));
                }
                let rows = array
                    .as_array()
                    .rows()
                    .into_iter()
                    .map(|r| [r[0], r[1], r[2], r[3]])
                    .collect();
                Some(GyroTrack::new(rows).map_err(|e| PyValueError::new_err(e.to_string()))?)
            }
        };
        let rotation_scale = options.flow.rotation_scale;
        let sensor = FlowSensor::new(&options.flow, options.camera, gyro, width, height)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(Self {
            sensor,
            width,
            height,
            rotation_scale,
        })
    }

    /// Names of the values of each row: t, shift_x, shift_y, psr, flow_x,
    /// flow_y, quality (then rotation, scale, rs_psr, yaw_rate, vz_over_h
    /// with rotation and scale on).
    #[getter]
    fn columns(&self) -> Vec<&'static str> {
        let mut columns = FLOW_OUTPUT_COLUMNS.to_vec();
        if self.rotation_scale {
            columns.extend(ROTATION_SCALE_COLUMNS);
        }
        columns
    }

    /// The matched crop: (x, y, width, height) of its top-left corner and
    /// size, px.
    #[getter]
    fn crop(&self) -> (usize, usize, usize, usize) {
        let [x, y, width, height] = self.sensor.correlation_flow().crop();
        (x, y, width, height)
    }

    /// Matches `frame` ((height, width) C-contiguous float32, intensities in
    /// [0, 1]) taken at `t` (s) against the previous frame. Returns None for
    /// the first frame, else (row, derotated): the row's values in
    /// `columns` order, and whether the gyro covered the frame interval.
    fn push<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        frame: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Option<(Bound<'py, PyArray1<f64>>, bool)>> {
        let shape = frame.shape();
        if shape != [self.height, self.width] {
            return Err(PyValueError::new_err(format!(
                "frame is {} x {} pixels, expected {} x {} (width x height)",
                shape[1], shape[0], self.width, self.height
            )));
        }
        let pixels = frame
            .as_slice()
            .map_err(|_| PyValueError::new_err("frame must be a C-contiguous float32 array"))?;
        let (width, height) = (self.width, self.height);
        let sensor = &mut self.sensor;
        let row = py
            .allow_threads(|| {
                let frame = Frame::new(width, height, pixels)?;
                sensor.push(t, &frame)
            })
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(row.map(|row| (PyArray1::from_vec_bound(py, row.values()), row.derotated)))
    }
}

fn parse_simulation(sim_json: &str, camera_json: &str) -> PyResult<(SimConfig, CameraConfig)> {
    Ok((parse_sim(sim_json)?, parse_camera(camera_json)?))
}

/// A checked `relnav::sim::camera::CameraConfig` from its JSON (every key
/// optional, `{}` for the defaults). Errors read `camera: KEY: problem`.
pub(crate) fn parse_camera(camera_json: &str) -> PyResult<CameraConfig> {
    let camera: CameraConfig = parse("camera", camera_json)?;
    camera.validate().map_err(|e| {
        let key = e.key.strip_prefix("camera.").unwrap_or(&e.key);
        PyValueError::new_err(format!("camera: {key}: {}", e.problem))
    })?;
    Ok(camera)
}

/// Renders the simulated downward camera (`camera_json`: JSON of
/// `relnav::sim::camera::CameraConfig`, every key optional) along the flight
/// `sim_json` describes (as `simulate_flight`), noise from `seed`. Returns
/// (t (n,), frames (n, height, width) float32 in [0, 1]). Memory grows with
/// the flight: 60 s at 320 x 240 and 30 Hz is 550 MB.
#[pyfunction]
fn render_camera_frames<'py>(
    py: Python<'py>,
    sim_json: &str,
    camera_json: &str,
    seed: u64,
) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyAny>)> {
    let (sim, camera) = parse_simulation(sim_json, camera_json)?;
    let frames = py.allow_threads(|| {
        let trajectory = HarmonicTrajectory::from_config(&sim.trajectory);
        render_frames(&sim, &trajectory, &camera, seed)
    });
    let times: Vec<f64> = frames.iter().map(|(t, _)| *t).collect();
    let n = frames.len();
    let flat: Vec<f32> = frames.into_iter().flat_map(|(_, pixels)| pixels).collect();
    let array = PyArray1::from_vec_bound(py, flat).reshape([n, camera.height, camera.width])?;
    Ok((PyArray1::from_vec_bound(py, times), array.into_any()))
}

/// `simulate_flight`, with the flow stream from the simulated camera's
/// rendered frames through the correlation flow (de-rotated with the
/// simulated gyro) instead of the ideal flow sensor. Returns (streams,
/// estimator configuration JSON) as `simulate_flight` does.
#[pyfunction]
fn simulate_flight_camera<'py>(
    py: Python<'py>,
    sim_json: &str,
    camera_json: &str,
    seed: u64,
) -> PyResult<(Bound<'py, PyDict>, String)> {
    let (sim, camera) = parse_simulation(sim_json, camera_json)?;
    let log = py.allow_threads(|| simulate_with_camera(&sim, &camera, seed));
    let out = crate::log_streams(py, &log)?;
    let config = relnav::synthetic::estimator_config(&sim);
    let config_json = serde_json::to_string(&config).expect("a config serialises");
    Ok((out, config_json))
}

/// Adds the correlation-flow names to the module.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("FLOW_OUTPUT_COLUMNS", FLOW_OUTPUT_COLUMNS.to_vec())?;
    m.add("ROTATION_SCALE_COLUMNS", ROTATION_SCALE_COLUMNS.to_vec())?;
    m.add("PSR_VALID", PSR_VALID)?;
    m.add_class::<CorrelationFlow>()?;
    m.add_function(wrap_pyfunction!(render_camera_frames, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_flight_camera, m)?)?;
    Ok(())
}
