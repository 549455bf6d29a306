//! Two-dimensional FFT of an image, as the correlators need it.
//!
//! The correlators only multiply spectra element by element, so the
//! spectrum's memory layout is free: it is kept **transposed** (one row per
//! horizontal frequency `kx`, each row holding the `height` vertical
//! frequencies `ky`). That saves the transpose back after the column
//! transforms, one pass over the image in four: forward = row FFTs,
//! transpose, row FFTs; inverse = the same in reverse order.
//!
//! Transforms are unnormalised: `inverse(forward(x)) = N·x`, `N` the pixel
//! count; callers fold the `1/N` into their next element-wise pass.

use rustfft::num_complex::Complex32;
use rustfft::{Fft, FftPlanner};
use std::sync::Arc;

/// Side of the square tiles of the cache-blocked transpose, elements.
const TRANSPOSE_TILE: usize = 16;

/// A planned 2-D FFT for images of one size, with its scratch space.
pub(crate) struct Fft2 {
    width: usize,
    height: usize,
    row_forward: Arc<dyn Fft<f32>>,
    row_inverse: Arc<dyn Fft<f32>>,
    column_forward: Arc<dyn Fft<f32>>,
    column_inverse: Arc<dyn Fft<f32>>,
    scratch: Vec<Complex32>,
}

impl Fft2 {
    /// Plans the transforms of a `width × height` image.
    pub(crate) fn new(width: usize, height: usize) -> Self {
        let mut planner = FftPlanner::<f32>::new();
        let row_forward = planner.plan_fft_forward(width);
        let row_inverse = planner.plan_fft_inverse(width);
        let column_forward = planner.plan_fft_forward(height);
        let column_inverse = planner.plan_fft_inverse(height);
        let scratch_len = [&row_forward, &row_inverse, &column_forward, &column_inverse]
            .iter()
            .map(|fft| fft.get_inplace_scratch_len())
            .max()
            .unwrap_or(0);
        Self {
            width,
            height,
            row_forward,
            row_inverse,
            column_forward,
            column_inverse,
            scratch: vec![Complex32::default(); scratch_len],
        }
    }

    /// Number of pixels (and of frequencies).
    pub(crate) fn len(&self) -> usize {
        self.width * self.height
    }

    /// Forward transform of the row-major image `spatial` (overwritten)
    /// into `spectrum`, transposed: frequency `(kx, ky)` at `kx·height + ky`.
    pub(crate) fn forward(&mut self, spatial: &mut [Complex32], spectrum: &mut [Complex32]) {
        self.row_forward
            .process_with_scratch(spatial, &mut self.scratch);
        transpose(spatial, spectrum, self.height, self.width);
        self.column_forward
            .process_with_scratch(spectrum, &mut self.scratch);
    }

    /// Inverse transform of a transposed `spectrum` (overwritten) into the
    /// row-major image `spatial`, unnormalised (scaled by `N`).
    pub(crate) fn inverse(&mut self, spectrum: &mut [Complex32], spatial: &mut [Complex32]) {
        self.column_inverse
            .process_with_scratch(spectrum, &mut self.scratch);
        transpose(spectrum, spatial, self.width, self.height);
        self.row_inverse
            .process_with_scratch(spatial, &mut self.scratch);
    }
}

/// `dst = srcᵀ` for a row-major `rows × cols` matrix `src`, in cache-sized
/// tiles.
fn transpose(src: &[Complex32], dst: &mut [Complex32], rows: usize, cols: usize) {
    debug_assert_eq!(src.len(), rows * cols);
    debug_assert_eq!(dst.len(), rows * cols);
    for row_start in (0..rows).step_by(TRANSPOSE_TILE) {
        let row_end = (row_start + TRANSPOSE_TILE).min(rows);
        for col_start in (0..cols).step_by(TRANSPOSE_TILE) {
            let col_end = (col_start + TRANSPOSE_TILE).min(cols);
            for row in row_start..row_end {
                let src_row = &src[row * cols..(row + 1) * cols];
                for col in col_start..col_end {
                    dst[col * rows + row] = src_row[col];
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forward_matches_the_definition_and_inverse_undoes_it() {
        let (width, height) = (6, 4);
        let image: Vec<Complex32> = (0..width * height)
            .map(|i| Complex32::new((i as f32 * 0.37).sin(), (i as f32 * 0.11).cos()))
            .collect();
        let mut fft = Fft2::new(width, height);
        let mut spatial = image.clone();
        let mut spectrum = vec![Complex32::default(); width * height];
        fft.forward(&mut spatial, &mut spectrum);
        for kx in 0..width {
            for ky in 0..height {
                let mut sum = Complex32::default();
                for y in 0..height {
                    for x in 0..width {
                        let phase = -std::f32::consts::TAU
                            * ((kx * x) as f32 / width as f32 + (ky * y) as f32 / height as f32);
                        sum += image[y * width + x] * Complex32::from_polar(1.0, phase);
                    }
                }
                let got = spectrum[kx * height + ky];
                assert!((got - sum).norm() < 1e-4, "({kx}, {ky}): {got} vs {sum}");
            }
        }
        fft.inverse(&mut spectrum, &mut spatial);
        let n = (width * height) as f32;
        for (back, original) in spatial.iter().zip(&image) {
            assert!((back / n - original).norm() < 1e-5);
        }
    }
}
