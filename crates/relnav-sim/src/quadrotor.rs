//! A quadrotor good enough to produce realistic IMU signals: collective
//! thrust along body z and body rates as inputs (what a multirotor's rate
//! controller accepts), each followed through a first-order lag, linear
//! rotor drag, integrated with RK4 in steps of at most
//! [`QuadrotorParams::max_step`].
//!
//! Dynamics, in `w` (z up) and `b` (x forward, y left, z up):
//! ```text
//! ṗ_wb_w = v_wb_w
//! v̇_wb_w = R_wb (T e_z − D R_wbᵀ v_wb_w) + g_w          (D = diag(drag))
//! q̇_wb   = ½ q_wb ⊗ (0, ω_b)
//! ω̇_b    = (ω_cmd − ω_b) / τ_ω
//! Ṫ      = (T_cmd − T) / τ_T
//! ```
//! `T` is the collective thrust per unit mass (m/s²). The accelerometer
//! reads the specific force `f_b = T e_z − D R_wbᵀ v_wb_w` (the rotor drag is
//! an aerodynamic force and shows in it); the gyroscope reads `ω_b`. Both
//! are functions of the state, so they are consistent with the motion to the
//! integrator's accuracy by construction.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::target::TargetState;
use super::trajectory::{TrueState, GRAVITY_W};

/// Physical parameters of the vehicle.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QuadrotorParams {
    /// Linear drag per unit mass along body x, y, z, 1/s (rotor drag of a
    /// small quadrotor: a few tenths). Default [0.3, 0.3, 0.1].
    pub drag: [f64; 3],
    /// Time constant of the body-rate loop, s. Default 0.03.
    pub rate_time_constant: f64,
    /// Time constant of the thrust (motor) response, s. Default 0.02.
    pub thrust_time_constant: f64,
    /// Largest collective thrust per mass, m/s² (thrust-to-weight 2).
    pub max_thrust: f64,
    /// Largest integration step, s (≤ 1/200). Default 1/400.
    pub max_step: f64,
}

impl Default for QuadrotorParams {
    fn default() -> Self {
        Self {
            drag: [0.3, 0.3, 0.1],
            rate_time_constant: 0.03,
            thrust_time_constant: 0.02,
            max_thrust: 2.0 * 9.81,
            max_step: 1.0 / 400.0,
        }
    }
}

/// The inputs of the vehicle: collective thrust and body rates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Command {
    /// Collective thrust per unit mass along body z, m/s² (clamped to
    /// `[0, max_thrust]`).
    pub thrust: f64,
    /// Body rate set-point, rad/s, in `b`.
    pub omega_b: Vector3<f64>,
}

/// The vehicle's state in the world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quadrotor {
    /// Position of the body origin in `w`, m.
    pub p_wb_w: Vector3<f64>,
    /// Velocity over the ground in `w`, m/s.
    pub v_wb_w: Vector3<f64>,
    /// Attitude `R_wb`, Hamilton.
    pub q_wb: UnitQuaternion<f64>,
    /// Body rates, rad/s, in `b`.
    pub omega_b: Vector3<f64>,
    /// Collective thrust per mass, m/s².
    pub thrust: f64,
}

/// Time derivative of the integrated quantities.
#[derive(Clone, Copy)]
struct Rates {
    p: Vector3<f64>,
    v: Vector3<f64>,
    q: Quaternion<f64>,
    omega: Vector3<f64>,
    thrust: f64,
}

impl Quadrotor {
    /// Hovering at rest at `p_wb_w` (m, in `w`) with heading `yaw` (rad).
    pub fn hovering(p_wb_w: Vector3<f64>, yaw: f64) -> Self {
        Self {
            p_wb_w,
            v_wb_w: Vector3::zeros(),
            q_wb: UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
            omega_b: Vector3::zeros(),
            thrust: -GRAVITY_W.z,
        }
    }

    /// Specific force in `b`, m/s²: `T e_z − D R_wbᵀ v_wb_w`.
    pub fn specific_force_b(&self, params: &QuadrotorParams) -> Vector3<f64> {
        let v_b = self.q_wb.inverse_transform_vector(&self.v_wb_w);
        let drag = Vector3::from(params.drag);
        Vector3::new(0.0, 0.0, self.thrust) - drag.component_mul(&v_b)
    }

    /// Acceleration over the ground in `w`, m/s².
    pub fn acceleration_w(&self, params: &QuadrotorParams) -> Vector3<f64> {
        self.q_wb * self.specific_force_b(params) + GRAVITY_W
    }

    fn rates(&self, params: &QuadrotorParams, command: &Command) -> Rates {
        let omega_quaternion = Quaternion::from_parts(0.0, self.omega_b);
        Rates {
            p: self.v_wb_w,
            v: self.acceleration_w(params),
            q: self.q_wb.into_inner() * omega_quaternion * 0.5,
            omega: (command.omega_b - self.omega_b) / params.rate_time_constant,
            thrust: (command.thrust - self.thrust) / params.thrust_time_constant,
        }
    }

