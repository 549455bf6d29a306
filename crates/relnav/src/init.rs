//! Start (and restart) of the filter: robust multilateration from a burst of
//! ranges.
//!
//! The unknowns are the relative position `p_tb_w` and the yaw `ψ` of the MAV
//! (`q_wb = Rz(ψ) ⊗ q_ref`, with `q_ref` a known reference attitude: levelled
//! from the accelerometer, or the external AHRS). Roll and pitch are known
//! from that reference. Ranges to two responders leave the position on a
//! circle around their baseline and the antennas' lever arms (a fraction of
//! a metre) hardly lift that; a height measurement (rangefinder) does. The
//! cost is therefore multi-modal, and it is minimised by Gauss–Newton from a
//! grid of starts around the responders, keeping the best, with Huber
//! weights so a few outliers in the burst do not decide the start.

use alloc::vec::Vec;
use nalgebra::{Matrix4, SMatrix, SVector, UnitQuaternion, Vector3, Vector4};
#[cfg(not(feature = "std"))]
use num_traits::Float;

use crate::config::{Config, MotionModel};
use crate::filter::Ekf;
use crate::math::yaw_rotation;
use crate::models::magnetometer;
use crate::models::uwb_range::PairGeometry;
use crate::state::{idx, ErrCov, NominalState, MAX_BIAS_PAIRS};
use crate::state_helper::{Layout, StateHelper};

/// Most ranges one burst holds.
pub const BURST_CAPACITY: usize = 64;
/// Huber threshold of the multilateration residuals, m.
const HUBER_THRESHOLD: f64 = 0.1;
/// Gauss–Newton iterations per start.
const ITERATIONS: usize = 15;
/// Azimuths of the starting grid around the responders.
const START_AZIMUTHS: usize = 12;
/// Elevations of the starting grid, rad.
const START_ELEVATIONS: [f64; 3] = [-0.6, 0.0, 0.6];
/// Yaws of the starting grid.
const START_YAWS: usize = 4;
/// A range whose residual exceeds this is an outlier of the start (NLOS,
/// a corrupted sample), m: the starts are ranked by how many ranges they
/// explain within it (truncated least squares, a consensus measure).
pub const INLIER_THRESHOLD: f64 = 0.5;
/// Smallest range σ used to scale the start's covariance, m (a burst that
/// fits too well must not make the start over-confident).
const MIN_RANGE_SIGMA: f64 = 0.03;
/// Variance reported for a direction the burst does not determine.
const UNKNOWN_VARIANCE: f64 = 1.0e4;
/// Information on a heading uniform on the circle, rad⁻²: 1/σ² with
/// σ = π/√3.
const UNIFORM_YAW_INFORMATION: f64 = 3.0 / (core::f64::consts::PI * core::f64::consts::PI);

/// One range of the burst.
#[derive(Clone, Copy, Debug)]
pub struct BurstRange {
    /// The pair's geometry (lever arms, target attitude, offset).
    pub pair: PairGeometry,
    /// The pair's index in the rig ([`crate::rig::Rig::pair`]).
    pub pair_index: usize,
    /// Measured range, m.
    pub range: f64,
}

/// A known height of the MAV relative to the target frame origin, m, with its σ.
#[derive(Clone, Copy, Debug)]
pub struct HeightPrior {
    /// `p_tb_w.z`, m.
    pub z: f64,
    /// 1σ, m.
    pub sigma: f64,
}

/// The multilateration result.
#[derive(Clone, Copy, Debug)]
pub struct Start {
    /// Position of the MAV relative to the target, w, m.
    pub p_tb_w: Vector3<f64>,
    /// Yaw to apply to the reference attitude, rad.
    pub yaw: f64,
    /// Root-mean-square residual of the inlier ranges, m.
    pub rms_residual: f64,
    /// Fraction of the burst's ranges within [`INLIER_THRESHOLD`].
    pub inlier_fraction: f64,
    /// Covariance of (p_tb_w x, y, z, yaw) from the inliers' normal
    /// equations, scaled by their residual variance (m², rad²).
    pub covariance: Matrix4<f64>,
    /// Sensitivity of (p_tb_w, yaw) to a bias on each pair's ranges,
    /// `∂(p̂, ψ̂)/∂Δ_k` (column k is bias slot k; zero for ranges without a
    /// slot): a biased burst moves the start by `A Δ`, so its error is
    /// correlated with the biases, `Cov[δp, δΔ] = −A Σ_Δ`. For a TDoA
    /// start, the sensitivity to the error of each tag–anchor link in the
    /// slots (a difference of anchors (a, b) carries `g_b − g_a`).
    pub bias_sensitivity: SMatrix<f64, 4, MAX_BIAS_PAIRS>,
    /// The start is a TDoA multilateration's.
    pub tdoa: bool,
    /// Sum of the inlier ranges' squared residuals, m².
    pub sum_sq: f64,
    /// How many of the burst's ranges are inliers.
    pub inliers: usize,
}

fn residual_and_gradient<'a>(
    burst: &'a [BurstRange],
    q_ref: &UnitQuaternion<f64>,
    p: &Vector3<f64>,
    yaw: f64,
) -> impl Iterator<Item = (f64, Vector4<f64>)> + 'a {
    let q_wb = yaw_rotation(yaw) * q_ref;
    let p = *p;
    burst.iter().map(move |b| {
        let lever_w = q_wb * b.pair.a_i_b;
        let r_w = p + lever_w - b.pair.q_wt * b.pair.a_j_t;
        let distance = r_w.norm().max(1e-6);
        let u = r_w / distance;
        let d_yaw = u.dot(&Vector3::z().cross(&lever_w));
        (
            b.range - distance - b.pair.offset,
            Vector4::new(u.x, u.y, u.z, d_yaw),
        )
    })
}

fn huber_weight(residual: f64) -> f64 {
    let a = residual.abs();
    if a <= HUBER_THRESHOLD {
        1.0
    } else {
        HUBER_THRESHOLD / a
    }
}

fn robust_cost(
    burst: &[BurstRange],
    q_ref: &UnitQuaternion<f64>,
    p: &Vector3<f64>,
    yaw: f64,
    priors: &Priors,
) -> f64 {
    // Truncated quadratic: an outlier costs the same however wrong it is,
    // so the start that explains the most ranges wins.
    let ranges: f64 = residual_and_gradient(burst, q_ref, p, yaw)
        .map(|(r, _)| 0.5 * r.clamp(-INLIER_THRESHOLD, INLIER_THRESHOLD).powi(2))
        .sum();
    let height_term = priors.height.map_or(0.0, |h| {
        let r = (p.z - h.z) / h.sigma * HUBER_THRESHOLD;
        0.5 * r * r
    });
    let yaw_term = priors.yaw_sigma.map_or(0.0, |sigma| {
        let r = wrap_angle(yaw) / sigma * HUBER_THRESHOLD;
        0.5 * r * r
    });
    ranges + height_term + yaw_term
}

