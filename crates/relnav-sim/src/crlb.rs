//! The posterior Cramér–Rao lower bound (PCRLB) of a simulated flight: how
//! well *any* unbiased estimator could know `p_tb_w`, given the sensors,
//! their noise and the trajectory actually flown.
//!
//! Tichavský, Muravchik, Nehorai, "Posterior Cramér–Rao bounds for
//! discrete-time nonlinear filtering", IEEE TSP 46(5), 1998, eq. (21): the
//! Fisher information `J_k` of the state follows
//!
//! `J_{k+1} = D22 − D21 (J_k + D11)⁻¹ D12`,
//!
//! and for a process `x_{k+1} = f(x_k) + w_k`, `w_k ~ N(0, Q_k)`, with
//! measurements `z = h(x) + v`, `v ~ N(0, R)`, the blocks are (their
//! eq. (34)–(36)) `D11 = E[Fᵀ Q⁻¹ F]`, `D12 = D21ᵀ = −E[Fᵀ] Q⁻¹`,
//! `D22 = Q⁻¹ + E[Hᵀ R⁻¹ H]`, `F = ∂f/∂x` and `H = ∂h/∂x` at the true
//! state. Evaluated along one true trajectory (the expectation taken at the
//! trajectory flown, as is usual for a given flight) the matrix-inversion
//! lemma turns the recursion into
//!
//! `J_{k+1} = (Q + F J_k⁻¹ Fᵀ)⁻¹ + Hᵀ R⁻¹ H`,
//!
//! i.e. `P = J⁻¹` obeys the Kalman Riccati recursion with the Jacobians at
//! the *true* states instead of the estimates. That covariance form is what
//! [`position_variance`] runs, because it also holds when `Q` is singular
//! (the position has no process noise of its own, so the D-form's `Q⁻¹`
//! does not exist); [`information_step`] is the literal D-form, and the
//! tests check that the two agree.
//!
//! The model is the engine's own error-state model ([`relnav::models`]:
//! strapdown IMU propagation, eqs. (2)–(4); UWB (7), flow (8), rangefinder
//! (9), barometer (10), magnetometer (5)), with every Jacobian checked
//! against finite differences in `tests/jacobians.rs`, and with the noise
//! of the configuration given — for a simulated flight the simulation's own
//! ([`BoundModel::new`]). Measurements enter at the times and antenna pairs of
//! the log's rows; their values are never read. The prior `J_0⁻¹` is the
//! engine's start covariance (`initial.*`); the barometer's unknown offset
//! carries no prior (its first reading defines it, as in the engine).
//!
//! What the bound does *not* know, and the estimator suffers from in a
//! simulation: the start-up (multilateration), the 30 ms latency of the
//! target's attitude messages, sub-millimetre clock-drift range biases,
//! closed-loop motion and linearisation at the estimate. A moving target of
//! the paper's scenarios is driven with white horizontal acceleration
//! ([`crate::TargetMotion::random_accel`]); [`TargetPrior::GroundVehicle`]
//! with that density is the bound of that very process, and
//! [`TargetPrior::KnownPath`] the (unreachable) bound of an estimator told
//! the target's velocity.

use nalgebra::{DMatrix, Matrix3, SMatrix, UnitQuaternion, Vector3};

use crate::{specific_force_b, Trajectory, TrueState};
use relnav::config::{Config, MotionModel};
use relnav::event::{Event, Measurement};
use relnav::filter::Ekf;
use relnav::math::{log_so3, yaw_rotation};
use relnav::models::imu::{self, ImuNoise, RandomWalks};
use relnav::models::optical_flow::{self, FlowParams};
use relnav::models::rangefinder::{self, RangefinderParams};
use relnav::models::uwb_range::{self, PairGeometry};
use relnav::models::{barometer, magnetometer};
use relnav::state::{idx, ErrCov, ErrJac, NominalState};

/// Why a bound cannot be computed.
#[derive(Clone, Debug, PartialEq)]
pub struct BoundError(pub String);

