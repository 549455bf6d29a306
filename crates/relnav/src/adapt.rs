//! Online estimation of the measurement noise, and the report of what the
//! engine learned in a run.
//!
//! Each sensor's noise covariance is `λ R₀`, `R₀` the configured (or
//! default) noise and `λ` a scale estimated from the sensor's own accepted
//! innovations. The estimate is the expectation–maximisation step of the
//! variational-Bayes noise filter (Särkkä and Nummenmaa 2009) taken on the
//! prior innovation: for an innovation `ν = H δx + v` with `δx ~ N(0, P)`
//! and `v ~ N(0, r)`, `r = λ R₀`, `S = H P Hᵀ + r`,
//!
//! ```text
//! E[v vᵀ | ν] = r − r S⁻¹ r + r S⁻¹ ν νᵀ S⁻¹ r,
//! e = tr(R₀⁻¹ E[v vᵀ | ν]) / m,
//! ```
//!
//! and `λ = (n₀ + Σ ρᵏ e_k) / (n₀ + Σ ρᵏ)`: an inverse-gamma posterior mean
//! whose prior has mean 1 (the configured noise) and weight `n₀`
//! ([`NOISE_PRIOR_WEIGHT`]), with the evidence forgotten over
//! [`NOISE_MEMORY`] measurements, bounded by [`NOISE_SCALE_FLOOR`] and
//! [`NOISE_SCALE_CEILING`]. Since it conditions on the prior innovation,
//! whose covariance `S` holds every consider state (the time-correlated
//! range errors, held range biases) once, the part of the innovation those
//! explain is not taken for measurement noise: at `E[ν νᵀ] = S` the step
//! returns `λ` unchanged whatever the share of `S` that is `r`.
//!
//! Only fused innovations count (a gated one is an outlier, not noise), each
//! capped at [`NIS_CAP`] per degree of freedom (a tail the robust loss
//! down-weights must not inflate the noise of every other measurement), and
//! none while the estimate is settling after a start or is ambiguous.

use nalgebra::{SMatrix, SVector};
#[cfg(not(feature = "std"))]
use num_traits::Float;

use crate::event::Sensor;
use crate::filter::{Ekf, Held, Outcome, RobustLoss};
use crate::state::{ErrCov, ErrJac, ERR_DIM, MAX_BIAS_PAIRS};

/// Weight of the configured noise as the prior of its scale, in
/// measurements: an honest configured value moves little, a wrong one is
/// outweighed after a few hundred measurements.
pub const NOISE_PRIOR_WEIGHT: f64 = 100.0;
/// The scale's evidence is forgotten over this many measurements (an
/// exponential window): long enough to average, short enough to follow a
/// change of conditions within a minute of ranging.
pub const NOISE_MEMORY: f64 = 3000.0;
/// Smallest noise scale (of the variance) of the two-way ranges: the σ at
/// least a quarter of the configured one.
pub const NOISE_SCALE_FLOOR: f64 = 1.0 / 16.0;

/// The smallest scale of `sensor`'s noise: [`NOISE_SCALE_FLOOR`] for the
/// two-way ranges (unless `correlated`), 1 for every other sensor. Their errors are dominated by
/// offsets that drift slowly (an AHRS's attitude bias, the surface under a
/// rangefinder, the barometer's weather, the time differences' position-
/// dependent errors, for which `noise.tdoa` is deliberately widened): the
/// scatter of their innovations is smaller than their error, and a scale
/// learned down from it made the filter over-confident on the paper's
/// recorded flights (AHRS σ learned ×0.4, NEES 4.7 → 6.0). A noise that
/// is too small shows in the innovations and is raised for every sensor.
/// With a time-correlated range error model (`correlated`: Gauss–Markov
/// consider states) the ranges' noise is not lowered either: the
/// innovation's variance is the white and the correlated part added, and
/// a per-measurement estimate cannot tell which of the two is smaller than
/// stated (only their time structure differs); taken from the white part,
/// it learned the paper's flights' fitted 2 cm down to 1.4 cm and raised
/// their NEES.
pub fn scale_floor(sensor: Sensor, correlated: bool) -> f64 {
    match sensor {
        Sensor::Uwb if !correlated => NOISE_SCALE_FLOOR,
        _ => 1.0,
    }
}