fn wrap_angle(a: f64) -> f64 {
    use core::f64::consts::{PI, TAU};
    // `Euclid` is `f64::rem_euclid` with std, its formula without.
    num_traits::Euclid::rem_euclid(&(a + PI), &TAU) - PI
}

/// What else is known at the start besides the ranges.
#[derive(Clone, Copy, Debug, Default)]
pub struct Priors {
    /// The height, from the rangefinder.
    pub height: Option<HeightPrior>,
    /// The reference attitude's yaw is right to this σ (rad): the AHRS
    /// frame is known to be aligned with w. `None`: yaw is free.
    pub yaw_sigma: Option<f64>,
}

impl Priors {
    /// Adds the priors to Gauss–Newton normal equations in (p, yaw).
    fn add_to(
        &self,
        normal: &mut Matrix4<f64>,
        rhs: &mut Vector4<f64>,
        p: &Vector3<f64>,
        yaw: f64,
        scale: f64,
    ) {
        if let Some(h) = self.height {
            let w = scale / (h.sigma * h.sigma);
            normal[(2, 2)] += w;
            rhs[2] += (h.z - p.z) * w;
        }
        if let Some(sigma) = self.yaw_sigma {
            let w = scale / (sigma * sigma);
            normal[(3, 3)] += w;
            rhs[3] -= wrap_angle(yaw) * w;
        }
    }
}

/// Levenberg-damped Gauss–Newton on (p_tb_w, yaw) from `p`, `yaw`, the
/// ranges weighted by `weight(residual)`, until the step is below `tolerance`.
fn gauss_newton(
    burst: &[BurstRange],
    q_ref: &UnitQuaternion<f64>,
    priors: &Priors,
    mut p: Vector3<f64>,
    mut yaw: f64,
    weight: impl Fn(f64) -> f64,
    tolerance: f64,
) -> (Vector3<f64>, f64) {
    for _ in 0..ITERATIONS {
        let mut normal = Matrix4::<f64>::zeros();
        let mut rhs = Vector4::<f64>::zeros();
        for (r, g) in residual_and_gradient(burst, q_ref, &p, yaw) {
            let w = weight(r);
            normal += g * g.transpose() * w;
            rhs += g * (r * w);
        }
        // Ranges are weighted as if their σ were HUBER_THRESHOLD.
        priors.add_to(
            &mut normal,
            &mut rhs,
            &p,
            yaw,
            HUBER_THRESHOLD * HUBER_THRESHOLD,
        );
        // Levenberg damping keeps the step sane where the geometry is weak
        // (yaw from short lever arms).
        for k in 0..4 {
            normal[(k, k)] += 1e-6 + 1e-3 * normal[(k, k)];
        }
        let Some(step) = normal.cholesky().map(|c| c.solve(&rhs)) else {
            break;
        };
        p += step.fixed_rows::<3>(0);
        yaw += step[3];
        if step.norm() < tolerance {
            break;
        }
    }
    (p, yaw)
}

/// Most minima [`multilaterate_all`] returns.
pub const MAX_STARTS: usize = 4;
/// Two minima are one when their positions are closer than this, m...
const MIN_SEPARATION: f64 = 0.3;
/// ... or within this Mahalanobis distance under their summed covariances.
const MIN_SEPARATION_SIGMAS: f64 = 3.0;
/// A minimum is well supported when the burst's likelihood ratio against
/// the best is no more than e^(this/2): 1000 to 1.
const SUPPORT_CHI2: f64 = 13.8;
/// Range σ the support test assumes at least, m: the ranges' unmodelled
/// biases (antenna pattern, multipath) of a few centimetres must not make
/// a burst decide between two minima it cannot tell apart.
const SUPPORT_SIGMA: f64 = 0.05;

/// Solves for position and yaw from a burst, or `None` when the burst cannot
/// determine them (fewer than four ranges or three distinct pairs): the best
/// of [`multilaterate_all`].
pub fn multilaterate(
    burst: &[BurstRange],
    q_ref: &UnitQuaternion<f64>,
    priors: &Priors,
) -> Option<Start> {
    multilaterate_all(burst, q_ref, priors).into_iter().next()
}

/// Every well-supported minimum of the burst's cost, best first (at most
/// [`MAX_STARTS`]; empty when the burst cannot determine position and yaw).
///
/// Two responders leave the MAV on a circle around their baseline; a height
/// cuts it in two points, mirror images across the vertical plane through
/// the baseline, which only the antennas' lever arms (a fraction of a metre
/// against metres of range) tell apart. A burst of a few tenths of a second
/// cannot decide between them, so both are returned: a minimum is kept when
/// it explains as many ranges as the best (within one) and its squared
/// residuals exceed the best's by at most [`SUPPORT_CHI2`] range variances
/// (σ the best's RMS residual, at least [`SUPPORT_SIGMA`]).
pub fn multilaterate_all(
    burst: &[BurstRange],
    q_ref: &UnitQuaternion<f64>,
    priors: &Priors,
) -> Vec<Start> {
    let height = priors.height;
    if burst.len() < 4 {
        return Vec::new();
    }
    let mut distinct = 0usize;
    for (k, b) in burst.iter().enumerate() {
        let seen = burst[..k].iter().any(|o| o.pair_index == b.pair_index);
        if !seen {
            distinct += 1;
        }
    }
    if distinct < 3 {
        return Vec::new();
    }
    let n = burst.len() as f64;
    let centre_w = burst
        .iter()
        .map(|b| b.pair.q_wt * b.pair.a_j_t)
        .sum::<Vector3<f64>>()
        / n;
    let mean_range = burst.iter().map(|b| b.range).sum::<f64>() / n;

    let mut minima: Vec<(f64, Vector3<f64>, f64)> =
        Vec::with_capacity(START_AZIMUTHS * START_ELEVATIONS.len() * START_YAWS);
    for ia in 0..START_AZIMUTHS {
        let azimuth = core::f64::consts::TAU * ia as f64 / START_AZIMUTHS as f64;
        for &elevation in &START_ELEVATIONS {
            for iy in 0..START_YAWS {
                let mut p = centre_w
                    + Vector3::new(
                        azimuth.cos() * elevation.cos(),
                        azimuth.sin() * elevation.cos(),
                        elevation.sin(),
                    ) * mean_range;
                if let Some(h) = height {
                    p.z = h.z;
                }
                let yaw = core::f64::consts::TAU * iy as f64 / START_YAWS as f64;
                let (p, yaw) = gauss_newton(burst, q_ref, priors, p, yaw, huber_weight, 1e-6);
                let cost = robust_cost(burst, q_ref, &p, yaw, priors);
                if cost.is_finite() && p.iter().all(|c| c.is_finite()) {
                    minima.push((cost, p, yaw));
                }
            }
        }
    }
    minima.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut starts: Vec<Start> = Vec::with_capacity(MAX_STARTS);
    for &(_, p, yaw) in &minima {
        if starts.len() == MAX_STARTS {
            break;
        }
        // The grid's starts mostly fall into a few basins: skip those whose
        // descent ended where a kept one is.
        if starts
            .iter()
            .any(|s| (s.p_tb_w - p).norm() < MIN_SEPARATION)
        {
            continue;
        }
        let start = refine(burst, q_ref, priors, p, yaw);
        let separate = starts.iter().all(|s| {
            let d = s.p_tb_w - start.p_tb_w;
            let cov =
                s.covariance.fixed_view::<3, 3>(0, 0) + start.covariance.fixed_view::<3, 3>(0, 0);
            let mahalanobis = cov
                .try_inverse()
                .map_or(f64::INFINITY, |inv| (d.transpose() * inv * d)[(0, 0)]);
            d.norm() >= MIN_SEPARATION && mahalanobis >= MIN_SEPARATION_SIGMAS.powi(2)
        });
        if !separate {
            continue;
        }
        if let Some(best) = starts.first() {
            let sigma = best.rms_residual.max(SUPPORT_SIGMA);
            let excess = (start.sum_sq - best.sum_sq) / (sigma * sigma);
            if start.inliers + 1 < best.inliers || excess > SUPPORT_CHI2 {
                continue;
            }
        }
        starts.push(start);
    }
    starts
}

