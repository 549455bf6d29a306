//! A downward camera over a textured ground plane, rendered along a
//! trajectory, and the correlation flow of its frames as the log's flow
//! stream: the simulator closed from pixels to position.
//!
//! The ground is the plane at height 0 of a ground-fixed frame (the target
//! frame origin lies `rig.target_height` above it), painted with a
//! procedural texture ([`GroundTexture`]), so no image file is needed and
//! the picture is defined at every point, not just on a pixel grid: any
//! shift, rotation or scale renders without resampling. A pixel is the mean
//! of `supersample²` rays through it (the sensor integrates over its area)
//! and of `blur_samples` instants over the exposure (symmetric motion blur),
//! plus Gaussian noise, quantised to 8 bits like a real camera's output.
//!
//! [`simulate_trajectory_with_camera`] simulates every stream as
//! [`super::simulate_trajectory`] does, then replaces the ideal flow with
//! the correlation flow of the rendered frames, de-rotated with the
//! simulated (noisy, biased) gyroscope as a real system would. For a
//! closed-loop flight, whose trajectory is only known as it is flown,
//! [`CameraFlowStream`] renders and matches one frame at a time.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::config::{SimConfig, SimConfigError};
use super::trajectory::{HarmonicTrajectory, Trajectory, TrueState};
use super::{noise_rng, simulate_trajectory, NoiseStream, SimLog, SimRng};
use relnav_flow::{
    CameraMount, FlowConfig, FlowError, FlowRow, FlowSensor, Frame, GyroTrack, DOWNWARD_Q_BC,
    PSR_VALID,
};

/// Default focal length, px: a 60° horizontal field of view at 320 px.
pub const DEFAULT_FOCAL_PX: f64 = 277.0;

/// Intensity of a ray that never meets the ground (pointing above the
/// horizon, or a camera at or below the floor).
const SKY: f32 = 0.5;

/// Rays whose downward component is below this (per unit length) are taken
/// as parallel to the ground.
const GRAZING: f32 = 1e-6;

/// Levels of the 8-bit quantisation.
const LEVELS: f32 = 255.0;

/// The procedural ground texture: a sum of value-noise octaves.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TextureConfig {
    /// Seed of the pattern (not of the noise): the same seed paints the
    /// same floor. Default 1.
    pub seed: u64,
    /// Lattice spacing of the finest octave, m; each further octave doubles
    /// it. Default 0.01 (about 3 px at 0.9 m with the default camera).
    pub feature_size: f64,
    /// Number of octaves. Default 6 (1 cm to 32 cm).
    pub octaves: u32,
    /// Amplitude ratio of each octave to the next finer one. Default 0.8.
    pub persistence: f64,
    /// Amplitude of the pattern around the mean grey 0.5: the octaves'
    /// sum is normalised to unit RMS amplitude, then scaled by this and
    /// clipped to [0, 1]. Default 0.3, an intensity σ of about 0.13.
    pub contrast: f64,
}

impl Default for TextureConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            feature_size: 0.01,
            octaves: 6,
            persistence: 0.8,
            contrast: 0.3,
        }
    }
}

/// A simulated camera: image size, optics, mounting, exposure, noise, the
/// floor it looks at, and the correlation flow run on its frames.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    /// Image width, px. Default 320.
    pub width: usize,
    /// Image height, px. Default 240.
    pub height: usize,
    /// Focal length, px. Default [`DEFAULT_FOCAL_PX`].
    pub focal_px: f64,
    /// Rotation from the camera frame (x image right, y image down, z
    /// optical axis) to the body frame, Hamilton, w-first. Default
    /// [`DOWNWARD_Q_BC`]: looking down, top of the image forward.
    pub q_bc: [f64; 4],
    /// Frame rate, Hz. Default 30 (the paper's flow rate).
    pub rate: f64,
    /// Exposure time, s: each frame is the mean image over
    /// `[t − exposure/2, t + exposure/2]`. Default 0.004.
    pub exposure: f64,
    /// Instants averaged over the exposure. Default 3 (1 when the exposure
    /// is 0).
    pub blur_samples: usize,
    /// Rays per pixel side (`supersample²` per pixel). Default 1.
    pub supersample: usize,
    /// Pixel noise σ, intensity units (the image spans [0, 1]). Default
    /// 0.01, 2.5 grey levels.
    pub noise: f64,
    /// Round to 8-bit grey levels. Default true.
    pub quantize: bool,
    /// The floor.
    pub texture: TextureConfig,
    /// Correlation flow settings for the rendered frames.
    pub correlator: FlowConfig,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            width: 320,
            height: 240,
            focal_px: DEFAULT_FOCAL_PX,
            q_bc: DOWNWARD_Q_BC,
            rate: 30.0,
            exposure: 0.004,
            blur_samples: 3,
            supersample: 1,
            noise: 0.01,
            quantize: true,
            texture: TextureConfig::default(),
            correlator: FlowConfig::default(),
        }
    }
}

