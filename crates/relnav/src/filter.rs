//! Error-state EKF mechanics: covariance propagation with a block-sparse
//! transition, the Joseph-form update with χ² gating, and injection.
//!
//! Formulation after Solà, "Quaternion kinematics for the error-state Kalman
//! filter" (2017): the nominal state integrates the motion model, the error
//! state's covariance is propagated with the linearised transition `F` and
//! corrected by measurements; each correction is injected into the nominal
//! state and the error reset to zero. The reset Jacobian `I − [½δθ]×` is
//! taken as identity (its effect is second order in the correction).

use nalgebra::{Matrix3, SMatrix, SVector};
#[cfg(not(feature = "std"))]
use num_traits::Float;

use crate::state::{ErrCov, ErrJac, ErrVec, NominalState, ERR_DIM};

/// What happened to a measurement offered to the filter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Outcome {
    /// Fused; carries the normalised innovation squared `νᵀ S⁻¹ ν`.
    Fused(f64),
    /// Rejected by the χ² gate; carries the normalised innovation squared.
    Gated(f64),
    /// Not usable: a singular innovation covariance or a non-finite result.
    Invalid,
    /// Deliberately not fused (a model's validity condition failed, e.g. too
    /// much tilt for the rangefinder, or the filter is not yet initialised).
    Skipped,
}

/// The error states an update holds (Schmidt's consider update): their
/// uncertainty enters `S` and their correlations with the others are kept,
/// but their gain rows are zero, so they are neither corrected nor made more
/// certain; or, in groups, all but the group's common mode.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Held {
    /// The held error states.
    pub slots: core::ops::Range<usize>,
    /// 0, or the size of the consecutive groups `slots` fall in: each
    /// group's common mode is learned (every row of the group gets the
    /// group's mean gain row, the gain restricted to moving the group's
    /// states together), the rest held.
    pub common_group: usize,
}

impl Held {
    /// The states `slots`, held entirely.
    pub fn slots(slots: core::ops::Range<usize>) -> Self {
        Self {
            slots,
            common_group: 0,
        }
    }

    /// Nothing held.
    pub fn none() -> Self {
        Self::default()
    }

    /// The held states below `dim`, in their groups: consecutive runs of
    /// [`Held::common_group`] states (the last may be shorter), or, with
    /// no common mode, one run of all of them.
    pub fn groups(&self, dim: usize) -> impl Iterator<Item = core::ops::Range<usize>> {
        let slots = self.slots.start..self.slots.end.min(dim);
        let size = if self.common_group > 0 {
            self.common_group
        } else {
            slots.len().max(1)
        };
        slots
            .clone()
            .step_by(size)
            .map(move |start| start..(start + size).min(slots.end))
    }
}

/// A robust loss for the measurement update: iteratively reweighted least
/// squares on the normalised innovation, inflating `R` by `1/w`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RobustLoss {
    /// Plain least squares (weight 1).
    None,
    /// Huber with threshold `k` (normalised units): `w = min(1, k/|e|)`.
    Huber(f64),
    /// Geman–McClure with scale `c`: `w = 1 / (1 + e²/c²)²`, redescending, so
    /// gross outliers lose almost all influence.
    GemanMcClure(f64),
    /// Cauchy with scale `c`: `w = 1 / (1 + e²/c²)`, the IRLS weight of a
    /// Student-t noise with one degree of freedom.
    Cauchy(f64),
}

impl RobustLoss {
    /// The IRLS weight of a normalised innovation magnitude `e`.
    pub fn weight(&self, e: f64) -> f64 {
        match *self {
            RobustLoss::None => 1.0,
            RobustLoss::Huber(k) => {
                if e <= k {
                    1.0
                } else {
                    k / e
                }
            }
            RobustLoss::GemanMcClure(c) => {
                let q = 1.0 + (e * e) / (c * c);
                1.0 / (q * q)
            }
            RobustLoss::Cauchy(c) => 1.0 / (1.0 + (e * e) / (c * c)),
        }
    }
}