/// The minimum near `(p, yaw)` refined on its inliers, with its covariance.
fn refine(
    burst: &[BurstRange],
    q_ref: &UnitQuaternion<f64>,
    priors: &Priors,
    p: Vector3<f64>,
    yaw: f64,
) -> Start {
    let n = burst.len() as f64;
    let inlier = |r: f64| {
        if r.abs() <= INLIER_THRESHOLD {
            1.0
        } else {
            0.0
        }
    };
    let (p, yaw) = gauss_newton(burst, q_ref, priors, p, yaw, inlier, 1e-7);
    let (mut sum_sq, mut inliers) = (0.0, 0usize);
    let mut information = Matrix4::<f64>::zeros();
    let mut bias_gradient = SMatrix::<f64, 4, MAX_BIAS_PAIRS>::zeros();
    for ((r, g), b) in residual_and_gradient(burst, q_ref, &p, yaw).zip(burst) {
        if r.abs() <= INLIER_THRESHOLD {
            sum_sq += r * r;
            inliers += 1;
            information += g * g.transpose();
            if let Some(k) = b.pair.bias_slot.filter(|&k| k < MAX_BIAS_PAIRS) {
                let mut column = bias_gradient.column_mut(k);
                column += g;
            }
        }
    }
    let rms = (sum_sq / inliers.max(1) as f64).sqrt();
    let sigma = rms.max(MIN_RANGE_SIGMA);
    let mut information = information / (sigma * sigma);
    priors.add_to(&mut information, &mut Vector4::zeros(), &p, yaw, 1.0);
    if priors.yaw_sigma.is_none() {
        // A free heading is still an angle: uniform on the circle at worst
        // (σ π/√3). Without that bound a yaw the lever arms barely see makes
        // the normal equations singular (one antenna's yaw moves it along a
        // circle of its lever arm's radius, as a translation would), and
        // their inverse gives the position a σ of kilometres and the bias
        // sensitivity nonsense.
        information[(3, 3)] += UNIFORM_YAW_INFORMATION;
    }
    let inverse = information
        .try_inverse()
        .filter(|c| c.iter().all(|v| v.is_finite()));
    let covariance = inverse.unwrap_or_else(|| Matrix4::identity() * UNKNOWN_VARIANCE);
    let bias_sensitivity =
        inverse.map_or_else(SMatrix::zeros, |inv| inv * bias_gradient / (sigma * sigma));
    let yaw = wrap_angle(yaw);
    Start {
        p_tb_w: p,
        yaw,
        rms_residual: rms,
        inlier_fraction: inliers as f64 / n,
        covariance,
        bias_sensitivity,
        tdoa: false,
        sum_sq,
        inliers,
    }
}

/// One time difference of the burst of a TDoA start.
#[derive(Clone, Copy, Debug)]
pub struct BurstTdoa {
    /// The measurement's geometry (lever arms, target attitude, offset).
    pub geometry: crate::models::tdoa::TdoaGeometry,
    /// The indices of the two responders `(a, b)` in the rig.
    pub responders: (usize, usize),
    /// Measured difference `‖p_a − r_b‖ − ‖p_a − r_a‖`, m.
    pub diff: f64,
}

/// A TDoA start further than this outside the responders' bounding box is
/// refused, m.
const TDOA_START_OUTSIDE_MARGIN: f64 = 1.0;
/// Grid of starts of the TDoA multilateration per axis, across the
/// responders' bounding box.
const TDOA_START_GRID: usize = 3;

fn tdoa_residual_and_gradient<'a>(
    burst: &'a [BurstTdoa],
    q_ref: &'a UnitQuaternion<f64>,
    p: Vector3<f64>,
) -> impl Iterator<Item = (f64, Vector3<f64>)> + 'a {
    burst.iter().map(move |b| {
        let g = &b.geometry;
        let antenna = p + q_ref * g.a_i_b;
        let r_a = antenna - g.q_wt * g.a_a_t;
        let r_b = antenna - g.q_wt * g.a_b_t;
        let (d_a, d_b) = (r_a.norm().max(1e-6), r_b.norm().max(1e-6));
        (b.diff - (d_b - d_a) - g.offset, r_b / d_b - r_a / d_a)
    })
}

