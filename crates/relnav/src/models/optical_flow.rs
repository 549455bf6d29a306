//! Optical flow, the paper's (8), and its "augmented flow" shortcut.
//!
//! Full model (default): `[f_x, f_y] = k s · [I₂ 0] R_wbᵀ v_g / h`, where
//! `v_g = v_tb_w + v_wt_w` is the MAV's velocity over the ground in w (m/s;
//! `v_wt_w` is zero unless the target velocity is estimated), `h` the height
//! above ground (m), `s` the rig's flow scale and `k` the state's factor on
//! it (1 unless `filter.estimate_flow_scale`); flow in 1/s, body axes.
//! With `u = R_wbᵀ v_g` and `R_wb ← R_wb (I + [δθ]×)`:
//! `∂u/∂δθ = [u]×`, `∂u/∂δv = R_wbᵀ`, `∂(u/h)/∂h = −u/h²`, `∂f/∂δk = f/k`.
//! Singular case: height below `min_height` (the flow is skipped).
//!
//! Augmented (the paper's Algorithm 1 lines 12–14): the missing vertical flow
//! is filled in from the estimate, `f_z = e_zᵀ R_wbᵀ v̂ / h`, and
//! `v = h R_wb [f_x / (k s), f_y / (k s), f_z]` is fused as a measurement of
//! `v_g` with covariance `h² σ² I / (k s)²`.

use nalgebra::{Matrix3, SMatrix, SVector, Vector2, Vector3};

use crate::math::skew;
use crate::models::height_above_ground;
use crate::state::{idx, ErrJac, NominalState};

/// Parameters of the flow model.
#[derive(Clone, Copy, Debug)]
pub struct FlowParams {
    /// Height of the target frame origin above ground, m.
    pub target_height: f64,
    /// Flow scale `s`.
    pub scale: f64,
    /// Flow is skipped below this height, m.
    pub min_height: f64,
}

/// Predicted flow `h(x)` in 1/s, or `None` below the minimum height.
pub fn predict(x: &NominalState, params: &FlowParams) -> Option<Vector2<f64>> {
    let height = height_above_ground(x, params.target_height);
    if height < params.min_height {
        return None;
    }
    let u_b = x.q_wb.inverse() * (x.v_tb_w + x.v_wt_w);
    Some(Vector2::new(u_b.x, u_b.y) * (x.flow_scale * params.scale / height))
}

/// Innovation and Jacobian of a measured flow (full model (8)).
pub fn innovation(
    x: &NominalState,
    params: &FlowParams,
    flow_b: [f64; 2],
) -> Option<(SVector<f64, 2>, ErrJac<2>)> {
    let predicted = predict(x, params)?;
    let height = height_above_ground(x, params.target_height);
    let r_bw: Matrix3<f64> = x.q_wb.to_rotation_matrix().matrix().transpose();
    let u_b = r_bw * (x.v_tb_w + x.v_wt_w);
    let gain = x.flow_scale * params.scale / height;
    let mut h = ErrJac::<2>::zeros();
    let d_theta: SMatrix<f64, 2, 3> = (skew(&u_b) * gain).fixed_rows::<2>(0).into_owned();
    let d_v: SMatrix<f64, 2, 3> = (r_bw * gain).fixed_rows::<2>(0).into_owned();
    h.fixed_view_mut::<2, 3>(0, idx::ATT).copy_from(&d_theta);
    h.fixed_view_mut::<2, 3>(0, idx::VEL).copy_from(&d_v);
    h.fixed_view_mut::<2, 3>(0, idx::TARGET_VEL).copy_from(&d_v);
    h[(0, idx::POS + 2)] = -predicted.x / height;
    h[(1, idx::POS + 2)] = -predicted.y / height;
    h[(0, idx::TERRAIN)] = predicted.x / height;
    h[(1, idx::TERRAIN)] = predicted.y / height;
    h[(0, idx::FLOW_SCALE)] = predicted.x / x.flow_scale;
    h[(1, idx::FLOW_SCALE)] = predicted.y / x.flow_scale;
    let measured = Vector2::new(flow_b[0], flow_b[1]);
    Some((measured - predicted, h))
}

/// The augmented-flow shortcut: a velocity pseudo-measurement of `v_g` in w
/// (m/s) with its covariance, or `None` below the minimum height.
pub fn augmented_velocity(
    x: &NominalState,
    params: &FlowParams,
    flow_b: [f64; 2],
    sigma_flow: f64,
) -> Option<(SVector<f64, 3>, ErrJac<3>, Matrix3<f64>)> {
    let height = height_above_ground(x, params.target_height);
    if height < params.min_height {
        return None;
    }
    let v_g_w = x.v_tb_w + x.v_wt_w;
    let f_z = (x.q_wb.inverse() * v_g_w).z / height;
    let scale = x.flow_scale * params.scale;
    let flow_full_b = Vector3::new(flow_b[0] / scale, flow_b[1] / scale, f_z);
    let v_meas_w = x.q_wb * flow_full_b * height;
    let mut h = ErrJac::<3>::zeros();
    h.fixed_view_mut::<3, 3>(0, idx::VEL)
        .copy_from(&Matrix3::identity());
    h.fixed_view_mut::<3, 3>(0, idx::TARGET_VEL)
        .copy_from(&Matrix3::identity());
    // A larger factor makes the measured velocity smaller: the innovation
    // falls by `∂v/∂k = −h R_wb [f_x, f_y, 0] / (k² s)`.
    let d_k = x.q_wb * Vector3::new(flow_full_b.x, flow_full_b.y, 0.0) * (height / x.flow_scale);
    h.fixed_view_mut::<3, 1>(0, idx::FLOW_SCALE).copy_from(&d_k);
    let sigma_v = height * sigma_flow / scale;
    Some((
        v_meas_w - v_g_w,
        h,
        Matrix3::identity() * (sigma_v * sigma_v),
    ))
}
