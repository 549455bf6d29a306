//! The estimate in the autopilots' frames, and its accuracy.
//!
//! relnav's frames (`relnav` crate docs): `w` world, z up; `b` body, x
//! forward, y left, z up. For MAVLink, `w` is taken as east-north-up — true
//! when the heading comes from the magnetometer with `mag_field_w` the local
//! field in ENU — and mapped to north-east-down; the body goes to
//! forward-right-down. Both maps are 180° rotations, proper rotations.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use relnav::filter::Ekf;
use relnav::fusion::ESTIMATE_COLUMNS;
use relnav::state::idx;

/// `R_ned_enu`: ENU vectors into NED (x ↔ y, z → −z).
pub fn ned_from_enu() -> Matrix3<f64> {
    Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0)
}

/// `R_frd_flu`: body x-forward/y-left/z-up vectors into forward-right-down.
pub fn frd_from_flu() -> Matrix3<f64> {
    Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0))
}

/// What the MAVLink messages are built from: one sampled filter state.
#[derive(Clone, Debug, PartialEq)]
pub struct Snapshot {
    /// Time of validity, s (the sensors' clock).
    pub t: f64,
    /// MAV relative to the target, w, m.
    pub p_tb_w: Vector3<f64>,
    /// MAV velocity relative to the target, w, m/s.
    pub v_tb_w: Vector3<f64>,
    /// Attitude, body to w.
    pub q_wb: UnitQuaternion<f64>,
    /// Covariance of `[δθ_b, p_tb_w]` (attitude error in b, rad; position, m).
    pub cov_att_pos: nalgebra::Matrix6<f64>,
    /// Covariance of `v_tb_w`, m²/s².
    pub cov_vel: Matrix3<f64>,
}