/// Solves for the position from a burst of time differences (the yaw is
/// not determined by them: the start's yaw is the reference's, reported
/// with [`UNKNOWN_VARIANCE`]), or `None` with fewer than four differences
/// or three distinct responder pairs. Gauss–Newton with Huber weights from
/// a grid of starts across the responders' bounding box, the start that
/// explains the most differences within [`INLIER_THRESHOLD`] kept (the
/// truncated cost of [`multilaterate`]), then refined on its inliers.
pub fn multilaterate_tdoa(
    burst: &[BurstTdoa],
    q_ref: &UnitQuaternion<f64>,
    height: Option<HeightPrior>,
) -> Option<Start> {
    if burst.len() < 4 {
        return None;
    }
    let distinct = burst
        .iter()
        .enumerate()
        .filter(|(k, b)| !burst[..*k].iter().any(|o| o.responders == b.responders))
        .count();
    if distinct < 3 {
        return None;
    }
    let (mut lo, mut hi) = (
        Vector3::repeat(f64::INFINITY),
        Vector3::repeat(f64::NEG_INFINITY),
    );
    for b in burst {
        for a in [b.geometry.a_a_t, b.geometry.a_b_t] {
            let a_w = b.geometry.q_wt * a;
            lo = lo.inf(&a_w);
            hi = hi.sup(&a_w);
        }
    }
    let solve = |mut p: Vector3<f64>, weight: &dyn Fn(f64) -> f64, tolerance: f64| {
        for _ in 0..ITERATIONS {
            let mut normal = nalgebra::Matrix3::<f64>::zeros();
            let mut rhs = Vector3::<f64>::zeros();
            for (r, g) in tdoa_residual_and_gradient(burst, q_ref, p) {
                let w = weight(r);
                normal += g * g.transpose() * w;
                rhs += g * (r * w);
            }
            if let Some(h) = height {
                let w = (HUBER_THRESHOLD / h.sigma).powi(2);
                normal[(2, 2)] += w;
                rhs[2] += (h.z - p.z) * w;
            }
            for k in 0..3 {
                normal[(k, k)] += 1e-6 + 1e-3 * normal[(k, k)];
            }
            let Some(step) = normal.cholesky().map(|c| c.solve(&rhs)) else {
                break;
            };
            // A step longer than the room is a wild one: shorten it.
            let step = step * (1.0f64).min(2.0 / step.norm().max(1e-12));
            p += step;
            if step.norm() < tolerance {
                break;
            }
        }
        p
    };
    let cost = |p: &Vector3<f64>| {
        let residuals: f64 = tdoa_residual_and_gradient(burst, q_ref, *p)
            .map(|(r, _)| 0.5 * r.clamp(-INLIER_THRESHOLD, INLIER_THRESHOLD).powi(2))
            .sum();
        residuals
            + height.map_or(0.0, |h| {
                0.5 * ((p.z - h.z) / h.sigma * HUBER_THRESHOLD).powi(2)
            })
    };
    let mut best: Option<(f64, Vector3<f64>)> = None;
    let n_grid = TDOA_START_GRID;
    for i in 0..n_grid {
        for j in 0..n_grid {
            for k in 0..n_grid {
                let f = |c: usize| (c as f64 + 0.5) / n_grid as f64;
                let mut p = lo + (hi - lo).component_mul(&Vector3::new(f(i), f(j), f(k)));
                if let Some(h) = height {
                    p.z = h.z;
                }
                let p = solve(p, &huber_weight, 1e-6);
                let c = cost(&p);
                if c.is_finite() && best.is_none_or(|(b, _)| c < b) {
                    best = Some((c, p));
                }
            }
        }
    }
    let (_, p) = best?;
    let inlier = |r: f64| {
        if r.abs() <= INLIER_THRESHOLD {
            1.0
        } else {
            0.0
        }
    };
    let p = solve(p, &inlier, 1e-7);
    // Time differences place a tag well only among the responders (outside
    // their hull the hyperbolae become parallel): a solution far outside
    // their bounding box is a mode made of outliers, not a start.
    let margin = Vector3::repeat(TDOA_START_OUTSIDE_MARGIN);
    if (p - (lo - margin)).min() < 0.0 || ((hi + margin) - p).min() < 0.0 {
        return None;
    }
    let (mut sum_sq, mut inliers) = (0.0, 0usize);
    let mut information = nalgebra::Matrix3::<f64>::zeros();
    // Σ g (e_b − e_a)ᵀ over the inliers: how the links' errors in the slots
    // enter the normal equations' right-hand side.
    let mut link_gradient = SMatrix::<f64, 3, MAX_BIAS_PAIRS>::zeros();
    for ((r, g), b) in tdoa_residual_and_gradient(burst, q_ref, p).zip(burst) {
        if r.abs() <= INLIER_THRESHOLD {
            sum_sq += r * r;
            inliers += 1;
            information += g * g.transpose();
            if let Some((slot_a, slot_b)) = b.geometry.bias_slots {
                if slot_a < MAX_BIAS_PAIRS && slot_b < MAX_BIAS_PAIRS {
                    let mut column = link_gradient.column_mut(slot_b);
                    column += g;
                    let mut column = link_gradient.column_mut(slot_a);
                    column -= g;
                }
            }
        }
    }
    let rms = (sum_sq / inliers.max(1) as f64).sqrt();
    let sigma = rms.max(MIN_RANGE_SIGMA);
    let mut information = information / (sigma * sigma);
    if let Some(h) = height {
        information[(2, 2)] += 1.0 / (h.sigma * h.sigma);
    }
    let mut covariance = Matrix4::identity() * UNKNOWN_VARIANCE;
    let mut bias_sensitivity = SMatrix::<f64, 4, MAX_BIAS_PAIRS>::zeros();
    if let Some(inv) = information
        .try_inverse()
        .filter(|c| c.iter().all(|v| v.is_finite()))
    {
        covariance.fixed_view_mut::<3, 3>(0, 0).copy_from(&inv);
        bias_sensitivity
            .fixed_view_mut::<3, MAX_BIAS_PAIRS>(0, 0)
            .copy_from(&(inv * link_gradient / (sigma * sigma)));
    }
    Some(Start {
        p_tb_w: p,
        yaw: 0.0,
        rms_residual: rms,
        inlier_fraction: inliers as f64 / burst.len() as f64,
        covariance,
        bias_sensitivity,
        tdoa: true,
        sum_sq,
        inliers,
    })
}

/// The multilateration burst spans at most this long, s.
pub const INIT_WINDOW: f64 = 0.3;
/// A start whose inlier range residual is larger than this is not accepted, m.
const INIT_MAX_RMS: f64 = 0.25;
/// A start must explain at least this fraction of its burst's ranges.
const INIT_MIN_INLIERS: f64 = 0.6;
/// The start's covariance is inflated by this factor for the motion during
/// its burst.
const START_COVARIANCE_INFLATION: f64 = 4.0;
/// Position σ of a start is at least this, m (the MAV moves during the
/// 0.3 s burst at a velocity not yet known).
const START_POSITION_SIGMA_FLOOR: f64 = 0.1;
/// Largest start position variance when range biases are estimated, m².
const START_UNBOUNDED_VARIANCE: f64 = 25.0;
/// Yaw σ of a start is at least this, rad.
const START_YAW_SIGMA_FLOOR: f64 = 0.02;
/// σ of the rangefinder-derived height used by the start, m.
const INIT_HEIGHT_SIGMA: f64 = 0.05;
/// Most time differences one TDoA start burst holds.
pub const TDOA_BURST_CAPACITY: usize = 128;
/// Distinct responder pairs a TDoA start needs.
const TDOA_START_PAIRS: usize = 4;

impl Start {
    /// The start fits its burst well enough to begin from: an inlier RMS
    /// residual of at most 0.25 m and at least 60% of the burst explained
    /// (`INIT_MAX_RMS`, `INIT_MIN_INLIERS`).
    pub fn is_acceptable(&self) -> bool {
        !(self.rms_residual > INIT_MAX_RMS || self.inlier_fraction < INIT_MIN_INLIERS)
    }
}

/// The ranges collected for a start, `(t, range)` oldest first: those of
/// the last [`INIT_WINDOW`], at most [`BURST_CAPACITY`] (the oldest is
/// dropped when full). Fixed storage, no allocation.
#[derive(Clone, Debug)]
pub struct RangeBurst {
    ranges: [(f64, BurstRange); BURST_CAPACITY],
    len: usize,
}

