//! Small rotation helpers on nalgebra types.

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

/// Skew-symmetric matrix `[v]×`, so that `[v]× u = v × u`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Exponential map of SO(3): the unit quaternion of rotation vector `theta` (rad).
pub fn exp_so3(theta: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(*theta)
}

/// Logarithm of SO(3): the rotation vector (rad) of a unit quaternion, in (−π, π].
pub fn log_so3(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    q.scaled_axis()
}

/// Builds a unit quaternion from w-first components, or `None` when they are
/// not finite or their norm is not within 10% of one (a malformed message).
pub fn quat_from_wxyz(q: [f64; 4]) -> Option<UnitQuaternion<f64>> {
    const NORM_TOLERANCE: f64 = 0.1;
    if !q.iter().all(|c| c.is_finite()) {
        return None;
    }
    let raw = Quaternion::new(q[0], q[1], q[2], q[3]);
    let norm = raw.norm();
    if (norm - 1.0).abs() > NORM_TOLERANCE {
        return None;
    }
    Some(UnitQuaternion::from_quaternion(raw))
}

/// The w-first components of a unit quaternion.
pub fn quat_to_wxyz(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}

/// Rotation about the world z axis by `yaw` (rad).
pub fn yaw_rotation(yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
}

/// Roll, pitch, yaw (rad) of `q_wb` in the ZYX convention: `R = Rz(yaw) Ry(pitch) Rx(roll)`.
pub fn euler_zyx(q: &UnitQuaternion<f64>) -> (f64, f64, f64) {
    q.euler_angles()
}
