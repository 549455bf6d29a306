//! The kernel cross-correlator (KCC, Wang et al. 2018) with a Gaussian
//! kernel, trained on one frame and evaluated on the next.
//!
//! With `x` the previous (preprocessed) frame, `z` the current one, `N`
//! their pixel count, `^` the 2-D DFT and `*` complex conjugation:
//!
//! - kernel correlation, for every cyclic shift `s` at once:
//!   `k_zx[s] = exp(−max(0, ‖z‖² + ‖x‖² − 2 c_zx[s]) / (N σ²))`,
//!   `c_zx = F⁻¹(ẑ ⊙ x̂*)`, so `c_zx[s] = Σₙ x[n] z[n + s]`;
//! - training on `x`: `ĥ = ŷ / (k̂_xx + λ)`, `y` the label (a peak at shift 0);
//! - detection on `z`: `g = F⁻¹(ĥ ⊙ k̂_zx)`. If the content moved by `d`
//!   (`z[n] = x[n − d]`), `k_zx` is `k_xx` moved by `d`, so `g` is `y` moved
//!   by `d`: the peak's offset from shift 0 is the content displacement.
//!
//! The filter is retrained on every frame, as in the reference. Both
//! correlations and both kernels are real, so each pair is transformed as
//! one complex signal `a + i b` and split by Hermitian symmetry: a frame
//! costs four FFTs (the frame's spectrum, the two correlations back, the two
//! kernels forward, the response back). `k_xx` is symmetric, so `k̂_xx` and
//! `ĥ` are real and stored as such.

use rustfft::num_complex::Complex32;

use super::fft2::Fft2;
use super::subpixel::{locate_peak, Peak};

/// Settings of one correlator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct KccParams {
    /// Gaussian kernel width σ, in intensity units (pixels in [0, 1]).
    pub(crate) sigma: f32,
    /// Ridge regularisation λ of the training.
    pub(crate) lambda: f32,
    /// Standard deviation of the Gaussian label peak, px; 0 for a single
    /// pixel (the reference's label).
    pub(crate) label_sigma: f32,
    /// Whether the peak is refined to a fraction of a pixel.
    pub(crate) subpixel: bool,
}

/// What the correlator keeps of the previous frame.
struct Model {
    /// Spectrum `x̂` of the previous frame, transposed layout.
    x_hat: Vec<Complex32>,
    /// `‖x‖²`.
    x_energy: f32,
    /// The trained filter `ĥ = ŷ / (k̂_xx + λ)`, real, transposed layout.
    filter_hat: Vec<f32>,
}

/// A frame-to-frame kernel cross-correlator of `width × height` signals.
pub(crate) struct KernelCorrelator {
    width: usize,
    height: usize,
    params: KccParams,
    fft: Fft2,
    /// `ŷ`, real (the label is symmetric), transposed layout.
    label_hat: Vec<f32>,
    model: Option<Model>,
    /// Spectrum of the signal trained on in this step.
    train_hat: Vec<Complex32>,
    /// Spectrum of the signal detected in, when it differs from the
    /// training signal ([`KernelCorrelator::step_pair`]).
    detect_hat: Vec<Complex32>,
    work_a: Vec<Complex32>,
    work_b: Vec<Complex32>,
    response: Vec<f32>,
}

impl KernelCorrelator {
    /// A correlator with no previous frame.
    pub(crate) fn new(width: usize, height: usize, params: KccParams) -> Self {
        let mut fft = Fft2::new(width, height);
        let n = fft.len();
        let mut work_a = vec![Complex32::default(); n];
        let mut work_b = vec![Complex32::default(); n];
        gaussian_label(width, height, params.label_sigma, &mut work_a);
        fft.forward(&mut work_a, &mut work_b);
        let label_hat = work_b.iter().map(|value| value.re).collect();
        Self {
            width,
            height,
            params,
            fft,
            label_hat,
            model: None,
            train_hat: vec![Complex32::default(); n],
            detect_hat: vec![Complex32::default(); n],
            work_a,
            work_b,
            response: vec![0.0; n],
        }
    }

    /// Forgets the previous frame: the next step only trains.
    pub(crate) fn reset(&mut self) {
        self.model = None;
    }

    /// The correlation response of the last detection, row-major, origin at
    /// sample 0 (for inspection and tests).
    #[cfg(test)]
    pub(crate) fn response(&self) -> &[f32] {
        &self.response
    }

    /// Detects the displacement from the previous signal to `signal`
    /// (row-major, preprocessed, `energy = ‖signal‖²`), then retrains on
    /// `signal`. `None` on the first step.
    pub(crate) fn step(&mut self, signal: &[f32], energy: f32) -> Option<Peak> {
        for (slot, &value) in self.work_a.iter_mut().zip(signal) {
            *slot = Complex32::new(value, 0.0);
        }
        self.fft.forward(&mut self.work_a, &mut self.train_hat);
        self.advance(false, energy, energy)
    }

