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
use crate::state::{idx, ErrCov, NominalState, ERR_DIM};

/// Gravity in w, m/s².
pub const GRAVITY_W: Vector3<f64> = Vector3::new(0.0, 0.0, -9.81);

/// Continuous-time noise of the inertial model.
#[derive(Clone, Copy, Debug)]
pub struct ImuNoise {
    /// Gyro white noise, rad/s/√Hz.
    pub gyro: f64,
    /// Accelerometer white noise, m/s²/√Hz.
    pub accel: f64,
    /// Accelerometer noise measured in body x and y, m/s²/√Hz: used on an
    /// axis where it exceeds `accel` (0 = not measured).
    pub accel_measured_b: [f64; 2],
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
    /// Terrain height, m/√s (0 when the state is off).
    pub terrain: f64,
    /// Flow scale factor, 1/√s (0 when the state is off).
    pub flow_scale: f64,
    /// Target velocity, m/s/√s (0 when off).
    pub target_velocity: f64,
    /// Yaw offset, rad/√s (0 when off).
    pub yaw_offset: f64,
    /// Range bias, m/√s (0 when off).
    pub range_bias: f64,
    /// Number of range-bias slots in use.
    pub range_bias_slots: usize,
    /// Time-correlated range errors held in the slots as first-order
    /// Gauss–Markov processes `(σ, τ)` (m, s): each step scales their rows and
    /// columns by `φ = e^(−dt/τ)` and adds `σ² (1 − φ²)`; `None` when the
    /// slots hold learned biases (a random walk).
    pub range_markov: Option<(f64, f64)>,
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
    Strapdown::new(x, gyro_b, accel_b, dt, step).blocks()
}

/// The non-identity blocks of the strapdown transition, from which both the
/// general [`BlockTransition`] (tests, the Cramér–Rao bound) and the fast
/// covariance propagation of [`Strapdown::propagate`] are built.
#[derive(Clone, Copy, Debug)]
pub struct Strapdown {
    /// `∂δθ⁺/∂δθ = Exp(ω dt)ᵀ`.
    pub att_att: Matrix3<f64>,
    /// `∂δθ⁺/∂δb_g = −J_r(ω dt) dt`, the right Jacobian to first order.
    pub att_gyro_bias: Matrix3<f64>,
    /// `∂δv⁺/∂δθ = −R_wb [f]× dt`.
    pub vel_att: Matrix3<f64>,
    /// `∂δv⁺/∂δb_a = −R_wb dt`.
    pub vel_accel_bias: Matrix3<f64>,
    /// The step, s: `∂δp⁺/∂δv = I dt`, and the position rows are the
    /// velocity rows' changes times `dt/2`.
    pub dt: f64,
}

impl Strapdown {
    /// The blocks of one step of `dt` from `x` with the step's rotation `step`.
    pub fn new(
        x: &NominalState,
        gyro_b: &Vector3<f64>,
        accel_b: &Vector3<f64>,
        dt: f64,
        step: &UnitQuaternion<f64>,
    ) -> Self {
        let omega_b = gyro_b - x.b_g;
        let f_b = accel_b - x.b_a;
        let r_wb: Matrix3<f64> = *x.q_wb.to_rotation_matrix().matrix();
        let right_jacobian = Matrix3::identity() - skew(&(omega_b * dt)) * 0.5;
        Self {
            att_att: step.to_rotation_matrix().matrix().transpose(),
            att_gyro_bias: -right_jacobian * dt,
            vel_att: -(r_wb * skew(&f_b)) * dt,
            vel_accel_bias: -r_wb * dt,
            dt,
        }
    }

    /// As a general block transition.
    pub fn blocks(&self) -> BlockTransition {
        let half = 0.5 * self.dt;
        let mut f = BlockTransition::default();
        f.add(idx::ATT, idx::ATT, self.att_att - Matrix3::identity());
        f.add(idx::ATT, idx::GYRO_BIAS, self.att_gyro_bias);
        f.add(idx::VEL, idx::ATT, self.vel_att);
        f.add(idx::VEL, idx::ACCEL_BIAS, self.vel_accel_bias);
        f.add(idx::POS, idx::VEL, Matrix3::identity() * self.dt);
        f.add(idx::POS, idx::ATT, self.vel_att * half);
        f.add(idx::POS, idx::ACCEL_BIAS, self.vel_accel_bias * half);
        f
    }

