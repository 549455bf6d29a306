//! χ² innovation gates: a normalised innovation test per sensor with a
//! configurable probability (PX4 EKF2 style), thresholds computed once.
//!
//! With the `std` feature the quantiles come from statrs. Without it
//! (`no_std`) they come from [`chi2_quantile`]: the closed-form distribution
//! function of integer degrees of freedom, inverted by bisection to full
//! precision. The two agree to 1e-9 relative wherever statrs's own search
//! converges (a test checks it); at a few degrees of freedom of the
//! integrity monitor's window sums (263 and 300 among those tested)
//! statrs's search stops early, up to 0.3 % off, and the closed form is the
//! exact one.

#[cfg(not(feature = "std"))]
use num_traits::Float;

/// The threshold on the normalised innovation squared `νᵀ S⁻¹ ν` that a
/// consistent innovation with `dof` degrees of freedom passes with
/// probability `probability`; infinite (no gate) for probability 1.
pub fn chi2_threshold(dof: usize, probability: f64) -> f64 {
    if probability >= 1.0 {
        return f64::INFINITY;
    }
    quantile(dof, probability)
}

#[cfg(feature = "std")]
fn quantile(dof: usize, probability: f64) -> f64 {
    use statrs::distribution::{ChiSquared, ContinuousCDF};
    ChiSquared::new(dof as f64)
        .map(|chi2| chi2.inverse_cdf(probability))
        .unwrap_or(f64::INFINITY)
}

#[cfg(not(feature = "std"))]
fn quantile(dof: usize, probability: f64) -> f64 {
    chi2_quantile(dof, probability)
}

/// `P(X ≤ x)` for `X ~ χ²(dof)`, in closed form: with `h = x/2`,
/// `1 − e^{−h} Σ_{i<dof/2} hⁱ/i!` for even `dof`, and
/// `erf(√h) − e^{−h} Σ_{i<(dof−1)/2} h^{i+½}/Γ(i+3/2)` for odd `dof`.
/// Each term is formed from its logarithm, so none overflows and the
/// negligible ones underflow to 0 harmlessly.
pub fn chi2_cdf(dof: usize, x: f64) -> f64 {
    if dof == 0 {
        return 1.0;
    }
    if x <= 0.0 {
        return 0.0;
    }
    if !x.is_finite() {
        return 1.0;
    }
    let h = 0.5 * x;
    let odd = dof % 2 == 1;
    // Term i is e^{−h} h^{i+s} / Γ(i+s+1), s = ½ for odd dof, 0 for even.
    let s = if odd { 0.5 } else { 0.0 };
    let ln_h = h.ln();
    let mut ln_term = -h + s * ln_h - libm::lgamma(s + 1.0);
    let mut tail = 0.0;
    for i in 0..dof / 2 {
        if i > 0 {
            ln_term += ln_h - (i as f64 + s).ln();
        }
        let term = ln_term.exp();
        tail += term;
        // Past the peak (i + s > h) the terms only shrink.
        if i as f64 + s > h && term <= tail * 1e-17 {
            break;
        }
    }
    let head = if odd { libm::erf(h.sqrt()) } else { 1.0 };
    (head - tail).clamp(0.0, 1.0)
}

/// The `probability` quantile of `χ²(dof)`: [`chi2_cdf`] inverted by
/// bisection until the bracket cannot shrink (full f64 precision); 0 for a
/// probability ≤ 0, infinite for ≥ 1 or `dof` 0.
pub fn chi2_quantile(dof: usize, probability: f64) -> f64 {
    if dof == 0 || probability >= 1.0 || probability.is_nan() {
        return f64::INFINITY;
    }
    if probability <= 0.0 {
        return 0.0;
    }
    let (mut lo, mut hi) = (0.0, dof as f64 + 10.0);
    while chi2_cdf(dof, hi) < probability {
        lo = hi;
        hi *= 2.0;
    }
    loop {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            return mid;
        }
        if chi2_cdf(dof, mid) < probability {
            lo = mid;
        } else {
            hi = mid;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_quantiles() {
        // Tabulated χ² quantiles.
        assert!((chi2_threshold(1, 0.95) - 3.841).abs() < 1e-3);
        assert!((chi2_threshold(2, 0.99) - 9.210).abs() < 1e-3);
        assert!((chi2_threshold(3, 0.999) - 16.266).abs() < 1e-3);
        assert!(chi2_threshold(3, 1.0).is_infinite());
        assert!((chi2_quantile(1, 0.95) - 3.841_458_820_694_124).abs() < 1e-12);
        assert!((chi2_quantile(2, 0.99) - 9.210_340_371_976_182).abs() < 1e-12);
    }

    /// The `no_std` quantiles against statrs, from the per-sensor gates
    /// (1 to 3 dof) to the integrity monitor's window sums (hundreds of
    /// dof): each is the probability's quantile by statrs's own
    /// distribution function, and equals statrs's inverse wherever that
    /// inverse is itself accurate (statrs's search stops early at a few
    /// degrees of freedom, e.g. 263 and 300).
    #[cfg(feature = "std")]
    #[test]
    fn closed_form_matches_statrs() {
        use statrs::distribution::{ChiSquared, ContinuousCDF};
        let (mut compared, mut statrs_off) = (0, 0);
        for dof in (1..=40).chain((41..=3000).step_by(37)) {
            let chi2 = ChiSquared::new(dof as f64).unwrap();
            for p in [0.5, 0.9, 0.95, 0.99, 0.999, 0.9999] {
                let closed = chi2_quantile(dof, p);
                let miss = (chi2.cdf(closed) - p).abs();
                assert!(
                    miss < 1e-10,
                    "dof {dof} p {p}: cdf(quantile) - p = {miss:e}"
                );
                let statrs = quantile(dof, p);
                if (chi2.cdf(statrs) - p).abs() > 1e-10 {
                    statrs_off += 1;
                    continue;
                }
                compared += 1;
                let relative = (closed - statrs).abs() / statrs;
                assert!(relative < 1e-9, "dof {dof} p {p}: {closed} vs {statrs}");
            }
        }
        assert!(
            compared > 20 * statrs_off,
            "{compared} compared, {statrs_off} skipped"
        );
    }

    #[test]
    fn cdf_inverts_quantile() {
        for dof in [1, 2, 7, 120] {
            for p in [0.1, 0.95, 0.999] {
                let x = chi2_quantile(dof, p);
                assert!((chi2_cdf(dof, x) - p).abs() < 1e-12, "dof {dof} p {p}");
            }
        }
        assert_eq!(chi2_cdf(3, 0.0), 0.0);
        assert_eq!(chi2_cdf(3, f64::INFINITY), 1.0);
    }
}