    /// Like [`step`](Self::step), but detects in `detect` and then trains on
    /// a different signal `train` of the same frame (the log-polar
    /// correlator detects around the moved centre and trains around the
    /// fixed one). Both spectra come from one complex FFT.
    pub(crate) fn step_pair(
        &mut self,
        detect: &[f32],
        detect_energy: f32,
        train: &[f32],
        train_energy: f32,
    ) -> Option<Peak> {
        for ((slot, &d), &t) in self.work_a.iter_mut().zip(detect).zip(train) {
            *slot = Complex32::new(d, t);
        }
        self.fft.forward(&mut self.work_a, &mut self.work_b);
        let (width, height) = (self.width, self.height);
        for_each_frequency(width, height, |k, minus_k| {
            let c = self.work_b[k];
            let c_minus = self.work_b[minus_k].conj();
            self.detect_hat[k] = (c + c_minus) * 0.5;
            let difference = c - c_minus; // = 2i · train_hat
            self.train_hat[k] = Complex32::new(difference.im, -difference.re) * 0.5;
        });
        self.advance(true, detect_energy, train_energy)
    }

    /// The detection against the stored model (unless this is the first
    /// step) and the training on `train_hat`.
    fn advance(&mut self, separate: bool, detect_energy: f32, train_energy: f32) -> Option<Peak> {
        let Some(mut model) = self.model.take() else {
            let filter_hat = self.train_filter(train_energy);
            self.model = Some(Model {
                x_hat: std::mem::take(&mut self.train_hat),
                x_energy: train_energy,
                filter_hat,
            });
            self.train_hat = vec![Complex32::default(); self.fft.len()];
            return None;
        };
        let n = self.fft.len();
        let inv_n = 1.0 / n as f32;
        let inv_n_sigma_sq = inv_n / (self.params.sigma * self.params.sigma);

        // c_dx + i c_tt in one inverse transform: both are real.
        let detect_hat = if separate {
            &self.detect_hat
        } else {
            &self.train_hat
        };
        for (((slot, &d), &x), &t) in self
            .work_b
            .iter_mut()
            .zip(detect_hat)
            .zip(&model.x_hat)
            .zip(&self.train_hat)
        {
            let cross = d * x.conj();
            *slot = Complex32::new(cross.re, cross.im + t.norm_sqr());
        }
        self.fft.inverse(&mut self.work_b, &mut self.work_a);

        // k_dx + i k_tt, then both kernels forward in one transform.
        let cross_base = detect_energy + model.x_energy;
        let auto_base = 2.0 * train_energy;
        for slot in self.work_a.iter_mut() {
            let cross = kernel(cross_base - 2.0 * inv_n * slot.re, inv_n_sigma_sq);
            let auto = kernel(auto_base - 2.0 * inv_n * slot.im, inv_n_sigma_sq);
            *slot = Complex32::new(cross, auto);
        }
        self.fft.forward(&mut self.work_a, &mut self.work_b);

        // Split: k̂_dx = (C[k] + C[−k]*)/2, k̂_tt = Im(C[k] + C[−k])/2 (real).
        // ĝ = ĥ_old ⊙ k̂_dx; ĥ_new = ŷ / (k̂_tt + λ).
        let lambda = self.params.lambda;
        let (width, height) = (self.width, self.height);
        for_each_frequency(width, height, |k, minus_k| {
            let c = self.work_b[k];
            let c_minus = self.work_b[minus_k];
            let k_dx = (c + c_minus.conj()) * 0.5;
            let k_tt = 0.5 * (c.im + c_minus.im);
            self.work_a[k] = k_dx * model.filter_hat[k];
            model.filter_hat[k] = self.label_hat[k] / (k_tt + lambda);
        });
        self.fft.inverse(&mut self.work_a, &mut self.work_b);
        for (value, slot) in self.response.iter_mut().zip(&self.work_b) {
            *value = slot.re * inv_n;
        }
        let peak = locate_peak(&self.response, width, height, self.params.subpixel);

        std::mem::swap(&mut model.x_hat, &mut self.train_hat);
        model.x_energy = train_energy;
        self.model = Some(model);
        Some(peak)
    }

    /// `ĥ = ŷ / (k̂_tt + λ)` of the signal in `train_hat` alone (first step).
    fn train_filter(&mut self, energy: f32) -> Vec<f32> {
        let n = self.fft.len();
        let inv_n = 1.0 / n as f32;
        let inv_n_sigma_sq = inv_n / (self.params.sigma * self.params.sigma);
        for (slot, &t) in self.work_b.iter_mut().zip(&self.train_hat) {
            *slot = Complex32::new(t.norm_sqr(), 0.0);
        }
        self.fft.inverse(&mut self.work_b, &mut self.work_a);
        for slot in self.work_a.iter_mut() {
            *slot = Complex32::new(
                kernel(2.0 * energy - 2.0 * inv_n * slot.re, inv_n_sigma_sq),
                0.0,
            );
        }
        self.fft.forward(&mut self.work_a, &mut self.work_b);
        self.work_b
            .iter()
            .zip(&self.label_hat)
            .map(|(k_tt, &label)| label / (k_tt.re + self.params.lambda))
            .collect()
    }
}