impl Default for RangeBurst {
    fn default() -> Self {
        let empty = BurstRange {
            pair: PairGeometry {
                a_i_b: Vector3::zeros(),
                a_j_t: Vector3::zeros(),
                q_wt: UnitQuaternion::identity(),
                offset: 0.0,
                bias_slot: None,
            },
            pair_index: 0,
            range: 0.0,
        };
        Self {
            ranges: [(0.0, empty); BURST_CAPACITY],
            len: 0,
        }
    }
}

impl RangeBurst {
    /// Forgets every range.
    pub fn clear(&mut self) {
        self.len = 0;
    }

    /// Adds a range measured at `t`, first dropping those older than
    /// [`INIT_WINDOW`], and the oldest when the burst is full.
    pub fn push(&mut self, t: f64, range: BurstRange) {
        let keep_from = self.ranges[..self.len]
            .iter()
            .position(|(tb, _)| *tb >= t - INIT_WINDOW)
            .unwrap_or(self.len);
        let drop = if self.len - keep_from == BURST_CAPACITY {
            keep_from + 1
        } else {
            keep_from
        };
        self.ranges.copy_within(drop..self.len, 0);
        self.len -= drop;
        self.ranges[self.len] = (t, range);
        self.len += 1;
    }

    /// The burst can determine a start at `t` from a rig of `pairs` pairs:
    /// it holds every pair (at most 8 needed), or at least 4 over most of
    /// the window.
    pub fn is_ready(&self, t: f64, pairs: usize) -> bool {
        let Some((t0, _)) = self.ranges[..self.len].first() else {
            return false;
        };
        let span = t - t0;
        let mut seen = [false; MAX_BIAS_PAIRS * MAX_BIAS_PAIRS];
        let mut distinct = 0;
        for (_, b) in &self.ranges[..self.len] {
            if b.pair_index < seen.len() && !seen[b.pair_index] {
                seen[b.pair_index] = true;
                distinct += 1;
            }
        }
        distinct >= pairs.min(8) || (distinct >= pairs.min(4) && span >= 0.8 * INIT_WINDOW)
    }

    /// The ranges, oldest first.
    pub fn ranges(&self) -> Vec<BurstRange> {
        self.ranges[..self.len].iter().map(|(_, b)| *b).collect()
    }
}

/// The time differences collected for a TDoA start, `(t, difference)`
/// oldest first: those of the last [`INIT_WINDOW`], at most
/// [`TDOA_BURST_CAPACITY`] (capacity reserved when made).
#[derive(Clone, Debug)]
pub struct TdoaBurst {
    diffs: Vec<(f64, BurstTdoa)>,
}

impl Default for TdoaBurst {
    fn default() -> Self {
        Self {
            diffs: Vec::with_capacity(TDOA_BURST_CAPACITY),
        }
    }
}

impl TdoaBurst {
    /// Forgets every difference.
    pub fn clear(&mut self) {
        self.diffs.clear();
    }

    /// Adds a difference measured at `t`, first dropping those older than
    /// [`INIT_WINDOW`], and the oldest when the burst is full.
    pub fn push(&mut self, t: f64, diff: BurstTdoa) {
        let keep_from = self
            .diffs
            .iter()
            .position(|(tb, _)| *tb >= t - INIT_WINDOW)
            .unwrap_or(self.diffs.len());
        let mut drop = keep_from;
        if self.diffs.len() - drop >= TDOA_BURST_CAPACITY {
            drop += 1;
        }
        self.diffs.drain(..drop);
        self.diffs.push((t, diff));
    }

    /// The burst can determine a start at `t`: it spans most of the window
    /// and holds 4 distinct responder pairs (`TDOA_START_PAIRS`).
    pub fn is_ready(&self, t: f64) -> bool {
        let Some((t0, _)) = self.diffs.first() else {
            return false;
        };
        if t - t0 < 0.8 * INIT_WINDOW {
            return false;
        }
        let mut pairs: Vec<(usize, usize)> = Vec::new();
        for (_, b) in &self.diffs {
            if !pairs.contains(&b.responders) {
                pairs.push(b.responders);
            }
        }
        pairs.len() >= TDOA_START_PAIRS
    }

    /// The differences, oldest first.
    pub fn diffs(&self) -> Vec<BurstTdoa> {
        self.diffs.iter().map(|(_, b)| *b).collect()
    }
}

/// The attitude to start from, and whether its yaw is known: roll and pitch
/// from gravity in the specific force `f_b` of the last IMU sample, the
/// heading from a magnetometer reading `mag_b` (of the world field `m_w`)
/// when there is one (the inertial model; the kinematic model's AHRS
/// heading `ahrs` may be far off, so its yaw stays free).
pub fn reference_attitude(
    motion_model: MotionModel,
    ahrs: Option<UnitQuaternion<f64>>,
    f_b: Option<Vector3<f64>>,
    mag_b: Option<Vector3<f64>>,
    m_w: &Vector3<f64>,
) -> (UnitQuaternion<f64>, bool) {
    match (motion_model, ahrs, f_b) {
        (MotionModel::Kinematic, Some(q), _) => (q, false),
        (_, _, Some(f_b)) if f_b.norm() > 1.0 => {
            let roll = f_b.y.atan2(f_b.z);
            let pitch = (-f_b.x).atan2((f_b.y * f_b.y + f_b.z * f_b.z).sqrt());
            let level = UnitQuaternion::from_euler_angles(roll, pitch, 0.0);
            match mag_b.and_then(|mag_b| magnetometer::heading(&level, &mag_b, m_w)) {
                Some(yaw) => (yaw_rotation(yaw) * level, true),
                None => (level, false),
            }
        }
        (_, Some(q), _) => (q, false),
        _ => (UnitQuaternion::identity(), false),
    }
}

/// The height prior of a start at `t` from the latest rangefinder reading
/// `(t, range)` of a MAV at attitude `q_ref`, over a target whose origin is
/// `target_height` above the ground: `None` when the reading is older than
/// [`INIT_WINDOW`] or the MAV is tilted beyond 60°.
pub fn height_prior(
    t: f64,
    rangefinder: Option<(f64, f64)>,
    q_ref: &UnitQuaternion<f64>,
    target_height: f64,
) -> Option<HeightPrior> {
    rangefinder.and_then(|(t_rf, l)| {
        let cos_tilt = q_ref.to_rotation_matrix().matrix()[(2, 2)];
        (t - t_rf < INIT_WINDOW && cos_tilt > 0.5).then_some(HeightPrior {
            z: l * cos_tilt - target_height,
            sigma: INIT_HEIGHT_SIGMA,
        })
    })
}