fn error(key: &str, problem: impl Into<String>) -> SimConfigError {
    SimConfigError {
        key: format!("camera.{key}"),
        problem: problem.into(),
    }
}

fn require(key: &str, ok: bool, problem: impl FnOnce() -> String) -> Result<(), SimConfigError> {
    if ok {
        Ok(())
    } else {
        Err(error(key, problem()))
    }
}

impl CameraConfig {
    /// The focal length and mounting, as `relnav flow` reads them from
    /// `rig.yaml`'s `camera:` keys.
    pub fn mount(&self) -> CameraMount {
        CameraMount {
            focal_px: self.focal_px,
            q_bc: self.q_bc,
        }
    }

    /// Checks every setting; the error names the key (`camera.…`).
    pub fn validate(&self) -> Result<(), SimConfigError> {
        for (key, side) in [("width", self.width), ("height", self.height)] {
            require(
                key,
                (relnav_flow::MIN_CROP..=16_384).contains(&side),
                || {
                    format!(
                        "must be in [{}, 16384] px, got {side}",
                        relnav_flow::MIN_CROP
                    )
                },
            )?;
        }
        let positive = |v: f64| v.is_finite() && v > 0.0;
        let non_negative = |v: f64| v.is_finite() && v >= 0.0;
        require("focal_px", positive(self.focal_px), || {
            format!("must be finite and > 0, got {}", self.focal_px)
        })?;
        require("rate", positive(self.rate), || {
            format!("must be finite and > 0, got {}", self.rate)
        })?;
        require(
            "exposure",
            non_negative(self.exposure) && self.exposure < 1.0 / self.rate,
            || {
                format!(
                    "must be >= 0 and shorter than the frame interval, got {}",
                    self.exposure
                )
            },
        )?;
        require(
            "blur_samples",
            (1..=64).contains(&self.blur_samples),
            || format!("must be in [1, 64], got {}", self.blur_samples),
        )?;
        require("supersample", (1..=8).contains(&self.supersample), || {
            format!("must be in [1, 8], got {}", self.supersample)
        })?;
        require("noise", non_negative(self.noise), || {
            format!("must be finite and >= 0, got {}", self.noise)
        })?;
        let texture = &self.texture;
        require(
            "texture.feature_size",
            positive(texture.feature_size),
            || format!("must be finite and > 0, got {}", texture.feature_size),
        )?;
        require(
            "texture.octaves",
            (1..=16).contains(&texture.octaves),
            || format!("must be in [1, 16], got {}", texture.octaves),
        )?;
        require("texture.persistence", positive(texture.persistence), || {
            format!("must be finite and > 0, got {}", texture.persistence)
        })?;
        require("texture.contrast", non_negative(texture.contrast), || {
            format!("must be finite and >= 0, got {}", texture.contrast)
        })?;
        let flow_error = |e: FlowError| match e {
            FlowError::Config { key, problem } if key.starts_with("camera.") => {
                SimConfigError { key, problem }
            }
            FlowError::Config { key, problem } => error(&format!("correlator.{key}"), problem),
            other => error("correlator", other.to_string()),
        };
        self.mount().validate().map_err(flow_error)?;
        self.correlator.validate().map_err(flow_error)
    }

