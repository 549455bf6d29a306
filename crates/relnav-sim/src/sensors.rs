//! Sensor synthesis: each stream as its measurement model applied to the
//! true state, plus the configured errors.
//!
//! The models here are the ones the estimator inverts (docs/models.md, paper
//! equation numbers in each doc comment), written independently of it so
//! that a simulated flight checks the estimator rather than repeating it.
//! Every stream draws its noise from its own random generator, seeded from
//! the run's seed and the stream's identity: switching one sensor off or
//! changing its rate leaves the noise of every other stream unchanged.

use super::config::{SimConfig, FAULT_FLOW_QUALITY};
use super::trajectory::{Trajectory, TrueState, GRAVITY_W};
use crate::ranging::TwoWayRanging;
use nalgebra::{UnitQuaternion, Vector3};
use rand::{rngs::StdRng, Rng, SeedableRng};
use rand_distr::{Exp1, StandardNormal};

/// The generator behind every noise sample.
///
/// In rand 0.8, `StdRng` is ChaCha12 and `StdRng::from_seed` is
/// `rand_chacha::ChaCha12Rng::from_seed`, so a run is reproducible for a
/// given seed on every platform while rand stays at 0.8; naming
/// `ChaCha12Rng` here once `rand_chacha` becomes a direct dependency would
/// pin it for good without changing a single sample.
pub type SimRng = StdRng;

/// Quality reported with every simulated flow sample. The correlation
/// flow's peak-to-sidelobe ratio is ≥ 40 for a usable sample in the paper's
/// data; simulated flow is always usable.
pub const FLOW_QUALITY: f64 = 100.0;

/// Below this height above ground, m, the flow camera sees no texture in
/// focus and no flow sample is produced (and the model `v / h` diverges).
pub const FLOW_MIN_HEIGHT: f64 = 0.05;

/// Below this cosine of the tilt the rangefinder beam runs almost parallel
/// to the floor and returns nothing: no sample is produced.
pub const RANGEFINDER_MIN_COS_TILT: f64 = 0.1;

/// Identity of a noise stream, mixed into its generator's seed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u64)]
pub enum NoiseStream {
    /// Gyroscope and accelerometer noise and bias walks.
    Imu = 1,
    /// UWB range noise.
    Uwb = 2,
    /// Optical-flow noise.
    Flow = 3,
    /// Rangefinder noise.
    Rangefinder = 4,
    /// Barometer noise and offset walk.
    Baro = 5,
    /// Magnetometer noise.
    Mag = 6,
    /// Time-correlated UWB range errors ([`CorrelatedRangeErrors`]): a
    /// stream of its own, so a rig without them draws the same white noise.
    UwbCorrelated = 8,
    /// Fault draws (UWB dropouts and NLOS, flow dropouts): a stream of its
    /// own, so switching faults on leaves every noise sample unchanged.
    Faults = 7,
    /// Pixel noise of the simulated camera ([`crate::camera`]): far
    /// from the small numbers of the sensors ("CAMERA" in ASCII), so that
    /// no future sensor stream collides with it.
    Camera = 0x4341_4d45_5241,
}

/// The generator of one noise stream of run `seed`: the ChaCha key is the
/// seed followed by the stream identity, so no two (seed, stream) pairs
/// share a sequence.
pub fn noise_rng(seed: u64, stream: NoiseStream) -> SimRng {
    let mut key = [0_u8; 32];
    key[..8].copy_from_slice(&seed.to_le_bytes());
    key[8..16].copy_from_slice(&(stream as u64).to_le_bytes());
    SimRng::from_seed(key)
}

/// One N(0, σ²) sample. σ = 0 gives exactly 0 (the generator still
/// advances, so noise-free and noisy runs stay aligned).
pub(super) fn gaussian(rng: &mut SimRng, sigma: f64) -> f64 {
    sigma * rng.sample::<f64, _>(StandardNormal)
}

