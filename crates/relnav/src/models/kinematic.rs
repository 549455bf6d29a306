//! Kinematic motion model, for logs with no raw IMU: constant velocity driven
//! by white acceleration, attitude a random walk corrected by the external
//! attitude stream ([`super::attitude`]):
//!
//! `ṗ_tb_w = v_tb_w`, `v̇_tb_w = w_a`, `q̇_wb = ½ q_wb ⊗ w_θ`,
//!
//! with `w_a` white, density `σ_a` (m/s²/√Hz), and `w_θ` white, `σ_θ`
//! (rad/√s). Discrete process noise of the (p, v) pair per axis:
//! `σ_a² [[dt³/3, dt²/2], [dt²/2, dt]]`.

use nalgebra::Matrix3;
#[cfg(not(feature = "std"))]
use num_traits::Float;

use crate::filter::{BlockTransition, Ekf};
use crate::models::imu::RandomWalks;
use crate::state::{idx, ErrCov, ERR_DIM};

/// Continuous-time noise of the kinematic model.
#[derive(Clone, Copy, Debug)]
pub struct KinematicNoise {
    /// White acceleration, m/s²/√Hz.
    pub accel: f64,
    /// Attitude random walk, rad/√s.
    pub attitude: f64,
}

/// Propagates state and covariance by `dt` (s).
pub fn propagate(ekf: &mut Ekf, dt: f64, noise: &KinematicNoise, walks: &RandomWalks) {
    if dt <= 0.0 {
        return;
    }
    ekf.x.p_tb_w += ekf.x.v_tb_w * dt;
    let mut f = BlockTransition::default();
    f.add(idx::POS, idx::VEL, Matrix3::identity() * dt);
    f.propagate_active(&mut ekf.p, ekf.active_dim);
    let qa = noise.accel * noise.accel;
    let q_att = noise.attitude * noise.attitude * dt;
    let p = &mut ekf.p;
    for k in 0..3 {
        p[(idx::POS + k, idx::POS + k)] += qa * dt * dt * dt / 3.0;
        p[(idx::POS + k, idx::VEL + k)] += qa * dt * dt / 2.0;
        p[(idx::VEL + k, idx::POS + k)] += qa * dt * dt / 2.0;
        p[(idx::VEL + k, idx::VEL + k)] += qa * dt;
        p[(idx::ATT + k, idx::ATT + k)] += q_att;
    }
    add_random_walks(p, walks, dt);
}

/// Adds the random-walk noise of the slowly varying states for a step `dt`.
pub fn add_random_walks(p: &mut ErrCov, walks: &RandomWalks, dt: f64) {
    p[(idx::BARO_OFFSET, idx::BARO_OFFSET)] += walks.baro_offset * walks.baro_offset * dt;
    p[(idx::TERRAIN, idx::TERRAIN)] += walks.terrain * walks.terrain * dt;
    p[(idx::FLOW_SCALE, idx::FLOW_SCALE)] += walks.flow_scale * walks.flow_scale * dt;
    p[(idx::YAW_OFFSET, idx::YAW_OFFSET)] += walks.yaw_offset * walks.yaw_offset * dt;
    let q_vt = walks.target_velocity * walks.target_velocity * dt;
    for k in 0..3 {
        p[(idx::TARGET_VEL + k, idx::TARGET_VEL + k)] += q_vt;
    }
    let q_bias = walks.range_bias * walks.range_bias * dt;
    for k in 0..walks.range_bias_slots {
        p[(idx::RANGE_BIAS + k, idx::RANGE_BIAS + k)] += q_bias;
    }
    if let Some((sigma, tau)) = walks.range_markov {
        let phi = (-dt / tau).exp();
        let slots = idx::RANGE_BIAS..idx::RANGE_BIAS + walks.range_bias_slots;
        for j in slots.clone() {
            for i in 0..ERR_DIM {
                p[(i, j)] *= phi;
                p[(j, i)] *= phi;
            }
            // The diagonal was scaled twice (φ²); the driving noise keeps
            // the stationary variance σ².
            p[(j, j)] += sigma * sigma * (1.0 - phi * phi);
        }
    }
}