    /// Frame times `k / rate`, s, in `[0, duration)`.
    pub fn frame_times(&self, duration: f64) -> impl Iterator<Item = f64> {
        let rate = self.rate;
        (0_u32..)
            .map(move |k| f64::from(k) / rate)
            .take_while(move |&t| t < duration)
    }
}

/// One octave of value noise: the lattice is rotated and offset per octave
/// so that the octaves' grid lines do not align.
#[derive(Clone, Copy, Debug)]
struct Octave {
    /// `[cos, sin] / size`: world metres to lattice units, rotated.
    axis: [f32; 2],
    offset: [f32; 2],
    amplitude: f32,
    seed: u32,
}

/// The floor's intensity at every point of the ground plane.
#[derive(Clone, Debug)]
pub struct GroundTexture {
    octaves: Vec<Octave>,
    contrast: f32,
}

/// The golden angle, rad: successive octave rotations never repeat.
const GOLDEN_ANGLE: f64 = 2.399_963_229_728_653;

impl GroundTexture {
    /// The texture `config` describes.
    pub fn new(config: &TextureConfig) -> Self {
        let mut octaves = Vec::with_capacity(config.octaves as usize);
        let mut total_sq = 0.0;
        for k in 0..config.octaves {
            let size = config.feature_size * 2_f64.powi(k as i32);
            let amplitude = config.persistence.powi(-(k as i32)).recip();
            total_sq += amplitude * amplitude;
            let (sin, cos) = (GOLDEN_ANGLE * f64::from(k)).sin_cos();
            let seed = mix(config.seed as u32 ^ (config.seed >> 32) as u32, k);
            octaves.push(Octave {
                axis: [(cos / size) as f32, (sin / size) as f32],
                offset: [unit(seed) * 1000.0, unit(seed ^ 0x9e37_79b9) * 1000.0],
                amplitude: amplitude as f32,
                seed,
            });
        }
        let norm = total_sq.sqrt() as f32;
        for octave in &mut octaves {
            octave.amplitude /= norm;
        }
        Self {
            octaves,
            contrast: config.contrast as f32,
        }
    }

    /// Intensity in [0, 1] at ground point `(x, y)`, m.
    #[inline]
    pub fn intensity(&self, x: f32, y: f32) -> f32 {
        let mut sum = 0.0;
        for octave in &self.octaves {
            let [c, s] = octave.axis;
            let u = c * x + s * y + octave.offset[0];
            let v = c * y - s * x + octave.offset[1];
            sum += octave.amplitude * value_noise(u, v, octave.seed);
        }
        (0.5 + self.contrast * sum).clamp(0.0, 1.0)
    }
}

/// Smooth value noise in [−1, 1]: random values on the integer lattice,
/// blended with the quintic fade (C² across cells).
#[inline]
fn value_noise(u: f32, v: f32, seed: u32) -> f32 {
    let (u0, v0) = (u.floor(), v.floor());
    let (fu, fv) = (u - u0, v - v0);
    let (i, j) = (u0 as i32, v0 as i32);
    let corner = |di: i32, dj: i32| lattice(i.wrapping_add(di), j.wrapping_add(dj), seed);
    let fade = |t: f32| t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
    let (a, b) = (fade(fu), fade(fv));
    let bottom = corner(0, 0) + a * (corner(1, 0) - corner(0, 0));
    let top = corner(0, 1) + a * (corner(1, 1) - corner(0, 1));
    bottom + b * (top - bottom)
}

/// A pseudo-random value in [−1, 1] for lattice point `(i, j)`.
#[inline]
fn lattice(i: i32, j: i32, seed: u32) -> f32 {
    let h = (i as u32).wrapping_mul(0x8da6_b343) ^ (j as u32).wrapping_mul(0xd816_3841) ^ seed;
    unit(mix(h, 0))
}