/// Three independent N(0, σ²) samples.
pub(super) fn gaussian3(rng: &mut SimRng, sigma: f64) -> Vector3<f64> {
    Vector3::new(
        gaussian(rng, sigma),
        gaussian(rng, sigma),
        gaussian(rng, sigma),
    )
}

/// Sample times `k / rate`, s, of a periodic stream in `[0, duration)`.
/// Computed from the index, not accumulated, so there is no drift.
pub(super) fn sample_times(rate: f64, duration: f64) -> impl Iterator<Item = f64> {
    (0_u32..)
        .map(move |k| f64::from(k) / rate)
        .take_while(move |&t| t < duration)
}

/// `[qw, qx, qy, qz]`: a quaternion written w-first, as the log format does.
pub(super) fn w_first(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}

/// Specific force in the body frame, m/s²:
/// `f_b = R_wbᵀ (a_wb_w − g_w)`, `a_wb_w` the MAV's inertial acceleration.
/// A MAV at rest reads `[0, 0, +9.81]`.
pub fn specific_force_b(state: &TrueState) -> Vector3<f64> {
    state
        .q_wb
        .inverse_transform_vector(&(state.a_wb_w() - GRAVITY_W))
}

/// Geometric UWB range between requester `a_i_b` (m, in `b`) and responder
/// `a_j_t` (m, in `t`), m — paper eq. (7) without the bias:
/// `d_ij = ‖p_tb_w + R_wb a_i_b − R_wt a_j_t‖`.
pub fn uwb_range(state: &TrueState, a_i_b: &Vector3<f64>, a_j_t: &Vector3<f64>) -> f64 {
    (state.p_tb_w + state.q_wb * a_i_b - state.q_wt * a_j_t).norm()
}

/// Height of the MAV body origin above the ground, m: `p_tb_w.z` plus the
/// target frame origin's height `target_height` (m).
pub fn height_above_ground(state: &TrueState, target_height: f64) -> f64 {
    state.p_tb_w.z + target_height
}

/// De-rotated optical flow, 1/s — paper eq. (8):
/// `[fx, fy] = [I₂ 0] R_wbᵀ v / h`, `v` the MAV's velocity over the ground
/// (`v_tb_w` for a static target), `h` the height above ground.
/// `None` below [`FLOW_MIN_HEIGHT`].
pub fn optical_flow(state: &TrueState, target_height: f64) -> Option<[f64; 2]> {
    let height = height_above_ground(state, target_height);
    if height < FLOW_MIN_HEIGHT {
        return None;
    }
    let v_b = state.q_wb.inverse_transform_vector(&state.v_wb_w());
    Some([v_b.x / height, v_b.y / height])
}

/// Laser range along body −z to a flat floor, m — paper eq. (9):
/// `l = h / cos(tilt)`, `cos(tilt)` the zz element of `R_wb`
/// (`qw² − qx² − qy² + qz²`). `None` at or below zero height or when
/// `cos(tilt)` is below [`RANGEFINDER_MIN_COS_TILT`].
pub fn rangefinder_range(state: &TrueState, target_height: f64) -> Option<f64> {
    let height = height_above_ground(state, target_height);
    let cos_tilt = state.q_wb.to_rotation_matrix()[(2, 2)];
    (height > 0.0 && cos_tilt >= RANGEFINDER_MIN_COS_TILT).then(|| height / cos_tilt)
}

/// Magnetic field in the body frame, unit of `m_w` — paper eq. (5):
/// `m_b = R_wbᵀ m_w`.
pub fn magnetic_field_b(state: &TrueState, m_w: &Vector3<f64>) -> Vector3<f64> {
    state.q_wb.inverse_transform_vector(m_w)
}

