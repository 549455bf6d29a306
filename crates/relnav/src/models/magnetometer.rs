//! Magnetometer, the paper's (5): `m_b = R_wbᵀ m_w`, both normalised to unit
//! length so the sensor's unit and gain do not matter (only direction is
//! fused). With `u = R_wbᵀ m_w`: `∂u/∂δθ = [u]×`.
//! Singular case: a zero-length measured field.
//!
//! Heading ([`heading`]): with roll and pitch known (`R_wb = Rz(ψ) R_level`),
//! the reading rotated into the level frame, `m_l = R_level m_b`, and the
//! world field differ only by `Rz(ψ)` about z, so
//! `ψ = atan2(m_w,y, m_w,x) − atan2(m_l,y, m_l,x)`.

use nalgebra::{SVector, UnitQuaternion, Vector3};
#[cfg(not(feature = "std"))]
use num_traits::Float;

use crate::math::skew;
use crate::state::{idx, ErrJac, NominalState};

/// Below this norm a measured field has no direction (sensor units).
pub const MIN_FIELD_NORM: f64 = 1e-9;

/// Smallest horizontal share of a field (world or read) that gives a heading.
pub const MIN_HORIZONTAL_SHARE: f64 = 0.2;

/// The yaw `ψ` (rad, about w's z, counter-clockwise seen from above) with
/// `R_wb = Rz(ψ) R_level` for a reading `mag_b` of the world field `m_w`,
/// given the level attitude `level` (roll and pitch, yaw zero); `None` when
/// either field is (nearly) vertical.
pub fn heading(
    level: &UnitQuaternion<f64>,
    mag_b: &Vector3<f64>,
    m_w: &Vector3<f64>,
) -> Option<f64> {
    let m_l = level * mag_b;
    let horizontal = |v: &Vector3<f64>| v.x.hypot(v.y) / v.norm().max(f64::MIN_POSITIVE);
    (horizontal(m_w) >= MIN_HORIZONTAL_SHARE && horizontal(&m_l) >= MIN_HORIZONTAL_SHARE)
        .then(|| m_w.y.atan2(m_w.x) - m_l.y.atan2(m_l.x))
}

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::yaw_rotation;

    #[test]
    fn heading_recovers_the_yaw_of_a_tilted_reading() {
        // m_b = R_wbᵀ m_w with R_wb = Rz(ψ) R_level: the heading is ψ (mod
        // 2π), for a dipping field and a tilted MAV; a sign or frame slip
        // gives −ψ or ψ + π.
        let m_w = Vector3::new(0.4, 0.1, -0.9).normalize();
        for (roll, pitch, yaw) in [(0.0, 0.0, 1.0), (0.2, -0.1, -2.5), (-0.3, 0.25, 3.0)] {
            let level = UnitQuaternion::from_euler_angles(roll, pitch, 0.0);
            let q_wb = yaw_rotation(yaw) * level;
            let mag_b = q_wb.inverse() * m_w * 50.0;
            let psi = heading(&level, &mag_b, &m_w).unwrap();
            let error = (psi - yaw + core::f64::consts::PI).rem_euclid(core::f64::consts::TAU)
                - core::f64::consts::PI;
            assert!(error.abs() < 1e-12, "yaw {yaw}: heading {psi}");
        }
        let vertical = Vector3::new(0.0, 0.01, -1.0);
        assert!(heading(&UnitQuaternion::identity(), &vertical, &vertical).is_none());
    }
}