/// An integer hash (a 32-bit finaliser) of `value` and `salt`.
#[inline]
fn mix(value: u32, salt: u32) -> u32 {
    let mut h = value ^ salt.wrapping_mul(0xcb1a_b31f);
    h ^= h >> 16;
    h = h.wrapping_mul(0x7feb_352d);
    h ^= h >> 15;
    h = h.wrapping_mul(0x846c_a68b);
    h ^ (h >> 16)
}

/// A hash mapped to [−1, 1].
#[inline]
fn unit(h: u32) -> f32 {
    (h as f32 / u32::MAX as f32) * 2.0 - 1.0
}

/// Where the ground-fixed frame's origin is relative to the target's: the
/// target's displacement, integrated from its velocity (zero for a static
/// target).
struct TargetPath {
    t: f64,
    p_wt_w: Vector3<f64>,
}

/// Integration step of the target's path, s.
const TARGET_STEP: f64 = 1e-3;

impl TargetPath {
    fn new() -> Self {
        Self {
            t: 0.0,
            p_wt_w: Vector3::zeros(),
        }
    }

    /// The target's displacement since t = 0 at `t` (≥ every earlier call's
    /// `t`), by the trapezoid rule on its velocity; a little past the last
    /// integrated time, extrapolated at the current velocity.
    fn at(&mut self, trajectory: &dyn Trajectory, t: f64) -> Vector3<f64> {
        while self.t + TARGET_STEP <= t {
            let next = self.t + TARGET_STEP;
            let v0 = trajectory.state(self.t).v_wt_w;
            let v1 = trajectory.state(next).v_wt_w;
            self.p_wt_w += (v0 + v1) * (0.5 * TARGET_STEP);
            self.t = next;
        }
        self.p_wt_w + trajectory.state(self.t).v_wt_w * (t - self.t)
    }
}

/// What a camera needs to see at one instant of an exposure.
#[derive(Clone, Copy, Debug)]
struct Pose {
    /// The MAV's state (its `p_tb_w`, `q_wb` are used).
    pub state: TrueState,
    /// Position of the target frame origin in the ground-fixed frame, m
    /// (its displacement since the start; zero for a static target).
    pub p_wt_w: Vector3<f64>,
}

/// The image formation shared by the offline renderer and the stream:
/// rays, texture, exposure accumulation, noise, quantisation.
struct ImageFormation {
    config: CameraConfig,
    target_height: f64,
    texture: GroundTexture,
    r_bc: UnitQuaternion<f64>,
    /// Ray directions in the camera frame (z = 1), `supersample²` per
    /// pixel, pixel after pixel.
    rays_c: Vec<[f32; 3]>,
    rng: SimRng,
    image: Vec<f32>,
}

impl ImageFormation {
    fn new(config: &CameraConfig, target_height: f64, seed: u64) -> Self {
        if let Err(reason) = config.validate() {
            panic!("camera: {reason}");
        }
        let (width, height, n) = (config.width, config.height, config.supersample);
        let (cx, cy) = (0.5 * width as f64, 0.5 * height as f64);
        let mut rays_c = Vec::with_capacity(width * height * n * n);
        for row in 0..height {
            for column in 0..width {
                for sub_row in 0..n {
                    for sub_column in 0..n {
                        // Pixel (column, row) covers [column, column + 1) in
                        // image coordinates; its centre is column + ½.
                        let x = column as f64 + (sub_column as f64 + 0.5) / n as f64;
                        let y = row as f64 + (sub_row as f64 + 0.5) / n as f64;
                        rays_c.push([
                            ((x - cx) / config.focal_px) as f32,
                            ((y - cy) / config.focal_px) as f32,
                            1.0,
                        ]);
                    }
                }
            }
        }
        Self {
            config: config.clone(),
            target_height,
            texture: GroundTexture::new(&config.texture),
            r_bc: config.mount().r_bc(),
            rays_c,
            rng: noise_rng(seed, NoiseStream::Camera),
            image: vec![0.0; width * height],
        }
    }

    /// Offsets of the exposure's instants from the frame time, s: the
    /// middles of `blur_samples` equal parts of the exposure (symmetric).
    fn exposure_offsets(&self) -> Vec<f64> {
        let config = &self.config;
        let n = if config.exposure > 0.0 {
            config.blur_samples
        } else {
            1
        };
        (0..n)
            .map(|k| config.exposure * ((k as f64 + 0.5) / n as f64 - 0.5))
            .collect()
    }

