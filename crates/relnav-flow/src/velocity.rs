//! From image shift to the log format's flow: the camera's focal length and
//! mounting, and the removal of the image motion the MAV's rotation causes.
//!
//! Camera frame `c`: x to the image's right, y to its bottom, z along the
//! optical axis (towards the ground for a downward camera); `q_bc` rotates
//! `c` vectors into the body frame `b`. A ground point seen at the image
//! centre, at depth `Z` along the axis, moves in the image at
//! (Longuet-Higgins & Prazdny, at the principal point)
//!
//! `u̇ = f (−v_x / Z − ω_y)`,  `v̇ = f (−v_y / Z + ω_x)`   (px/s)
//!
//! with `v`, `ω` the camera's velocity over the ground and angular rate in
//! `c` and `f` the focal length in px. So a shift `s` over `Δt` gives
//! `a = s / (f Δt)` (rad/s), the gyro's `ω` removes the rotational part,
//! `v_xy / Z = −(a − [−ω_y, ω_x])`, and `q_bc` turns that into the body
//! frame: the log format's `[f_x, f_y] = [I₂ 0] R_wbᵀ v / h` (paper eq. 8).
//!
//! Approximations, all second order for a camera looking straight down from
//! a MAV flying within a few degrees of level: the depth at the image
//! centre is `h / cos(tilt)`, not `h`; the component of `v` along the
//! optical axis is taken as zero when mapping to `b` (exact for a mount
//! whose axis is body −z); the shift of the crop is the flow at its centre.

use nalgebra::{Unit, UnitQuaternion, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use super::FlowError;

/// `q_bc` of a camera looking straight down with the top of the image
/// towards body +x (forward): image right = body −y, image down = body −x,
/// optical axis = body −z. Hamilton, w-first: a half turn about
/// `(1, −1, 0)/√2`.
pub const DOWNWARD_Q_BC: [f64; 4] = [
    0.0,
    std::f64::consts::FRAC_1_SQRT_2,
    -std::f64::consts::FRAC_1_SQRT_2,
    0.0,
];

fn downward_q_bc() -> [f64; 4] {
    DOWNWARD_Q_BC
}

/// The camera as the flow conversion needs it: the `camera:` keys of
/// `rig.yaml` (docs/flow.md).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraMount {
    /// Focal length, px (of the images as they are read, before the crop).
    pub focal_px: f64,
    /// Rotation taking camera vectors (x image right, y image down, z
    /// optical axis) to body vectors, Hamilton, w-first. Default
    /// [`DOWNWARD_Q_BC`].
    #[serde(default = "downward_q_bc")]
    pub q_bc: [f64; 4],
}

impl CameraMount {
    /// A camera of focal length `focal_px` (px) on the downward mount.
    pub fn downward(focal_px: f64) -> Self {
        Self {
            focal_px,
            q_bc: DOWNWARD_Q_BC,
        }
    }

    /// Checks a positive finite focal length and a finite, non-zero `q_bc`.
    pub fn validate(&self) -> Result<(), FlowError> {
        if !(self.focal_px.is_finite() && self.focal_px > 0.0) {
            return Err(FlowError::config(
                "camera.focal_px",
                format!("must be finite and > 0, got {}", self.focal_px),
            ));
        }
        let norm = self.q_bc.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(norm.is_finite() && norm > 1e-9) {
            return Err(FlowError::config(
                "camera.q_bc",
                format!(
                    "must be a non-zero quaternion [qw, qx, qy, qz], got {:?}",
                    self.q_bc
                ),
            ));
        }
        Ok(())
    }

    /// `q_bc` as a unit quaternion (normalised).
    pub fn r_bc(&self) -> UnitQuaternion<f64> {
        let [w, x, y, z] = self.q_bc;
        Unit::new_normalize(nalgebra::Quaternion::new(w, x, y, z))
    }

    /// The log format's flow `[f_x, f_y]` (1/s, body frame): the body
    /// velocity over the ground divided by the height, from a content shift
    /// `shift` (px, image axes) over `dt` (s). With `omega_b`, the mean body
    /// rate over the interval (rad/s), the rotation's image motion is
    /// removed first; without it, the flow still holds the rotation.
    pub fn body_flow(&self, shift: [f64; 2], dt: f64, omega_b: Option<&Vector3<f64>>) -> [f64; 2] {
        let mut rate_c = Vector2::new(shift[0], shift[1]) / (self.focal_px * dt);
        let r_bc = self.r_bc();
        if let Some(omega_b) = omega_b {
            let omega_c = r_bc.inverse_transform_vector(omega_b);
            rate_c -= Vector2::new(-omega_c.y, omega_c.x);
        }
        let velocity_over_depth_c = Vector3::new(-rate_c.x, -rate_c.y, 0.0);
        let flow_b = r_bc * velocity_over_depth_c;
        [flow_b.x, flow_b.y]
    }

    /// The shift (px) that a pure rotation at body rate `omega_b` (rad/s)
    /// produces over `dt` (s): what [`body_flow`](Self::body_flow) removes.
    pub fn rotation_shift(&self, omega_b: &Vector3<f64>, dt: f64) -> [f64; 2] {
        let omega_c = self.r_bc().inverse_transform_vector(omega_b);
        let scale = self.focal_px * dt;
        [-omega_c.y * scale, omega_c.x * scale]
    }

    /// Body rate about body z, rad/s, from a content rotation `rotation`
    /// (rad, image +x towards +y) over `dt` (s): the camera turned by
    /// `−rotation` about its axis.
    pub fn yaw_rate(&self, rotation: f64, dt: f64) -> f64 {
        let omega_c = Vector3::new(0.0, 0.0, -rotation / dt);
        (self.r_bc() * omega_c).z
    }

