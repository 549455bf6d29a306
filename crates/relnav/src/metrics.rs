//! Accuracy and consistency of an estimate against truth, as the paper's
//! scripts score it: the estimate interpolated linearly to each truth time,
//! error = truth − estimate, RMSE and SD per axis; and the position NEES.

use nalgebra::{Matrix3, Vector3};
#[cfg(not(feature = "std"))]
use num_traits::Float;

use crate::fusion::EstimateRow;

/// Scores of one estimate against truth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scores {
    /// RMSE per axis of `p_tb_w`, m.
    pub rmse: [f64; 3],
    /// Standard deviation (population) of the error per axis, m.
    pub sd: [f64; 3],
    /// `sqrt(mean |e|²)`, m.
    pub rmse_3d: f64,
    /// Mean position NEES `eᵀ P⁻¹ e` (3 degrees of freedom when consistent).
    pub nees_mean: f64,
    /// Number of truth samples scored.
    pub n: usize,
}

fn interpolate(rows: &[EstimateRow], t: f64) -> Option<EstimateRow> {
    let k = rows.partition_point(|r| r[0] < t);
    if k == 0 {
        return (rows.first()?[0] == t).then(|| rows[0]);
    }
    if k == rows.len() {
        return None;
    }
    let (a, b) = (&rows[k - 1], &rows[k]);
    let span = b[0] - a[0];
    let w = if span > 0.0 { (t - a[0]) / span } else { 0.0 };
    let mut out = *a;
    for (o, (x, y)) in out.iter_mut().zip(a.iter().zip(b.iter())) {
        *o = x + w * (y - x);
    }
    Some(out)
}

/// Scores `rows` against truth rows `t, px, py, pz, ...` with truth time in
/// `[from, to]`; truth outside the estimate's time span is not scored.
pub fn score(rows: &[EstimateRow], truth: &[[f64; 11]], from: f64, to: f64) -> Option<Scores> {
    let mut sum = Vector3::zeros();
    let mut sum_sq = Vector3::zeros();
    let mut nees = 0.0;
    let mut n = 0usize;
    for tr in truth.iter().filter(|r| r[0] >= from && r[0] <= to) {
        let Some(est) = interpolate(rows, tr[0]) else {
            continue;
        };
        let e = Vector3::new(tr[1] - est[1], tr[2] - est[2], tr[3] - est[3]);
        sum += e;
        sum_sq += e.component_mul(&e);
        let p = Matrix3::new(
            est[11], est[17], est[18], est[17], est[12], est[19], est[18], est[19], est[13],
        );
        if let Some(chol) = p.cholesky() {
            nees += e.dot(&chol.solve(&e));
        }
        n += 1;
    }
    if n == 0 {
        return None;
    }
    let nf = n as f64;
    let mean = sum / nf;
    let ms = sum_sq / nf;
    Some(Scores {
        rmse: [ms.x.sqrt(), ms.y.sqrt(), ms.z.sqrt()],
        sd: [
            (ms.x - mean.x * mean.x).max(0.0).sqrt(),
            (ms.y - mean.y * mean.y).max(0.0).sqrt(),
            (ms.z - mean.z * mean.z).max(0.0).sqrt(),
        ],
        rmse_3d: (ms.x + ms.y + ms.z).sqrt(),
        nees_mean: nees / nf,
        n,
    })
}