/// The Gaussian kernel `exp(−max(0, d²) / (N σ²))` of a squared distance
/// (rounding can make a zero distance slightly negative).
#[inline]
fn kernel(distance_sq: f32, inv_n_sigma_sq: f32) -> f32 {
    (-distance_sq.max(0.0) * inv_n_sigma_sq).exp()
}

/// Calls `visit(k, minus_k)` for every frequency of a transposed
/// `width × height` spectrum: `k` the index of `(kx, ky)`, `minus_k` that
/// of `(−kx, −ky)` modulo the size.
#[inline]
fn for_each_frequency(width: usize, height: usize, mut visit: impl FnMut(usize, usize)) {
    for kx in 0..width {
        let minus_kx = (width - kx) % width;
        let row = kx * height;
        let minus_row = minus_kx * height;
        visit(row, minus_row);
        for ky in 1..height {
            visit(row + ky, minus_row + height - ky);
        }
    }
}

/// The label `y`: a Gaussian of standard deviation `sigma` px centred on
/// shift 0 (sample 0, periodic), peak 1; a single 1 at sample 0 for
/// `sigma = 0`. Written row-major into `out` as a real signal.
fn gaussian_label(width: usize, height: usize, sigma: f32, out: &mut [Complex32]) {
    let wrapped = |i: usize, n: usize| {
        let i = i as f32;
        let n = n as f32;
        if i > 0.5 * n {
            i - n
        } else {
            i
        }
    };
    for row in 0..height {
        let dy = wrapped(row, height);
        for column in 0..width {
            let dx = wrapped(column, width);
            let value = if sigma > 0.0 {
                (-(dx * dx + dy * dy) / (2.0 * sigma * sigma)).exp()
            } else if row == 0 && column == 0 {
                1.0
            } else {
                0.0
            };
            out[row * width + column] = Complex32::new(value, 0.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn texture(width: usize, height: usize, dx: i64, dy: i64) -> Vec<f32> {
        // A smooth pseudo-random pattern on an infinite plane, sampled at
        // integer positions shifted by (dx, dy).
        (0..height as i64)
            .flat_map(|y| {
                (0..width as i64).map(move |x| {
                    let (u, v) = ((x - dx) as f32, (y - dy) as f32);
                    (0.3 * u).sin() * (0.23 * v).cos() + (0.17 * u + 0.41 * v).sin()
                })
            })
            .collect()
    }

    #[test]
    fn a_circular_shift_is_found_exactly_with_the_right_sign() {
        let (width, height) = (32, 24);
        let params = KccParams {
            sigma: 0.2,
            lambda: 0.1,
            label_sigma: 1.0,
            subpixel: true,
        };
        let mut correlator = KernelCorrelator::new(width, height, params);
        let base = texture(width, height, 0, 0);
        // The content moved by (+3, −2): z[x, y] = x[x − 3, y + 2], circularly.
        let moved: Vec<f32> = (0..height)
            .flat_map(|y| {
                let base = &base;
                (0..width).map(move |x| base[((y + 2) % height) * width + (x + width - 3) % width])
            })
            .collect();
        let energy = |s: &[f32]| s.iter().map(|v| v * v).sum::<f32>();
        assert!(correlator.step(&base, energy(&base)).is_none());
        let peak = correlator.step(&moved, energy(&moved)).unwrap();
        assert!((peak.column - 3.0).abs() < 1e-3, "{peak:?}");
        assert!((peak.row + 2.0).abs() < 1e-3, "{peak:?}");
        assert!(peak.psr > 10.0);
        assert_eq!(correlator.response().len(), width * height);
    }

    #[test]
    fn the_pair_split_recovers_both_spectra() {
        let (width, height) = (10, 6);
        let params = KccParams {
            sigma: 0.5,
            lambda: 0.1,
            label_sigma: 0.0,
            subpixel: false,
        };
        let mut pair = KernelCorrelator::new(width, height, params);
        let mut single = KernelCorrelator::new(width, height, params);
        let a = texture(width, height, 0, 0);
        let b = texture(width, height, 1, 0);
        let energy = |s: &[f32]| s.iter().map(|v| v * v).sum::<f32>();
        // Training on `a` twice through different paths gives one model.
        pair.step_pair(&b, energy(&b), &a, energy(&a));
        single.step(&a, energy(&a));
        let (p, s) = (pair.model.as_ref().unwrap(), single.model.as_ref().unwrap());
        for (x, y) in p.x_hat.iter().zip(&s.x_hat) {
            assert!((x - y).norm() < 1e-3);
        }
        for (x, y) in p.filter_hat.iter().zip(&s.filter_hat) {
            assert!((x - y).abs() < 1e-3 * y.abs().max(1.0));
        }
    }
}