    /// The frame: the mean over `poses` of the image each would see, plus
    /// noise and quantisation; row-major intensities in [0, 1].
    fn form(&mut self, poses: &[Pose]) -> &[f32] {
        let rays_per_pixel = self.config.supersample * self.config.supersample;
        let weight = 1.0 / (poses.len() * rays_per_pixel) as f32;
        self.image.fill(0.0);
        for pose in poses {
            let state = &pose.state;
            let height = state.p_tb_w.z + self.target_height;
            let r_wc: Matrix3<f32> = (state.q_wb * self.r_bc)
                .to_rotation_matrix()
                .matrix()
                .cast::<f32>();
            let origin = [
                (pose.p_wt_w.x + state.p_tb_w.x) as f32,
                (pose.p_wt_w.y + state.p_tb_w.y) as f32,
                height as f32,
            ];
            accumulate(
                &self.texture,
                &r_wc,
                origin,
                &self.rays_c,
                rays_per_pixel,
                weight,
                &mut self.image,
            );
        }
        let sigma = self.config.noise as f32;
        let quantize = self.config.quantize;
        for value in &mut self.image {
            if sigma > 0.0 {
                *value += sigma * self.rng.sample::<f32, _>(StandardNormal);
            }
            if quantize {
                *value = (*value * LEVELS).round() / LEVELS;
            }
            *value = value.clamp(0.0, 1.0);
        }
        &self.image
    }
}

/// Renders a camera's frames along a known trajectory, each exposure
/// instant from the trajectory's exact state.
pub struct CameraRenderer<'a> {
    formation: ImageFormation,
    trajectory: &'a dyn Trajectory,
    target: TargetPath,
}

impl<'a> CameraRenderer<'a> {
    /// A renderer of `config`'s camera on the MAV of `trajectory`, over a
    /// floor `target_height` (m) below the target frame origin, its noise
    /// drawn from `seed`.
    ///
    /// # Panics
    /// If `config` is invalid (see [`CameraConfig::validate`]).
    pub fn new(
        config: &CameraConfig,
        trajectory: &'a dyn Trajectory,
        target_height: f64,
        seed: u64,
    ) -> Self {
        Self {
            formation: ImageFormation::new(config, target_height, seed),
            trajectory,
            target: TargetPath::new(),
        }
    }

    /// The frame at `t`, s (non-decreasing from call to call): row-major
    /// intensities in [0, 1].
    pub fn render(&mut self, t: f64) -> &[f32] {
        let p_wt_w = self.target.at(self.trajectory, t);
        let v_wt_w = self.trajectory.state(t).v_wt_w;
        let poses: Vec<Pose> = self
            .formation
            .exposure_offsets()
            .into_iter()
            .map(|offset| Pose {
                state: self.trajectory.state(t + offset),
                p_wt_w: p_wt_w + v_wt_w * offset,
            })
            .collect();
        self.formation.form(&poses)
    }
}

/// The state `offset` seconds after `state`, at constant acceleration and
/// body rate: over an exposure of a few milliseconds the error is of the
/// order of the jerk times offset³.
fn extrapolate(state: &TrueState, offset: f64) -> TrueState {
    let half_sq = 0.5 * offset * offset;
    TrueState {
        p_tb_w: state.p_tb_w + state.v_tb_w * offset + state.a_tb_w * half_sq,
        v_tb_w: state.v_tb_w + state.a_tb_w * offset,
        q_wb: state.q_wb * UnitQuaternion::from_scaled_axis(state.omega_b * offset),
        v_wt_w: state.v_wt_w + state.a_wt_w * offset,
        ..*state
    }
}

/// Gyroscope history a [`CameraFlowStream`] keeps beyond two frame
/// intervals, s.
const GYRO_HISTORY: f64 = 0.1;

