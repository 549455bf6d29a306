//! Accuracy and consistency of an estimate against truth, as the paper's
//! scripts score it: the estimate interpolated linearly to each truth time,
//! error = truth − estimate, RMSE and SD per axis; and the position NEES.

use alloc::vec::Vec;

use nalgebra::{Matrix3, Vector3};
#[cfg(not(feature = "std"))]
use num_traits::Float;

use crate::fusion::EstimateRow;

/// Scores of one estimate against truth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scores {
    /// RMSE per axis of `p_tb_w`, m.
    pub rmse: [f64; 3],
    /// Standard deviation (population) of the error per axis, m.
    pub sd: [f64; 3],
    /// `sqrt(mean |e|²)`, m.
    pub rmse_3d: f64,
    /// Mean position NEES `eᵀ P⁻¹ e` (3 degrees of freedom when consistent).
    pub nees_mean: f64,
    /// Number of truth samples scored.
    pub n: usize,
}

fn interpolate(rows: &[EstimateRow], t: f64) -> Option<EstimateRow> {
    let k = rows.partition_point(|r| r[0] < t);
    if k == 0 {
        return (rows.first()?[0] == t).then(|| rows[0]);
    }
    if k == rows.len() {
        return None;
    }
    let (a, b) = (&rows[k - 1], &rows[k]);
    let span = b[0] - a[0];
    let w = if span > 0.0 { (t - a[0]) / span } else { 0.0 };
    let mut out = *a;
    for (o, (x, y)) in out.iter_mut().zip(a.iter().zip(b.iter())) {
        *o = x + w * (y - x);
    }
    Some(out)
}

/// Scores `rows` against truth rows `t, px, py, pz, ...` with truth time in
/// `[from, to]`; truth outside the estimate's time span is not scored.
pub fn score(rows: &[EstimateRow], truth: &[[f64; 11]], from: f64, to: f64) -> Option<Scores> {
    let mut errors = Vec::new();
    let mut nees = 0.0;
    for tr in truth.iter().filter(|r| r[0] >= from && r[0] <= to) {
        let Some(est) = interpolate(rows, tr[0]) else {
            continue;
        };
        let e = [tr[1] - est[1], tr[2] - est[2], tr[3] - est[3]];
        errors.push(e);
        let p = Matrix3::new(
            est[11], est[17], est[18], est[17], est[12], est[19], est[18], est[19], est[13],
        );
        // a covariance that is not positive definite adds nothing
        if let Some(chol) = p.cholesky() {
            let e = Vector3::from(e);
            nees += e.dot(&chol.solve(&e));
        }
    }
    let stats = error_stats(&errors)?;
    Some(Scores {
        rmse: stats.rmse,
        sd: stats.sd,
        rmse_3d: stats.rmse_3d,
        nees_mean: nees / stats.n as f64,
        n: stats.n,
    })
}

// ---------------------------------------------------------------------------
// The pieces of a score, for any estimate (the front end's `relnav eval`
// scores logs whose estimate has columns of its own): error statistics, the
// position NEES, the number of independent samples a correlated series is
// worth, and the χ² band a consistent filter's mean NEES lies in.
// ---------------------------------------------------------------------------

/// Two-sided probability of the NEES consistency band of `relnav eval`.
pub const NEES_BAND_PROBABILITY: f64 = 0.95;

/// Statistics of position errors `truth − estimate`, per axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ErrorStats {
    /// RMSE per axis, m.
    pub rmse: [f64; 3],
    /// Standard deviation (population, two-pass) per axis, m.
    pub sd: [f64; 3],
    /// Mean per axis, m.
    pub mean: [f64; 3],
    /// `sqrt(mean |e|²)`, m.
    pub rmse_3d: f64,
    /// Number of errors.
    pub n: usize,
}

/// RMSE, SD and mean per axis of `errors`; None when there are none.
pub fn error_stats(errors: &[[f64; 3]]) -> Option<ErrorStats> {
    if errors.is_empty() {
        return None;
    }
    let nf = errors.len() as f64;
    let mut mean = [0.0; 3];
    let mut ms = [0.0; 3];
    for e in errors {
        for axis in 0..3 {
            mean[axis] += e[axis];
            ms[axis] += e[axis] * e[axis];
        }
    }
    for axis in 0..3 {
        mean[axis] /= nf;
        ms[axis] /= nf;
    }
    let mut var = [0.0; 3];
    for e in errors {
        for axis in 0..3 {
            let d = e[axis] - mean[axis];
            var[axis] += d * d;
        }
    }
    Some(ErrorStats {
        rmse: [ms[0].sqrt(), ms[1].sqrt(), ms[2].sqrt()],
        sd: [
            (var[0] / nf).sqrt(),
            (var[1] / nf).sqrt(),
            (var[2] / nf).sqrt(),
        ],
        mean,
        rmse_3d: (ms[0] + ms[1] + ms[2]).sqrt(),
        n: errors.len(),
    })
}