impl Snapshot {
    /// This snapshot moved to an estimate row of the regular output grid
    /// (`relnav::batch::Grid`): the row's time, position, velocity and
    /// attitude, and its position covariance (the grid carries the state's
    /// position to the row's time and grows that covariance); the attitude
    /// and velocity blocks are the state's.
    pub fn at_row(&self, row: &[f64]) -> Self {
        let col = |name: &str| {
            ESTIMATE_COLUMNS
                .iter()
                .position(|c| *c == name)
                .expect("an estimate column")
        };
        let (p, v, q, var) = (col("px"), col("vx"), col("qw"), col("var_px"));
        let (xy, xz, yz) = (col("cov_pxpy"), col("cov_pxpz"), col("cov_pypz"));
        let mut out = self.clone();
        out.t = row[col("t")];
        out.p_tb_w = Vector3::new(row[p], row[p + 1], row[p + 2]);
        out.v_tb_w = Vector3::new(row[v], row[v + 1], row[v + 2]);
        out.q_wb = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            row[q],
            row[q + 1],
            row[q + 2],
            row[q + 3],
        ));
        let pos = Matrix3::new(
            row[var],
            row[xy],
            row[xz], //
            row[xy],
            row[var + 1],
            row[yz], //
            row[xz],
            row[yz],
            row[var + 2],
        );
        out.cov_att_pos.fixed_view_mut::<3, 3>(3, 3).copy_from(&pos);
        out
    }

    /// The snapshot of a filter at time `t`.
    pub fn of(t: f64, ekf: &Ekf) -> Self {
        let x = &ekf.x;
        let p = &ekf.p;
        let mut cov_att_pos = nalgebra::Matrix6::zeros();
        let blocks = [idx::ATT, idx::POS];
        for (bi, &i0) in blocks.iter().enumerate() {
            for (bj, &j0) in blocks.iter().enumerate() {
                for r in 0..3 {
                    for c in 0..3 {
                        cov_att_pos[(3 * bi + r, 3 * bj + c)] = p[(i0 + r, j0 + c)];
                    }
                }
            }
        }
        let cov_vel = Matrix3::from_fn(|r, c| p[(idx::VEL + r, idx::VEL + c)]);
        Self {
            t,
            p_tb_w: x.p_tb_w,
            v_tb_w: x.v_tb_w,
            q_wb: x.q_wb,
            cov_att_pos,
            cov_vel,
        }
    }

    /// Position covariance in w, m².
    pub fn cov_pos_w(&self) -> Matrix3<f64> {
        self.cov_att_pos.fixed_view::<3, 3>(3, 3).into_owned()
    }

    /// 1σ of the horizontal position: the square root of the larger
    /// eigenvalue of its 2×2 covariance, m.
    pub fn horizontal_sigma(&self) -> f64 {
        let c = self.cov_pos_w();
        let (a, b, d) = (c[(0, 0)], c[(0, 1)], c[(1, 1)]);
        let mean = 0.5 * (a + d);
        let spread = (0.25 * (a - d) * (a - d) + b * b).sqrt();
        (mean + spread).max(0.0).sqrt()
    }

    /// 1σ of the vertical position, m.
    pub fn vertical_sigma(&self) -> f64 {
        self.cov_pos_w()[(2, 2)].max(0.0).sqrt()
    }

    /// The target relative to the MAV in the body's FRD frame, m.
    pub fn target_in_body_frd(&self) -> Vector3<f64> {
        frd_from_flu() * (self.q_wb.inverse() * (-self.p_tb_w))
    }

    /// The MAV relative to the target in NED, m.
    pub fn position_ned(&self) -> Vector3<f64> {
        ned_from_enu() * self.p_tb_w
    }

    /// `q_ned_frd`, w-first (MAVLink's order).
    pub fn q_ned_frd(&self) -> [f64; 4] {
        let r = ned_from_enu() * self.q_wb.to_rotation_matrix().matrix() * frd_from_flu();
        let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
        [q.w, q.i, q.j, q.k]
    }

    /// MAV velocity relative to the target in body FRD, m/s.
    pub fn velocity_body_frd(&self) -> Vector3<f64> {
        frd_from_flu() * (self.q_wb.inverse() * self.v_tb_w)
    }

    /// Covariance of `[position NED, attitude error FRD]` (ODOMETRY's pose
    /// order x, y, z, roll, pitch, yaw).
    pub fn pose_covariance_ned_frd(&self) -> nalgebra::Matrix6<f64> {
        let mut t = nalgebra::Matrix6::zeros();
        // rows: [p_ned; δθ_frd]; columns: [δθ_b; p_w]
        t.fixed_view_mut::<3, 3>(0, 3).copy_from(&ned_from_enu());
        t.fixed_view_mut::<3, 3>(3, 0).copy_from(&frd_from_flu());
        t * self.cov_att_pos * t.transpose()
    }

    /// Covariance of the body-FRD velocity (the attitude's share left out:
    /// at the speeds of a landing it is small against the velocity's own).
    pub fn velocity_covariance_frd(&self) -> Matrix3<f64> {
        let r = frd_from_flu() * self.q_wb.inverse().to_rotation_matrix().matrix();
        r * self.cov_vel * r.transpose()
    }
}

/// The upper triangle of a symmetric matrix, row-major: MAVLink's
/// 21-element covariance of a 6×6.
pub fn upper_triangle(m: &nalgebra::Matrix6<f64>) -> [f32; 21] {
    let mut out = [0.0f32; 21];
    let mut k = 0;
    for r in 0..6 {
        for c in r..6 {
            out[k] = m[(r, c)] as f32;
            k += 1;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_map_known_vectors() {
        // MAV 2 m north and 1 m above the target, facing east (yaw 0 in ENU).
        let snapshot = Snapshot {
            t: 0.0,
            p_tb_w: Vector3::new(0.0, 2.0, 1.0),
            v_tb_w: Vector3::new(1.0, 0.0, 0.0),
            q_wb: UnitQuaternion::identity(),
            cov_att_pos: nalgebra::Matrix6::identity(),
            cov_vel: Matrix3::identity(),
        };
        assert_eq!(snapshot.position_ned(), Vector3::new(2.0, 0.0, -1.0));
        // The target is 2 m to the MAV's right (south, body facing east) and 1 m below.
        assert!((snapshot.target_in_body_frd() - Vector3::new(0.0, 2.0, 1.0)).norm() < 1e-12);
        // Flying forward (east) at 1 m/s.
        assert!((snapshot.velocity_body_frd() - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-12);
        // Facing east: heading 90° in NED.
        let q = snapshot.q_ned_frd();
        let yaw =
            (2.0 * (q[0] * q[3] + q[1] * q[2])).atan2(1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]));
        assert!((yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12, "{yaw}");
    }
}
