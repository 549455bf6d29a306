//! Correlation flow: the image motion of a downward camera from frame to
//! frame, by a kernel cross-correlator (KCC), and from it the flow stream of
//! the log format.
//!
//! This is the "correlation flow" of the paper's Sec. II-D (Wang et al.,
//! "Correlation Flow: Robust Optical Flow Using Kernel Cross-Correlators",
//! ICRA 2018), with three changes that docs/flow.md explains: a cosine
//! window, a sub-pixel peak, and optional de-rotation by the gyroscope.
//!
//! - [`CorrelationFlow`] turns frames into [`FlowSample`]s: the shift of the
//!   image content from the previous frame to this one (px, x right, y
//!   down), its peak-to-sidelobe ratio, and optionally the rotation and
//!   scale ([`RotationScale`]).
//! - [`CameraMount`] converts a sample to the log format's flow (the MAV's
//!   body-frame velocity over the ground divided by its height, 1/s),
//!   removing the rotation the gyroscope saw ([`GyroTrack`]).
//! - [`FlowSensor`] does both: frames in, [`FlowRow`]s out, the rows of
//!   `relnav flow`'s output.
//!
//! No file I/O here: frames arrive as greyscale pixel slices ([`Frame`]).
//!
//! ```
//! use relnav_flow::{CorrelationFlow, FlowConfig, Frame};
//!
//! // A textured floor: pseudo-random intensities on a 3 px lattice,
//! // bilinearly interpolated; and the same view after the content moved
//! // 2.5 px right and 1 px down.
//! let lattice = |i: i32, j: i32| {
//!     let h = (i as u32).wrapping_mul(0x9e37_79b1) ^ (j as u32).wrapping_mul(0x85eb_ca77);
//!     (h.wrapping_mul(0x2c1b_3c6d) >> 16) as f32 / 65535.0
//! };
//! let floor = |x: f32, y: f32| {
//!     let (u, v) = (x / 3.0, y / 3.0);
//!     let (i, j, fu, fv) = (u.floor() as i32, v.floor() as i32, u - u.floor(), v - v.floor());
//!     let row = |j| lattice(i, j) * (1.0 - fu) + lattice(i + 1, j) * fu;
//!     row(j) * (1.0 - fv) + row(j + 1) * fv
//! };
//! let (width, height) = (96, 72);
//! let render = |dx: f32, dy: f32| -> Vec<f32> {
//!     (0..width * height)
//!         .map(|i| floor((i % width) as f32 - dx, (i / width) as f32 - dy))
//!         .collect()
//! };
//! // The default 320 x 240 crop shrinks to the whole 96 x 72 image.
//! let mut flow = CorrelationFlow::new(&FlowConfig::default(), width, height).unwrap();
//! let (first, second) = (render(0.0, 0.0), render(2.5, 1.0));
//! let frame = |pixels| Frame::new(width, height, pixels).unwrap();
//! assert!(flow.push(0.0, &frame(&first)).unwrap().is_none());
//! let sample = flow.push(0.033, &frame(&second)).unwrap().unwrap();
//! assert!((sample.shift[0] - 2.5).abs() < 0.05 && (sample.shift[1] - 1.0).abs() < 0.05);
//! ```

#![deny(missing_docs)]
#![forbid(unsafe_code)]

mod fft2;
mod kcc;
mod logpolar;
mod sensor;
mod subpixel;
mod velocity;
mod window;

use std::fmt;

use serde::{Deserialize, Serialize};

use kcc::{KccParams, KernelCorrelator};
use logpolar::LogPolarCorrelator;
use window::CosineWindow;

pub use logpolar::RotationScale;
pub use sensor::{
    FlowRow, FlowSensor, RotationScaleRow, FLOW_OUTPUT_COLUMNS, PSR_VALID, ROTATION_SCALE_COLUMNS,
};
pub use velocity::{CameraMount, GyroTrack, DOWNWARD_Q_BC};

/// Default crop, px: the reference's 320 × 240.
pub const DEFAULT_CROP: [usize; 2] = [320, 240];
/// Smallest crop side, px.
pub const MIN_CROP: usize = 16;

/// Settings of the correlation flow. Every key is optional (defaults are
/// the reference's where it has one); an unknown key is an error.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FlowConfig {
    /// `[width, height]` of the central crop that is matched, px. Default
    /// [320, 240]. A smaller image is used whole (each side made even).
    pub crop: [usize; 2],
    /// Width σ of the Gaussian kernel, intensity units (pixels in [0, 1]).
    /// Default 0.2 (the reference's).
    pub sigma: f64,
    /// Regularisation λ of the correlator's training. Default 0.1 (the
    /// reference's).
    pub lambda: f64,
    /// Standard deviation of the correlator's target peak, px. Default 1;
    /// 0 is the reference's single-pixel peak, which biases the sub-pixel
    /// fit (docs/flow.md).
    pub label_sigma: f64,
    /// Taper the crop with a cosine window before matching. Default true
    /// (the reference has no window).
    pub window: bool,
    /// Refine the peak to a fraction of a pixel. Default true (the
    /// reference reports whole pixels).
    pub subpixel: bool,
    /// Also estimate rotation and scale with a log-polar correlator.
    /// Default false.
    pub rotation_scale: bool,
}