impl std::fmt::Display for BoundError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for BoundError {}

/// What the bound assumes about the target's motion, which the simulation
/// makes deterministic but no estimator on the MAV knows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TargetPrior {
    /// The target does not move (its frame is `w`): no target velocity
    /// state, no target acceleration. Exactly the simulation.
    Static,
    /// The target drives at an unknown constant velocity: a velocity state
    /// `v_wt_w` with the engine's prior (`initial.target_velocity_sigma`)
    /// and no process noise. Exactly the simulation of
    /// [`ConstantVelocityTarget`].
    ConstantVelocity,
    /// The target's path is known (a genie tells the estimator its
    /// velocity at every instant): no target state, no target noise. Any
    /// estimator that does not know the path does at best as well, so this
    /// is a lower bound for every target motion — the loosest of the three
    /// for a moving target, and exact for a static one.
    KnownPath,
    /// A ground vehicle on the flat floor whose horizontal acceleration
    /// `a_t` is white noise of density `accel` (m/s²/√Hz): exactly the
    /// simulation of a target with [`crate::TargetMotion::random_accel`]
    /// `= accel`, the density its estimator is configured with
    /// (`noise.target_accel`). It drives the target's velocity by `+a_t`
    /// and the relative velocity by `−a_t` (one process, fully
    /// correlated); vertically the target does not move.
    GroundVehicle {
        /// Density of the horizontal target acceleration, m/s²/√Hz.
        accel: f64,
    },
}

/// The model of a bound: the engine's configuration for the sensors' noise,
/// rates and validity limits, and the target's motion.
#[derive(Clone, Debug, PartialEq)]
pub struct BoundModel {
    /// Noise and settings; its `noise.target_accel`,
    /// `noise.target_velocity_rw` and `filter.estimate_*` are not used.
    pub config: Config,
    /// The target's motion.
    pub target: TargetPrior,
}

impl BoundModel {
    /// The bound's model for a simulated flight whose estimator runs with
    /// `estimator` (for a simulation, [`crate::synthetic::estimator_config`]:
    /// its noise is the simulation's). The estimator keeps a little target
    /// acceleration noise even for a static target
    /// (`synthetic::STATIC_TARGET_ACCEL`) so as never to become
    /// over-certain, and models a moving target's acceleration as
    /// uncorrelated noises on both velocities; the bound takes the truth's
    /// motion as `target` says.
    pub fn new(estimator: &Config, target: TargetPrior) -> Self {
        Self {
            config: estimator.clone(),
            target,
        }
    }
}

/// The nominal state of a true state (biases zero: the IMU input handed to
/// the transition is the true rate and specific force, so only `ω − b_g`
/// and `f − b_a` matter, and those are exact). The target's velocity is the
/// true one even when it is not a state: the flow's Jacobian depends on the
/// velocity over the ground.
fn nominal_of(state: &TrueState) -> NominalState {
    NominalState {
        q_wb: state.q_wb,
        v_tb_w: state.v_tb_w,
        p_tb_w: state.p_tb_w,
        v_wt_w: state.v_wt_w,
        ..NominalState::default()
    }
}

/// The engine's start covariance `J_0⁻¹` (`config.initial`).
fn prior(config: &Config, target_velocity: bool) -> ErrCov {
    let s = &config.initial;
    let mut p = ErrCov::zeros();
    let mut set = |i: usize, sigma: f64| p[(i, i)] = sigma * sigma;
    set(idx::ATT, s.attitude_sigma);
    set(idx::ATT + 1, s.attitude_sigma);
    set(idx::ATT + 2, s.yaw_sigma);
    for k in 0..3 {
        set(idx::VEL + k, s.velocity_sigma);
        set(idx::POS + k, s.position_sigma);
        set(idx::GYRO_BIAS + k, s.gyro_bias_sigma);
        set(idx::ACCEL_BIAS + k, s.accel_bias_sigma);
        if target_velocity && k < 2 {
            // The target drives on the floor: its vertical velocity is 0.
            set(idx::TARGET_VEL + k, s.target_velocity_sigma);
        }
    }
    p
}