/// `eᵀ P⁻¹ e` per sample; `Err(k)` when covariance `k` is not positive
/// definite (its Cholesky factorisation fails).
pub fn nees(errors: &[[f64; 3]], covariances: &[[[f64; 3]; 3]]) -> Result<Vec<f64>, usize> {
    errors
        .iter()
        .zip(covariances)
        .enumerate()
        .map(|(k, (e, p))| {
            let e = Vector3::from(*e);
            let p = Matrix3::from_fn(|i, j| p[i][j]);
            let chol = p.cholesky().ok_or(k)?;
            Ok(e.dot(&chol.solve(&e)))
        })
        .collect()
}

/// `n / τ`: how many independent samples a time-correlated series is worth,
/// with `τ = 1 + 2 Σ ρ_k` summed over the autocorrelations while they stay
/// positive (Geyer's initial positive sequence, simplified). Each lag costs
/// one pass over the series, and the sum stops at the first non-positive
/// one.
pub fn effective_sample_size(series: &[f64]) -> usize {
    let n = series.len();
    if n < 3 {
        return n.max(1);
    }
    let mean = series.iter().sum::<f64>() / n as f64;
    let centred: Vec<f64> = series.iter().map(|x| x - mean).collect();
    let variance: f64 = centred.iter().map(|c| c * c).sum();
    if variance <= 0.0 {
        return n;
    }
    let mut positive = 0.0;
    for lag in 1..n {
        let rho = centred[..n - lag]
            .iter()
            .zip(&centred[lag..])
            .map(|(a, b)| a * b)
            .sum::<f64>()
            / variance;
        if rho <= 0.0 {
            break;
        }
        positive += rho;
    }
    let tau = (1.0 + 2.0 * positive).max(1.0);
    let ratio = n as f64 / tau;
    // to the nearest whole number, halves to the even one
    let floor = ratio.floor();
    let size = if ratio - floor == 0.5 {
        floor + floor % 2.0
    } else {
        ratio.round()
    };
    (size as usize).clamp(1, n)
}

#[cfg(feature = "std")]
/// From this many degrees of freedom on, [`chi2_quantile`] uses
/// Wilson–Hilferty's approximation (relative error below 1e-3 there).
pub const WILSON_HILFERTY_MIN_DOF: f64 = 30.0;

#[cfg(feature = "std")]
/// Quantile of the χ² distribution with `dof` degrees of freedom at
/// `probability` in (0, 1): Wilson–Hilferty's cube-root normal
/// approximation from [`WILSON_HILFERTY_MIN_DOF`] on, else bisection on the
/// regularized lower incomplete gamma function to 1e-12 relative. None
/// outside the domain.
pub fn chi2_quantile(probability: f64, dof: f64) -> Option<f64> {
    use statrs::distribution::{ContinuousCDF, Normal};
    use statrs::function::gamma::gamma_lr;

    let valid = probability > 0.0 && probability < 1.0 && dof > 0.0 && dof.is_finite();
    if !valid {
        return None;
    }
    if dof >= WILSON_HILFERTY_MIN_DOF {
        let z = Normal::standard().inverse_cdf(probability);
        let spread = 2.0 / (9.0 * dof);
        return Some(dof * (1.0 - spread + z * spread.sqrt()).powi(3));
    }
    let half = 0.5 * dof;
    let (mut low, mut high) = (0.0, dof + 10.0 * (2.0 * dof).sqrt() + 10.0);
    while gamma_lr(half, 0.5 * high) < probability {
        (low, high) = (high, 2.0 * high);
    }
    for _ in 0..200 {
        let middle = 0.5 * (low + high);
        if gamma_lr(half, 0.5 * middle) < probability {
            low = middle;
        } else {
            high = middle;
        }
        if high - low <= 1e-12 * high {
            break;
        }
    }
    Some(0.5 * (low + high))
}