/// The largest scale of `sensor`'s noise: [`NOISE_SCALE_CEILING`], except
/// for the two sensors whose noise is not learned at all (1). The time
/// differences': `noise.tdoa` is the core of a heavy-tailed,
/// position-dependent error whose tails the robust loss takes, not a
/// Gaussian σ this estimator can measure. The barometer's: its error is the
/// slowly drifting offset (a state of its own) and the propellers' wash near
/// the ground, so its innovations are largest at take-off and landing;
/// raised from them on the UTIL flights, it left the height of a landing to
/// the time differences alone (the smoother 1.05 m off on `0426-traj1`,
/// against 0.87 m).
pub fn scale_ceiling(sensor: Sensor) -> f64 {
    match sensor {
        Sensor::Tdoa | Sensor::Baro => 1.0,
        _ => NOISE_SCALE_CEILING,
    }
}
/// Largest noise scale (of the variance): the σ at most 3 × the configured
/// one (a model that is wrong elsewhere must not push a sensor's noise
/// without bound).
pub const NOISE_SCALE_CEILING: f64 = 9.0;
/// An innovation's normalised square counts at most this much per degree
/// of freedom (the expectation of a χ² variable capped so is within 0.5%
/// of its mean).
pub const NIS_CAP: f64 = 9.0;
/// After a start (or restart) the scales are not updated for this long, s:
/// the state is still settling from the multilateration and its innovations
/// say more about the start than about the noise.
pub const NOISE_FREEZE_AFTER_START: f64 = 5.0;

/// The running scale estimate of one sensor's noise.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoiseScale {
    /// Forgotten sum of the per-measurement estimates `e_k`.
    sum: f64,
    /// Forgotten count of measurements.
    weight: f64,
    /// Measurements that contributed.
    pub count: u64,
    /// The current scale `λ` of the noise variance.
    pub scale: f64,
}

impl Default for NoiseScale {
    fn default() -> Self {
        Self {
            sum: 0.0,
            weight: 0.0,
            count: 0,
            scale: 1.0,
        }
    }
}

impl NoiseScale {
    fn add(&mut self, e: f64, floor: f64, ceiling: f64) {
        let keep = 1.0 - 1.0 / NOISE_MEMORY;
        self.sum = keep * self.sum + e;
        self.weight = keep * self.weight + 1.0;
        self.count += 1;
        self.scale = ((NOISE_PRIOR_WEIGHT + self.sum) / (NOISE_PRIOR_WEIGHT + self.weight))
            .clamp(floor, ceiling);
    }
}

/// The noise scales of every sensor, and whether they are learned.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoiseAdapter {
    /// Learn the scales (`filter.estimate_noise`); off, every scale stays 1.
    pub enabled: bool,
    /// The ranges carry a time-correlated error model ([`scale_floor`]).
    pub correlated_ranges: bool,
    /// No learning before this time (the start's settling), s.
    pub frozen_until: f64,
    scales: [NoiseScale; Sensor::COUNT],
}

impl NoiseAdapter {
    /// Scales of 1, learned when `enabled`; `correlated_ranges` when the
    /// ranges carry a time-correlated error model ([`scale_floor`]).
    pub fn new(enabled: bool, correlated_ranges: bool) -> Self {
        Self {
            enabled,
            correlated_ranges,
            frozen_until: f64::INFINITY,
            scales: [NoiseScale::default(); Sensor::COUNT],
        }
    }

    /// The noise-variance scale of `sensor` (1 unless learned).
    pub fn scale(&self, sensor: Sensor) -> f64 {
        self.scales[sensor.index()].scale
    }

    /// The running estimate of `sensor`.
    pub fn estimate(&self, sensor: Sensor) -> &NoiseScale {
        &self.scales[sensor.index()]
    }

    /// Holds the scales for [`NOISE_FREEZE_AFTER_START`] from `t` (a start).
    pub fn started(&mut self, t: f64) {
        self.frozen_until = t + NOISE_FREEZE_AFTER_START;
    }