/// The camera and its correlation flow, one frame at a time, for flights
/// whose trajectory is not known in advance (closed loop). Each exposure
/// instant is extrapolated from the state at the frame time.
pub struct CameraFlowStream {
    formation: ImageFormation,
    sensor: FlowSensor,
    gyro: std::collections::VecDeque<[f64; 4]>,
    frame_k: u32,
}

impl std::fmt::Debug for CameraFlowStream {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CameraFlowStream")
            .field("config", &self.formation.config)
            .field("target_height", &self.formation.target_height)
            .field("next_time", &self.next_time())
            .finish_non_exhaustive()
    }
}

impl CameraFlowStream {
    /// A stream of `config`'s camera over a floor `target_height` (m) below
    /// the target frame origin, its noise drawn from `seed`.
    ///
    /// # Panics
    /// If `config` is invalid (see [`CameraConfig::validate`]).
    pub fn new(config: &CameraConfig, target_height: f64, seed: u64) -> Self {
        let formation = ImageFormation::new(config, target_height, seed);
        let sensor = FlowSensor::new(
            &config.correlator,
            config.mount(),
            None,
            config.width,
            config.height,
        )
        .expect("a validated camera makes a valid flow sensor");
        Self {
            formation,
            sensor,
            gyro: std::collections::VecDeque::new(),
            frame_k: 0,
        }
    }

    /// When the next frame is due on the camera's own clock (`k / rate`), s.
    pub fn next_time(&self) -> f64 {
        f64::from(self.frame_k) / self.formation.config.rate
    }

    /// Offers a gyroscope sample `[t, ω_x, ω_y, ω_z]` (s, rad/s, body), in
    /// time order, for de-rotating the next frames.
    pub fn push_gyro(&mut self, row: [f64; 4]) {
        self.gyro.push_back(row);
        let keep_from = row[0] - GYRO_HISTORY - 2.0 / self.formation.config.rate;
        while self.gyro.len() > 2 && self.gyro[1][0] < keep_from {
            self.gyro.pop_front();
        }
    }

    /// Renders the frame at `t` (s, after the previous frame's) from the
    /// MAV's true `state` at `t` and the target's displacement `p_wt_w` (m,
    /// zero for a static target), and matches it against the previous
    /// frame. De-rotated with the gyroscope samples offered so far (the last
    /// one held to `t`). `None` for the first frame; keep a row for the log
    /// when its `psr` reaches [`PSR_VALID`].
    ///
    /// # Panics
    /// If `t` does not come after the previous frame's time.
    pub fn sample(&mut self, t: f64, state: &TrueState, p_wt_w: &Vector3<f64>) -> Option<FlowRow> {
        let poses: Vec<Pose> = self
            .formation
            .exposure_offsets()
            .into_iter()
            .map(|offset| Pose {
                state: extrapolate(state, offset),
                p_wt_w: p_wt_w + state.v_wt_w * offset,
            })
            .collect();
        let (width, height) = (self.formation.config.width, self.formation.config.height);
        while self.next_time() <= t {
            self.frame_k += 1;
        }
        let image = self.formation.form(&poses);
        let frame = Frame::new(width, height, image).expect("sized by the camera");
        let sample = self
            .sensor
            .correlation_flow_mut()
            .push(t, &frame)
            .expect("frame times increase and sizes match")?;
        let omega_b = held_mean_rate(&self.gyro, sample.t_previous, t);
        Some(self.sensor.row_with_rate(&sample, omega_b.as_ref()))
    }
}

/// The mean rate over `[t0, t1]` of the samples, the first and last held
/// constant outside them; `None` without samples.
fn held_mean_rate(
    gyro: &std::collections::VecDeque<[f64; 4]>,
    t0: f64,
    t1: f64,
) -> Option<Vector3<f64>> {
    let (first, last) = (*gyro.front()?, *gyro.back()?);
    let mut rows: Vec<[f64; 4]> = Vec::with_capacity(gyro.len() + 2);
    if first[0] > t0 {
        rows.push([t0, first[1], first[2], first[3]]);
    }
    for &row in gyro {
        if rows.last().is_none_or(|previous| row[0] > previous[0]) {
            rows.push(row);
        }
    }
    if last[0] < t1 {
        rows.push([t1, last[1], last[2], last[3]]);
    }
    GyroTrack::new(rows).ok()?.mean_rate(t0, t1)
}