/// Covariance-only measurement update `P ← P − P Hᵀ (H P Hᵀ + R)⁻¹ H P`
/// (the engine's Joseph-form update with a zero innovation and no gate).
fn inform<const M: usize>(ekf: &mut Ekf, h: &ErrJac<M>, r: &SMatrix<f64, M, M>) {
    let zero = SMatrix::<f64, M, 1>::zeros();
    let _ = ekf.update(&zero, h, r, f64::INFINITY);
}

/// The bound's position variance (m², per axis of `p_tb_w`) at each of
/// `sample_times` (s, non-decreasing): `diag(J⁻¹)` of the position after
/// every event at or before that time.
///
/// `events` are the log's measurements in time order (their values are not
/// read, only their time, kind and antenna pair); `truth` gives the true
/// state at any time; `model` the noise, settings and target motion.
/// Samples before the first IMU sample are NaN.
///
/// # Errors
/// A kinematic motion model (the bound needs the IMU-driven process), or an
/// event naming an antenna the rig does not have.
pub fn position_variance(
    model: &BoundModel,
    events: &[Event],
    truth: &dyn Trajectory,
    sample_times: &[f64],
) -> Result<Vec<[f64; 3]>, BoundError> {
    let target = model.target;
    let model = &model.config;
    if model.motion_model != MotionModel::Inertial {
        return Err(BoundError(
            "the bound needs the inertial motion model (an IMU stream)".into(),
        ));
    }
    let n = &model.noise;
    let f = &model.filter;
    let target_velocity = !matches!(target, TargetPrior::Static | TargetPrior::KnownPath);
    let target_accel = match target {
        TargetPrior::GroundVehicle { accel } => accel,
        _ => 0.0,
    };
    let imu_noise = ImuNoise {
        gyro: n.gyro,
        accel: n.accel,
        accel_measured_b: [0.0; 2],
        gyro_bias_rw: n.gyro_bias_rw,
        accel_bias_rw: n.accel_bias_rw,
        target_accel: 0.0,
    };
    let mut walks = RandomWalks::default();
    let flow_params = FlowParams {
        target_height: model.target_height,
        scale: model.flow_scale,
        min_height: f.flow_min_height,
    };
    let rangefinder_params = RangefinderParams {
        target_height: model.target_height,
        max_tilt: f.rangefinder_max_tilt,
    };
    let m_w = Vector3::from(model.mag_field_w).normalize();
    let r1 = |sigma: f64| SMatrix::<f64, 1, 1>::new(sigma * sigma);

    let mut ekf = Ekf::new(NominalState::default(), prior(model, target_velocity));
    ekf.active_dim = if target_velocity {
        idx::TARGET_VEL + 3
    } else {
        idx::BARO_OFFSET + 1
    };
    // (time of the state, IMU input held since the last sample)
    let mut t_state: Option<f64> = None;
    let mut imu_input: Option<(Vector3<f64>, Vector3<f64>)> = None;
    let mut baro_started = false;

    let mut out = Vec::with_capacity(sample_times.len());
    let mut next_sample = 0;
    let record = |out: &mut Vec<[f64; 3]>, ekf: &Ekf, started: bool| {
        if started {
            let p = &ekf.p;
            let (i, j, k) = (idx::POS, idx::POS + 1, idx::POS + 2);
            out.push([p[(i, i)], p[(j, j)], p[(k, k)]]);
        } else {
            out.push([f64::NAN; 3]);
        }
    };

    for event in events {
        let t = event.t;
        while next_sample < sample_times.len() && sample_times[next_sample] < t {
            record(&mut out, &ekf, t_state.is_some());
            next_sample += 1;
        }
        // Predict to t along the truth, the last IMU sample held (as the
        // engine does).
        if let (Some(from), Some((gyro_b, accel_b))) = (t_state, imu_input) {
            if t > from {
                ekf.x = nominal_of(&truth.state(from));
                imu::propagate(&mut ekf, &gyro_b, &accel_b, t - from, &imu_noise, &walks);
                if target_accel > 0.0 {
                    add_target_acceleration(&mut ekf.p, target_accel, t - from);
                }
            }
        }
        if t_state.is_some() {
            t_state = Some(t_state.map_or(t, |from| from.max(t)));
        }
        let state = truth.state(t);
        ekf.x = nominal_of(&state);
        match event.measurement {
            Measurement::Imu { .. } => {
                imu_input = Some((state.omega_b, specific_force_b(&state)));
                t_state.get_or_insert(t);
            }
            _ if t_state.is_none() => {}
            Measurement::Uwb {
                requester,
                responder,
                ..
            } => {
                let (Some(a_i_b), Some(a_j_t)) = (
                    model.requesters_b.get(requester),
                    model.responders_t.get(responder),
                ) else {
                    return Err(BoundError(format!(
                        "uwb pair [{requester}, {responder}] is not in the rig"
                    )));
                };
                let pair = PairGeometry {
                    a_i_b: Vector3::from(*a_i_b),
                    a_j_t: Vector3::from(*a_j_t),
                    q_wt: state.q_wt,
                    offset: 0.0,
                    bias_slot: None,
                };
                if let Some((_, h)) = uwb_range::innovation(&ekf.x, &pair, 1.0) {
                    inform(&mut ekf, &h, &r1(n.uwb_range));
                }
            }
            Measurement::Flow { .. } => {
                if let Some((_, h)) = optical_flow::innovation(&ekf.x, &flow_params, [0.0; 2]) {
                    inform(
                        &mut ekf,
                        &h,
                        &(SMatrix::<f64, 2, 2>::identity() * n.flow.powi(2)),
                    );
                }
            }
            Measurement::Rangefinder { .. } => {
                if let Some((_, h)) = rangefinder::innovation(&ekf.x, &rangefinder_params, 1.0) {
                    inform(&mut ekf, &h, &r1(n.rangefinder));
                }
            }
            Measurement::Baro { .. } => {
                if baro_started {
                    let (_, h) = barometer::innovation(&ekf.x, 0.0);
                    inform(&mut ekf, &h, &r1(n.baro));
                } else {
                    // No prior on the offset: the first reading defines it,
                    // δb0 = v − δz, and tells nothing about the height.
                    baro_started = true;
                    walks.baro_offset = n.baro_offset_rw;
                    let p = &mut ekf.p;
                    let z = idx::POS + 2;
                    let b = idx::BARO_OFFSET;
                    for c in 0..idx::BARO_OFFSET {
                        let value = -p[(z, c)];
                        p[(b, c)] = value;
                        p[(c, b)] = value;
                    }
                    p[(b, b)] = p[(z, z)] + n.baro * n.baro;
                }
            }
            Measurement::Mag { .. } => {
                let predicted = magnetometer::predict(&ekf.x, &m_w);
                if let Some((_, h)) = magnetometer::innovation(&ekf.x, &m_w, &predicted) {
                    let r = Matrix3::identity() * (n.mag * n.mag);
                    inform(&mut ekf, &h, &r);
                }
            }
            Measurement::Tdoa {
                requester,
                responder_a,
                responder_b,
                ..
            } => {
                let (Some(a_i_b), Some(a_a_t), Some(a_b_t)) = (
                    model.requesters_b.get(requester),
                    model.responders_t.get(responder_a),
                    model.responders_t.get(responder_b),
                ) else {
                    return Err(BoundError(format!(
                        "tdoa [{requester}, {responder_a}, {responder_b}] is not in the rig"
                    )));
                };
                let geometry = relnav::models::tdoa::TdoaGeometry {
                    a_i_b: Vector3::from(*a_i_b),
                    a_a_t: Vector3::from(*a_a_t),
                    a_b_t: Vector3::from(*a_b_t),
                    q_wt: state.q_wt,
                    offset: 0.0,
                    bias_slots: None,
                    anchor_slots: None,
                };
                if let Some((_, h)) = relnav::models::tdoa::innovation(&ekf.x, &geometry, 0.0) {
                    inform(&mut ekf, &h, &r1(n.tdoa));
                }
            }
            // The target's attitude is known to the bound (it is the truth's).
            Measurement::Target { .. } | Measurement::Attitude { .. } => {}
        }
    }
    while next_sample < sample_times.len() {
        record(&mut out, &ekf, t_state.is_some());
        next_sample += 1;
    }
    Ok(out)
}

