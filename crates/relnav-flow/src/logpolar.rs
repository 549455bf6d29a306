//! Rotation and scale between frames: a second correlator on a log-polar
//! resampling of the image.
//!
//! Around a centre `c`, the log-polar image samples the frame at
//! `c + r_i (cos φ_j, sin φ_j)` with `r_i = r_min e^{iΔρ}` (rows) and
//! `φ_j = j Δφ` (columns; image axes, x right, y down, so φ runs clockwise
//! on screen). A rotation of the content by θ about `c` moves it θ/Δφ
//! columns; a magnification by `s` moves it `ln s / Δρ` rows. The angle is
//! periodic, exactly what the FFT assumes; the radius is not, so only the
//! rows are windowed.
//!
//! A translation does not become a shift in log-polar coordinates, so the
//! translation is found first: the current frame is sampled around the
//! point the previous centre moved to (`c + shift`), and the model is
//! trained on the current frame around `c` for the next step.

use std::f64::consts::TAU;

use super::kcc::{KccParams, KernelCorrelator};
use super::window::CosineWindow;
use super::Frame;

/// Number of log-radius samples (rows).
const RADIUS_SAMPLES: usize = 96;
/// Number of angle samples over the full turn (columns): 1° each, fine
/// enough that the outer ring is sampled about every 2 px at 320 × 240.
const ANGLE_SAMPLES: usize = 360;
/// Ratio of the largest to the smallest sampled radius.
const RADIUS_RATIO: f64 = 15.0;

/// Rotation and scale of the image content from the previous frame to
/// the current one, about the crop centre.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RotationScale {
    /// Rotation of the content, rad, from image +x towards image +y
    /// (clockwise on screen).
    pub rotation: f64,
    /// Magnification of the content (> 1: it grows, the camera approaches).
    pub scale: f64,
    /// Peak-to-sidelobe ratio of the log-polar correlator.
    pub psr: f64,
}

/// The log-polar correlator of one crop size.
pub(crate) struct LogPolarCorrelator {
    log_radius_step: f64,
    radii: Vec<f32>,
    directions: Vec<(f32, f32)>,
    window: CosineWindow,
    correlator: KernelCorrelator,
    detect: Vec<f32>,
    train: Vec<f32>,
    has_previous: bool,
}

impl LogPolarCorrelator {
    /// For a `crop_width × crop_height` crop: the largest radius keeps the
    /// circle inside the crop.
    pub(crate) fn new(crop_width: usize, crop_height: usize, params: KccParams) -> Self {
        let r_max = 0.5 * crop_width.min(crop_height) as f64 - 1.0;
        let r_min = r_max / RADIUS_RATIO;
        let log_radius_step = RADIUS_RATIO.ln() / (RADIUS_SAMPLES - 1) as f64;
        let radii = (0..RADIUS_SAMPLES)
            .map(|i| (r_min * (i as f64 * log_radius_step).exp()) as f32)
            .collect();
        let directions = (0..ANGLE_SAMPLES)
            .map(|j| {
                let (sin, cos) = (TAU * j as f64 / ANGLE_SAMPLES as f64).sin_cos();
                (cos as f32, sin as f32)
            })
            .collect();
        let n = RADIUS_SAMPLES * ANGLE_SAMPLES;
        Self {
            log_radius_step,
            radii,
            directions,
            window: CosineWindow::rows_only(ANGLE_SAMPLES, RADIUS_SAMPLES),
            correlator: KernelCorrelator::new(ANGLE_SAMPLES, RADIUS_SAMPLES, params),
            detect: vec![0.0; n],
            train: vec![0.0; n],
            has_previous: false,
        }
    }

    /// Forgets the previous frame.
    pub(crate) fn reset(&mut self) {
        self.correlator.reset();
        self.has_previous = false;
    }

    /// Rotation and scale from the previous frame to `frame`, whose content
    /// from the previous `centre` (image px) is now at `moved_centre`; then
    /// retrains around `centre`. `None` on the first frame.
    pub(crate) fn step(
        &mut self,
        frame: &Frame<'_>,
        centre: [f64; 2],
        moved_centre: [f64; 2],
    ) -> Option<RotationScale> {
        sample(
            frame,
            centre,
            &self.radii,
            &self.directions,
            &mut self.train,
        );
        let train_energy = self.window.apply(&mut self.train);
        if !self.has_previous {
            self.has_previous = true;
            self.correlator.step(&self.train, train_energy);
            return None;
        }
        sample(
            frame,
            moved_centre,
            &self.radii,
            &self.directions,
            &mut self.detect,
        );
        let detect_energy = self.window.apply(&mut self.detect);
        let peak =
            self.correlator
                .step_pair(&self.detect, detect_energy, &self.train, train_energy)?;
        Some(RotationScale {
            rotation: peak.column * TAU / ANGLE_SAMPLES as f64,
            scale: (peak.row * self.log_radius_step).exp(),
            psr: peak.psr,
        })
    }
}

/// The log-polar image of `frame` around `centre` (image px, x right, y
/// down): row `i`, column `j` holds the bilinear sample at
/// `centre + radii[i] · directions[j]`, positions clamped to the frame.
fn sample(
    frame: &Frame<'_>,
    centre: [f64; 2],
    radii: &[f32],
    directions: &[(f32, f32)],
    out: &mut [f32],
) {
    let (width, height) = (frame.width, frame.height);
    let x_max = (width - 1) as f32;
    let y_max = (height - 1) as f32;
    let (cx, cy) = (centre[0] as f32, centre[1] as f32);
    let pixels = frame.pixels;
    for (row, &radius) in out.chunks_exact_mut(directions.len()).zip(radii) {
        for (value, &(cos, sin)) in row.iter_mut().zip(directions) {
            let x = (cx + radius * cos).clamp(0.0, x_max);
            let y = (cy + radius * sin).clamp(0.0, y_max);
            let (x0, y0) = (x.floor(), y.floor());
            let (fx, fy) = (x - x0, y - y0);
            let (i, j) = (x0 as usize, y0 as usize);
            let i1 = (i + 1).min(width - 1);
            let j1 = (j + 1).min(height - 1);
            let top = pixels[j * width + i] * (1.0 - fx) + pixels[j * width + i1] * fx;
            let bottom = pixels[j1 * width + i] * (1.0 - fx) + pixels[j1 * width + i1] * fx;
            *value = top * (1.0 - fy) + bottom * fy;
        }
    }
}