    fn advanced(&self, rates: &Rates, dt: f64) -> Self {
        Self {
            p_wb_w: self.p_wb_w + rates.p * dt,
            v_wb_w: self.v_wb_w + rates.v * dt,
            q_wb: UnitQuaternion::new_normalize(self.q_wb.into_inner() + rates.q * dt),
            omega_b: self.omega_b + rates.omega * dt,
            thrust: self.thrust + rates.thrust * dt,
        }
    }

    /// Advances by `duration` s under a constant `command`, in RK4 steps of
    /// at most `params.max_step`.
    pub fn step(&mut self, params: &QuadrotorParams, command: &Command, duration: f64) {
        if duration <= 0.0 {
            return;
        }
        let command = Command {
            thrust: command.thrust.clamp(0.0, params.max_thrust),
            omega_b: command.omega_b,
        };
        let steps = (duration / params.max_step).ceil().max(1.0);
        let dt = duration / steps;
        for _ in 0..steps as usize {
            let k1 = self.rates(params, &command);
            let k2 = self.advanced(&k1, 0.5 * dt).rates(params, &command);
            let k3 = self.advanced(&k2, 0.5 * dt).rates(params, &command);
            let k4 = self.advanced(&k3, dt).rates(params, &command);
            let sixth = dt / 6.0;
            let combine = Rates {
                p: (k1.p + k2.p * 2.0 + k3.p * 2.0 + k4.p) * sixth / dt,
                v: (k1.v + k2.v * 2.0 + k3.v * 2.0 + k4.v) * sixth / dt,
                q: (k1.q + k2.q * 2.0 + k3.q * 2.0 + k4.q) * (sixth / dt),
                omega: (k1.omega + k2.omega * 2.0 + k3.omega * 2.0 + k4.omega) * sixth / dt,
                thrust: (k1.thrust + 2.0 * k2.thrust + 2.0 * k3.thrust + k4.thrust) * sixth / dt,
            };
            *self = self.advanced(&combine, dt);
        }
    }

    /// Tilt of body z from `w`'s z, rad.
    pub fn tilt(&self) -> f64 {
        (self.q_wb * Vector3::z()).z.clamp(-1.0, 1.0).acos()
    }

    /// The true state relative to `target`: `p_tb_w = p_wb_w − p_wt_w`, its
    /// rates, and the vehicle's attitude and body rates.
    pub fn true_state(&self, params: &QuadrotorParams, target: &TargetState) -> TrueState {
        TrueState {
            p_tb_w: self.p_wb_w - target.p_wt_w,
            v_tb_w: self.v_wb_w - target.v_wt_w,
            a_tb_w: self.acceleration_w(params) - target.a_wt_w,
            q_wb: self.q_wb,
            omega_b: self.omega_b,
            q_wt: target.q_wt,
            v_wt_w: target.v_wt_w,
            a_wt_w: target.a_wt_w,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hover_thrust_holds_position() {
        let params = QuadrotorParams::default();
        let mut vehicle = Quadrotor::hovering(Vector3::new(0.0, 0.0, 1.0), 0.3);
        let command = Command {
            thrust: 9.81,
            omega_b: Vector3::zeros(),
        };
        vehicle.step(&params, &command, 10.0);
        assert!((vehicle.p_wb_w - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-9);
        assert!((vehicle.specific_force_b(&params) - Vector3::new(0.0, 0.0, 9.81)).norm() < 1e-9);
    }

    #[test]
    fn constant_rate_turns_the_attitude_by_rate_times_time() {
        let params = QuadrotorParams::default();
        let mut vehicle = Quadrotor::hovering(Vector3::zeros(), 0.0);
        vehicle.omega_b = Vector3::new(0.0, 0.0, 0.5);
        let command = Command {
            thrust: 9.81,
            omega_b: Vector3::new(0.0, 0.0, 0.5),
        };
        vehicle.step(&params, &command, 2.0);
        let expected = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 1.0);
        assert!(vehicle.q_wb.angle_to(&expected) < 1e-10);
    }

    #[test]
    fn drag_decelerates_a_coasting_vehicle_exponentially() {
        let params = QuadrotorParams::default();
        let mut vehicle = Quadrotor::hovering(Vector3::zeros(), 0.0);
        vehicle.v_wb_w = Vector3::new(1.0, 0.0, 0.0);
        let command = Command {
            thrust: 9.81,
            omega_b: Vector3::zeros(),
        };
        vehicle.step(&params, &command, 2.0);
        let expected = (-params.drag[0] * 2.0).exp();
        assert!((vehicle.v_wb_w.x - expected).abs() < 1e-8);
    }
}
