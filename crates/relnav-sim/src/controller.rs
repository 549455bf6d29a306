//! Setpoints relative to the target, and the position controller that
//! tracks them.
//!
//! Setpoints are positions of the MAV relative to the target, `p_tb_w`
//! (the paper's feedback quantity), sampled at a fixed rate and linearly
//! interpolated; either expressed in `w` (the paper's static and
//! translating-target flights) or in the target frame `t` and rotated by
//! `R_wt` at every instant: the rotating-target flight's `R_wt · [0, −2,
//! 0.75]` ("2 m behind the target").
//!
//! The controller is a cascade as on a real autopilot: position PID with
//! velocity feed-forward on `p_tb_w` / `v_tb_w` gives an acceleration
//! demand, tilted-thrust geometry turns it into a thrust direction (tilt
//! clamped to [`ControllerGains::max_tilt`]) and a collective thrust, and a
//! proportional attitude loop gives body rates. Position and velocity come
//! from truth (open loop) or from relnav's estimate (closed loop); the
//! attitude loop always runs on the vehicle's attitude, as the autopilot's
//! own AHRS does.

use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::quadrotor::Command;
use super::trajectory::GRAVITY_W;

/// The frame setpoints are expressed in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SetpointFrame {
    /// `p_tb_w` directly.
    World,
    /// `p_tb_t`, turned into `p_tb_w = R_wt p_tb_t` with the target's attitude.
    Target,
}

/// A setpoint path: `p_tb` at `rate` Hz from t = `start`, held before and
/// after.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Setpoints {
    /// Setpoints, m, in `frame`.
    pub points: Vec<[f64; 3]>,
    /// Rate of the setpoints, Hz.
    pub rate: f64,
    /// Time of the first setpoint, s (the first is held until then).
    pub start: f64,
    /// Frame of the points.
    pub frame: SetpointFrame,
}

impl Setpoints {
    /// A path walking the polyline `vertices` (m, in `frame`) at `speed`
    /// (m/s), sampled at `rate` Hz, starting at `start` s.
    pub fn polyline(
        vertices: &[[f64; 3]],
        speed: f64,
        rate: f64,
        start: f64,
        frame: SetpointFrame,
    ) -> Self {
        let step = speed / rate;
        let mut points = Vec::new();
        if let Some(first) = vertices.first() {
            points.push(*first);
        }
        let mut carried = 0.0; // distance already walked past the last sample
        for pair in vertices.windows(2) {
            let (a, b) = (Vector3::from(pair[0]), Vector3::from(pair[1]));
            let length = (b - a).norm();
            let mut s = step - carried;
            while s <= length {
                let p = a + (b - a) * (s / length);
                points.push([p.x, p.y, p.z]);
                s += step;
            }
            carried = length - (s - step);
        }
        if let Some(last) = vertices.last() {
            if points.last() != Some(last) {
                points.push(*last);
            }
        }
        Self {
            points,
            rate,
            start,
            frame,
        }
    }

    /// Time of the last setpoint, s.
    pub fn end(&self) -> f64 {
        self.start + (self.points.len().saturating_sub(1)) as f64 / self.rate
    }

    /// Setpoint and its rate at `t` in the setpoints' frame: `(p, dp/dt)`,
    /// m and m/s (the rate is the slope of the segment being walked).
    pub fn at(&self, t: f64) -> (Vector3<f64>, Vector3<f64>) {
        let n = self.points.len();
        if n == 0 {
            return (Vector3::zeros(), Vector3::zeros());
        }
        let position = (t - self.start) * self.rate;
        if position <= 0.0 || n == 1 {
            return (Vector3::from(self.points[0]), Vector3::zeros());
        }
        let k = position.floor() as usize;
        if k >= n - 1 {
            return (Vector3::from(self.points[n - 1]), Vector3::zeros());
        }
        let (a, b) = (
            Vector3::from(self.points[k]),
            Vector3::from(self.points[k + 1]),
        );
        let u = position - k as f64;
        (a + (b - a) * u, (b - a) * self.rate)
    }

    /// The setpoint in `w` at `t` for a target with attitude `q_wt` turning
    /// at `yaw_rate` (rad/s about `w`'s z): `(p_ref_tb_w, v_ref_tb_w)`.
    pub fn world_at(
        &self,
        t: f64,
        q_wt: &UnitQuaternion<f64>,
        yaw_rate: f64,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let (p, v) = self.at(t);
        match self.frame {
            SetpointFrame::World => (p, v),
            SetpointFrame::Target => {
                let p_w = q_wt * p;
                let turn_w = Vector3::new(0.0, 0.0, yaw_rate);
                (p_w, q_wt * v + turn_w.cross(&p_w))
            }
        }
    }
}

/// Gains and limits of the position controller.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControllerGains {
    /// Position gain, 1/s².
    pub position: f64,
    /// Velocity gain, 1/s.
    pub velocity: f64,
    /// Integral gain on the position error, 1/s³.
    pub integral: f64,
    /// Bound of the integral term's acceleration, m/s².
    pub integral_limit: f64,
    /// Attitude gain: body rate per rad of attitude error, 1/s.
    pub attitude: f64,
    /// Largest tilt commanded, rad (the paper's flights stay below 5°).
    pub max_tilt: f64,
    /// Bound of the horizontal acceleration demand before the tilt clamp, m/s².
    pub max_acceleration: f64,
}

