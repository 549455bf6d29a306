//! The correlation peak: where it is, to a fraction of a pixel, and how
//! distinct it is (the peak-to-sidelobe ratio).
//!
//! The reference reads the shift off the integer position of the maximum,
//! so its velocity is quantised to one pixel per frame interval — at 30 Hz
//! and a 300 px focal length, 0.1 rad/s, or 10 cm/s at 1 m height. Here the
//! peak is refined per axis from its two neighbours by fitting a Gaussian
//! (a parabola through the logarithms), which is exact for the Gaussian
//! peak the correlator is trained to produce, and falls back to a parabola
//! through the values when a neighbour is not positive (docs/flow.md).

/// Below this spread, relative to its level, a response counts as flat.
const FLAT_RESPONSE_SPREAD: f64 = 1e-4;

/// The response's maximum.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Peak {
    /// Offset of the peak from the response origin along the columns, in
    /// columns, in `[-width/2, width/2)` plus the sub-pixel part.
    pub(crate) column: f64,
    /// The same along the rows.
    pub(crate) row: f64,
    /// Peak-to-sidelobe ratio `(g_max − μ) / σ` over the whole response
    /// (zero for a flat response).
    pub(crate) psr: f64,
}

/// Finds the peak of a row-major `width × height` response whose origin is
/// sample 0 (periodic: the sample at index `width − 1` is offset −1).
pub(crate) fn locate_peak(response: &[f32], width: usize, height: usize, subpixel: bool) -> Peak {
    debug_assert_eq!(response.len(), width * height);
    let mut best_index = 0;
    let mut best = f32::NEG_INFINITY;
    let mut sum = 0.0_f64;
    let mut sum_sq = 0.0_f64;
    for (row_index, row) in response.chunks_exact(width).enumerate() {
        let mut row_sum = 0.0_f32;
        let mut row_sum_sq = 0.0_f32;
        for (column, &value) in row.iter().enumerate() {
            row_sum += value;
            row_sum_sq += value * value;
            if value > best {
                best = value;
                best_index = row_index * width + column;
            }
        }
        sum += f64::from(row_sum);
        sum_sq += f64::from(row_sum_sq);
    }
    let n = response.len() as f64;
    let mean = sum / n;
    let sd = (sum_sq / n - mean * mean).max(0.0).sqrt();
    let peak = f64::from(best);
    // A flat response (a texture-less frame) has no peak at all; rounding
    // leaves a σ of a few parts in 10⁷ of the level, which must not count.
    let level = peak.abs().max(mean.abs()).max(f64::MIN_POSITIVE);
    let psr = if sd > FLAT_RESPONSE_SPREAD * level {
        (peak - mean) / sd
    } else {
        0.0
    };

    let (row, column) = (best_index / width, best_index % width);
    let (mut row_offset, mut column_offset) = (0.0, 0.0);
    if subpixel {
        let at = |r: usize, c: usize| f64::from(response[r * width + c]);
        let left = at(row, (column + width - 1) % width);
        let right = at(row, (column + 1) % width);
        let up = at((row + height - 1) % height, column);
        let down = at((row + 1) % height, column);
        column_offset = refine(left, peak, right);
        row_offset = refine(up, peak, down);
    }
    Peak {
        column: signed_offset(column, width) + column_offset,
        row: signed_offset(row, height) + row_offset,
        psr,
    }
}

/// Index `i` of a periodic axis of length `n` as an offset in `[-n/2, n/2)`.
fn signed_offset(i: usize, n: usize) -> f64 {
    if 2 * i >= n {
        i as f64 - n as f64
    } else {
        i as f64
    }
}

/// Sub-sample position of a maximum `centre` between its neighbours
/// `before` (at −1) and `after` (at +1), in `[-½, ½]`.
///
/// Gaussian fit `g(s) = a·exp(−(s − s₀)²/2w²)`: the logarithms lie on a
/// parabola, whose vertex is `s₀ = (ln b − ln a) / (2 (ln b − 2 ln c + ln a))`
/// with `b` before and `a` after. Without three positive values, the same
/// vertex formula on the values themselves.
pub(crate) fn refine(before: f64, centre: f64, after: f64) -> f64 {
    let vertex = |b: f64, c: f64, a: f64| {
        let curvature = b - 2.0 * c + a;
        (curvature < 0.0).then(|| 0.5 * (b - a) / curvature)
    };
    let offset = if before > 0.0 && centre > 0.0 && after > 0.0 {
        vertex(before.ln(), centre.ln(), after.ln())
    } else {
        vertex(before, centre, after)
    };
    offset.unwrap_or(0.0).clamp(-0.5, 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaussian_fit_is_exact_for_a_gaussian() {
        for s0 in [-0.45, -0.2, 0.0, 0.13, 0.4] {
            let g = |s: f64| (-(s - s0) * (s - s0) / (2.0 * 0.8 * 0.8)).exp();
            let got = refine(g(-1.0), g(0.0), g(1.0));
            assert!((got - s0).abs() < 1e-12, "{got} vs {s0}");
        }
    }

    #[test]
    fn peak_offsets_wrap_and_flat_responses_have_no_psr() {
        let (width, height) = (8, 6);
        let mut response = vec![0.0_f32; width * height];
        response[5 * width + 7] = 1.0; // row offset −1, column offset −1
        let peak = locate_peak(&response, width, height, false);
        assert_eq!((peak.column, peak.row), (-1.0, -1.0));
        assert!(peak.psr > 6.0);
        let flat = vec![0.25_f32; width * height];
        assert_eq!(locate_peak(&flat, width, height, true).psr, 0.0);
    }
}
