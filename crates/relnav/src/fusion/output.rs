//! The engine's output: the estimate row (position, velocity, attitude,
//! their covariance terms) and its protection levels.

#[cfg(not(feature = "std"))]
use num_traits::Float;

use crate::filter::Ekf;
use crate::state::{idx, ErrCov};

/// Column names of an estimate row (the log format's estimate file).
pub const ESTIMATE_COLUMNS: [&str; 22] = [
    "t", "px", "py", "pz", "vx", "vy", "vz", "qw", "qx", "qy", "qz", "var_px", "var_py", "var_pz",
    "var_vx", "var_vy", "var_vz", "cov_pxpy", "cov_pxpz", "cov_pypz", "hpl", "vpl",
];

/// One estimate: see [`ESTIMATE_COLUMNS`]; `p_tb_w` (m), `v_tb_w` (m/s),
/// `q_wb` (w-first), position and velocity covariance terms, then the
/// horizontal and vertical protection levels (m) at [`INTEGRITY_RISK`]
/// together.
pub type EstimateRow = [f64; ESTIMATE_COLUMNS.len()];

/// Probability, per row, that the position error exceeds a protection level
/// (horizontal or vertical) while the covariance is right; allocated half
/// to each direction.
pub const INTEGRITY_RISK: f64 = 1.0e-3;
/// `√(−2 ln (INTEGRITY_RISK / 2))`: a 2D Gaussian error leaves the circle of
/// this many σ of its largest axis with probability at most
/// `INTEGRITY_RISK / 2`.
pub const HPL_SIGMAS: f64 = 3.898_949_207_040_81;
/// `Φ⁻¹(1 − INTEGRITY_RISK / 4)`: a 1D Gaussian error exceeds this many σ
/// in magnitude with probability `INTEGRITY_RISK / 2`.
pub const VPL_SIGMAS: f64 = 3.480_756_404_346_242;

/// Horizontal and vertical protection levels of a position covariance
/// (m): [`HPL_SIGMAS`] times the σ of the horizontal covariance's major
/// axis, [`VPL_SIGMAS`] times the vertical σ.
pub fn protection_levels(p: &ErrCov) -> (f64, f64) {
    protection_levels_of(
        p[(idx::POS, idx::POS)],
        p[(idx::POS, idx::POS + 1)],
        p[(idx::POS + 1, idx::POS + 1)],
        p[(idx::POS + 2, idx::POS + 2)],
    )
}

/// [`protection_levels`] from the position covariance's terms (m²): the
/// horizontal block `[[var_x, cov_xy], [cov_xy, var_y]]` and `var_z`.
pub fn protection_levels_of(var_x: f64, cov_xy: f64, var_y: f64, var_z: f64) -> (f64, f64) {
    let (a, b, c) = (var_x, cov_xy, var_y);
    let major = 0.5 * (a + c) + (0.25 * (a - c) * (a - c) + b * b).sqrt();
    (
        HPL_SIGMAS * major.max(0.0).sqrt(),
        VPL_SIGMAS * var_z.max(0.0).sqrt(),
    )
}

/// The estimate row of a filter at time `t`.
pub fn estimate_row(t: f64, ekf: &Ekf) -> EstimateRow {
    let x = &ekf.x;
    let p = &ekf.p;
    let (pi, vi) = (idx::POS, idx::VEL);
    let (hpl, vpl) = protection_levels(p);
    [
        t,
        x.p_tb_w.x,
        x.p_tb_w.y,
        x.p_tb_w.z,
        x.v_tb_w.x,
        x.v_tb_w.y,
        x.v_tb_w.z,
        x.q_wb.w,
        x.q_wb.i,
        x.q_wb.j,
        x.q_wb.k,
        p[(pi, pi)],
        p[(pi + 1, pi + 1)],
        p[(pi + 2, pi + 2)],
        p[(vi, vi)],
        p[(vi + 1, vi + 1)],
        p[(vi + 2, vi + 2)],
        p[(pi, pi + 1)],
        p[(pi, pi + 2)],
        p[(pi + 1, pi + 2)],
        hpl,
        vpl,
    ]
}