#[cfg(feature = "std")]
/// Two-sided band holding, with `probability`, the mean of `count`
/// independent χ²(`dof`) samples: `[χ²⁻¹(α/2; dof·count), χ²⁻¹(1 − α/2;
/// dof·count)] / count`, α = 1 − probability.
pub fn mean_chi2_band(count: usize, dof: usize, probability: f64) -> Option<(f64, f64)> {
    if count == 0 || dof == 0 {
        return None;
    }
    let tail = 0.5 * (1.0 - probability);
    let total = (dof * count) as f64;
    let n = count as f64;
    Some((
        chi2_quantile(tail, total)? / n,
        chi2_quantile(1.0 - tail, total)? / n,
    ))
}

#[cfg(feature = "std")]
/// The position-consistency test of a NEES series (3 degrees of freedom):
/// its mean against the band of the independent samples it is worth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Consistency {
    /// Mean NEES.
    pub mean: f64,
    /// Independent samples the series is worth ([`effective_sample_size`]).
    pub n_independent: usize,
    /// The band of [`mean_chi2_band`] for that many samples.
    pub band: (f64, f64),
    /// Whether the mean lies inside the band.
    pub in_band: bool,
}

#[cfg(feature = "std")]
/// [`Consistency`] of a position NEES series at band `probability`; None
/// for an empty series.
pub fn nees_consistency(nees: &[f64], probability: f64) -> Option<Consistency> {
    if nees.is_empty() {
        return None;
    }
    let mean = nees.iter().sum::<f64>() / nees.len() as f64;
    let n_independent = effective_sample_size(nees);
    let band = mean_chi2_band(n_independent, 3, probability)?;
    Some(Consistency {
        mean,
        n_independent,
        band,
        in_band: band.0 <= mean && mean <= band.1,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(feature = "std")]
    #[test]
    fn chi2_quantiles_match_reference_values() {
        // scipy.stats.chi2.ppf
        for (p, dof, expected, rel) in [
            (0.95, 3.0, 7.814_727_903_251_178, 1e-10),
            (0.999, 3.0, 16.266_236_196_238_1, 1e-10),
            (0.025, 1.0, 0.000_982_069_117_175_6, 1e-8),
            (0.5, 10.0, 9.341_817_765_591_96, 1e-10),
            (0.975, 300.0, 349.874_499_446_474_1, 1e-3),
        ] {
            let q = chi2_quantile(p, dof).unwrap();
            assert!((q - expected).abs() <= rel * expected, "{p} {dof}: {q}");
        }
        assert_eq!(chi2_quantile(1.0, 3.0), None);
        assert_eq!(chi2_quantile(0.5, 0.0), None);
    }

    #[test]
    fn an_uncorrelated_series_is_worth_all_its_samples_a_correlated_one_fewer() {
        // a linear congruential generator's high bits: white enough
        let mut u: u64 = 1;
        let white: Vec<f64> = (0..1000)
            .map(|_| {
                u = u
                    .wrapping_mul(6_364_136_223_846_793_005)
                    .wrapping_add(1_442_695_040_888_963_407);
                (u >> 11) as f64 / (1u64 << 53) as f64
            })
            .collect();
        assert!(effective_sample_size(&white) > 800);
        let slow: Vec<f64> = (0..1000).map(|k| (k as f64 / 100.0).sin()).collect();
        assert!(effective_sample_size(&slow) < 50);
        assert_eq!(effective_sample_size(&[1.0, 2.0]), 2);
        assert_eq!(effective_sample_size(&[4.0; 10]), 10);
        // ρ₁ = 0.44 / 1.2, ρ₂ < 0: n / τ = 5 / (1 + 2 ρ₁) = 2.88 -> 3
        assert_eq!(effective_sample_size(&[1.0, 1.0, 0.0, 0.0, 0.0]), 3);
    }

    #[test]
    fn error_stats_and_nees_of_known_errors() {
        let errors = [[1.0, 0.0, -2.0], [3.0, 0.0, 2.0]];
        let s = error_stats(&errors).unwrap();
        assert_eq!(s.mean, [2.0, 0.0, 0.0]);
        assert_eq!(s.sd, [1.0, 0.0, 2.0]);
        assert!((s.rmse[0] - 5.0f64.sqrt()).abs() < 1e-15);
        assert!((s.rmse_3d - 9.0f64.sqrt()).abs() < 1e-15);
        let identity = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 4.0]];
        assert_eq!(nees(&errors, &[identity, identity]).unwrap(), [2.0, 10.0]);
        let singular = [[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
        assert_eq!(nees(&errors, &[identity, singular]), Err(1));
    }
}