/// The filter a start begins from: position and yaw from the burst's
/// solution `start` (its covariance inflated for the motion during the
/// burst, kept between a floor and the configured start's σ), roll and
/// pitch from `q_ref`, the rest from the configured start
/// (`config.initial`), the blocks of `layout` switched on. With learned
/// range biases the start's error is correlated with them. Slow states
/// (IMU biases, barometer offset, pair slots) of a `carried` filter are
/// kept. The optional blocks switched on later are not set here.
pub fn start_filter(
    config: &Config,
    layout: &Layout,
    start: &Start,
    q_ref: &UnitQuaternion<f64>,
    carried: Option<&Ekf>,
) -> Ekf {
    // Learned biases carried over a restart: the burst's ranges carried
    // them too, so the start is corrected by them to first order
    // (−A Δ̂), and what is left of them is their carried uncertainty.
    let carried_biases = carried.filter(|_| layout.range_bias && !start.tdoa);
    let mut start = *start;
    if let Some(previous) = carried_biases {
        let biases = SVector::<f64, MAX_BIAS_PAIRS>::from_fn(|k, _| {
            if k < layout.pairs {
                previous.x.range_bias[k]
            } else {
                0.0
            }
        });
        let shift = start.bias_sensitivity * biases;
        start.p_tb_w -= shift.fixed_rows::<3>(0);
        start.yaw -= shift[3];
    }
    let start = &start;
    let x = NominalState {
        q_wb: yaw_rotation(start.yaw) * q_ref,
        p_tb_w: start.p_tb_w,
        ..NominalState::default()
    };
    let s = &config.initial;
    let mut p = ErrCov::zeros();
    let set = |p: &mut ErrCov, i: usize, sigma: f64| StateHelper::set_variance(p, i, sigma * sigma);
    set(&mut p, idx::ATT, s.attitude_sigma);
    set(&mut p, idx::ATT + 1, s.attitude_sigma);
    // Position and yaw as certain as the burst made them (inflated for the
    // motion during the burst), never more uncertain than the configured
    // start.
    let mut inflated = start.covariance * START_COVARIANCE_INFLATION;
    let (mut position_cap, mut yaw_cap) = (s.position_sigma.powi(2), s.yaw_sigma.powi(2));
    let mut bias_coupling = None;
    let markov_var = layout.range_markov.map_or(0.0, |(sigma, _)| sigma * sigma);
    let slot_var = if layout.range_bias {
        s.range_bias_sigma.powi(2) + markov_var
    } else {
        markov_var
    };
    // The slots' prior covariance: `slot_var` each, plus a requester's
    // common part shared by its slots when modelled.
    let slot_cov = match carried_biases {
        Some(previous) => SMatrix::<f64, MAX_BIAS_PAIRS, MAX_BIAS_PAIRS>::from_fn(|k, l| {
            if k < layout.pairs && l < layout.pairs {
                previous.p[(idx::RANGE_BIAS + k, idx::RANGE_BIAS + l)]
            } else {
                0.0
            }
        }),
        None => SMatrix::<f64, MAX_BIAS_PAIRS, MAX_BIAS_PAIRS>::from_fn(|k, l| {
            layout.pair_prior(k, l, slot_var)
        }),
    };
    // The slots' errors entered the burst: learned range biases, or the
    // links' errors held as consider states under a TDoA start (a range
    // start's Gauss–Markov range errors are left out: centimetres against
    // the start's 0.1 m floor).
    let coupled = layout.range_bias || (start.tdoa && layout.range_markov_considered().is_some());
    // A TDoA start's differences carry the links' constant offsets too.
    let anchor_var = match layout.anchor_offset {
        Some(sigma) if start.tdoa => sigma * sigma,
        _ => 0.0,
    };
    let mut anchor_coupling = None;
    if anchor_var > 0.0 && start.bias_sensitivity.iter().any(|a| *a != 0.0) {
        let a = start.bias_sensitivity;
        inflated += a * a.transpose() * anchor_var;
        anchor_coupling = Some(-a * anchor_var);
    }
    if coupled && start.bias_sensitivity.iter().any(|a| *a != 0.0) {
        // Unknown per-slot errors moved the start by A Δ: its error is
        // −A Δ, correlated with the slot states (Cov = −A Σ_Δ), and its
        // variance grows by A Σ_Δ Aᵀ.
        let a = start.bias_sensitivity;
        if layout.range_bias_common.is_some() || carried_biases.is_some() {
            inflated += a * slot_cov * a.transpose();
            bias_coupling = Some(-a * slot_cov);
        } else {
            inflated += a * a.transpose() * slot_var;
            bias_coupling = Some(-a * slot_var);
        }
        if layout.range_bias {
            // Biases of any size: the start can be anywhere, at any yaw.
            position_cap = START_UNBOUNDED_VARIANCE;
            yaw_cap = core::f64::consts::PI.powi(2);
        }
    }
    // The joint (p, yaw) block: its diagonal clamped, its off-diagonals
    // only where the bias coupling is modelled.
    let mut joint = inflated;
    for k in 0..3 {
        let floor = START_POSITION_SIGMA_FLOOR.powi(2);
        joint[(k, k)] = inflated[(k, k)].clamp(floor, position_cap.max(floor));
    }
    let yaw_floor = START_YAW_SIGMA_FLOOR.powi(2);
    joint[(3, 3)] = inflated[(3, 3)].clamp(yaw_floor, yaw_cap.max(yaw_floor));
    for (k, &i) in StateHelper::START_STATES.iter().enumerate() {
        StateHelper::set_variance(&mut p, i, joint[(k, k)]);
    }
    if bias_coupling.is_some() || anchor_coupling.is_some() {
        // The clamped variances' rows and columns scaled to match them, so
        // that the joint covariance stays positive semi-definite.
        let mut couplings: Vec<&mut SMatrix<f64, 4, MAX_BIAS_PAIRS>> = bias_coupling
            .iter_mut()
            .chain(anchor_coupling.iter_mut())
            .collect();
        crate::adapt::scale_start_block(&mut inflated, &mut couplings, &p);
        for r in 0..4 {
            for c in 0..4 {
                if r != c {
                    joint[(r, c)] = inflated[(r, c)];
                }
            }
        }
    }
    for k in 0..3 {
        set(&mut p, idx::VEL + k, s.velocity_sigma);
        if layout.inertial {
            set(&mut p, idx::GYRO_BIAS + k, s.gyro_bias_sigma);
            set(&mut p, idx::ACCEL_BIAS + k, s.accel_bias_sigma);
        }
        if layout.target_velocity {
            let fraction = crate::adapt::target_velocity_prior_fraction(k);
            set(
                &mut p,
                idx::TARGET_VEL + k,
                s.target_velocity_sigma * fraction,
            );
        }
    }
    if layout.uses_pair_slots() {
        for (k, i) in layout.pair_slots().enumerate() {
            for (l, j) in layout.pair_slots().enumerate() {
                p[(i, j)] = slot_cov[(k, l)];
            }
        }
    }
    if anchor_var > 0.0 {
        for i in layout.anchor_slots() {
            StateHelper::set_variance(&mut p, i, anchor_var);
        }
    }
    let states = StateHelper::START_STATES;
    if let Some(coupling) = bias_coupling {
        StateHelper::set_cross_with_slots(&mut p, &states, layout.pair_slots(), &coupling);
    }
    if let Some(coupling) = anchor_coupling {
        StateHelper::set_cross_with_slots(&mut p, &states, layout.anchor_slots(), &coupling);
    }
    if bias_coupling.is_some() || anchor_coupling.is_some() {
        StateHelper::set_joint(&mut p, &states, &joint);
    }
    let mut ekf = Ekf::new(x, p);
    if let Some(previous) = carried {
        // Biases learned before a restart stay learned, with their joint
        // covariance; the start is correlated with them through the slots
        // its burst's errors coupled it to.
        let mut coupled: Vec<usize> = Vec::new();
        if bias_coupling.is_some() {
            coupled.extend(layout.pair_slots());
        }
        if anchor_coupling.is_some() {
            coupled.extend(layout.anchor_slots());
        }
        StateHelper::carry_slow_states(&mut ekf, previous, &coupled);
    }
    ekf
}

