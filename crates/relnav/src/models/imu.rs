//! Inertial motion model: strapdown prediction, the paper's (2)–(4),
//!
//! `q̇_wb = ½ q_wb ⊗ (ω_b − b_g)`, `v̇_tb_w = R_wb (f_b − b_a) + g_w − v̇_wt_w`,
//! `ṗ_tb_w = v_tb_w`,
//!
//! with `ω_b` the gyro rate (rad/s), `f_b` the specific force (m/s²), `g_w`
//! gravity, and the target's acceleration `v̇_wt_w` unknown: process noise.
//! One step of `dt` holds the IMU sample constant over the step.
//!
//! Error-state transition (Solà 2017, local attitude error):
//! `δθ⁺ = Exp(ω dt)ᵀ δθ − J_r(ω dt) dt δb_g`, `δv⁺ = δv − R [f]× dt δθ − R dt δb_a`,
//! `δp⁺ = δp + dt δv − ½dt² (R [f]× δθ + R δb_a)`, biases random walks.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use crate::filter::{BlockTransition, Ekf};
use crate::math::{exp_so3, skew};
use crate::models::kinematic::add_random_walks;
use crate::state::{idx, NominalState};

/// Gravity in w, m/s².
pub const GRAVITY_W: Vector3<f64> = Vector3::new(0.0, 0.0, -9.81);

/// Continuous-time noise of the inertial model.
#[derive(Clone, Copy, Debug)]
pub struct ImuNoise {
    /// Gyro white noise, rad/s/√Hz.
    pub gyro: f64,
    /// Accelerometer white noise, m/s²/√Hz.
    pub accel: f64,
    /// Gyro bias random walk, rad/s²/√Hz.
    pub gyro_bias_rw: f64,
    /// Accelerometer bias random walk, m/s³/√Hz.
    pub accel_bias_rw: f64,
    /// Target acceleration, m/s²/√Hz.
    pub target_accel: f64,
}

/// Which optional states take process noise.
#[derive(Clone, Copy, Debug, Default)]
pub struct RandomWalks {
    /// Barometer offset, m/√s (0 when the state is off).
    pub baro_offset: f64,
    /// Target velocity, m/s/√s (0 when off).
    pub target_velocity: f64,
    /// Yaw offset, rad/√s (0 when off).
    pub yaw_offset: f64,
    /// Range bias, m/√s (0 when off).
    pub range_bias: f64,
    /// Number of range-bias slots in use.
    pub range_bias_slots: usize,
}

/// The error-state transition of one step from state `x` (before the step).
pub fn transition(
    x: &NominalState,
    gyro_b: &Vector3<f64>,
    accel_b: &Vector3<f64>,
    dt: f64,
) -> BlockTransition {
    let step = exp_so3(&((gyro_b - x.b_g) * dt));
    transition_with_step(x, gyro_b, accel_b, dt, &step)
}

/// As [`transition`], given the step's rotation `Exp((ω − b_g) dt)`.
fn transition_with_step(
    x: &NominalState,
    gyro_b: &Vector3<f64>,
    accel_b: &Vector3<f64>,
    dt: f64,
    step: &UnitQuaternion<f64>,
) -> BlockTransition {
    let omega_b = gyro_b - x.b_g;
    let f_b = accel_b - x.b_a;
    let r_wb: Matrix3<f64> = *x.q_wb.to_rotation_matrix().matrix();
    let step_t: Matrix3<f64> = step.to_rotation_matrix().matrix().transpose();
    let d_vel_d_att = -(r_wb * skew(&f_b));
    let mut f = BlockTransition::default();
    f.add(idx::ATT, idx::ATT, step_t - Matrix3::identity());
    // −J_r(ω dt) dt, the right Jacobian of SO(3) to first order.
    let right_jacobian = Matrix3::identity() - skew(&(omega_b * dt)) * 0.5;
    f.add(idx::ATT, idx::GYRO_BIAS, -right_jacobian * dt);
    f.add(idx::VEL, idx::ATT, d_vel_d_att * dt);
    f.add(idx::VEL, idx::ACCEL_BIAS, -r_wb * dt);
    f.add(idx::POS, idx::VEL, Matrix3::identity() * dt);
    f.add(idx::POS, idx::ATT, d_vel_d_att * (0.5 * dt * dt));
    f.add(idx::POS, idx::ACCEL_BIAS, -r_wb * (0.5 * dt * dt));
    f
}

/// Propagates state and covariance by `dt` (s) with gyro `gyro_b` (rad/s)
/// and specific force `accel_b` (m/s²) held over the step.
pub fn propagate(
    ekf: &mut Ekf,
    gyro_b: &Vector3<f64>,
    accel_b: &Vector3<f64>,
    dt: f64,
    noise: &ImuNoise,
    walks: &RandomWalks,
) {
    if dt <= 0.0 {
        return;
    }
    let step = exp_so3(&((gyro_b - ekf.x.b_g) * dt));
    let f = transition_with_step(&ekf.x, gyro_b, accel_b, dt, &step);
    let x = &mut ekf.x;
    let f_b = accel_b - x.b_a;
    let a_w = x.q_wb * f_b + GRAVITY_W;
    x.p_tb_w += x.v_tb_w * dt + a_w * (0.5 * dt * dt);
    x.v_tb_w += a_w * dt;
    x.q_wb *= step;
    x.q_wb.renormalize();
    f.propagate_active(&mut ekf.p, ekf.active_dim);

    let p = &mut ekf.p;
    let q_att = noise.gyro * noise.gyro * dt;
    let q_vel = (noise.accel * noise.accel + noise.target_accel * noise.target_accel) * dt;
    let q_bg = noise.gyro_bias_rw * noise.gyro_bias_rw * dt;
    let q_ba = noise.accel_bias_rw * noise.accel_bias_rw * dt;
    for k in 0..3 {
        p[(idx::ATT + k, idx::ATT + k)] += q_att;
        p[(idx::VEL + k, idx::VEL + k)] += q_vel;
        p[(idx::GYRO_BIAS + k, idx::GYRO_BIAS + k)] += q_bg;
        p[(idx::ACCEL_BIAS + k, idx::ACCEL_BIAS + k)] += q_ba;
    }
    add_random_walks(p, walks, dt);
}
