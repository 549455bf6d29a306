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
//!
//! Second order ([`second_order`]): the range is curved across the line of
//! sight, `∂²d/∂r² = (I − u uᵀ)/‖r‖`, so with `r` uncertain by `P_rr` its
//! mean exceeds `d(r̂)` by `½ tr(M P_rr)` and its variance grows by
//! `½ tr(M P_rr M P_rr)`, `M = (I − u uᵀ)/‖r‖`, plus the mean of the
//! rotated lever arm under attitude uncertainty (the Gaussian second-order
//! filter: Gelb, *Applied Optimal Estimation*, 1974, §6.1; Bar-Shalom, Li,
//! Kirubarajan 2001, §10.3.3). Negligible once the position is known to
//! centimetres; at a start that is uncertain across the line of sight (two
//! responders and the MAV near their axis, where the range is flat in the
//! crossing direction) it keeps the filter from taking the range's slope
//! at the estimate for information it does not have.

use nalgebra::{Matrix3, SVector, UnitQuaternion, Vector3};

use crate::math::skew;
use crate::state::{idx, ErrCov, ErrJac, NominalState, MAX_BIAS_PAIRS};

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

/// The antenna-to-antenna vector `r` in w and its length, m, or `None` in
/// the singular case.
fn antenna_vector_w(x: &NominalState, pair: &PairGeometry) -> Option<(Vector3<f64>, f64)> {
    let r_w = x.p_tb_w + x.q_wb * pair.a_i_b - pair.q_wt * pair.a_j_t;
    let distance = r_w.norm();
    (distance >= MIN_SEPARATION).then_some((r_w, distance))
}

/// Predicted range `h(x)`, m, or `None` in the singular case.
pub fn predict(x: &NominalState, pair: &PairGeometry) -> Option<(f64, Vector3<f64>)> {
    let (r_w, distance) = antenna_vector_w(x, pair)?;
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

/// The second-order terms of the range at `x` with error covariance `p`:
/// `(½ tr(M P_rr) + uᵀ E[r − r̂], ½ tr(M P_rr M P_rr))`, the expected
/// excess of the range over `d(x̂)` (m) and the variance it adds (m²), where
/// `P_rr` is the covariance of the antenna-to-antenna vector from position
/// and attitude (`∂r/∂δp = I`, `∂r/∂δθ = −R_wb [a_i_b]×`) and
/// `E[r − r̂] = R_wb ½ (P_θθ − tr(P_θθ) I) a_i_b` the mean of the rotated
/// lever arm. `None` in the singular case.
pub fn second_order(x: &NominalState, pair: &PairGeometry, p: &ErrCov) -> Option<(f64, f64)> {
    let (r_w, distance) = antenna_vector_w(x, pair)?;
    let u = r_w / distance;
    let j_theta = -(x.q_wb.to_rotation_matrix().matrix() * skew(&pair.a_i_b));
    let p_pp = p.fixed_view::<3, 3>(idx::POS, idx::POS).into_owned();
    let p_tp = p.fixed_view::<3, 3>(idx::ATT, idx::POS).into_owned();
    let p_tt = p.fixed_view::<3, 3>(idx::ATT, idx::ATT).into_owned();
    let cross = j_theta * p_tp;
    let p_rr: Matrix3<f64> =
        p_pp + cross + cross.transpose() + j_theta * p_tt * j_theta.transpose();
    let m = (Matrix3::identity() - u * u.transpose()) / distance;
    let mp = m * p_rr;
    // The lever arm's own curvature: R exp(δθ) a ≈ R (a + δθ × a + ½ δθ ×
    // (δθ × a)), whose mean is R ½ (P_θθ − tr(P_θθ) I) a.
    let arm_mean = x.q_wb * ((p_tt - Matrix3::identity() * p_tt.trace()) * pair.a_i_b * 0.5);
    Some((0.5 * mp.trace() + u.dot(&arm_mean), 0.5 * (mp * mp).trace()))
}