#[cfg(test)]
mod tests {
    use super::*;

    fn range(pair_index: usize) -> BurstRange {
        BurstRange {
            pair: PairGeometry {
                a_i_b: Vector3::zeros(),
                a_j_t: Vector3::zeros(),
                q_wt: UnitQuaternion::identity(),
                offset: 0.0,
                bias_slot: None,
            },
            pair_index,
            range: 3.0,
        }
    }

    #[test]
    fn one_antennas_free_yaw_leaves_the_starts_position_bounded() {
        // One tag 9 cm off the body origin, eight room anchors, no heading:
        // the yaw moves the tag as a translation would, so the normal
        // equations alone are singular. Bounded by a uniform heading, the
        // start's position σ is the ranges' and the lever arm's, and its
        // sensitivity to the biases stays that of the geometry.
        let tag = Vector3::new(-0.0124, 0.0013, 0.0908);
        let p_true = Vector3::new(1.37, 0.01, 0.14);
        let anchors = [
            [-3.04, -4.03, 0.21],
            [-3.23, 3.76, 2.95],
            [3.68, 3.72, 0.17],
            [4.10, -4.27, 3.20],
            [-3.04, -4.41, 3.04],
            [3.92, -3.79, 0.20],
        ];
        let burst: Vec<BurstRange> = (0..24)
            .map(|k| {
                let j = k % anchors.len();
                let a_j_t = Vector3::from(anchors[j]);
                BurstRange {
                    pair: PairGeometry {
                        a_i_b: tag,
                        a_j_t,
                        q_wt: UnitQuaternion::identity(),
                        offset: 0.0,
                        bias_slot: Some(j),
                    },
                    pair_index: j,
                    range: (p_true + tag - a_j_t).norm() + 0.01 * ((k * 7 % 5) as f64 - 2.0),
                }
            })
            .collect();
        let start = multilaterate(&burst, &UnitQuaternion::identity(), &Priors::default())
            .expect("a start");
        assert!((start.p_tb_w - p_true).norm() < 0.1, "{:?}", start.p_tb_w);
        for k in 0..3 {
            let sigma = start.covariance[(k, k)].sqrt();
            assert!(sigma < 0.2, "axis {k}: σ {sigma} m");
        }
        // A bias on one pair moves it by less than the bias's own size
        // times the geometry's dilution (a few), not by kilometres.
        let worst = start.bias_sensitivity.fixed_rows::<3>(0).abs().max();
        assert!(worst < 3.0, "{:?}", start.bias_sensitivity);
    }

    #[test]
    fn a_range_burst_counts_pairs_by_index_and_slides_its_window() {
        let mut burst = RangeBurst::default();
        // Four pairs whose antennas coincide: they are still four pairs.
        for (k, pair) in [0, 1, 2].into_iter().enumerate() {
            burst.push(0.01 * k as f64, range(pair));
        }
        assert!(
            !burst.is_ready(0.02, 4),
            "three of four pairs, early in the window"
        );
        burst.push(0.03, range(3));
        assert!(burst.is_ready(0.03, 4));
        // A range past the window drops the older ones.
        burst.push(0.03 + INIT_WINDOW + 0.001, range(0));
        assert_eq!(burst.ranges().len(), 1);
        assert!(!burst.is_ready(0.03 + INIT_WINDOW + 0.001, 4));
        // Full: the oldest goes.
        burst.clear();
        for k in 0..BURST_CAPACITY + 3 {
            burst.push(1e-4 * k as f64, range(k % 2));
        }
        assert_eq!(burst.ranges().len(), BURST_CAPACITY);
        assert_eq!(burst.ranges()[0].pair_index, 1);
    }

    /// Eight anchors of a room, a tag inside; every ordered pair of
    /// distinct anchors once, each difference carrying its links' errors
    /// `g_b − g_a`: the anchors, the tag's position and the burst.
    fn room_burst(g: [f64; 8]) -> ([Vector3<f64>; 8], Vector3<f64>, Vec<BurstTdoa>) {
        let anchors = [
            Vector3::new(-3.0, -4.0, 0.2),
            Vector3::new(-3.2, 3.8, 2.9),
            Vector3::new(3.7, 3.7, 0.2),
            Vector3::new(4.1, -4.3, 3.2),
            Vector3::new(-3.0, -4.4, 3.0),
            Vector3::new(3.9, -3.8, 0.2),
            Vector3::new(4.1, 3.9, 3.1),
            Vector3::new(-3.2, 3.3, 0.2),
        ];
        let p_true = Vector3::new(0.4, -0.7, 1.3);
        let burst: Vec<BurstTdoa> = (0..8)
            .flat_map(|a| (0..8).filter(move |&b| b != a).map(move |b| (a, b)))
            .map(|(a, b)| BurstTdoa {
                geometry: crate::models::tdoa::TdoaGeometry {
                    a_i_b: Vector3::zeros(),
                    a_a_t: anchors[a],
                    a_b_t: anchors[b],
                    q_wt: UnitQuaternion::identity(),
                    offset: 0.0,
                    bias_slots: Some((a, b)),
                    anchor_slots: None,
                },
                responders: (a, b),
                diff: (p_true - anchors[b]).norm() - (p_true - anchors[a]).norm() + g[b] - g[a],
            })
            .collect();
        (anchors, p_true, burst)
    }