impl Default for FlowConfig {
    fn default() -> Self {
        Self {
            crop: DEFAULT_CROP,
            sigma: 0.2,
            lambda: 0.1,
            label_sigma: 1.0,
            window: true,
            subpixel: true,
            rotation_scale: false,
        }
    }
}

impl FlowConfig {
    /// Checks the ranges: crop sides at least [`MIN_CROP`], σ and λ finite
    /// and positive, the label width finite and non-negative.
    pub fn validate(&self) -> Result<(), FlowError> {
        if self.crop.iter().any(|&side| side < MIN_CROP) {
            return Err(FlowError::config(
                "crop",
                format!("each side must be >= {MIN_CROP} px, got {:?}", self.crop),
            ));
        }
        for (key, value) in [("sigma", self.sigma), ("lambda", self.lambda)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(FlowError::config(
                    key,
                    format!("must be finite and > 0, got {value}"),
                ));
            }
        }
        if !(self.label_sigma.is_finite() && self.label_sigma >= 0.0) {
            return Err(FlowError::config(
                "label_sigma",
                format!("must be finite and >= 0, got {}", self.label_sigma),
            ));
        }
        Ok(())
    }

    fn kcc_params(&self) -> KccParams {
        KccParams {
            sigma: self.sigma as f32,
            lambda: self.lambda as f32,
            label_sigma: self.label_sigma as f32,
            subpixel: self.subpixel,
        }
    }
}

/// Why flow cannot be computed.
#[derive(Clone, Debug, PartialEq)]
pub enum FlowError {
    /// A setting is out of range; `key` names it.
    Config {
        /// The setting, e.g. `sigma` or `camera.focal_px`.
        key: String,
        /// What is wrong with it.
        problem: String,
    },
    /// A frame does not have the size of the first one, or its pixel count
    /// does not match its size.
    FrameSize {
        /// What was expected.
        expected: String,
        /// What came.
        got: String,
    },
    /// Frame times must be finite and strictly increasing, s.
    Time {
        /// The previous frame's time.
        previous: f64,
        /// The offending time.
        t: f64,
    },
}

impl FlowError {
    pub(crate) fn config(key: impl Into<String>, problem: impl Into<String>) -> Self {
        Self::Config {
            key: key.into(),
            problem: problem.into(),
        }
    }
}

impl fmt::Display for FlowError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Config { key, problem } => write!(f, "flow: {key}: {problem}"),
            Self::FrameSize { expected, got } => {
                write!(f, "flow: frame is {got}, expected {expected}")
            }
            Self::Time { previous, t } => write!(
                f,
                "flow: frame time {t} s does not follow the previous frame's {previous} s"
            ),
        }
    }
}

impl std::error::Error for FlowError {}

/// A greyscale frame: row-major pixels, intensities in [0, 1] (the kernel
/// width σ is in those units), x to the right, y down.
#[derive(Clone, Copy, Debug)]
pub struct Frame<'a> {
    /// Columns, px.
    pub width: usize,
    /// Rows, px.
    pub height: usize,
    /// `width · height` intensities, row after row from the top.
    pub pixels: &'a [f32],
}

impl<'a> Frame<'a> {
    /// A frame view, checking that `pixels` holds `width · height` values.
    pub fn new(width: usize, height: usize, pixels: &'a [f32]) -> Result<Self, FlowError> {
        if pixels.len() != width * height || width == 0 || height == 0 {
            return Err(FlowError::FrameSize {
                expected: format!("{width} x {height} = {} pixels", width * height),
                got: format!("{} pixels", pixels.len()),
            });
        }
        Ok(Self {
            width,
            height,
            pixels,
        })
    }
}

/// The motion of the image content from one frame to the next.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlowSample {
    /// Time of the previous frame, s.
    pub t_previous: f64,
    /// Time of this frame, s.
    pub t: f64,
    /// Displacement of the content from the previous frame to this one, px,
    /// `[x right, y down]`.
    pub shift: [f64; 2],
    /// Peak-to-sidelobe ratio `(g_max − μ)/σ` of the translation
    /// correlator's response; above [`PSR_VALID`] the shift is trustworthy.
    pub psr: f64,
    /// Rotation and scale, when [`FlowConfig::rotation_scale`] is on.
    pub rotation_scale: Option<RotationScale>,
}