    /// The measurement's contribution `e` (see the module's documentation),
    /// from the prior `P` (through `u = P Hᵀ`), or `None` when `S` or `R₀`
    /// is singular.
    fn contribution<const M: usize>(
        nu: &SVector<f64, M>,
        h: &ErrJac<M>,
        u: &SMatrix<f64, ERR_DIM, M>,
        r: &SMatrix<f64, M, M>,
        r_total: &SMatrix<f64, M, M>,
        r0: &SMatrix<f64, M, M>,
    ) -> Option<f64> {
        let s: SMatrix<f64, M, M> = h * u + r_total;
        let chol = s.cholesky()?;
        let nis = nu.dot(&chol.solve(nu));
        if !nis.is_finite() {
            return None;
        }
        let cap = NIS_CAP * M as f64;
        let nu = if nis > cap {
            nu * (cap / nis).sqrt()
        } else {
            *nu
        };
        let r_s_nu = r * chol.solve(&nu);
        let expected = r - r * chol.solve(r) + r_s_nu * r_s_nu.transpose();
        let r0_inv = r0.try_inverse()?;
        let e = (r0_inv * expected).trace() / M as f64;
        e.is_finite().then_some(e)
    }
}

/// A measurement update with the sensor's learned noise: `R = λ R₀ +
/// extra` (`extra` the part of the noise that is not the sensor's, e.g. the
/// range's second-order term), and, when `learn` and the update fuses, the
/// prior innovation added to the sensor's scale estimate.
#[allow(clippy::too_many_arguments)]
pub fn update<const M: usize>(
    ekf: &mut Ekf,
    adapter: &mut NoiseAdapter,
    learn: bool,
    sensor: Sensor,
    nu: &SVector<f64, M>,
    h: &ErrJac<M>,
    r0: &SMatrix<f64, M, M>,
    extra: &SMatrix<f64, M, M>,
    gate: f64,
    loss: RobustLoss,
    held: &Held,
) -> Outcome {
    let r = r0 * adapter.scale(sensor);
    let r_total = r + extra;
    // U = P Hᵀ once, for the learning and the update alike.
    let u = ekf.p_ht(h);
    let contribution = (learn && adapter.enabled)
        .then(|| NoiseAdapter::contribution(nu, h, &u, &r, &r_total, r0))
        .flatten();
    let outcome = ekf.update_given_p_ht(nu, h, &u, &r_total, gate, loss, held);
    if let (Outcome::Fused(_), Some(e)) = (outcome, contribution) {
        let floor = scale_floor(sensor, adapter.correlated_ranges);
        adapter.scales[sensor.index()].add(e, floor, scale_ceiling(sensor));
    }
    outcome
}

/// How the per-pair range biases were handled in a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BiasMode {
    /// The rig gave calibrated offsets (`range_offsets`) and biases were
    /// not estimated.
    Calibrated,
    /// Estimated online and learned (the MAV moved far enough).
    Learned,
    /// Estimated online but still held as consider states at the end (the
    /// MAV never moved far enough from its start to tell them from the
    /// position): their uncertainty is in the estimate, their value is the
    /// prior's.
    Held,
    /// Not estimated, and no offsets given (switched off, or too many pairs).
    Off,
}

impl BiasMode {
    /// Lower-case name, as printed and written to JSON.
    pub fn name(self) -> &'static str {
        match self {
            BiasMode::Calibrated => "calibrated",
            BiasMode::Learned => "learned",
            BiasMode::Held => "held",
            BiasMode::Off => "off",
        }
    }
}

/// What the engine learned: per-pair range biases and the noise scales.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Learned {
    /// How the range biases were handled.
    pub bias_mode: BiasMode,
    /// Antenna pairs (`requester · n_responders + responder`).
    pub pairs: usize,
    /// Per pair: the bias (m) and its σ (m); meaningful for the first
    /// [`Learned::pairs`] entries when [`Learned::bias_mode`] is learned
    /// or held.
    pub biases: [(f64, f64); MAX_BIAS_PAIRS],
    /// Each requester's common part of the biases is learned while the
    /// pairs' own parts are held (`initial.range_bias_common_sigma`).
    pub common_learned: bool,
    /// Noise scales were learned (`filter.estimate_noise`).
    pub noise_enabled: bool,
    /// Per sensor (indexed by [`Sensor::index`]): the σ factor `√λ` applied
    /// to the configured noise, and how many measurements it rests on.
    pub noise: [(f64, u64); Sensor::COUNT],
    /// The target's velocity was estimated.
    pub target_velocity: bool,
    /// The factor on the rig's flow scale and its σ, when it is a state.
    pub flow_scale: Option<(f64, f64)>,
}

/// The target's vertical velocity starts with this fraction of the
/// prior σ `initial.target_velocity_sigma` of its horizontal velocity: the
/// targets a MAV lands on (vehicles, vessels) move horizontally, and the
/// flow sees the vertical component only through the MAV's tilt, so a
/// full prior there is a near-unobservable state that the linearisation
/// drives to metres per second.
pub const TARGET_VERTICAL_VELOCITY_FRACTION: f64 = 0.1;

