//! Bindings of the correlation flow (docs/flow.md): frames in,
//! flow rows out, and the simulated downward camera.

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::json::{parse, parse_sim};
use pyo3::types::PyDict;
use serde::Deserialize;

use relnav_flow::{
    CameraMount, FlowConfig, FlowSensor, Frame, GyroTrack, FLOW_OUTPUT_COLUMNS, PSR_VALID,
    ROTATION_SCALE_COLUMNS,
};
use relnav_sim::camera::{render_frames, simulate_with_camera, CameraConfig, CameraRenderer};
use relnav_sim::{HarmonicTrajectory, SimConfig, Trajectory, TrueState};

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

/// A checked `relnav_sim::camera::CameraConfig` from its JSON (every key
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
/// `relnav_sim::camera::CameraConfig`, every key optional) along the flight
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
    let config = relnav_sim::synthetic::estimator_config(&sim);
    let config_json = serde_json::to_string(&config).expect("a config serialises");
    Ok((out, config_json))
}

/// A flown trajectory given by its samples: the MAV's truth rows (t, p_tb_w,
/// v_tb_w, q_wb) and the target's path (t, p_wt_w, yaw), interpolated
/// linearly (attitudes by slerp); accelerations and rates are the
/// differences of neighbouring samples.
struct SampledTrajectory {
    truth: Vec<[f64; 11]>,
    target: Vec<[f64; 5]>,
}

/// (index k, fraction) with `times[k] <= t < times[k + 1]`, clamped to the ends.
fn bracket(times: impl Fn(usize) -> f64, n: usize, t: f64) -> (usize, f64) {
    if n < 2 || t <= times(0) {
        return (0, 0.0);
    }
    if t >= times(n - 1) {
        return (n - 2, 1.0);
    }
    let (mut lo, mut hi) = (0, n - 1);
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if times(mid) <= t {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let span = times(hi) - times(lo);
    (
        lo,
        if span > 0.0 {
            (t - times(lo)) / span
        } else {
            0.0
        },
    )
}

impl Trajectory for SampledTrajectory {
    fn state(&self, t: f64) -> TrueState {
        use nalgebra::{Quaternion, UnitQuaternion, Vector3};
        let truth = &self.truth;
        let (k, f) = bracket(|i| truth[i][0], truth.len(), t);
        let (a, b) = (&truth[k], &truth[(k + 1).min(truth.len() - 1)]);
        let v3 = |r: &[f64; 11], i: usize| Vector3::new(r[i], r[i + 1], r[i + 2]);
        let quat = |r: &[f64; 11]| {
            UnitQuaternion::from_quaternion(Quaternion::new(r[7], r[8], r[9], r[10]))
        };
        let dt = (b[0] - a[0]).max(1e-9);
        let (qa, qb) = (quat(a), quat(b));
        let q_wb = qa.try_slerp(&qb, f, 1e-12).unwrap_or(qa);
        let omega_b = (qa.inverse() * qb).scaled_axis() / dt;
        let target = &self.target;
        let (j, g) = bracket(|i| target[i][0], target.len(), t);
        let (ta, tb) = (&target[j], &target[(j + 1).min(target.len() - 1)]);
        let tdt = (tb[0] - ta[0]).max(1e-9);
        let yaw = ta[4] + g * (tb[4] - ta[4]);
        let v_wt_w = if target.len() > 1 {
            Vector3::new(tb[1] - ta[1], tb[2] - ta[2], tb[3] - ta[3]) / tdt
        } else {
            Vector3::zeros()
        };
        TrueState {
            p_tb_w: v3(a, 1).lerp(&v3(b, 1), f),
            v_tb_w: v3(a, 4).lerp(&v3(b, 4), f),
            a_tb_w: (v3(b, 4) - v3(a, 4)) / dt,
            q_wb,
            omega_b,
            q_wt: UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
            v_wt_w,
            a_wt_w: Vector3::zeros(),
        }
    }
}

/// Renders the simulated downward camera (`camera_json`, as for
/// `simulate_scenario`) along a flown trajectory — its truth rows (n, 11)
/// and target path (m, 5: t, p_wt_w, yaw) — over a floor `target_height`
/// below the target frame, noise from `seed`, and writes every frame into
/// `folder` as a 16-bit binary PGM (`frame_000000.pgm`, ...) with
/// `frames.csv` (`t,file`) listing them: the frames `relnav flow` reads.
/// One frame is held at a time. Returns the number of frames.
#[pyfunction]
fn write_flight_frames(
    py: Python<'_>,
    truth: PyReadonlyArray2<'_, f64>,
    target_path: PyReadonlyArray2<'_, f64>,
    camera_json: &str,
    target_height: f64,
    seed: u64,
    folder: std::path::PathBuf,
) -> PyResult<usize> {
    use std::io::Write;
    let camera = parse_camera(camera_json)?;
    let rows = |array: &PyReadonlyArray2<'_, f64>, width: usize, name: &str| {
        let view = array.as_array();
        if view.ncols() != width || view.nrows() == 0 {
            return Err(PyValueError::new_err(format!(
                "{name}: expected (n, {width}) rows, got {:?}",
                view.shape()
            )));
        }
        Ok(view
            .rows()
            .into_iter()
            .map(|r| r.iter().copied().collect::<Vec<f64>>())
            .collect::<Vec<_>>())
    };
    let truth: Vec<[f64; 11]> = rows(&truth, 11, "truth")?
        .into_iter()
        .map(|r| r.try_into().expect("width checked"))
        .collect();
    let target: Vec<[f64; 5]> = rows(&target_path, 5, "target_path")?
        .into_iter()
        .map(|r| r.try_into().expect("width checked"))
        .collect();
    let duration = truth.last().map_or(0.0, |r| r[0]);
    let io = |e: std::io::Error| pyo3::exceptions::PyOSError::new_err(e.to_string());
    py.allow_threads(move || {
        let trajectory = SampledTrajectory { truth, target };
        let mut renderer = CameraRenderer::new(&camera, &trajectory, target_height, seed);
        let mut index =
            std::io::BufWriter::new(std::fs::File::create(folder.join("frames.csv")).map_err(io)?);
        writeln!(index, "t,file").map_err(io)?;
        let header = format!("P5\n{} {}\n65535\n", camera.width, camera.height);
        let mut bytes = Vec::with_capacity(header.len() + 2 * camera.width * camera.height);
        let mut count = 0;
        for t in camera.frame_times(duration) {
            let pixels = renderer.render(t);
            bytes.clear();
            bytes.extend_from_slice(header.as_bytes());
            for &value in pixels {
                let level = (value.clamp(0.0, 1.0) * 65535.0).round() as u16;
                bytes.extend_from_slice(&level.to_be_bytes());
            }
            let name = format!("frame_{count:06}.pgm");
            std::fs::write(folder.join(&name), &bytes).map_err(io)?;
            writeln!(index, "{t:.6},{name}").map_err(io)?;
            count += 1;
        }
        index.flush().map_err(io)?;
        Ok(count)
    })
}

/// Adds the correlation-flow names to the module.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("FLOW_OUTPUT_COLUMNS", FLOW_OUTPUT_COLUMNS.to_vec())?;
    m.add("ROTATION_SCALE_COLUMNS", ROTATION_SCALE_COLUMNS.to_vec())?;
    m.add("PSR_VALID", PSR_VALID)?;
    m.add_class::<CorrelationFlow>()?;
    m.add_function(wrap_pyfunction!(render_camera_frames, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_flight_camera, m)?)?;
    m.add_function(wrap_pyfunction!(write_flight_frames, m)?)?;
    Ok(())
}