/// IMU rows `[t, gyro xyz (rad/s), acc xyz (m/s²)]` and the true biases
/// added to each, `[t, b_g xyz (rad/s), b_a xyz (m/s²)]`.
///
/// `gyro = ω_b + b_g + n_g`, `acc = f_b + b_a + n_a`, with white noise of
/// per-sample σ = density · √rate (a density σ_c over a sample interval Δt
/// has variance σ_c²/Δt) and biases walking by `σ_rw √Δt` per sample.
pub(super) fn imu_rows(
    trajectory: &dyn Trajectory,
    config: &SimConfig,
    rng: &mut SimRng,
) -> (Vec<[f64; 7]>, Vec<[f64; 7]>) {
    let rate = config.rates.imu;
    let noise = &config.noise;
    let sample_interval = 1.0 / rate;
    let gyro_sigma = noise.gyro * rate.sqrt();
    let accel_sigma = noise.accel * rate.sqrt();
    let gyro_walk_sigma = noise.gyro_bias_rw * sample_interval.sqrt();
    let accel_walk_sigma = noise.accel_bias_rw * sample_interval.sqrt();
    let mut b_g = Vector3::from(config.systematic.gyro_bias_b);
    let mut b_a = Vector3::from(config.systematic.accel_bias_b);

    let mut imu = Vec::new();
    let mut biases = Vec::new();
    for t in sample_times(rate, config.duration) {
        let state = trajectory.state(t);
        let gyro_b = state.omega_b + b_g + gaussian3(rng, gyro_sigma);
        let acc_b = specific_force_b(&state) + b_a + gaussian3(rng, accel_sigma);
        imu.push([t, gyro_b.x, gyro_b.y, gyro_b.z, acc_b.x, acc_b.y, acc_b.z]);
        biases.push([t, b_g.x, b_g.y, b_g.z, b_a.x, b_a.y, b_a.z]);
        b_g += gaussian3(rng, gyro_walk_sigma);
        b_a += gaussian3(rng, accel_walk_sigma);
    }
    (imu, biases)
}

/// The time-correlated part of the UWB range errors: per antenna pair a
/// first-order Gauss–Markov process `g`, stationary with σ
/// `noise.uwb_range_correlated` and correlation time `τ`; between two
/// ranges of the pair `Δt` apart, `g ← φ g + σ √(1 − φ²) n`, `φ = e^(−Δt/τ)`,
/// n ~ N(0, 1); the first range of a pair draws `g` ~ N(0, σ²).
#[derive(Clone, Debug)]
pub struct CorrelatedRangeErrors {
    sigma: f64,
    tau: f64,
    n_responders: usize,
    last: Vec<Option<(f64, f64)>>,
    rng: SimRng,
}

impl CorrelatedRangeErrors {
    /// The process of run `seed` for `config`'s rig and noise.
    pub fn new(config: &SimConfig, seed: u64) -> Self {
        let n_responders = config.rig.responders_t.len();
        Self {
            sigma: config.noise.uwb_range_correlated,
            tau: config.noise.uwb_range_correlation_time,
            n_responders,
            last: vec![None; config.rig.requesters_b.len() * n_responders],
            rng: noise_rng(seed, NoiseStream::UwbCorrelated),
        }
    }

    /// The error of pair (`requester`, `responder`) at `t` (s, not before
    /// the pair's last one), m; exactly 0 when σ is 0 (nothing is drawn).
    pub fn sample(&mut self, t: f64, requester: usize, responder: usize) -> f64 {
        if self.sigma <= 0.0 {
            return 0.0;
        }
        let pair = requester * self.n_responders + responder;
        let value = match self.last[pair] {
            Some((t_last, g)) => {
                let phi = (-(t - t_last).max(0.0) / self.tau).exp();
                phi * g + gaussian(&mut self.rng, self.sigma * (1.0 - phi * phi).sqrt())
            }
            None => gaussian(&mut self.rng, self.sigma),
        };
        self.last[pair] = Some((t, value));
        value
    }
}