/// Process noise of a ground vehicle's horizontal acceleration `a_t`
/// (density `accel`, m/s²/√Hz) over `dt` s: `v_wt += a_t dt`,
/// `v_tb −= a_t dt`, so `Q = accel² dt [[I, −I], [−I, I]]` on the
/// horizontal components of (`v_tb_w`, `v_wt_w`).
fn add_target_acceleration(p: &mut ErrCov, accel: f64, dt: f64) {
    let q = accel * accel * dt;
    for k in 0..2 {
        let (v, t) = (idx::VEL + k, idx::TARGET_VEL + k);
        p[(v, v)] += q;
        p[(t, t)] += q;
        p[(v, t)] -= q;
        p[(t, v)] -= q;
    }
}

/// The bound on the RMSE per axis over a window: `sqrt(mean_k P_k)` over the
/// samples with time in `[from, to]` (m). The mean squared error of any
/// unbiased estimator at each sample is at least `P_k`, so its RMSE over the
/// window is at least this. `None` when no sample falls in the window.
pub fn window_bound(times: &[f64], variances: &[[f64; 3]], from: f64, to: f64) -> Option<[f64; 3]> {
    let mut sum = [0.0; 3];
    let mut count = 0usize;
    for (t, var) in times.iter().zip(variances) {
        if *t < from || *t > to || var.iter().any(|v| !v.is_finite()) {
            continue;
        }
        for (s, v) in sum.iter_mut().zip(var) {
            *s += v;
        }
        count += 1;
    }
    (count > 0).then(|| sum.map(|s| (s / count as f64).sqrt()))
}