    /// Body z velocity over the height, 1/s, from a content magnification
    /// `scale` over `dt` (s): `ln s / Δt` is the approach rate along the
    /// optical axis over the depth.
    pub fn vz_over_h(&self, scale: f64, dt: f64) -> f64 {
        let approach_c = Vector3::new(0.0, 0.0, scale.ln() / dt);
        (self.r_bc() * approach_c).z
    }
}

/// Gyroscope samples `[t (s), ω_x, ω_y, ω_z (rad/s, body)]`, for the mean
/// body rate over any interval within them.
#[derive(Clone, Debug)]
pub struct GyroTrack {
    rows: Vec<[f64; 4]>,
    /// `∫ ω dt` from the first sample to each sample (trapezoid), rad.
    angle: Vec<Vector3<f64>>,
}

impl GyroTrack {
    /// A track of gyroscope rows, times finite and strictly increasing.
    pub fn new(rows: Vec<[f64; 4]>) -> Result<Self, FlowError> {
        if rows.len() < 2 {
            return Err(FlowError::config(
                "gyro",
                "needs at least two samples".to_string(),
            ));
        }
        let mut angle = Vec::with_capacity(rows.len());
        angle.push(Vector3::zeros());
        for pair in rows.windows(2) {
            let [a, b] = [pair[0], pair[1]];
            if b[0] <= a[0] || a.iter().chain(&b).any(|v| !v.is_finite()) {
                return Err(FlowError::config(
                    "gyro",
                    format!(
                        "times must be finite and strictly increasing (at t = {})",
                        b[0]
                    ),
                ));
            }
            let mean = (rate(&a) + rate(&b)) * 0.5;
            let last = *angle.last().expect("seeded");
            angle.push(last + mean * (b[0] - a[0]));
        }
        Ok(Self { rows, angle })
    }

    /// Time span covered, s.
    pub fn span(&self) -> [f64; 2] {
        [self.rows[0][0], self.rows[self.rows.len() - 1][0]]
    }

    /// The mean body rate over `[t0, t1]`, rad/s, of the piecewise-linear
    /// interpolation of the samples; `None` unless the samples cover the
    /// interval and `t1 > t0`.
    pub fn mean_rate(&self, t0: f64, t1: f64) -> Option<Vector3<f64>> {
        let [first, last] = self.span();
        if !(t1 > t0 && t0 >= first && t1 <= last) {
            return None;
        }
        Some((self.angle_at(t1) - self.angle_at(t0)) / (t1 - t0))
    }

    /// `∫ ω dt` from the first sample to `t`, `t` within the span.
    fn angle_at(&self, t: f64) -> Vector3<f64> {
        let after = self.rows.partition_point(|row| row[0] <= t);
        let k = after.clamp(1, self.rows.len() - 1) - 1;
        let (a, b) = (&self.rows[k], &self.rows[k + 1]);
        let fraction = (t - a[0]) / (b[0] - a[0]);
        let rate_t = rate(a) + (rate(b) - rate(a)) * fraction;
        self.angle[k] + (rate(a) + rate_t) * (0.5 * (t - a[0]))
    }
}

fn rate(row: &[f64; 4]) -> Vector3<f64> {
    Vector3::new(row[1], row[2], row[3])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn downward_mount_maps_image_axes_to_body_axes() {
        let r_bc = CameraMount::downward(300.0).r_bc();
        let close = |a: Vector3<f64>, b: Vector3<f64>| (a - b).norm() < 1e-12;
        assert!(close(r_bc * Vector3::x(), -Vector3::y())); // image right = body right
        assert!(close(r_bc * Vector3::y(), -Vector3::x())); // image down = body back
        assert!(close(r_bc * Vector3::z(), -Vector3::z())); // optical axis down
    }

    #[test]
    fn forward_motion_moves_the_content_down_the_image() {
        // Flying forward at 1 m/s at 2 m: the floor moves towards the
        // bottom of the image at f·v/h px/s.
        let mount = CameraMount::downward(300.0);
        let dt = 0.1;
        let shift = [0.0, 300.0 * 1.0 / 2.0 * dt];
        let [fx, fy] = mount.body_flow(shift, dt, None);
        assert!((fx - 0.5).abs() < 1e-12 && fy.abs() < 1e-12, "{fx} {fy}");
    }

    #[test]
    fn a_pure_rotation_is_removed_by_the_gyro() {
        let mount = CameraMount::downward(250.0);
        let omega_b = Vector3::new(0.3, -0.2, 0.1);
        let shift = mount.rotation_shift(&omega_b, 0.05);
        let [fx, fy] = mount.body_flow(shift, 0.05, Some(&omega_b));
        assert!(fx.abs() < 1e-12 && fy.abs() < 1e-12);
        // Pitching nose-down (ω_y > 0 in the x-forward z-up body frame)
        // swings the optical axis backwards: the floor moves up the image.
        let pitch = mount.rotation_shift(&Vector3::new(0.0, 0.2, 0.0), 0.05);
        assert!(pitch[1] < 0.0 && pitch[0].abs() < 1e-12, "{pitch:?}");
    }

    #[test]
    fn mean_rate_integrates_the_interpolated_gyro() {
        let rows: Vec<[f64; 4]> = (0..11)
            .map(|i| {
                let t = 0.1 * f64::from(i);
                [t, t, 2.0, -t * 3.0]
            })
            .collect();
        let track = GyroTrack::new(rows).unwrap();
        let mean = track.mean_rate(0.23, 0.71).unwrap();
        assert!(
            (mean - Vector3::new(0.47, 2.0, -1.41)).norm() < 1e-12,
            "{mean}"
        );
        assert!(track.mean_rate(-0.1, 0.5).is_none());
        assert!(track.mean_rate(0.5, 0.5).is_none());
    }
}
