//! UWB time difference of arrival (TDoA): the difference of the distances
//! from one requester antenna to two responders,
//!
//! `diff = ‖r_b‖ − ‖r_a‖ + (Δ_b − Δ_a)`, `r_k = p_tb_w + R_wb a_i_b − R_wt a_k_t`,
//!
//! `p_tb_w` MAV relative to target in w (m); `R_wb` MAV attitude; `a_i_b`
//! requester antenna in b (m); `R_wt` target attitude (from its messages;
//! identity for a fixed-anchor rig, where the target frame is w);
//! `a_a_t`, `a_b_t` the two responders in t (m). With anchors that send in
//! turn (Loco TDoA2/TDoA3), the tag hears anchor b's message some time after
//! anchor a's; the difference of their arrival times, less the known send
//! interval, is the difference of the two distances.
//!
//! Offsets: an anchor's antenna delay and clock-offset calibration error
//! shifts every difference it takes part in, with opposite signs as first
//! or second anchor, so the offset of pair (a, b) is `Δ_b − Δ_a`, the
//! difference of one offset per responder (the online range-bias slots of
//! the requester's pairs, [`crate::state::idx::RANGE_BIAS`]). A common
//! offset of every responder cancels and stays at its prior.
//!
//! Jacobian, `u_k = r_k/‖r_k‖`: `∂/∂δp = (u_b − u_a)ᵀ`,
//! `∂/∂δθ = −(u_b − u_a)ᵀ R_wb [a_i_b]×`, `∂/∂δΔ_b = 1`, `∂/∂δΔ_a = −1`.
//! Singular case: the requester within [`super::uwb_range::MIN_SEPARATION`]
//! of either responder.

use nalgebra::{SVector, UnitQuaternion, Vector3};

use crate::math::skew;
use crate::models::uwb_range::MIN_SEPARATION;
use crate::state::{idx, ErrJac, NominalState, MAX_BIAS_PAIRS};

/// One TDoA measurement's geometry.
#[derive(Clone, Copy, Debug)]
pub struct TdoaGeometry {
    /// Requester antenna in b, m.
    pub a_i_b: Vector3<f64>,
    /// First responder (the earlier message, `responder_a`) in t, m.
    pub a_a_t: Vector3<f64>,
    /// Second responder (`responder_b`) in t, m.
    pub a_b_t: Vector3<f64>,
    /// Target attitude `R_wt`.
    pub q_wt: UnitQuaternion<f64>,
    /// Known offset of the difference, m (from the rig's range offsets:
    /// `o_b − o_a`).
    pub offset: f64,
    /// Offset slots of the two responders `(a, b)` when they are estimated.
    pub bias_slots: Option<(usize, usize)>,
    /// Anchor-offset slots of the two links `(a, b)`, when their constant
    /// offsets are considered (their nominal value is zero).
    pub anchor_slots: Option<(usize, usize)>,
}

fn unit(v: Vector3<f64>) -> Option<(Vector3<f64>, f64)> {
    let d = v.norm();
    (d >= MIN_SEPARATION).then(|| (v / d, d))
}

/// Predicted difference `h(x)` (m) and the two unit vectors `(u_a, u_b)`,
/// or `None` in the singular case.
pub fn predict(
    x: &NominalState,
    geometry: &TdoaGeometry,
) -> Option<(f64, Vector3<f64>, Vector3<f64>)> {
    let antenna_w = x.p_tb_w + x.q_wb * geometry.a_i_b;
    let (u_a, d_a) = unit(antenna_w - geometry.q_wt * geometry.a_a_t)?;
    let (u_b, d_b) = unit(antenna_w - geometry.q_wt * geometry.a_b_t)?;
    let bias = match geometry.bias_slots {
        Some((a, b)) if a < MAX_BIAS_PAIRS && b < MAX_BIAS_PAIRS => {
            x.range_bias[b] - x.range_bias[a]
        }
        _ => 0.0,
    };
    let anchor = match geometry.anchor_slots {
        Some((a, b)) if a < MAX_BIAS_PAIRS && b < MAX_BIAS_PAIRS => {
            x.anchor_offset[b] - x.anchor_offset[a]
        }
        _ => 0.0,
    };
    Some((d_b - d_a + bias + anchor + geometry.offset, u_a, u_b))
}

/// Innovation and Jacobian of a measured difference `diff` (m).
pub fn innovation(
    x: &NominalState,
    geometry: &TdoaGeometry,
    diff: f64,
) -> Option<(SVector<f64, 1>, ErrJac<1>)> {
    let (predicted, u_a, u_b) = predict(x, geometry)?;
    let du = u_b - u_a;
    let mut h = ErrJac::<1>::zeros();
    let d_theta = -(du.transpose() * x.q_wb.to_rotation_matrix().matrix() * skew(&geometry.a_i_b));
    h.fixed_view_mut::<1, 3>(0, idx::ATT).copy_from(&d_theta);
    h.fixed_view_mut::<1, 3>(0, idx::POS)
        .copy_from(&du.transpose());
    if let Some((a, b)) = geometry.bias_slots {
        if a < MAX_BIAS_PAIRS && b < MAX_BIAS_PAIRS {
            h[(0, idx::RANGE_BIAS + b)] += 1.0;
            h[(0, idx::RANGE_BIAS + a)] -= 1.0;
        }
    }
    if let Some((a, b)) = geometry.anchor_slots {
        if a < MAX_BIAS_PAIRS && b < MAX_BIAS_PAIRS {
            h[(0, idx::ANCHOR_OFFSET + b)] += 1.0;
            h[(0, idx::ANCHOR_OFFSET + a)] -= 1.0;
        }
    }
    Some((SVector::<f64, 1>::new(diff - predicted), h))
}