impl Default for ControllerGains {
    fn default() -> Self {
        Self {
            position: 2.0,
            velocity: 2.6,
            integral: 0.5,
            integral_limit: 0.5,
            attitude: 6.0,
            max_tilt: 8f64.to_radians(),
            max_acceleration: 1.5,
        }
    }
}

/// The feedback the controller acts on: relative position and velocity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Feedback {
    /// `p_tb_w`, m.
    pub p_tb_w: Vector3<f64>,
    /// `v_tb_w`, m/s.
    pub v_tb_w: Vector3<f64>,
}

/// The position controller with its integrator.
#[derive(Clone, Debug, PartialEq)]
pub struct PositionController {
    /// Gains and limits.
    pub gains: ControllerGains,
    /// Integral of the position error, m·s.
    integral_w: Vector3<f64>,
}

impl PositionController {
    /// A controller with a zero integrator.
    pub fn new(gains: ControllerGains) -> Self {
        Self {
            gains,
            integral_w: Vector3::zeros(),
        }
    }

    /// The command that tracks `(p_ref, v_ref)` (m, m/s, `p_tb_w`) with
    /// heading `yaw_ref` (rad), from `feedback`, for a vehicle with attitude
    /// `q_wb`; `dt` (s) advances the integrator.
    pub fn command(
        &mut self,
        p_ref_tb_w: &Vector3<f64>,
        v_ref_tb_w: &Vector3<f64>,
        yaw_ref: f64,
        feedback: &Feedback,
        q_wb: &UnitQuaternion<f64>,
        dt: f64,
    ) -> Command {
        let g = &self.gains;
        let error_w = p_ref_tb_w - feedback.p_tb_w;
        self.integral_w += error_w * dt;
        let mut integral_term = self.integral_w * g.integral;
        if integral_term.norm() > g.integral_limit {
            integral_term *= g.integral_limit / integral_term.norm();
            self.integral_w = integral_term / g.integral.max(1e-12);
        }
        let mut a_ref_w =
            error_w * g.position + (v_ref_tb_w - feedback.v_tb_w) * g.velocity + integral_term;
        let horizontal = a_ref_w.xy().norm();
        if horizontal > g.max_acceleration {
            let shrink = g.max_acceleration / horizontal;
            a_ref_w.x *= shrink;
            a_ref_w.y *= shrink;
        }
        // Thrust direction z_des ∥ a − g, tilted at most max_tilt.
        let mut thrust_w = a_ref_w - GRAVITY_W;
        thrust_w.z = thrust_w.z.max(0.5 * -GRAVITY_W.z);
        let max_horizontal = thrust_w.z * g.max_tilt.tan();
        let horizontal = thrust_w.xy().norm();
        if horizontal > max_horizontal {
            let shrink = max_horizontal / horizontal;
            thrust_w.x *= shrink;
            thrust_w.y *= shrink;
        }
        let z_des_w = thrust_w.normalize();
        // Heading: body x as close to yaw_ref as the tilt allows.
        let heading_w = Vector3::new(yaw_ref.cos(), yaw_ref.sin(), 0.0);
        let y_des_w = z_des_w.cross(&heading_w).normalize();
        let x_des_w = y_des_w.cross(&z_des_w);
        let q_des = UnitQuaternion::from_rotation_matrix(&Rotation3::from_basis_unchecked(&[
            x_des_w, y_des_w, z_des_w,
        ]));
        let error = q_wb.inverse() * q_des;
        let omega_b = error.scaled_axis() * g.attitude;
        // Collective thrust: the demand's component along the current body z.
        let z_b_w = q_wb * Vector3::z();
        let thrust = thrust_w.dot(&z_b_w).max(0.0);
        Command { thrust, omega_b }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polyline_is_walked_at_the_given_speed() {
        let path = Setpoints::polyline(
            &[[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [1.0, 1.0, 1.0]],
            0.5,
            20.0,
            2.0,
            SetpointFrame::World,
        );
        assert!((path.end() - 2.0 - 4.0).abs() < 0.06, "{}", path.end());
        let (p, v) = path.at(3.0);
        assert!((p - Vector3::new(0.5, 0.0, 1.0)).norm() < 1e-9);
        assert!((v - Vector3::new(0.5, 0.0, 0.0)).norm() < 1e-9);
        assert_eq!(path.at(0.0).0, Vector3::new(0.0, 0.0, 1.0));
    }

    #[test]
    fn target_frame_setpoints_turn_with_the_target() {
        let path = Setpoints {
            points: vec![[0.0, -2.0, 0.75]],
            rate: 1.0,
            start: 0.0,
            frame: SetpointFrame::Target,
        };
        let q_wt = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2);
        let (p, v) = path.world_at(5.0, &q_wt, 0.1);
        // 2 m behind a target facing +y is 2 m along +x... of w: R_wt [0,-2] = [2, 0].
        assert!((p - Vector3::new(2.0, 0.0, 0.75)).norm() < 1e-12);
        assert!((v - Vector3::new(0.0, 0.2, 0.0)).norm() < 1e-12);
    }
}