/// One step of Tichavský et al.'s recursion, eq. (21), literally:
/// `J⁺ = D22 − D21 (J + D11)⁻¹ D12` with `D11 = Fᵀ Q⁻¹ F`,
/// `D12 = −Fᵀ Q⁻¹`, `D22 = Q⁻¹ + Hᵀ R⁻¹ H` (additive Gaussian noise,
/// Jacobians at the true state). Dense; for checking [`riccati_step`] and
/// for small models. `None` when `Q`, `R` or `J + D11` is singular.
pub fn information_step(
    j: &DMatrix<f64>,
    f: &DMatrix<f64>,
    q: &DMatrix<f64>,
    h: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Option<DMatrix<f64>> {
    let q_inv = q.clone().try_inverse()?;
    let r_inv = r.clone().try_inverse()?;
    let d11 = f.transpose() * &q_inv * f;
    let d12 = -(f.transpose() * &q_inv);
    let d21 = d12.transpose();
    let d22 = &q_inv + h.transpose() * r_inv * h;
    let inner = (j + d11).try_inverse()?;
    Some(d22 - d21 * inner * d12)
}

/// The same step in covariance form, `P⁺ = ((F P Fᵀ + Q)⁻¹ + Hᵀ R⁻¹ H)⁻¹`
/// written as the Kalman update of the predicted covariance (no inverse of
/// `Q` needed). `P = J⁻¹`.
pub fn riccati_step(
    p: &DMatrix<f64>,
    f: &DMatrix<f64>,
    q: &DMatrix<f64>,
    h: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Option<DMatrix<f64>> {
    let predicted = f * p * f.transpose() + q;
    let s = h * &predicted * h.transpose() + r;
    let gain = &predicted * h.transpose() * s.try_inverse()?;
    Some(&predicted - gain * h * &predicted)
}

/// A trajectory sampled at discrete times (the `truth.csv` rows of a flight,
/// and the target's path), interpolated for the bound: positions and
/// velocities linearly, attitudes by slerp; the accelerations and body rates
/// the IMU sees come from central differences of the samples.
#[derive(Clone, Debug)]
pub struct SampledTrajectory {
    t: Vec<f64>,
    p_tb_w: Vec<Vector3<f64>>,
    v_tb_w: Vec<Vector3<f64>>,
    a_tb_w: Vec<Vector3<f64>>,
    q_wb: Vec<UnitQuaternion<f64>>,
    omega_b: Vec<Vector3<f64>>,
    target: Option<SampledTarget>,
}

#[derive(Clone, Debug)]
struct SampledTarget {
    t: Vec<f64>,
    yaw: Vec<f64>,
    v_wt_w: Vec<Vector3<f64>>,
    a_wt_w: Vec<Vector3<f64>>,
}

/// Central differences of `values` at `t` (one-sided at the ends).
fn differences<V>(
    t: &[f64],
    values: &[V],
    delta: impl Fn(&V, &V) -> Vector3<f64>,
) -> Vec<Vector3<f64>> {
    let n = t.len();
    (0..n)
        .map(|k| {
            let (a, b) = (k.saturating_sub(1), (k + 1).min(n - 1));
            let span = t[b] - t[a];
            if span > 0.0 {
                delta(&values[a], &values[b]) / span
            } else {
                Vector3::zeros()
            }
        })
        .collect()
}

/// Index `k` and weight `w` of `t` between samples `k` and `k + 1`.
fn bracket(times: &[f64], t: f64) -> (usize, f64) {
    let n = times.len();
    if n < 2 || t <= times[0] {
        return (0, 0.0);
    }
    if t >= times[n - 1] {
        return (n - 2, 1.0);
    }
    let k = times.partition_point(|&s| s <= t) - 1;
    let span = times[k + 1] - times[k];
    (
        k,
        if span > 0.0 {
            (t - times[k]) / span
        } else {
            0.0
        },
    )
}

fn lerp(a: &Vector3<f64>, b: &Vector3<f64>, w: f64) -> Vector3<f64> {
    a + (b - a) * w
}

impl SampledTrajectory {
    /// From truth rows `t, p_tb_w (m), v_tb_w (m/s), q_wb (w-first)` and,
    /// for a moving target, its path `t, p_wt_w (m), yaw (rad)` (the
    /// target's attitude is a rotation about `w`'s z; without a path the
    /// target is static and its frame is `w`).
    ///
    /// # Errors
    /// Fewer than two truth rows, or times that do not increase.
    pub fn new(truth: &[[f64; 11]], target_path: Option<&[[f64; 5]]>) -> Result<Self, BoundError> {
        let increasing = |t: &[f64]| t.len() >= 2 && t.windows(2).all(|w| w[1] > w[0]);
        let t: Vec<f64> = truth.iter().map(|r| r[0]).collect();
        if !increasing(&t) {
            return Err(BoundError(
                "truth: needs at least two rows with increasing time".into(),
            ));
        }
        let p_tb_w: Vec<_> = truth
            .iter()
            .map(|r| Vector3::new(r[1], r[2], r[3]))
            .collect();
        let v_tb_w: Vec<_> = truth
            .iter()
            .map(|r| Vector3::new(r[4], r[5], r[6]))
            .collect();
        let q_wb: Vec<_> = truth
            .iter()
            .map(|r| {
                UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(r[7], r[8], r[9], r[10]))
            })
            .collect();
        let a_tb_w = differences(&t, &v_tb_w, |a, b| b - a);
        let omega_b = differences(&t, &q_wb, |a, b| log_so3(&(a.inverse() * b)));
        let target = match target_path {
            None => None,
            Some(path) => {
                let tt: Vec<f64> = path.iter().map(|r| r[0]).collect();
                if !increasing(&tt) {
                    return Err(BoundError(
                        "target_path: needs at least two rows with increasing time".into(),
                    ));
                }
                let p_wt: Vec<_> = path
                    .iter()
                    .map(|r| Vector3::new(r[1], r[2], r[3]))
                    .collect();
                // Unwrapped yaw, so that interpolation never jumps by 2π.
                let mut yaw: Vec<f64> = Vec::with_capacity(path.len());
                for r in path {
                    let raw = r[4];
                    let value = match yaw.last() {
                        Some(&last) => {
                            last + (raw - last + std::f64::consts::PI)
                                .rem_euclid(std::f64::consts::TAU)
                                - std::f64::consts::PI
                        }
                        None => raw,
                    };
                    yaw.push(value);
                }
                let v_wt_w = differences(&tt, &p_wt, |a, b| b - a);
                let a_wt_w = differences(&tt, &v_wt_w, |a, b| b - a);
                Some(SampledTarget {
                    t: tt,
                    yaw,
                    v_wt_w,
                    a_wt_w,
                })
            }
        };
        Ok(Self {
            t,
            p_tb_w,
            v_tb_w,
            a_tb_w,
            q_wb,
            omega_b,
            target,
        })
    }
}

impl Trajectory for SampledTrajectory {
    fn state(&self, t: f64) -> TrueState {
        let (k, w) = bracket(&self.t, t);
        let k1 = (k + 1).min(self.t.len() - 1);
        let (q_wt, v_wt_w, a_wt_w) = match &self.target {
            None => (
                UnitQuaternion::identity(),
                Vector3::zeros(),
                Vector3::zeros(),
            ),
            Some(target) => {
                let (j, u) = bracket(&target.t, t);
                let j1 = (j + 1).min(target.t.len() - 1);
                let yaw = target.yaw[j] + (target.yaw[j1] - target.yaw[j]) * u;
                (
                    yaw_rotation(yaw),
                    lerp(&target.v_wt_w[j], &target.v_wt_w[j1], u),
                    lerp(&target.a_wt_w[j], &target.a_wt_w[j1], u),
                )
            }
        };
        TrueState {
            p_tb_w: lerp(&self.p_tb_w[k], &self.p_tb_w[k1], w),
            v_tb_w: lerp(&self.v_tb_w[k], &self.v_tb_w[k1], w),
            a_tb_w: lerp(&self.a_tb_w[k], &self.a_tb_w[k1], w),
            q_wb: self.q_wb[k].slerp(&self.q_wb[k1], w),
            omega_b: lerp(&self.omega_b[k], &self.omega_b[k1], w),
            q_wt,
            v_wt_w,
            a_wt_w,
        }
    }
}

/// A relative trajectory flown around a target that drives in a straight
/// line at constant velocity `v_wt_w` (m/s, in `w`) without turning: every
/// relative quantity is `inner`'s, the target's velocity is added to what
/// the flow sees, and since the target does not accelerate the IMU sees
/// exactly `inner`'s motion. A moving target for open-loop rig studies.
#[derive(Clone, Debug)]
pub struct ConstantVelocityTarget<T> {
    /// The MAV's motion relative to the target.
    pub inner: T,
    /// The target's velocity over the ground, in `w`, m/s.
    pub v_wt_w: Vector3<f64>,
}

impl<T> ConstantVelocityTarget<T> {
    /// `inner` flown around a target driving at `v_wt_w` (m/s, in `w`).
    pub fn new(inner: T, v_wt_w: [f64; 3]) -> Self {
        Self {
            inner,
            v_wt_w: Vector3::from(v_wt_w),
        }
    }
}

impl<T: Trajectory> Trajectory for ConstantVelocityTarget<T> {
    fn state(&self, t: f64) -> TrueState {
        TrueState {
            v_wt_w: self.v_wt_w,
            ..self.inner.state(t)
        }
    }
}