    /// `F` applied to one vector `w` of the error state (a column of `P`, or
    /// a row): the attitude, velocity and position parts of `F w`, the rest
    /// being `w`'s own. 42 multiply-adds, against 63 for the general blocks:
    /// `δp` takes `dt δv` and half a step of the velocity's change.
    #[inline(always)]
    fn apply(&self, w: &[f64]) -> [f64; 9] {
        let v3 = |k: usize| Vector3::new(w[k], w[k + 1], w[k + 2]);
        let (att, vel, pos) = (v3(idx::ATT), v3(idx::VEL), v3(idx::POS));
        let (gyro_bias, accel_bias) = (v3(idx::GYRO_BIAS), v3(idx::ACCEL_BIAS));
        let att_new = self.att_att * att + self.att_gyro_bias * gyro_bias;
        let dv = self.vel_att * att + self.vel_accel_bias * accel_bias;
        let vel_new = vel + dv;
        let pos_new = pos + vel * self.dt + dv * (0.5 * self.dt);
        [
            att_new.x, att_new.y, att_new.z, vel_new.x, vel_new.y, vel_new.z, pos_new.x, pos_new.y,
            pos_new.z,
        ]
    }

    /// `P ← F P Fᵀ` over the first `dim ≥ 15` error states (the rest of `P`
    /// is zero and stays zero), exactly symmetric on return. `F` changes only
    /// the rows `S` = attitude, velocity, position: first `F P` column by
    /// column (contiguous), then the `S × S` block of `(F P) Fᵀ` row by row;
    /// outside `S`, `(F P Fᵀ)[r, j] = (F P)[j, r]`.
    pub fn propagate(&self, p: &mut ErrCov, dim: usize) {
        const S: usize = 9;
        let dim = dim.clamp(idx::ACCEL_BIAS + 3, ERR_DIM);
        const { assert!(idx::ATT == 0 && idx::VEL == 3 && idx::POS == 6) };
        for c in 0..dim {
            let column = &mut p.as_mut_slice()[c * ERR_DIM..c * ERR_DIM + ERR_DIM];
            let new = self.apply(column);
            column[..S].copy_from_slice(&new);
        }
        let mut corner = [[0.0f64; S]; S];
        for (i, out) in corner.iter_mut().enumerate() {
            let mut row = [0.0f64; idx::ACCEL_BIAS + 3];
            for (l, v) in row.iter_mut().enumerate() {
                *v = p[(i, l)];
            }
            *out = self.apply(&row);
        }
        for i in 0..S {
            for j in i..S {
                let value = 0.5 * (corner[i][j] + corner[j][i]);
                p[(i, j)] = value;
                p[(j, i)] = value;
            }
            for r in S..dim {
                p[(r, i)] = p[(i, r)];
            }
        }
    }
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
    let f = Strapdown::new(&ekf.x, gyro_b, accel_b, dt, &step);
    let x = &mut ekf.x;
    let f_b = accel_b - x.b_a;
    let a_w = x.q_wb * f_b + GRAVITY_W;
    x.p_tb_w += x.v_tb_w * dt + a_w * (0.5 * dt * dt);
    x.v_tb_w += a_w * dt;
    x.q_wb *= step;
    x.q_wb.renormalize();
    f.propagate(&mut ekf.p, ekf.active_dim);

    let p = &mut ekf.p;
    let q_att = noise.gyro * noise.gyro * dt;
    let q_vel = (noise.accel * noise.accel + noise.target_accel * noise.target_accel) * dt;
    // Where the measured noise of a body axis exceeds the white noise, the
    // excess enters the velocity through the attitude: R diag(excess) Rᵀ.
    let excess = noise
        .accel_measured_b
        .map(|d| (d * d - noise.accel * noise.accel).max(0.0) * dt);
    if excess.iter().any(|&e| e > 0.0) {
        let r_wb = x.q_wb.to_rotation_matrix();
        let r = r_wb.matrix();
        for i in 0..3 {
            for j in 0..3 {
                p[(idx::VEL + i, idx::VEL + j)] +=
                    r[(i, 0)] * r[(j, 0)] * excess[0] + r[(i, 1)] * r[(j, 1)] * excess[1];
            }
        }
    }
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