/// Reweighting iterations of the robust update.
const IRLS_ITERATIONS: usize = 4;
/// Smallest weight: `R` is inflated at most this many times (keeps `S`
/// finite and the update well conditioned).
const MIN_ROBUST_WEIGHT: f64 = 1e-4;

/// A transition `F = I + Σ_k E_{r_k} B_k E_{c_k}ᵀ`: identity plus 3×3 blocks
/// `B_k` at (row block `r_k`, column block `c_k`). Propagating with it costs
/// O(blocks · n) instead of the O(n³) of a dense product.
#[derive(Clone, Debug, Default)]
pub struct BlockTransition {
    blocks: [(usize, usize, Matrix3<f64>); Self::MAX_BLOCKS],
    len: usize,
}

impl BlockTransition {
    /// Most blocks a transition may have.
    pub const MAX_BLOCKS: usize = 8;

    /// Adds block `b` at error-state rows `row..row+3`, columns `col..col+3`
    /// (to the identity, so a diagonal block holds `F_kk − I`).
    pub fn add(&mut self, row: usize, col: usize, b: Matrix3<f64>) {
        assert!(self.len < Self::MAX_BLOCKS, "too many transition blocks");
        self.blocks[self.len] = (row, col, b);
        self.len += 1;
    }

    /// The dense matrix (for tests).
    pub fn dense(&self) -> ErrCov {
        let mut f = ErrCov::identity();
        for (row, col, b) in &self.blocks[..self.len] {
            let mut view = f.fixed_view_mut::<3, 3>(*row, *col);
            view += b;
        }
        f
    }

    /// `M ← F M` in place over the first `dim` columns (the rows pass of
    /// [`BlockTransition::propagate`] alone): accumulates a product of
    /// transitions, e.g. for a smoother.
    pub fn apply_left(&self, m: &mut ErrCov, dim: usize) {
        let dim = dim.min(ERR_DIM);
        let blocks = &self.blocks[..self.len];
        let mut deltas = [[[0.0f64; 3]; ERR_DIM]; Self::MAX_BLOCKS];
        for (delta, &(_, col, ref b)) in deltas.iter_mut().zip(blocks) {
            for (c, d) in delta.iter_mut().enumerate().take(dim) {
                for (i, di) in d.iter_mut().enumerate() {
                    *di = b[(i, 0)] * m[(col, c)]
                        + b[(i, 1)] * m[(col + 1, c)]
                        + b[(i, 2)] * m[(col + 2, c)];
                }
            }
        }
        for (delta, &(row, _, _)) in deltas.iter().zip(blocks) {
            for (c, d) in delta.iter().enumerate().take(dim) {
                for (i, di) in d.iter().enumerate() {
                    m[(row + i, c)] += di;
                }
            }
        }
    }

    /// `P ← F P Fᵀ` in place: first the rows (`F P`), then the columns
    /// (`(F P) Fᵀ`), each block's contribution computed from the matrix
    /// before that pass. Symmetric up to rounding; the next update mirrors
    /// it exactly.
    pub fn propagate(&self, p: &mut ErrCov) {
        self.propagate_active(p, ERR_DIM);
    }

    /// As [`BlockTransition::propagate`] when only the first `dim` error
    /// states are active (the rest of `P` is zero and stays zero).
    pub fn propagate_active(&self, p: &mut ErrCov, dim: usize) {
        let dim = dim.min(ERR_DIM);
        let blocks = &self.blocks[..self.len];
        // Rows: (F P)[r_k] = P[r_k] + B_k P[c_k], from P before the pass.
        self.apply_left(p, dim);
        let mut deltas = [[[0.0f64; 3]; ERR_DIM]; Self::MAX_BLOCKS];
        // Columns: (F P Fᵀ)[:, r_k] = (F P)[:, r_k] + (F P)[:, c_k] B_kᵀ.
        for (delta, &(_, col, ref b)) in deltas.iter_mut().zip(blocks) {
            for (r, d) in delta.iter_mut().enumerate().take(dim) {
                for (i, di) in d.iter_mut().enumerate() {
                    *di = p[(r, col)] * b[(i, 0)]
                        + p[(r, col + 1)] * b[(i, 1)]
                        + p[(r, col + 2)] * b[(i, 2)];
                }
            }
        }
        for (delta, &(row, _, _)) in deltas.iter().zip(blocks) {
            for (r, d) in delta.iter().enumerate().take(dim) {
                for (i, di) in d.iter().enumerate() {
                    p[(r, row + i)] += di;
                }
            }
        }
    }
}