/// One UWB range, m, through the two-way time-of-flight model (6)
/// ([`crate::ranging`]): the exchange over the true antenna distance
/// (eq. (7) without bias) with the pair's bias `Δ_ij` and stamp noise of
/// σ `2 σ_range / c`, then, with `config.sample_faults`, a dropout (`None`) or an
/// NLOS excess; `correlated` (m, [`CorrelatedRangeErrors`]) is added to
/// the range. The noise sample is drawn whatever the faults, so that the
/// noise of a run does not depend on them.
pub(super) fn uwb_measurement(
    state: &TrueState,
    config: &SimConfig,
    requester: usize,
    responder: usize,
    correlated: f64,
    noise_rng: &mut SimRng,
    fault_rng: &mut SimRng,
) -> Option<f64> {
    let rig = &config.rig;
    let a_i_b = Vector3::from(rig.requesters_b[requester]);
    let a_j_t = Vector3::from(rig.responders_t[responder]);
    let stamp_noise = gaussian(
        noise_rng,
        TwoWayRanging::stamp_sigma(config.noise.uwb_range),
    );
    let exchange = config.ranging.exchange(
        requester,
        responder,
        uwb_range(state, &a_i_b, &a_j_t),
        config.range_bias(requester, responder),
        stamp_noise,
    );
    let mut range = config.ranging.range(&exchange) + correlated;
    let faults = &config.sample_faults;
    if faults.uwb_dropout > 0.0 && fault_rng.gen_bool(faults.uwb_dropout) {
        return None;
    }
    if faults.uwb_nlos > 0.0 && fault_rng.gen_bool(faults.uwb_nlos) {
        range += faults.uwb_nlos_excess * fault_rng.sample::<f64, _>(Exp1);
    }
    Some(range)
}

/// UWB rows `[t, requester, responder, range (m)]` on the configured
/// schedule, each from [`uwb_measurement`]: without drift or faults,
/// `range = d_ij + Δ_ij + n`, n ~ N(0, σ²). The pairs of one step share its
/// timestamp (simultaneous ranging on separate channels).
pub(super) fn uwb_rows(
    trajectory: &dyn Trajectory,
    config: &SimConfig,
    rng: &mut SimRng,
    fault_rng: &mut SimRng,
    correlated: &mut CorrelatedRangeErrors,
) -> Vec<[f64; 4]> {
    let schedule = &config.uwb_schedule;
    let mut rows = Vec::new();
    for cycle in 0_u32.. {
        let cycle_start = f64::from(cycle) * schedule.cycle;
        for step in &schedule.steps {
            let t = cycle_start + step.offset;
            if t >= config.duration {
                // Offsets are sorted: every later step is later still.
                return rows;
            }
            let state = trajectory.state(t);
            for &[requester, responder] in &step.pairs {
                let slow = correlated.sample(t, requester, responder);
                if let Some(range) =
                    uwb_measurement(&state, config, requester, responder, slow, rng, fault_rng)
                {
                    rows.push([t, requester as f64, responder as f64, range]);
                }
            }
        }
    }
    rows
}

/// One flow sample `[flow_x, flow_y (1/s), quality]`: `flow_scale ·` eq. (8)
/// plus N(0, σ²) per axis, quality [`FLOW_QUALITY`]; with
/// `faults.flow_dropout`, sometimes garbage (N(0, 1) 1/s) with quality
/// [`FAULT_FLOW_QUALITY`]. `None` below [`FLOW_MIN_HEIGHT`].
pub(super) fn flow_measurement(
    state: &TrueState,
    config: &SimConfig,
    rng: &mut SimRng,
    fault_rng: &mut SimRng,
) -> Option<[f64; 3]> {
    let [flow_x, flow_y] = optical_flow(state, config.rig.target_height)?;
    let (scale, sigma) = (config.systematic.flow_scale, config.noise.flow);
    let measured = [
        scale * flow_x + gaussian(rng, sigma),
        scale * flow_y + gaussian(rng, sigma),
        FLOW_QUALITY,
    ];
    let dropout = config.sample_faults.flow_dropout;
    if dropout > 0.0 && fault_rng.gen_bool(dropout) {
        return Some([
            gaussian(fault_rng, 1.0),
            gaussian(fault_rng, 1.0),
            FAULT_FLOW_QUALITY,
        ]);
    }
    Some(measured)
}

