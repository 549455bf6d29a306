//! External attitude (an autopilot's AHRS), for logs with no raw IMU.
//!
//! The AHRS reports `q_ahrs = Rz(ψ_off) ⊗ q_wb`: the body attitude seen from
//! a frame that differs from w by the yaw offset `ψ_off` (rad, a state). The
//! innovation is the body-frame rotation vector `ν = Log(q̂_ahrsᵀ ⊗ q_ahrs)`.
//! With `q_wb ← q_wb ⊗ Exp(δθ)` and `Rz(ψ + δψ) = Rz(δψ) Rz(ψ)`:
//! `∂h/∂δθ = I`, `∂h/∂δψ = R̂_ahrsᵀ e_z` (to first order).
//! Noise: roll/pitch σ on the body x and y components, yaw σ on z (the
//! tilt is small, so body z is close to world z).

use nalgebra::{Matrix3, SVector, UnitQuaternion, Vector3};

use crate::math::{log_so3, yaw_rotation};
use crate::state::{idx, ErrJac, NominalState};

/// Predicted AHRS attitude `Rz(ψ_off) ⊗ q_wb`.
pub fn predict(x: &NominalState) -> UnitQuaternion<f64> {
    yaw_rotation(x.yaw_offset) * x.q_wb
}

/// Innovation (rad, body frame) and Jacobian of an AHRS attitude.
pub fn innovation(x: &NominalState, q_ahrs: &UnitQuaternion<f64>) -> (SVector<f64, 3>, ErrJac<3>) {
    let predicted = predict(x);
    let nu = log_so3(&(predicted.inverse() * q_ahrs));
    let mut h = ErrJac::<3>::zeros();
    h.fixed_view_mut::<3, 3>(0, idx::ATT)
        .copy_from(&Matrix3::identity());
    let d_yaw = predicted.inverse() * Vector3::z();
    h.fixed_view_mut::<3, 1>(0, idx::YAW_OFFSET)
        .copy_from(&d_yaw);
    (nu, h)
}

/// Noise covariance in the body frame for roll/pitch σ and yaw σ (rad).
pub fn noise(sigma_roll_pitch: f64, sigma_yaw: f64) -> Matrix3<f64> {
    Matrix3::from_diagonal(&Vector3::new(
        sigma_roll_pitch * sigma_roll_pitch,
        sigma_roll_pitch * sigma_roll_pitch,
        sigma_yaw * sigma_yaw,
    ))
}