/// Adds `weight ·` the ground intensity seen along each ray to its pixel,
/// for a camera at `origin` (ground-fixed x, y and height, m) with
/// attitude `r_wc`.
fn accumulate(
    texture: &GroundTexture,
    r_wc: &Matrix3<f32>,
    origin: [f32; 3],
    rays_c: &[[f32; 3]],
    rays_per_pixel: usize,
    weight: f32,
    image: &mut [f32],
) {
    let m = r_wc;
    let [ox, oy, oz] = origin;
    for (pixel, rays) in image.iter_mut().zip(rays_c.chunks_exact(rays_per_pixel)) {
        let mut sum = 0.0;
        for &[x, y, z] in rays {
            let dx = m[(0, 0)] * x + m[(0, 1)] * y + m[(0, 2)] * z;
            let dy = m[(1, 0)] * x + m[(1, 1)] * y + m[(1, 2)] * z;
            let dz = m[(2, 0)] * x + m[(2, 1)] * y + m[(2, 2)] * z;
            sum += if oz > 0.0 && dz < -GRAZING {
                let reach = -oz / dz;
                texture.intensity(ox + reach * dx, oy + reach * dy)
            } else {
                SKY
            };
        }
        *pixel += weight * sum;
    }
}

/// Every frame of `camera` along `trajectory` over `sim.duration`, with
/// its time: `(t (s), row-major intensities)`. Memory grows with the
/// flight; [`camera_flow`] streams instead.
pub fn render_frames(
    sim: &SimConfig,
    trajectory: &dyn Trajectory,
    camera: &CameraConfig,
    seed: u64,
) -> Vec<(f64, Vec<f32>)> {
    let mut renderer = CameraRenderer::new(camera, trajectory, sim.rig.target_height, seed);
    camera
        .frame_times(sim.duration)
        .map(|t| (t, renderer.render(t).to_vec()))
        .collect()
}

/// The correlation flow of `camera`'s frames along `trajectory`: one row
/// per frame after the first (all of them, valid or not), de-rotated with
/// `gyro` where it covers the frame interval.
pub fn camera_flow(
    sim: &SimConfig,
    trajectory: &dyn Trajectory,
    camera: &CameraConfig,
    gyro: Option<GyroTrack>,
    seed: u64,
) -> Vec<FlowRow> {
    let mut renderer = CameraRenderer::new(camera, trajectory, sim.rig.target_height, seed);
    let mut sensor = FlowSensor::new(
        &camera.correlator,
        camera.mount(),
        gyro,
        camera.width,
        camera.height,
    )
    .expect("a validated camera makes a valid flow sensor");
    let (width, height) = (camera.width, camera.height);
    camera
        .frame_times(sim.duration)
        .filter_map(|t| {
            let frame = Frame::new(width, height, renderer.render(t)).expect("sized by the camera");
            sensor
                .push(t, &frame)
                .expect("frame times increase and sizes match")
        })
        .collect()
}

/// The gyroscope columns `t, gyro_x, gyro_y, gyro_z` of simulated IMU rows,
/// or `None` without at least two rows.
pub fn gyro_track(imu: &[[f64; 7]]) -> Option<GyroTrack> {
    GyroTrack::new(imu.iter().map(|r| [r[0], r[1], r[2], r[3]]).collect()).ok()
}

/// Flow rows of the log format, `t, flow_x, flow_y, quality`, from the
/// camera: the rows of [`camera_flow`] whose PSR reaches [`PSR_VALID`]
/// (a real correlation-flow sensor reports nothing for the others).
pub fn camera_flow_rows(
    sim: &SimConfig,
    trajectory: &dyn Trajectory,
    camera: &CameraConfig,
    imu: &[[f64; 7]],
    seed: u64,
) -> Vec<[f64; 4]> {
    camera_flow(sim, trajectory, camera, gyro_track(imu), seed)
        .iter()
        .filter(|row| row.psr >= PSR_VALID)
        .map(FlowRow::log_row)
        .collect()
}