    #[test]
    fn a_tdoa_start_knows_how_the_links_errors_moved_it() {
        // The start moves by its sensitivity times the links' errors g.
        let g = [0.03, -0.02, 0.01, 0.04, -0.03, 0.02, -0.01, 0.0];
        let (anchors, p_true, burst) = room_burst(g);
        let start = multilaterate_tdoa(&burst, &UnitQuaternion::identity(), None).unwrap();
        assert!(start.tdoa && start.inlier_fraction == 1.0);
        let moved = start.p_tb_w - p_true;
        let predicted = start.bias_sensitivity.fixed_view::<3, MAX_BIAS_PAIRS>(0, 0)
            * nalgebra::SVector::<f64, MAX_BIAS_PAIRS>::from_column_slice(&g);
        assert!(moved.norm() > 0.005, "{moved:?}");
        assert!(
            (moved - predicted).norm() < 1e-3,
            "{moved:?} against {predicted:?}"
        );
        // A common error on every link cancels in every difference.
        let common = start.bias_sensitivity * nalgebra::SVector::<f64, MAX_BIAS_PAIRS>::repeat(1.0);
        assert!(common.norm() < 1e-9, "{common:?}");

        // The filter started there holds the links' changing errors and
        // their constant offsets, each correlated with the start as its
        // sensitivity says (Cov = −A σ², the same clamping scale on both),
        // and its covariance stays positive semi-definite.
        let mut config = Config::with_antennas(
            alloc::vec![[0.0; 3]],
            anchors.iter().map(|a| [a.x, a.y, a.z]).collect(),
        );
        config.noise.tdoa_link_correlated = 0.16;
        config.noise.tdoa_anchor_offset = 0.07;
        let layout = Layout::of(&config, &crate::rig::Rig::from_config(&config), true);
        let ekf = start_filter(&config, &layout, &start, &UnitQuaternion::identity(), None);
        let p = &ekf.p;
        let ratio = 0.07f64.powi(2) / 0.16f64.powi(2);
        let mut coupled = 0;
        for k in 0..MAX_BIAS_PAIRS {
            assert!(
                (p[(idx::ANCHOR_OFFSET + k, idx::ANCHOR_OFFSET + k)] - 0.07f64.powi(2)).abs()
                    < 1e-15
            );
            assert!(
                (p[(idx::RANGE_BIAS + k, idx::RANGE_BIAS + k)] - 0.16f64.powi(2)).abs() < 1e-15
            );
            for i in 0..3 {
                let link = p[(idx::POS + i, idx::RANGE_BIAS + k)];
                let offset = p[(idx::POS + i, idx::ANCHOR_OFFSET + k)];
                assert!(
                    (offset - ratio * link).abs() < 1e-12,
                    "{offset} against {link}"
                );
                assert_eq!(offset, p[(idx::ANCHOR_OFFSET + k, idx::POS + i)]);
                coupled += usize::from(offset.abs() > 1e-6);
            }
        }
        assert!(
            coupled > 12,
            "{coupled} of 24 position-offset terms coupled"
        );
        let dim = idx::ANCHOR_OFFSET + MAX_BIAS_PAIRS;
        let active = nalgebra::DMatrix::from_fn(dim, dim, |r, c| p[(r, c)]);
        let smallest = active.symmetric_eigen().eigenvalues.min();
        assert!(smallest > -1e-12, "smallest eigenvalue {smallest}");
    }

    #[test]
    fn a_restart_keeps_the_slow_states_joint_covariance() {
        // A filter that learned an accelerometer bias and a barometer
        // offset that move together (correlation 0.9), and a bias in body x
        // correlated with one link's error, restarts from a TDoA burst.
        let (anchors, _, burst) = room_burst([0.03, -0.02, 0.01, 0.04, -0.03, 0.02, -0.01, 0.0]);
        let start = multilaterate_tdoa(&burst, &UnitQuaternion::identity(), None).unwrap();
        let mut config = Config::with_antennas(
            alloc::vec![[0.0; 3]],
            anchors.iter().map(|a| [a.x, a.y, a.z]).collect(),
        );
        config.noise.tdoa_link_correlated = 0.16;
        config.noise.tdoa_anchor_offset = 0.07;
        let layout = Layout::of(&config, &crate::rig::Rig::from_config(&config), true);
        let fresh = start_filter(&config, &layout, &start, &UnitQuaternion::identity(), None);
        let mut previous = Ekf::new(NominalState::default(), ErrCov::zeros());
        for k in 0..idx::RANGE_BIAS {
            previous.p[(k, k)] = 0.01;
        }
        for k in layout.pair_slots().chain(layout.anchor_slots()) {
            previous.p[(k, k)] = fresh.p[(k, k)];
        }
        let (bz, b0, bx, link) = (
            idx::ACCEL_BIAS + 2,
            idx::BARO_OFFSET,
            idx::ACCEL_BIAS,
            idx::RANGE_BIAS,
        );
        previous.p[(bz, bz)] = 0.04;
        previous.p[(b0, b0)] = 0.25;
        previous.p[(bz, b0)] = 0.9 * 0.2 * 0.5;
        previous.p[(b0, bz)] = previous.p[(bz, b0)];
        previous.p[(bx, bx)] = 0.04;
        previous.p[(bx, link)] = 0.5 * 0.2 * 0.16;
        previous.p[(link, bx)] = previous.p[(bx, link)];
        previous.x.b_a = Vector3::new(0.3, 0.0, -0.1);

        let ekf = start_filter(
            &config,
            &layout,
            &start,
            &UnitQuaternion::identity(),
            Some(&previous),
        );
        let p = &ekf.p;
        assert_eq!(ekf.x.b_a, previous.x.b_a);
        let slow: Vec<usize> = (idx::GYRO_BIAS..idx::FLOW_SCALE + 1)
            .chain(layout.pair_slots())
            .chain(layout.anchor_slots())
            .collect();
        for &i in &slow {
            for &j in &slow {
                assert_eq!(p[(i, j)], previous.p[(i, j)], "({i}, {j})");
            }
        }
        // The bias in body x is correlated with the start through the link
        // the burst carried: Cov[s, b] = Cov[s, c] σ_c⁻² Cov[c, b].
        let through = previous.p[(bx, link)] / previous.p[(link, link)];
        let mut coupled = 0;
        for i in 0..3 {
            let expected = p[(idx::POS + i, link)] * through;
            assert!((p[(idx::POS + i, bx)] - expected).abs() < 1e-15);
            coupled += usize::from(expected.abs() > 1e-6);
        }
        assert!(coupled > 0, "the link moved the start");
        let active =
            nalgebra::DMatrix::from_fn(crate::state::ERR_DIM, crate::state::ERR_DIM, |r, c| {
                p[(r, c)]
            });
        let smallest = active.symmetric_eigen().eigenvalues.min();
        assert!(smallest > -1e-12, "smallest eigenvalue {smallest}");
    }

    #[test]
    fn a_tdoa_burst_needs_distinct_responder_pairs_over_most_of_the_window() {
        let mut burst = TdoaBurst::default();
        let diff = |responders| BurstTdoa {
            geometry: crate::models::tdoa::TdoaGeometry {
                a_i_b: Vector3::zeros(),
                a_a_t: Vector3::zeros(),
                a_b_t: Vector3::zeros(),
                q_wt: UnitQuaternion::identity(),
                offset: 0.0,
                bias_slots: None,
                anchor_slots: None,
            },
            responders,
            diff: 0.1,
        };
        for (k, pair) in [(0, 1), (1, 2), (2, 3), (0, 1)].into_iter().enumerate() {
            burst.push(0.06 * k as f64, diff(pair));
        }
        assert!(!burst.is_ready(0.27), "three distinct pairs");
        burst.push(0.27, diff((3, 0)));
        assert!(burst.is_ready(0.27));
        assert!(
            !burst.is_ready(0.2),
            "a burst spanning less than 0.8 of the window"
        );
    }
}
