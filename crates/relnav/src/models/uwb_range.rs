//! UWB range, the paper's (7) with the online bias Δ:
//!
//! `d_ij = ‖p_tb_w + R_wb a_i_b − R_wt a_j_t‖ + Δ_ij + o_ij`
//!
//! `p_tb_w` MAV relative to target in w (m); `R_wb` MAV attitude; `a_i_b`
//! requester antenna i in b (m); `R_wt` target attitude (from its messages);
//! `a_j_t` responder antenna j in t (m); `Δ_ij` the online bias state of the
//! pair (m, zero unless estimated); `o_ij` the rig's known offset (m).
//!
//! Jacobian, with `r` the antenna-to-antenna vector in w and `u = r/‖r‖`:
//! `∂d/∂δp = uᵀ`, `∂d/∂δθ = −uᵀ R_wb [a_i_b]×`, `∂d/∂δΔ_ij = 1`.
//! Singular case: antennas closer than [`MIN_SEPARATION`] (no direction).

use nalgebra::{SVector, UnitQuaternion, Vector3};

use crate::math::skew;
use crate::state::{idx, ErrJac, NominalState, MAX_BIAS_PAIRS};

/// Below this antenna separation the range has no usable direction, m.
pub const MIN_SEPARATION: f64 = 1e-3;

/// Everything about one antenna pair that the model needs.
#[derive(Clone, Copy, Debug)]
pub struct PairGeometry {
    /// Requester antenna in b, m.
    pub a_i_b: Vector3<f64>,
    /// Responder antenna in t, m.
    pub a_j_t: Vector3<f64>,
    /// Target attitude `R_wt`.
    pub q_wt: UnitQuaternion<f64>,
    /// Known offset `o_ij`, m.
    pub offset: f64,
    /// Range-bias slot of the pair when Δ is estimated.
    pub bias_slot: Option<usize>,
}

/// Predicted range `h(x)`, m, or `None` in the singular case.
pub fn predict(x: &NominalState, pair: &PairGeometry) -> Option<(f64, Vector3<f64>)> {
    let r_w = x.p_tb_w + x.q_wb * pair.a_i_b - pair.q_wt * pair.a_j_t;
    let distance = r_w.norm();
    if distance < MIN_SEPARATION {
        return None;
    }
    let bias = pair
        .bias_slot
        .filter(|&k| k < MAX_BIAS_PAIRS)
        .map_or(0.0, |k| x.range_bias[k]);
    Some((distance + bias + pair.offset, r_w / distance))
}

/// Innovation and Jacobian of a measured range `range` (m).
pub fn innovation(
    x: &NominalState,
    pair: &PairGeometry,
    range: f64,
) -> Option<(SVector<f64, 1>, ErrJac<1>)> {
    let (predicted, u_w) = predict(x, pair)?;
    let mut h = ErrJac::<1>::zeros();
    let d_theta = -(u_w.transpose() * x.q_wb.to_rotation_matrix().matrix() * skew(&pair.a_i_b));
    h.fixed_view_mut::<1, 3>(0, idx::ATT).copy_from(&d_theta);
    h.fixed_view_mut::<1, 3>(0, idx::POS)
        .copy_from(&u_w.transpose());
    if let Some(k) = pair.bias_slot.filter(|&k| k < MAX_BIAS_PAIRS) {
        h[(0, idx::RANGE_BIAS + k)] = 1.0;
    }
    Some((SVector::<f64, 1>::new(range - predicted), h))
}