/// [`simulate_trajectory`], with the flow stream from `camera`'s rendered
/// frames instead of the ideal flow sensor (when `sim.sensors.flow` is on;
/// `sim.rates.flow`, `sim.noise.flow` and `sim.systematic.flow_scale` then
/// play no part: the camera has its own rate, noise and focal length).
///
/// # Panics
/// If `sim`'s sensor part or `camera` is invalid.
pub fn simulate_trajectory_with_camera(
    sim: &SimConfig,
    trajectory: &dyn Trajectory,
    camera: &CameraConfig,
    seed: u64,
) -> SimLog {
    let mut log = simulate_trajectory(sim, trajectory, seed);
    if sim.sensors.flow {
        log.flow = camera_flow_rows(sim, trajectory, camera, &log.imu, seed);
    }
    log
}

/// [`super::simulate`] with the flow stream from `camera`
/// ([`simulate_trajectory_with_camera`] along `sim.trajectory`).
///
/// # Panics
/// If `sim` or `camera` is invalid.
pub fn simulate_with_camera(sim: &SimConfig, camera: &CameraConfig, seed: u64) -> SimLog {
    if let Err(reason) = sim.validate() {
        panic!("simulate: {reason}");
    }
    let trajectory = HarmonicTrajectory::from_config(&sim.trajectory);
    simulate_trajectory_with_camera(sim, &trajectory, camera, seed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn texture_has_the_configured_spread_and_stays_in_range() {
        let texture = GroundTexture::new(&TextureConfig::default());
        let samples: Vec<f32> = (0..200 * 200)
            .map(|i| texture.intensity((i % 200) as f32 * 0.013, (i / 200) as f32 * 0.011))
            .collect();
        let mean = samples.iter().sum::<f32>() / samples.len() as f32;
        let sd =
            (samples.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / samples.len() as f32).sqrt();
        assert!((mean - 0.5).abs() < 0.05, "mean {mean}");
        assert!(sd > 0.1 && sd < 0.16, "sd {sd}");
        assert!(samples.iter().all(|v| (0.0..=1.0).contains(v)));
    }

    #[test]
    fn a_level_camera_sees_the_floor_under_it_at_the_image_centre() {
        // Hovering at 1 m, heading 0: moving the MAV by +1 cm along world x
        // (body forward) moves the floor towards the image bottom by f·0.01 px.
        let hover = HarmonicTrajectory::hover(Vector3::new(0.0, 0.0, 1.0), 0.0);
        let moved = HarmonicTrajectory::hover(Vector3::new(0.01, 0.0, 1.0), 0.0);
        let camera = CameraConfig {
            noise: 0.0,
            quantize: false,
            exposure: 0.0,
            ..CameraConfig::default()
        };
        let a = CameraRenderer::new(&camera, &hover, 0.0, 1)
            .render(0.0)
            .to_vec();
        let b = CameraRenderer::new(&camera, &moved, 0.0, 1)
            .render(0.0)
            .to_vec();
        let rows_moved = camera.focal_px * 0.01; // 2.77 px
        let (w, column) = (camera.width, camera.width / 2);
        // Pixel (column, row) of `a` against `b` at (column, row + shift),
        // interpolated between rows: small for the right sign only.
        let mismatch = |shift: f64| {
            let whole = shift.floor() as isize;
            let fraction = (shift - shift.floor()) as f32;
            let mut sum_sq = 0.0_f32;
            for row in 80..140_isize {
                let at = |r: isize| b[r as usize * w + column];
                let interpolated =
                    at(row + whole) + fraction * (at(row + whole + 1) - at(row + whole));
                sum_sq += (a[row as usize * w + column] - interpolated).powi(2);
            }
            (sum_sq / 60.0).sqrt()
        };
        let (right, wrong) = (mismatch(rows_moved), mismatch(-rows_moved));
        assert!(
            right < 0.01 && right < 0.1 * wrong,
            "RMS mismatch {right} (other sign {wrong})"
        );
    }
}