/// True when every value is finite (over a slice: a matrix's own iterator
/// is several times slower in the update's hot path).
pub(crate) fn all_finite(values: &[f64]) -> bool {
    values.iter().all(|v| v.is_finite())
}

/// `U = P Hᵀ` when only the first `dim` error states are active (`P` is
/// zero outside its leading `dim × dim` block but for the diagonal, so
/// `U`'s other rows are zero), summing only the columns of `P` that `H`
/// touches (models are sparse): each is added in turn, `u += h_mj p_j`,
/// whole columns of fixed length, so the sums vectorise.
pub(crate) fn p_ht<const M: usize>(
    p: &ErrCov,
    h: &ErrJac<M>,
    dim: usize,
) -> SMatrix<f64, ERR_DIM, M> {
    let mut u = SMatrix::<f64, ERR_DIM, M>::zeros();
    for (m, u_m) in u.as_mut_slice().chunks_exact_mut(ERR_DIM).enumerate() {
        for (j, p_j) in p.as_slice().chunks_exact(ERR_DIM).enumerate().take(dim) {
            let h_mj = h[(m, j)];
            if h_mj != 0.0 {
                for (y, x) in u_m.iter_mut().zip(p_j) {
                    *y += h_mj * x;
                }
            }
        }
    }
    u
}

/// The filter: nominal state and error-state covariance.
#[derive(Clone, Debug)]
pub struct Ekf {
    /// Nominal state.
    pub x: NominalState,
    /// Error-state covariance.
    pub p: ErrCov,
    /// Only the first `active_dim` error states take part in propagation and
    /// updates; the covariance of the others is zero (switched-off blocks).
    pub active_dim: usize,
    /// Sum of the log-likelihoods `ln N(ν; 0, S)` of every measurement
    /// offered since the filter was made (fused or gated; the normalised
    /// innovation squared capped at the gate, so one outlier costs what
    /// any rejected measurement costs). The weight of this filter in a
    /// Gaussian-sum bank.
    pub log_likelihood: f64,
}

impl Ekf {
    /// A filter at `x` with covariance `p`.
    pub fn new(x: NominalState, p: ErrCov) -> Self {
        Self {
            x,
            p,
            active_dim: ERR_DIM,
            log_likelihood: 0.0,
        }
    }

    /// Fuses a measurement with innovation `ν = z − h(x)`, Jacobian
    /// `H = ∂h/∂δx` and noise covariance `R`, unless its normalised
    /// innovation squared exceeds `gate`.
    ///
    /// The covariance update is the Joseph form
    /// `P⁺ = (I − KH) P (I − KH)ᵀ + K R Kᵀ`, expanded as
    /// `P − K Uᵀ − U Kᵀ + K S Kᵀ` with `U = P Hᵀ`, `S = H U + R`: exact for any
    /// gain and O(M n²) rather than O(n³).
    pub fn update<const M: usize>(
        &mut self,
        innovation: &SVector<f64, M>,
        h: &ErrJac<M>,
        r: &SMatrix<f64, M, M>,
        gate: f64,
    ) -> Outcome {
        self.update_robust(innovation, h, r, gate, RobustLoss::None)
    }

    /// As [`Ekf::update`] with a robust loss: after the χ² gate (on the
    /// unweighted innovation), the weight `w` is iterated to the fixed point
    /// `w = ψ(√(νᵀ S_w⁻¹ ν))`, `S_w = H P Hᵀ + R/w`, and the update made with
    /// `R/w`. Inliers keep `w = 1`; an outlier that passes the gate moves the
    /// state as if its noise were `1/√w` times larger.
    pub fn update_robust<const M: usize>(
        &mut self,
        innovation: &SVector<f64, M>,
        h: &ErrJac<M>,
        r: &SMatrix<f64, M, M>,
        gate: f64,
        loss: RobustLoss,
    ) -> Outcome {
        self.update_considering(innovation, h, r, gate, loss, 0..0)
    }

