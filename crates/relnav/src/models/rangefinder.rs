//! Laser rangefinder, the paper's (9), with the target's height:
//!
//! `l = h / cos(tilt)`, `h = p_tb_w.z + target_height − g` (m, `g` the
//! terrain's height under the MAV),
//! `cos(tilt) = e_zᵀ R_wb e_z = qw² − qx² − qy² + qz²`.
//!
//! With `c = cos(tilt)`, `r₃ = R_wbᵀ e_z` and `R_wb ← R_wb (I + [δθ]×)`:
//! `∂c/∂δθ = −(r₃ × e_z)ᵀ`, so `∂l/∂δθ = (h/c²)(r₃ × e_z)ᵀ`, `∂l/∂δp_z = 1/c`,
//! `∂l/∂δg = −1/c`.
//! Singular cases: tilt beyond `max_tilt` (skipped, also guards c → 0) and
//! a non-positive height.

use nalgebra::{SVector, Vector3};
#[cfg(not(feature = "std"))]
use num_traits::Float;

use crate::models::height_above_ground;
use crate::state::{idx, ErrJac, NominalState};

/// Parameters of the rangefinder model.
#[derive(Clone, Copy, Debug)]
pub struct RangefinderParams {
    /// Height of the target frame origin above ground, m.
    pub target_height: f64,
    /// Readings are skipped beyond this tilt, rad.
    pub max_tilt: f64,
}

/// Predicted reading, m, or `None` in the singular cases.
pub fn predict(x: &NominalState, params: &RangefinderParams) -> Option<f64> {
    let cos_tilt = x.q_wb.to_rotation_matrix().matrix()[(2, 2)];
    let height = height_above_ground(x, params.target_height);
    if cos_tilt < params.max_tilt.cos() || height <= 0.0 {
        return None;
    }
    Some(height / cos_tilt)
}

/// Innovation and Jacobian of a reading `range` (m).
pub fn innovation(
    x: &NominalState,
    params: &RangefinderParams,
    range: f64,
) -> Option<(SVector<f64, 1>, ErrJac<1>)> {
    let predicted = predict(x, params)?;
    let r_wb = x.q_wb.to_rotation_matrix();
    let cos_tilt = r_wb.matrix()[(2, 2)];
    let height = height_above_ground(x, params.target_height);
    let r3_b = r_wb.inverse() * Vector3::z();
    let d_theta = r3_b.cross(&Vector3::z()) * (height / (cos_tilt * cos_tilt));
    let mut h = ErrJac::<1>::zeros();
    h.fixed_view_mut::<1, 3>(0, idx::ATT)
        .copy_from(&d_theta.transpose());
    h[(0, idx::POS + 2)] = 1.0 / cos_tilt;
    h[(0, idx::TERRAIN)] = -1.0 / cos_tilt;
    Some((SVector::<f64, 1>::new(range - predicted), h))
}
