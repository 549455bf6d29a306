//! The nominal state and the error-state layout, defined once.
//!
//! The error state is a fixed-size vector (no allocation per event). Optional
//! blocks (terrain height, flow scale, target velocity, yaw offset, range biases, anchor offsets) always have their slots;
//! when switched off their covariance rows and columns are zero, so they take
//! no part in any update. Attitude error is a local (body-frame) rotation
//! vector, right-multiplied: `q_wb = q̂_wb ⊗ Exp(δθ)`, `R_wb = R̂_wb (I + [δθ]×)`.

use nalgebra::{SMatrix, SVector, UnitQuaternion, Vector3};

use crate::math::exp_so3;

/// Largest number of antenna pairs that can carry an online range bias.
pub const MAX_BIAS_PAIRS: usize = 8;

/// Error-state indices: the first index of each block.
pub mod idx {
    /// δθ, attitude error, rad, body frame (3).
    pub const ATT: usize = 0;
    /// δv_tb_w, relative velocity error, m/s, world frame (3).
    pub const VEL: usize = 3;
    /// δp_tb_w, relative position error, m, world frame (3).
    pub const POS: usize = 6;
    /// δb_g, gyro bias error, rad/s, body frame (3).
    pub const GYRO_BIAS: usize = 9;
    /// δb_a, accelerometer bias error, m/s², body frame (3).
    pub const ACCEL_BIAS: usize = 12;
    /// δb0, barometer offset error, m (1).
    pub const BARO_OFFSET: usize = 15;
    /// δg, terrain height error, m (1, optional).
    pub const TERRAIN: usize = 16;
    /// δk, error of the flow sensor's scale factor, dimensionless (1, optional).
    pub const FLOW_SCALE: usize = 17;
    /// δv_wt_w, target velocity error, m/s, world frame (3, optional).
    pub const TARGET_VEL: usize = 18;
    /// δψ_off, yaw offset of the external attitude source, rad (1).
    pub const YAW_OFFSET: usize = 21;
    /// δΔ_k, online range bias of antenna pair k, m ([`super::MAX_BIAS_PAIRS`], optional).
    pub const RANGE_BIAS: usize = 22;
    /// δo_k, constant offset of the time differences' link k (its anchor's
    /// survey and antenna delay), m ([`super::MAX_BIAS_PAIRS`], optional;
    /// a consider state, never estimated).
    pub const ANCHOR_OFFSET: usize = RANGE_BIAS + super::MAX_BIAS_PAIRS;
}

/// Dimension of the error state.
pub const ERR_DIM: usize = idx::ANCHOR_OFFSET + MAX_BIAS_PAIRS;

/// An error-state vector.
pub type ErrVec = SVector<f64, ERR_DIM>;
/// An error-state covariance.
pub type ErrCov = SMatrix<f64, ERR_DIM, ERR_DIM>;
/// A measurement Jacobian with `M` rows on the error state.
pub type ErrJac<const M: usize> = SMatrix<f64, M, ERR_DIM>;

/// The nominal (full) state.
#[derive(Clone, Debug, PartialEq)]
pub struct NominalState {
    /// Attitude of the MAV body in w (`R_wb`).
    pub q_wb: UnitQuaternion<f64>,
    /// Velocity of the MAV relative to the target, in w, m/s.
    pub v_tb_w: Vector3<f64>,
    /// Position of the MAV relative to the target, in w, m.
    pub p_tb_w: Vector3<f64>,
    /// Gyro bias, body frame, rad/s.
    pub b_g: Vector3<f64>,
    /// Accelerometer bias, body frame, m/s².
    pub b_a: Vector3<f64>,
    /// Barometer offset `b0` of (10), m.
    pub b0: f64,
    /// Height of the ground under the MAV above the target's ground (the
    /// plane `target_height` below the target frame's origin), m: what the
    /// rangefinder and the flow see is `p_tb_w.z + target_height − terrain`
    /// above them.
    pub terrain: f64,
    /// Factor on the rig's flow scale `s`: the flow sensor reads `k s` times
    /// the model's flow (1 unless estimated).
    pub flow_scale: f64,
    /// Target velocity over ground, in w, m/s (zero unless estimated).
    pub v_wt_w: Vector3<f64>,
    /// Yaw of the external attitude source's frame relative to w, rad.
    pub yaw_offset: f64,
    /// Online range bias Δ per antenna pair slot, m.
    pub range_bias: [f64; MAX_BIAS_PAIRS],
    /// Constant offset of the time differences' link per pair slot, m
    /// (a consider state: zero unless a caller sets it).
    pub anchor_offset: [f64; MAX_BIAS_PAIRS],
}

impl Default for NominalState {
    fn default() -> Self {
        Self {
            q_wb: UnitQuaternion::identity(),
            v_tb_w: Vector3::zeros(),
            p_tb_w: Vector3::zeros(),
            b_g: Vector3::zeros(),
            b_a: Vector3::zeros(),
            b0: 0.0,
            terrain: 0.0,
            flow_scale: 1.0,
            v_wt_w: Vector3::zeros(),
            yaw_offset: 0.0,
            range_bias: [0.0; MAX_BIAS_PAIRS],
            anchor_offset: [0.0; MAX_BIAS_PAIRS],
        }
    }
}

impl NominalState {
    /// Injects an error-state correction: `x ← x ⊕ δx`.
    pub fn inject(&mut self, dx: &ErrVec) {
        let dtheta = dx.fixed_rows::<3>(idx::ATT).into_owned();
        self.q_wb *= exp_so3(&dtheta);
        self.v_tb_w += dx.fixed_rows::<3>(idx::VEL);
        self.p_tb_w += dx.fixed_rows::<3>(idx::POS);
        self.b_g += dx.fixed_rows::<3>(idx::GYRO_BIAS);
        self.b_a += dx.fixed_rows::<3>(idx::ACCEL_BIAS);
        self.b0 += dx[idx::BARO_OFFSET];
        self.terrain += dx[idx::TERRAIN];
        self.flow_scale += dx[idx::FLOW_SCALE];
        self.v_wt_w += dx.fixed_rows::<3>(idx::TARGET_VEL);
        self.yaw_offset += dx[idx::YAW_OFFSET];
        for (k, bias) in self.range_bias.iter_mut().enumerate() {
            *bias += dx[idx::RANGE_BIAS + k];
        }
        for (k, offset) in self.anchor_offset.iter_mut().enumerate() {
            *offset += dx[idx::ANCHOR_OFFSET + k];
        }
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        let finite = crate::filter::all_finite;
        finite(self.q_wb.coords.as_slice())
            && finite(self.v_tb_w.as_slice())
            && finite(self.p_tb_w.as_slice())
            && finite(self.b_g.as_slice())
            && finite(self.b_a.as_slice())
            && self.b0.is_finite()
            && self.terrain.is_finite()
            && self.flow_scale.is_finite()
            && finite(self.v_wt_w.as_slice())
            && self.yaw_offset.is_finite()
            && finite(&self.range_bias)
            && finite(&self.anchor_offset)
    }
}