impl FlowSample {
    /// The frame interval, s.
    pub fn dt(&self) -> f64 {
        self.t - self.t_previous
    }

    /// The middle of the frame interval, s: the shift is the motion
    /// integrated over the interval, so the mean velocity it gives is the
    /// velocity at the midpoint (to second order).
    pub fn mid_time(&self) -> f64 {
        0.5 * (self.t + self.t_previous)
    }
}

/// Frame-to-frame correlation flow over a central crop of frames of one
/// size.
pub struct CorrelationFlow {
    image_size: [usize; 2],
    crop_origin: [usize; 2],
    crop_size: [usize; 2],
    window: CosineWindow,
    translation: KernelCorrelator,
    log_polar: Option<LogPolarCorrelator>,
    signal: Vec<f32>,
    previous_t: Option<f64>,
}

impl CorrelationFlow {
    /// Correlation flow for `image_width × image_height` frames.
    pub fn new(
        config: &FlowConfig,
        image_width: usize,
        image_height: usize,
    ) -> Result<Self, FlowError> {
        config.validate()?;
        let even = |side: usize| side - side % 2;
        let crop_size = [
            config.crop[0].min(even(image_width)),
            config.crop[1].min(even(image_height)),
        ];
        if crop_size.iter().any(|&side| side < MIN_CROP) {
            return Err(FlowError::FrameSize {
                expected: format!("at least {MIN_CROP} x {MIN_CROP} pixels"),
                got: format!("{image_width} x {image_height}"),
            });
        }
        let crop_origin = [
            (image_width - crop_size[0]) / 2,
            (image_height - crop_size[1]) / 2,
        ];
        let [width, height] = crop_size;
        let window = if config.window {
            CosineWindow::new(width, height)
        } else {
            CosineWindow::flat(width, height)
        };
        let params = config.kcc_params();
        Ok(Self {
            image_size: [image_width, image_height],
            crop_origin,
            crop_size,
            window,
            translation: KernelCorrelator::new(width, height, params),
            log_polar: config
                .rotation_scale
                .then(|| LogPolarCorrelator::new(width, height, params)),
            signal: vec![0.0; width * height],
            previous_t: None,
        })
    }

    /// The crop that is matched: `[x, y, width, height]` of its top-left
    /// corner and size, px.
    pub fn crop(&self) -> [usize; 4] {
        let ([x, y], [width, height]) = (self.crop_origin, self.crop_size);
        [x, y, width, height]
    }

    /// Forgets the previous frame: the next frame starts a new sequence
    /// (e.g. after a gap in the video).
    pub fn reset(&mut self) {
        self.translation.reset();
        if let Some(log_polar) = &mut self.log_polar {
            log_polar.reset();
        }
        self.previous_t = None;
    }

    /// Matches `frame`, taken at `t` (s), against the previous frame, then
    /// keeps it as the reference for the next one. `None` for the first
    /// frame of a sequence.
    pub fn push(&mut self, t: f64, frame: &Frame<'_>) -> Result<Option<FlowSample>, FlowError> {
        if [frame.width, frame.height] != self.image_size {
            return Err(FlowError::FrameSize {
                expected: format!("{} x {}", self.image_size[0], self.image_size[1]),
                got: format!("{} x {}", frame.width, frame.height),
            });
        }
        if !t.is_finite() || self.previous_t.is_some_and(|previous| t <= previous) {
            return Err(FlowError::Time {
                previous: self.previous_t.unwrap_or(f64::NEG_INFINITY),
                t,
            });
        }
        let ([x0, y0], [width, _]) = (self.crop_origin, self.crop_size);
        for (row, out) in self.signal.chunks_exact_mut(width).enumerate() {
            let start = (y0 + row) * frame.width + x0;
            out.copy_from_slice(&frame.pixels[start..start + width]);
        }
        let energy = self.window.apply(&mut self.signal);
        let peak = self.translation.step(&self.signal, energy);

        let centre = [
            x0 as f64 + 0.5 * (self.crop_size[0] as f64 - 1.0),
            y0 as f64 + 0.5 * (self.crop_size[1] as f64 - 1.0),
        ];
        let shift = peak.map_or([0.0, 0.0], |p| [p.column, p.row]);
        let rotation_scale = self.log_polar.as_mut().and_then(|log_polar| {
            let moved = [centre[0] + shift[0], centre[1] + shift[1]];
            log_polar.step(frame, centre, moved)
        });

        let previous = self.previous_t.replace(t);
        Ok(peak.zip(previous).map(|(peak, t_previous)| FlowSample {
            t_previous,
            t,
            shift,
            psr: peak.psr,
            rotation_scale,
        }))
    }
}
