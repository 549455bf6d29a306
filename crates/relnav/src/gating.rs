//! χ² innovation gates: a normalised innovation test per sensor with a
//! configurable probability (PX4 EKF2 style), thresholds computed once.

use statrs::distribution::{ChiSquared, ContinuousCDF};

/// The threshold on the normalised innovation squared `νᵀ S⁻¹ ν` that a
/// consistent innovation with `dof` degrees of freedom passes with
/// probability `probability`; infinite (no gate) for probability 1.
pub fn chi2_threshold(dof: usize, probability: f64) -> f64 {
    if probability >= 1.0 {
        return f64::INFINITY;
    }
    ChiSquared::new(dof as f64)
        .map(|chi2| chi2.inverse_cdf(probability))
        .unwrap_or(f64::INFINITY)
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
    }
}