/// The factor of `initial.target_velocity_sigma` for component `k` of the
/// target's velocity in w (x, y: 1; z: [`TARGET_VERTICAL_VELOCITY_FRACTION`]).
pub fn target_velocity_prior_fraction(k: usize) -> f64 {
    if k == 2 {
        TARGET_VERTICAL_VELOCITY_FRACTION
    } else {
        1.0
    }
}

/// Error-state indices of the start's (p_x, p_y, p_z, yaw) block.
const START_ROWS: [usize; 4] = [
    crate::state::idx::POS,
    crate::state::idx::POS + 1,
    crate::state::idx::POS + 2,
    crate::state::idx::ATT + 2,
];

/// Makes the start's joint covariance of (position, yaw) and the range
/// biases consistent with the variances the start kept: where a variance
/// of `inflated` was clamped to `p`'s diagonal, its row and column (its
/// correlations with the other three and its coupling to the biases) are
/// scaled by `√(kept / computed)` (in every one of `couplings`: the
/// learned or considered slots' and the anchor offsets'). This is `D M D` with `D` diagonal and
/// positive, so the joint covariance stays positive semi-definite; copying
/// the unclamped off-diagonal terms beside clamped variances does not
/// (a tag at the body origin leaves the yaw unknown to thousands of rad²,
/// capped at π², and the start's covariance then was indefinite).
pub fn scale_start_block(
    inflated: &mut nalgebra::Matrix4<f64>,
    couplings: &mut [&mut SMatrix<f64, 4, MAX_BIAS_PAIRS>],
    p: &ErrCov,
) {
    let mut d = [1.0f64; 4];
    for (r, &i) in START_ROWS.iter().enumerate() {
        let computed = inflated[(r, r)];
        if computed > 0.0 && computed.is_finite() {
            d[r] = (p[(i, i)] / computed).sqrt();
        }
    }
    for r in 0..4 {
        for c in 0..4 {
            inflated[(r, c)] *= d[r] * d[c];
        }
        for coupling in couplings.iter_mut() {
            for k in 0..MAX_BIAS_PAIRS {
                coupling[(r, k)] *= d[r];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::state::{idx, NominalState};
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    /// A filter whose position x is uncertain by `sigma_p` and whose bias
    /// slot 0 holds a consider state of σ `sigma_c`, and one range-like
    /// measurement `H = [1 on x, 1 on the slot]`.
    fn setup(sigma_p: f64, sigma_c: f64) -> (Ekf, ErrJac<1>) {
        let mut p = ErrCov::zeros();
        p[(idx::POS, idx::POS)] = sigma_p * sigma_p;
        p[(idx::RANGE_BIAS, idx::RANGE_BIAS)] = sigma_c * sigma_c;
        let mut h = ErrJac::<1>::zeros();
        h[(0, idx::POS)] = 1.0;
        h[(0, idx::RANGE_BIAS)] = 1.0;
        (Ekf::new(NominalState::default(), p), h)
    }

    /// Feeds innovations drawn from `N(0, σ_p² + σ_c² + r_true)` for a
    /// configured noise `r0` (the prior's covariance restored after each
    /// update, so every innovation sees the same prior) and returns the
    /// learned scale of the ranges.
    fn learned_scale(r_true: f64, r0: f64, sigma_c: f64, correlated: bool) -> f64 {
        let (sigma_p, n) = (0.01, 20_000);
        let (mut ekf, h) = setup(sigma_p, sigma_c);
        let prior = ekf.clone();
        let mut adapter = NoiseAdapter::new(true, correlated);
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let spread = (sigma_p * sigma_p + sigma_c * sigma_c + r_true).sqrt();
        let normal = Normal::new(0.0, spread).unwrap();
        for _ in 0..n {
            let nu = SVector::<f64, 1>::new(normal.sample(&mut rng));
            let r0 = SMatrix::<f64, 1, 1>::new(r0);
            let outcome = update(
                &mut ekf,
                &mut adapter,
                true,
                Sensor::Uwb,
                &nu,
                &h,
                &r0,
                &SMatrix::zeros(),
                f64::INFINITY,
                RobustLoss::None,
                &Held::slots(idx::RANGE_BIAS..idx::RANGE_BIAS + 1),
            );
            assert!(matches!(outcome, Outcome::Fused(_)));
            ekf = prior.clone();
        }
        adapter.scale(Sensor::Uwb)
    }

    #[test]
    fn the_scale_converges_to_the_true_noise_from_either_side() {
        let r = 0.03f64.powi(2);
        for (declared, expected) in [(2.0, 0.25), (0.5, 4.0), (1.0, 1.0)] {
            let r0 = r * declared * declared;
            let scale = learned_scale(r, r0, 0.0, false);
            // The prior (weight 100 against a memory of 3000) holds the
            // estimate a few percent towards 1.
            let pull = NOISE_PRIOR_WEIGHT / (NOISE_PRIOR_WEIGHT + NOISE_MEMORY);
            let target = expected * (1.0 - pull) + pull;
            assert!(
                (scale / target - 1.0).abs() < 0.08,
                "declared {declared}× σ: scale {scale:.3}, expected {target:.3}"
            );
        }
    }

    #[test]
    fn a_consider_state_in_the_innovation_is_not_taken_for_noise() {
        // The innovation's variance is mostly the consider state's (3 cm of
        // correlated error against 1 cm of white noise): with the noise
        // stated right, the scale stays at 1; the posterior-residual form
        // would count the consider variance again and raise it ~10×.
        let r = 0.01f64.powi(2);
        let scale = learned_scale(r, r, 0.03, false);
        assert!((scale - 1.0).abs() < 0.1, "scale {scale:.3}");
        // Smaller than stated, with a correlated model: not lowered.
        let scale = learned_scale(r / 4.0, r, 0.03, true);
        assert_eq!(scale, 1.0);
    }

    /// The joint covariance of (x, y, z, yaw, bias 0) as the start builds
    /// it: `block` beside `coupling`, the bias's variance `var_bias`.
    fn joint(
        block: &nalgebra::Matrix4<f64>,
        coupling: &SMatrix<f64, 4, MAX_BIAS_PAIRS>,
        var_bias: f64,
    ) -> SMatrix<f64, 5, 5> {
        let mut joint = SMatrix::<f64, 5, 5>::zeros();
        joint.fixed_view_mut::<4, 4>(0, 0).copy_from(block);
        for r in 0..4 {
            joint[(r, 4)] = coupling[(r, 0)];
            joint[(4, r)] = coupling[(r, 0)];
        }
        joint[(4, 4)] = var_bias;
        joint
    }

    #[test]
    fn a_clamped_start_block_stays_positive_semi_definite() {
        // A start whose yaw a bias moves 200 rad per metre (a tag at the
        // body origin): Cov = [[C + a aᵀ σ², −a σ²], [−aᵀ σ², σ²]], positive
        // semi-definite by construction, its yaw variance 3610 rad².
        let var_bias = 0.09;
        let a = nalgebra::Vector4::new(0.1, -0.2, 0.0, 200.0);
        let c = nalgebra::Matrix4::from_diagonal(&nalgebra::Vector4::new(0.01, 0.01, 0.01, 10.0));
        let mut inflated = c + a * a.transpose() * var_bias;
        let mut coupling = SMatrix::<f64, 4, MAX_BIAS_PAIRS>::zeros();
        coupling.set_column(0, &(-a * var_bias));
        assert!(
            joint(&inflated, &coupling, var_bias)
                .symmetric_eigenvalues()
                .min()
                > -1e-9
        );
        // The start keeps the yaw variance at π².
        let mut p = ErrCov::zeros();
        for (r, &i) in START_ROWS.iter().enumerate() {
            p[(i, i)] = inflated[(r, r)];
        }
        let kept = core::f64::consts::PI.powi(2);
        p[(idx::ATT + 2, idx::ATT + 2)] = kept;
        // Clamping the variance alone leaves it indefinite ...
        let mut clamped = inflated;
        clamped[(3, 3)] = kept;
        let before = joint(&clamped, &coupling, var_bias)
            .symmetric_eigenvalues()
            .min();
        assert!(before < -1.0, "clamped alone: smallest eigenvalue {before}");
        // ... scaling its row and column with it does not.
        scale_start_block(&mut inflated, &mut [&mut coupling], &p);
        assert!((inflated[(3, 3)] - kept).abs() < 1e-9);
        let after = joint(&inflated, &coupling, var_bias)
            .symmetric_eigenvalues()
            .min();
        assert!(after > -1e-9, "scaled: smallest eigenvalue {after}");
    }
}
