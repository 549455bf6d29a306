//! Magnetometer, the paper's (5): `m_b = R_wbᵀ m_w`, both normalised to unit
//! length so the sensor's unit and gain do not matter (only direction is
//! fused). With `u = R_wbᵀ m_w`: `∂u/∂δθ = [u]×`.
//! Singular case: a zero-length measured field.

use nalgebra::{SVector, Vector3};

use crate::math::skew;
use crate::state::{idx, ErrJac, NominalState};

/// Below this norm a measured field has no direction (sensor units).
pub const MIN_FIELD_NORM: f64 = 1e-9;

/// Predicted unit field in b for the unit world field `m_w`.
pub fn predict(x: &NominalState, m_w: &Vector3<f64>) -> Vector3<f64> {
    x.q_wb.inverse() * m_w
}

/// Innovation and Jacobian of a measured field `mag_b` (any unit).
pub fn innovation(
    x: &NominalState,
    m_w: &Vector3<f64>,
    mag_b: &Vector3<f64>,
) -> Option<(SVector<f64, 3>, ErrJac<3>)> {
    let norm = mag_b.norm();
    if !norm.is_finite() || norm <= MIN_FIELD_NORM {
        return None;
    }
    let predicted = predict(x, m_w);
    let mut h = ErrJac::<3>::zeros();
    h.fixed_view_mut::<3, 3>(0, idx::ATT)
        .copy_from(&skew(&predicted));
    Some((mag_b / norm - predicted, h))
}