    /// As [`Ekf::update_robust`], with the error states `consider` held
    /// (Schmidt's consider update): their uncertainty enters `S` and their
    /// correlations with the others are kept, but their gain rows are zero,
    /// so they are neither corrected nor made more certain. The Joseph form
    /// is exact for this gain too, so `P` stays the covariance of the error.
    pub fn update_considering<const M: usize>(
        &mut self,
        innovation: &SVector<f64, M>,
        h: &ErrJac<M>,
        r: &SMatrix<f64, M, M>,
        gate: f64,
        loss: RobustLoss,
        consider: core::ops::Range<usize>,
    ) -> Outcome {
        let u = self.p_ht(h);
        self.update_given_p_ht(innovation, h, &u, r, gate, loss, &Held::slots(consider))
    }

    /// `U = P Hᵀ` of this filter's covariance ([`p_ht`] over the active
    /// states).
    pub(crate) fn p_ht<const M: usize>(&self, h: &ErrJac<M>) -> SMatrix<f64, ERR_DIM, M> {
        p_ht(&self.p, h, self.active_dim.min(ERR_DIM))
    }

    /// As [`Ekf::update_considering`], given `u = P Hᵀ` of the current `P`
    /// ([`Ekf::p_ht`]), for a caller that needs it too.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn update_given_p_ht<const M: usize>(
        &mut self,
        innovation: &SVector<f64, M>,
        h: &ErrJac<M>,
        u: &SMatrix<f64, ERR_DIM, M>,
        r: &SMatrix<f64, M, M>,
        gate: f64,
        loss: RobustLoss,
        held: &Held,
    ) -> Outcome {
        if !all_finite(innovation.as_slice()) || !all_finite(h.as_slice()) {
            return Outcome::Invalid;
        }
        let dim = self.active_dim.min(ERR_DIM);
        let u = *u;
        let hph: SMatrix<f64, M, M> = h * u;
        let mut s: SMatrix<f64, M, M> = hph + r;
        let Some(mut chol) = s.cholesky() else {
            return Outcome::Invalid;
        };
        let nis = innovation.dot(&chol.solve(innovation));
        if !nis.is_finite() {
            return Outcome::Invalid;
        }
        let l = chol.l_dirty();
        let log_det: f64 = (0..M).map(|i| 2.0 * l[(i, i)].ln()).sum();
        self.log_likelihood -=
            0.5 * (nis.min(gate) + log_det + M as f64 * (core::f64::consts::TAU).ln());
        if nis > gate {
            return Outcome::Gated(nis);
        }
        let first_weight = match loss {
            RobustLoss::None => 1.0,
            _ => loss.weight(nis.sqrt()).max(MIN_ROBUST_WEIGHT),
        };
        // An inlier (w = 1) is its own fixed point: S and its factor stand.
        if first_weight != 1.0 {
            let mut weight = first_weight;
            for _ in 0..IRLS_ITERATIONS {
                let s_w = hph + r / weight;
                let Some(c) = s_w.cholesky() else {
                    return Outcome::Invalid;
                };
                let nis_w = innovation.dot(&c.solve(innovation));
                let next = loss.weight(nis_w.max(0.0).sqrt()).max(MIN_ROBUST_WEIGHT);
                if next == weight {
                    break; // the fixed point: further iterations change nothing
                }
                weight = next;
            }
            s = hph + r / weight;
            let Some(c) = s.cholesky() else {
                return Outcome::Invalid;
            };
            chol = c;
        }
        // K = U S⁻¹, computed as (S⁻¹ Uᵀ)ᵀ since S is symmetric, over the
        // active rows (U's others are zero, and so are K's).
        let mut k_t = u.transpose();
        chol.solve_mut(&mut k_t.columns_mut(0, dim));
        let mut k: SMatrix<f64, ERR_DIM, M> = k_t.transpose();
        // Held rows get no gain; a group whose common mode is learned moves
        // together by its mean gain row, a gain like any other, so the
        // Joseph form below stays exact.
        for group in held.groups(ERR_DIM) {
            let mut mean = SMatrix::<f64, 1, M>::zeros();
            if held.common_group > 0 {
                for i in group.clone() {
                    mean += k.row(i);
                }
                mean /= group.len() as f64;
            }
            for i in group {
                k.row_mut(i).copy_from(&mean);
            }
        }
        // P − K Uᵀ − U Kᵀ + K S Kᵀ = P − K Uᵀ − A Kᵀ with A = U − K S.
        let a: SMatrix<f64, ERR_DIM, M> = u - k * s;
        let dx: ErrVec = k * innovation;
        // Entry (r, c) of K Uᵀ + A Kᵀ from the rows of K, U and A.
        let rows = |m: &SMatrix<f64, ERR_DIM, M>| -> [[f64; M]; ERR_DIM] {
            core::array::from_fn(|r| core::array::from_fn(|j| m[(r, j)]))
        };
        let (k_rows, u_rows, a_rows) = (rows(&k), rows(&u), rows(&a));
        let entry = |k_r: &[f64; M], a_r: &[f64; M], u_c: &[f64; M], k_c: &[f64; M]| {
            let mut sum = 0.0;
            for m in 0..M {
                sum += k_r[m] * u_c[m] + a_r[m] * k_c[m];
            }
            sum
        };
        let mut diagonal = [0.0f64; ERR_DIM];
        for (i, d) in diagonal.iter_mut().enumerate().take(dim) {
            *d = self.p[(i, i)] - entry(&k_rows[i], &a_rows[i], &u_rows[i], &k_rows[i]);
        }
        let diagonal_ok = diagonal[..dim].iter().all(|d| *d >= 0.0 && d.is_finite());
        if !diagonal_ok || !all_finite(dx.as_slice()) {
            return Outcome::Invalid;
        }
        let mut x_new = self.x.clone();
        x_new.inject(&dx);
        if !x_new.is_finite() {
            return Outcome::Invalid;
        }
        self.x = x_new;
        // Upper triangle from the pre-update P, mirrored: exactly symmetric.
        let p = self.p.as_mut_slice();
        for (c, &on_diagonal) in diagonal.iter().enumerate().take(dim) {
            let (u_c, k_c) = (&u_rows[c], &k_rows[c]);
            for (r, (k_r, a_r)) in k_rows.iter().zip(&a_rows).enumerate().take(c) {
                let (rc, cr) = (c * ERR_DIM + r, r * ERR_DIM + c);
                let value = 0.5 * (p[rc] + p[cr]) - entry(k_r, a_r, u_c, k_c);
                p[rc] = value;
                p[cr] = value;
            }
            p[c * ERR_DIM + c] = on_diagonal;
        }
        Outcome::Fused(nis)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::state::idx;

    fn random_spd(seed: u64) -> ErrCov {
        // A deterministic SPD matrix: A Aᵀ + I.
        let mut a = ErrCov::zeros();
        let mut state = seed;
        for v in a.iter_mut() {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            *v = ((state >> 33) as f64 / (1u64 << 31) as f64) - 0.5;
        }
        a * a.transpose() + ErrCov::identity()
    }

    #[test]
    fn block_propagation_equals_dense_product() {
        let p0 = random_spd(7);
        let mut f = BlockTransition::default();
        f.add(
            0,
            0,
            Matrix3::new(0.1, 0.2, 0.0, -0.3, 0.0, 0.1, 0.0, 0.05, -0.02),
        );
        f.add(0, 9, Matrix3::identity() * -0.01);
        f.add(
            3,
            0,
            Matrix3::new(0.0, 0.4, -0.2, 0.1, 0.0, 0.3, 0.2, -0.1, 0.0),
        );
        f.add(6, 3, Matrix3::identity() * 0.01);
        let dense = f.dense();
        let expected = dense * p0 * dense.transpose();
        let mut p = p0;
        f.propagate(&mut p);
        assert!((p - expected).abs().max() < 1e-12);
        // Applied twice, in place, it stays equal to the dense products.
        f.propagate(&mut p);
        let expected = dense * expected * dense.transpose();
        assert!((p - expected).abs().max() < 1e-10);
    }

    #[test]
    fn joseph_update_matches_textbook_form() {
        let p0 = random_spd(11);
        let mut ekf = Ekf::new(NominalState::default(), p0);
        let mut h = ErrJac::<2>::zeros();
        h[(0, 6)] = 1.0;
        h[(1, 7)] = 0.5;
        h[(1, 0)] = -0.3;
        let r = SMatrix::<f64, 2, 2>::identity() * 0.01;
        let nu = SVector::<f64, 2>::new(0.1, -0.05);
        let s = h * p0 * h.transpose() + r;
        let k = p0 * h.transpose() * s.try_inverse().unwrap();
        let i_kh = ErrCov::identity() - k * h;
        let expected = i_kh * p0 * i_kh.transpose() + k * r * k.transpose();
        assert!(matches!(
            ekf.update(&nu, &h, &r, f64::INFINITY),
            Outcome::Fused(_)
        ));
        assert!((ekf.p - expected).abs().max() < 1e-10);
        let dx = k * nu;
        assert!((ekf.x.p_tb_w.x - dx[6]).abs() < 1e-12);
    }

    #[test]
    fn consider_update_is_the_joseph_form_of_the_gain_with_held_rows_zero() {
        let p0 = random_spd(3) * 0.01;
        let mut h = ErrJac::<1>::zeros();
        for (j, v) in [
            (6, 0.6),
            (7, -0.3),
            (8, 0.74),
            (0, 0.1),
            (idx::RANGE_BIAS, 1.0),
        ] {
            h[(0, j)] = v;
        }
        let r = SMatrix::<f64, 1, 1>::new(0.0009);
        let nu = SVector::<f64, 1>::new(0.05);
        let mut ekf = Ekf::new(NominalState::default(), p0);
        let held = idx::RANGE_BIAS..ERR_DIM;
        let outcome =
            ekf.update_considering(&nu, &h, &r, f64::INFINITY, RobustLoss::None, held.clone());
        assert!(matches!(outcome, Outcome::Fused(_)));
        // Dense reference: K = P Hᵀ S⁻¹ with the held rows zeroed, Joseph form.
        let s = (h * p0 * h.transpose() + r)[(0, 0)];
        let mut k = p0 * h.transpose() / s;
        for i in held.clone() {
            k[(i, 0)] = 0.0;
        }
        let i_kh = ErrCov::identity() - k * h;
        let expected = i_kh * p0 * i_kh.transpose() + k * r * k.transpose();
        assert!((ekf.p - expected).abs().max() < 1e-12);
        // Held states: estimate unchanged, their block of P unchanged.
        assert!(ekf.x.range_bias.iter().all(|&b| b == 0.0));
        for i in held.clone() {
            for j in held.clone() {
                assert_eq!(ekf.p[(i, j)], p0[(i, j)]);
            }
        }
        // Without holding, the bias is corrected and made more certain.
        let mut free = Ekf::new(NominalState::default(), p0);
        free.update(&nu, &h, &r, f64::INFINITY);
        assert!(
            free.x.range_bias[0] != 0.0
                && free.p[(idx::RANGE_BIAS, idx::RANGE_BIAS)]
                    < p0[(idx::RANGE_BIAS, idx::RANGE_BIAS)]
        );
    }

    #[test]
    fn a_held_groups_common_mode_moves_its_states_together_by_their_mean_gain() {
        let p0 = random_spd(5) * 0.01;
        let mut h = ErrJac::<1>::zeros();
        for (j, v) in [(6, 0.6), (7, -0.3), (8, 0.74), (idx::RANGE_BIAS + 1, 1.0)] {
            h[(0, j)] = v;
        }
        let r = SMatrix::<f64, 1, 1>::new(0.0009);
        let nu = SVector::<f64, 1>::new(0.05);
        // Two groups of four slots: the update's slot is in the first.
        let held = Held {
            slots: idx::RANGE_BIAS..idx::RANGE_BIAS + 8,
            common_group: 4,
        };
        let mut ekf = Ekf::new(NominalState::default(), p0);
        let u = ekf.p_ht(&h);
        let outcome =
            ekf.update_given_p_ht(&nu, &h, &u, &r, f64::INFINITY, RobustLoss::None, &held);
        assert!(matches!(outcome, Outcome::Fused(_)));
        // Dense reference: each group's gain rows replaced by their mean.
        let s = (h * p0 * h.transpose() + r)[(0, 0)];
        let mut k = p0 * h.transpose() / s;
        for group in [0..4, 4..8] {
            let rows = group.clone().map(|g| idx::RANGE_BIAS + g);
            let mean = rows.clone().map(|i| k[(i, 0)]).sum::<f64>() / 4.0;
            for i in rows {
                k[(i, 0)] = mean;
            }
        }
        let i_kh = ErrCov::identity() - k * h;
        let expected = i_kh * p0 * i_kh.transpose() + k * r * k.transpose();
        assert!((ekf.p - expected).abs().max() < 1e-12);
        // Each group moved as one, the first by more than nothing.
        let b = ekf.x.range_bias;
        assert!(
            b[0] != 0.0 && b[..4].iter().all(|&v| (v - b[0]).abs() < 1e-15),
            "{b:?}"
        );
        assert!(b[4..8].iter().all(|&v| (v - b[4]).abs() < 1e-15), "{b:?}");
        // A Joseph form of some gain: the covariance stays positive semi-definite.
        let dense = nalgebra::DMatrix::from_fn(ERR_DIM, ERR_DIM, |r, c| ekf.p[(r, c)]);
        assert!(dense.symmetric_eigen().eigenvalues.min() > -1e-12);
    }

    #[test]
    fn gate_rejects_large_innovation_and_leaves_state_alone() {
        let mut ekf = Ekf::new(NominalState::default(), ErrCov::identity() * 0.01);
        let mut h = ErrJac::<1>::zeros();
        h[(0, 6)] = 1.0;
        let r = SMatrix::<f64, 1, 1>::new(0.01);
        let nu = SVector::<f64, 1>::new(10.0);
        assert!(matches!(ekf.update(&nu, &h, &r, 9.0), Outcome::Gated(_)));
        assert_eq!(ekf.x, NominalState::default());
    }

    #[test]
    fn robust_update_moves_less_on_an_outlier_and_equally_on_an_inlier() {
        let p0 = ErrCov::identity() * 0.01;
        let mut h = ErrJac::<1>::zeros();
        h[(0, 6)] = 1.0;
        let r = SMatrix::<f64, 1, 1>::new(0.01);
        let step = |nu: f64, loss: RobustLoss| {
            let mut ekf = Ekf::new(NominalState::default(), p0);
            ekf.update_robust(&SVector::<f64, 1>::new(nu), &h, &r, f64::INFINITY, loss);
            ekf.x.p_tb_w.x
        };
        // Inlier (0.5σ of S): identical to least squares.
        assert_eq!(
            step(0.07, RobustLoss::Huber(1.5)),
            step(0.07, RobustLoss::None)
        );
        // Outlier (10σ): Huber moves less, Geman–McClure far less.
        let ls = step(1.4, RobustLoss::None);
        let huber = step(1.4, RobustLoss::Huber(1.5));
        let gm = step(1.4, RobustLoss::GemanMcClure(2.0));
        assert!(
            huber < 0.5 * ls && gm < 0.1 * ls,
            "ls {ls} huber {huber} gm {gm}"
        );
        assert!(gm > 0.0);
    }

    #[test]
    fn nan_innovation_is_invalid_and_harmless() {
        let mut ekf = Ekf::new(NominalState::default(), ErrCov::identity());
        let mut h = ErrJac::<1>::zeros();
        h[(0, 6)] = 1.0;
        let r = SMatrix::<f64, 1, 1>::new(0.01);
        let nu = SVector::<f64, 1>::new(f64::NAN);
        assert_eq!(ekf.update(&nu, &h, &r, f64::INFINITY), Outcome::Invalid);
        assert!(ekf.x.is_finite());
    }
}
