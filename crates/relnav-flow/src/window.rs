//! The cosine (Hann) window and the preprocessing of a correlator's input.
//!
//! The FFT treats the crop as one tile of a periodic image, so without a
//! window the crop's opposite edges meet in a seam that matches itself at
//! zero shift whatever the motion, pulling the peak towards zero. Tapering
//! the crop to zero at its border removes the seam (this is the first of
//! the three changes to the reference, docs/flow.md).
//!
//! The window-weighted mean is removed before tapering, so that the
//! windowed signal has no DC term: a bright, flat frame is not a blob that
//! correlates with itself at zero shift, and a texture-less frame gives a
//! flat response (a PSR near zero) rather than a spurious peak.

/// A separable cosine window `w(x, y) = wx(x) · wy(y)`, with
/// `wx(x) = sin²(π (x + ½) / width)`: symmetric about the crop centre,
/// never exactly zero, ≈ 1 in the middle.
#[derive(Clone, Debug)]
pub(crate) struct CosineWindow {
    columns: Vec<f32>,
    rows: Vec<f32>,
}

impl CosineWindow {
    /// The window of a `width × height` crop.
    pub(crate) fn new(width: usize, height: usize) -> Self {
        Self {
            columns: hann(width),
            rows: hann(height),
        }
    }

    /// A window along the rows only (`wx ≡ 1`): for the log-polar image,
    /// periodic in angle (its columns) and bounded in radius (its rows).
    pub(crate) fn rows_only(width: usize, height: usize) -> Self {
        Self {
            columns: vec![1.0; width],
            rows: hann(height),
        }
    }

    /// No taper at all (the reference's behaviour).
    pub(crate) fn flat(width: usize, height: usize) -> Self {
        Self {
            columns: vec![1.0; width],
            rows: vec![1.0; height],
        }
    }

    /// Width of the window, px.
    pub(crate) fn width(&self) -> usize {
        self.columns.len()
    }

    /// Height of the window, px.
    pub(crate) fn height(&self) -> usize {
        self.rows.len()
    }

    /// Removes the window-weighted mean of `signal` (row-major, the window's
    /// size) and applies the window, in place. Returns the signal's energy
    /// `Σ s²` after windowing.
    pub(crate) fn apply(&self, signal: &mut [f32]) -> f32 {
        let width = self.width();
        debug_assert_eq!(signal.len(), width * self.height());
        let mut weighted_sum = 0.0_f64;
        let mut weight_sum = 0.0_f64;
        for (row, &wy) in signal.chunks_exact(width).zip(&self.rows) {
            let mut row_sum = 0.0_f32;
            for (&value, &wx) in row.iter().zip(&self.columns) {
                row_sum += value * wx;
            }
            weighted_sum += f64::from(row_sum) * f64::from(wy);
        }
        let column_weight: f64 = self.columns.iter().map(|&w| f64::from(w)).sum();
        for &wy in &self.rows {
            weight_sum += column_weight * f64::from(wy);
        }
        let mean = (weighted_sum / weight_sum) as f32;
        let mut energy = 0.0_f64;
        for (row, &wy) in signal.chunks_exact_mut(width).zip(&self.rows) {
            let mut row_energy = 0.0_f32;
            for (value, &wx) in row.iter_mut().zip(&self.columns) {
                *value = (*value - mean) * (wx * wy);
                row_energy += *value * *value;
            }
            energy += f64::from(row_energy);
        }
        energy as f32
    }
}

/// `sin²(π (i + ½) / n)` for `i` in `0..n`.
fn hann(n: usize) -> Vec<f32> {
    (0..n)
        .map(|i| {
            let phase = std::f64::consts::PI * (i as f64 + 0.5) / n as f64;
            phase.sin().powi(2) as f32
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windowed_signal_has_no_dc_and_tapers_to_the_border() {
        let window = CosineWindow::new(8, 6);
        let mut signal: Vec<f32> = (0..48).map(|i| 0.7 + 0.1 * (i as f32).sin()).collect();
        let energy = window.apply(&mut signal);
        let dc: f32 = signal.iter().sum();
        assert!(dc.abs() < 1e-5, "DC {dc}");
        assert!((energy - signal.iter().map(|v| v * v).sum::<f32>()).abs() < 1e-6);
        let corner = window.columns[0] * window.rows[0];
        assert!(corner < 0.01 && window.columns[3] > 0.9);
    }
}