/// Flow rows `[t, flow_x, flow_y (1/s), quality]` from [`flow_measurement`].
pub(super) fn flow_rows(
    trajectory: &dyn Trajectory,
    config: &SimConfig,
    rng: &mut SimRng,
    fault_rng: &mut SimRng,
) -> Vec<[f64; 4]> {
    sample_times(config.rates.flow, config.duration)
        .filter_map(|t| {
            let [flow_x, flow_y, quality] =
                flow_measurement(&trajectory.state(t), config, rng, fault_rng)?;
            Some([t, flow_x, flow_y, quality])
        })
        .collect()
}

/// Rangefinder rows `[t, range (m)]`: eq. (9) plus N(0, σ²).
pub(super) fn rangefinder_rows(
    trajectory: &dyn Trajectory,
    config: &SimConfig,
    rng: &mut SimRng,
) -> Vec<[f64; 2]> {
    sample_times(config.rates.rangefinder, config.duration)
        .filter_map(|t| {
            let range = rangefinder_range(&trajectory.state(t), config.rig.target_height)?;
            Some([t, range + gaussian(rng, config.noise.rangefinder)])
        })
        .collect()
}

/// Barometer rows `[t, altitude (m)]` — paper eq. (10): `b = h + b0 + n`,
/// the offset `b0` starting at `baro_offset` and walking by
/// `σ_rw √Δt` per sample.
pub(super) fn baro_rows(
    trajectory: &dyn Trajectory,
    config: &SimConfig,
    rng: &mut SimRng,
) -> Vec<[f64; 2]> {
    let rate = config.rates.baro;
    let walk_sigma = config.noise.baro_offset_rw * rate.recip().sqrt();
    let mut offset = config.systematic.baro_offset;
    sample_times(rate, config.duration)
        .map(|t| {
            let height = height_above_ground(&trajectory.state(t), config.rig.target_height);
            let row = [t, height + offset + gaussian(rng, config.noise.baro)];
            offset += gaussian(rng, walk_sigma);
            row
        })
        .collect()
}

/// Magnetometer rows `[t, mag xyz]`: eq. (5) plus N(0, σ²) per axis.
pub(super) fn mag_rows(
    trajectory: &dyn Trajectory,
    config: &SimConfig,
    rng: &mut SimRng,
) -> Vec<[f64; 4]> {
    let m_w = Vector3::from(config.rig.mag_field_w);
    sample_times(config.rates.mag, config.duration)
        .map(|t| {
            let m_b =
                magnetic_field_b(&trajectory.state(t), &m_w) + gaussian3(rng, config.noise.mag);
            [t, m_b.x, m_b.y, m_b.z]
        })
        .collect()
}

/// Target attitude rows `[t, qw, qx, qy, qz]` of `q_wt`, w-first, exact (the
/// target's own AHRS error is not modelled) but late: the message received
/// at `t` was measured at `t − target_latency` (clamped at 0).
pub(super) fn target_rows(trajectory: &dyn Trajectory, config: &SimConfig) -> Vec<[f64; 5]> {
    sample_times(config.rates.target, config.duration)
        .map(|t| {
            let measured_at = (t - config.target_latency).max(0.0);
            let [qw, qx, qy, qz] = w_first(&trajectory.state(measured_at).q_wt);
            [t, qw, qx, qy, qz]
        })
        .collect()
}

/// Truth rows `[t, p_tb_w xyz (m), v_tb_w xyz (m/s), q_wb w-first]`, exact.
pub(super) fn truth_rows(trajectory: &dyn Trajectory, config: &SimConfig) -> Vec<[f64; 11]> {
    sample_times(config.rates.truth, config.duration)
        .map(|t| {
            let state = trajectory.state(t);
            let (p, v) = (state.p_tb_w, state.v_tb_w);
            let [qw, qx, qy, qz] = w_first(&state.q_wb);
            [t, p.x, p.y, p.z, v.x, v.y, v.z, qw, qx, qy, qz]
        })
        .collect()
}
