//! Every measurement Jacobian and motion-model transition against central
//! finite differences on the error-state manifold, at random states.
//!
//! For a measurement with innovation `ν(x) = z − h(x)` the model's `H` must
//! equal `−∂ν/∂δx`, column k estimated as `−(ν(x ⊕ εe_k) − ν(x ⊕ −εe_k)) / 2ε`.
//! A sign or frame error in any model (a transposed rotation, a lever arm in
//! the wrong frame, a flipped attitude perturbation) fails these tests.

use nalgebra::{SVector, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use relnav::math::{exp_so3, log_so3};
use relnav::models::optical_flow::FlowParams;
use relnav::models::rangefinder::RangefinderParams;
use relnav::models::tdoa::TdoaGeometry;
use relnav::models::uwb_range::PairGeometry;
use relnav::models::{
    attitude, barometer, imu, magnetometer, optical_flow, rangefinder, tdoa, uwb_range,
};
use relnav::state::{idx, ErrJac, ErrVec, NominalState, ERR_DIM, MAX_BIAS_PAIRS};

const EPS: f64 = 1e-6;
/// Absolute tolerance on a Jacobian entry (FD truncation + rounding).
const TOL: f64 = 1e-6;
const STATES: usize = 25;

fn random_vec(rng: &mut impl Rng, scale: f64) -> Vector3<f64> {
    Vector3::new(
        rng.gen_range(-scale..scale),
        rng.gen_range(-scale..scale),
        rng.gen_range(-scale..scale),
    )
}

fn random_state(rng: &mut impl Rng) -> NominalState {
    let tilt = random_vec(rng, 0.3);
    let yaw = rng.gen_range(-3.0..3.0);
    let mut range_bias = [0.0; MAX_BIAS_PAIRS];
    for b in range_bias.iter_mut() {
        *b = rng.gen_range(-0.3..0.3);
    }
    NominalState {
        q_wb: UnitQuaternion::from_euler_angles(tilt.x, tilt.y, yaw),
        v_tb_w: random_vec(rng, 2.0),
        p_tb_w: Vector3::new(
            rng.gen_range(-4.0..4.0),
            rng.gen_range(-4.0..4.0),
            rng.gen_range(0.5..2.5),
        ),
        b_g: random_vec(rng, 0.05),
        b_a: random_vec(rng, 0.3),
        b0: rng.gen_range(-5.0..5.0),
        terrain: rng.gen_range(-0.3..0.3),
        flow_scale: rng.gen_range(0.7..1.3),
        v_wt_w: random_vec(rng, 0.5),
        yaw_offset: rng.gen_range(-3.0..3.0),
        range_bias,
        anchor_offset: core::array::from_fn(|_| rng.gen_range(-0.2..0.2)),
    }
}

fn perturbed(x: &NominalState, k: usize, eps: f64) -> NominalState {
    let mut dx = ErrVec::zeros();
    dx[k] = eps;
    let mut y = x.clone();
    y.inject(&dx);
    y
}

/// Checks `H` against finite differences of `nu` for every error-state index.
fn check<const M: usize>(
    name: &str,
    x: &NominalState,
    h: &ErrJac<M>,
    nu: impl Fn(&NominalState) -> SVector<f64, M>,
) {
    for k in 0..ERR_DIM {
        let column = -(nu(&perturbed(x, k, EPS)) - nu(&perturbed(x, k, -EPS))) / (2.0 * EPS);
        for m in 0..M {
            let scale = 1.0 + column[m].abs();
            assert!(
                (h[(m, k)] - column[m]).abs() < TOL * scale,
                "{name}: H[{m},{k}] = {} but finite differences give {}",
                h[(m, k)],
                column[m]
            );
        }
    }
}

#[test]
fn uwb_range_jacobian() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    for _ in 0..STATES {
        let x = random_state(&mut rng);
        let pair = PairGeometry {
            a_i_b: random_vec(&mut rng, 0.4),
            a_j_t: random_vec(&mut rng, 1.0),
            q_wt: UnitQuaternion::from_euler_angles(0.05, -0.02, rng.gen_range(-3.0..3.0)),
            offset: 0.05,
            bias_slot: Some(rng.gen_range(0..MAX_BIAS_PAIRS)),
        };
        let z = 3.0;
        let (_, h) = uwb_range::innovation(&x, &pair, z).unwrap();
        check("uwb", &x, &h, |y| {
            uwb_range::innovation(y, &pair, z).unwrap().0
        });
    }
}

#[test]
fn uwb_range_second_order_terms_match_sampling() {
    // Mean and variance of d(x ⊕ δx) − d(x) over δx ~ N(0, P), sampled,
    // against the second-order terms: the mean excess is ½ tr(M P_rr) and the
    // variance u P_rr uᵀ + ½ tr(M P_rr M P_rr), to the sampling error. The
    // MAV sits on the axis through the responder, 0.25 m uncertain across
    // it, where the range is flat and the first-order model says little.
    // (Further out, at σ ~ ‖r‖/4, the second-order mean is ~30% high.)
    use rand_distr::{Distribution, StandardNormal};
    let x = NominalState {
        q_wb: UnitQuaternion::from_euler_angles(0.02, -0.03, 0.4),
        p_tb_w: Vector3::new(2.0, 0.0, 0.9),
        ..NominalState::default()
    };
    let pair = PairGeometry {
        a_i_b: Vector3::new(0.275, -0.275, 0.0),
        a_j_t: Vector3::new(0.5, 0.0, 1.75),
        q_wt: UnitQuaternion::identity(),
        offset: 0.0,
        bias_slot: None,
    };
    let mut p = relnav::state::ErrCov::zeros();
    let sigmas = [
        (idx::POS, 0.1),
        (idx::POS + 1, 0.25),
        (idx::POS + 2, 0.05),
        (idx::ATT + 2, 0.2),
    ];
    for &(i, sigma) in &sigmas {
        p[(i, i)] = sigma * sigma;
    }
    let (d0, u) = uwb_range::predict(&x, &pair).unwrap();
    let (excess, extra_variance) = uwb_range::second_order(&x, &pair, &p).unwrap();
    let (_, h) = uwb_range::innovation(&x, &pair, d0).unwrap();
    let first_order_variance = (h * p * h.transpose())[(0, 0)];
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    let n = 200_000;
    let (mut sum, mut sum_sq) = (0.0, 0.0);
    for _ in 0..n {
        let mut dx = ErrVec::zeros();
        for &(i, sigma) in &sigmas {
            let z: f64 = StandardNormal.sample(&mut rng);
            dx[i] = sigma * z;
        }
        let mut y = x.clone();
        y.inject(&dx);
        let dd = uwb_range::predict(&y, &pair).unwrap().0 - d0;
        sum += dd;
        sum_sq += dd * dd;
    }
    let mean = sum / n as f64;
    let variance = sum_sq / n as f64 - mean * mean;
    assert!(u.norm() > 0.99);
    assert!(
        excess > 0.01,
        "the crossing uncertainty lengthens the range: {excess}"
    );
    assert!(
        (mean - excess).abs() < 0.15 * excess,
        "mean {mean:.4} vs {excess:.4}"
    );
    let predicted = first_order_variance + extra_variance;
    assert!(
        (variance - predicted).abs() < 0.15 * variance,
        "variance {variance:.5} vs {predicted:.5} (first order alone {first_order_variance:.5})"
    );
}

#[test]
fn tdoa_jacobian() {
    // Both lever arms, a rotated target and the two offset slots.
    let mut rng = rand::rngs::StdRng::seed_from_u64(21);
    for _ in 0..STATES {
        let x = random_state(&mut rng);
        let a = rng.gen_range(0..MAX_BIAS_PAIRS);
        let b = (a + rng.gen_range(1..MAX_BIAS_PAIRS)) % MAX_BIAS_PAIRS;
        let geometry = TdoaGeometry {
            a_i_b: random_vec(&mut rng, 0.4),
            a_a_t: random_vec(&mut rng, 4.0),
            a_b_t: random_vec(&mut rng, 4.0),
            q_wt: UnitQuaternion::from_euler_angles(0.05, -0.02, rng.gen_range(-3.0..3.0)),
            offset: 0.03,
            bias_slots: Some((a, b)),
            anchor_slots: Some((a, b)),
        };
        let z = 0.7;
        let (_, h) = tdoa::innovation(&x, &geometry, z).unwrap();
        check("tdoa", &x, &h, |y| {
            tdoa::innovation(y, &geometry, z).unwrap().0
        });
        assert_eq!(h[(0, idx::RANGE_BIAS + b)], 1.0);
        assert_eq!(h[(0, idx::RANGE_BIAS + a)], -1.0);
        assert_eq!(h[(0, idx::ANCHOR_OFFSET + b)], 1.0);
        assert_eq!(h[(0, idx::ANCHOR_OFFSET + a)], -1.0);
    }
}

#[test]
fn tdoa_sign_and_geometry() {
    // diff = ‖p_a − r_b‖ − ‖p_a − r_a‖ with the antenna placed in w through
    // R_wb: the MAV next to responder a gives a positive difference.
    let x = NominalState {
        q_wb: UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        p_tb_w: Vector3::new(1.0, 0.0, 0.0),
        ..NominalState::default()
    };
    let geometry = TdoaGeometry {
        a_i_b: Vector3::new(1.0, 0.0, 0.0), // body x is world y: antenna at (1, 1, 0)
        a_a_t: Vector3::new(1.0, 1.0, 1.0),
        a_b_t: Vector3::new(-3.0, 1.0, 0.0),
        q_wt: UnitQuaternion::identity(),
        offset: 0.0,
        bias_slots: None,
        anchor_slots: None,
    };
    let (d, _, _) = tdoa::predict(&x, &geometry).unwrap();
    assert!((d - (4.0 - 1.0)).abs() < 1e-12, "{d}");
    // A responder on the antenna: no direction, no measurement.
    let singular = TdoaGeometry {
        a_a_t: Vector3::new(1.0, 1.0, 0.0),
        ..geometry
    };
    assert!(tdoa::innovation(&x, &singular, 0.0).is_none());
}

#[test]
fn uwb_range_matches_geometry() {
    // The predicted range is the distance between the antennas placed in w:
    // a lever arm rotated the wrong way would not match.
    let x = NominalState {
        q_wb: UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        p_tb_w: Vector3::new(1.0, 0.0, 0.0),
        ..NominalState::default()
    };
    let pair = PairGeometry {
        a_i_b: Vector3::new(1.0, 0.0, 0.0), // body x points along world y
        a_j_t: Vector3::new(0.0, 0.0, 1.0),
        q_wt: UnitQuaternion::identity(),
        offset: 0.0,
        bias_slot: None,
    };
    let (d, _): (f64, _) = uwb_range::predict(&x, &pair).unwrap();
    let expected: f64 = (Vector3::new(1.0, 1.0, 0.0) - Vector3::new(0.0, 0.0, 1.0)).norm();
    assert!((d - expected).abs() < 1e-12);
}

#[test]
fn uwb_range_singular_case_is_none() {
    let x = NominalState::default();
    let pair = PairGeometry {
        a_i_b: Vector3::zeros(),
        a_j_t: Vector3::zeros(),
        q_wt: UnitQuaternion::identity(),
        offset: 0.0,
        bias_slot: None,
    };
    assert!(uwb_range::innovation(&x, &pair, 1.0).is_none());
}

#[test]
fn optical_flow_jacobian() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(2);
    let params = FlowParams {
        target_height: 0.1,
        scale: 0.9,
        min_height: 0.2,
    };
    for _ in 0..STATES {
        let x = random_state(&mut rng);
        let z = [0.3, -0.2];
        let (_, h) = optical_flow::innovation(&x, &params, z).unwrap();
        check("flow", &x, &h, |y| {
            optical_flow::innovation(y, &params, z).unwrap().0
        });
    }
}

#[test]
fn optical_flow_sign_and_frame() {
    // Flying forward along body x at 1 m/s, 2 m up, yawed 90°: body x is
    // world y, so the world velocity is +y and the flow is +x/h.
    let x = NominalState {
        q_wb: UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        v_tb_w: Vector3::new(0.0, 1.0, 0.0),
        p_tb_w: Vector3::new(0.0, 0.0, 2.0),
        ..NominalState::default()
    };
    let params = FlowParams {
        target_height: 0.0,
        scale: 1.0,
        min_height: 0.2,
    };
    let flow = optical_flow::predict(&x, &params).unwrap();
    assert!(
        (flow.x - 0.5).abs() < 1e-12 && flow.y.abs() < 1e-12,
        "{flow:?}"
    );
}

#[test]
fn augmented_flow_jacobian() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let params = FlowParams {
        target_height: 0.0,
        scale: 1.0,
        min_height: 0.2,
    };
    for _ in 0..STATES {
        let x = random_state(&mut rng);
        // The pseudo-measurement depends on the state itself; at a measured
        // flow equal to the prediction it must give a zero innovation.
        let predicted = optical_flow::predict(&x, &params).unwrap();
        let (nu, h, _) =
            optical_flow::augmented_velocity(&x, &params, [predicted.x, predicted.y], 0.1).unwrap();
        assert!(nu.norm() < 1e-9);
        assert_eq!(h[(0, idx::VEL)], 1.0);
        // The scale factor enters through the measured velocity alone: its
        // column against finite differences at a fixed measured flow.
        let z = [0.3, -0.2];
        let (_, h, _) = optical_flow::augmented_velocity(&x, &params, z, 0.1).unwrap();
        let nu_at = |y: &NominalState| {
            optical_flow::augmented_velocity(y, &params, z, 0.1)
                .unwrap()
                .0
        };
        let k = idx::FLOW_SCALE;
        let column =
            -(nu_at(&perturbed(&x, k, EPS)) - nu_at(&perturbed(&x, k, -EPS))) / (2.0 * EPS);
        for m in 0..3 {
            assert!(
                (h[(m, k)] - column[m]).abs() < TOL * (1.0 + column[m].abs()),
                "augmented flow: H[{m},{k}] = {} but finite differences give {}",
                h[(m, k)],
                column[m]
            );
        }
    }
}

#[test]
fn rangefinder_jacobian() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(4);
    let params = RangefinderParams {
        target_height: 0.2,
        max_tilt: 0.8,
    };
    for _ in 0..STATES {
        let x = random_state(&mut rng);
        let (_, h) = rangefinder::innovation(&x, &params, 1.0).unwrap();
        check("rangefinder", &x, &h, |y| {
            rangefinder::innovation(y, &params, 1.0).unwrap().0
        });
    }
}

#[test]
fn rangefinder_tilt_and_guard() {
    let params = RangefinderParams {
        target_height: 0.0,
        max_tilt: 0.5,
    };
    let tilted = |angle: f64| NominalState {
        q_wb: UnitQuaternion::from_euler_angles(angle, 0.0, 0.7),
        p_tb_w: Vector3::new(0.0, 0.0, 1.0),
        ..NominalState::default()
    };
    let l = rangefinder::predict(&tilted(0.3), &params).unwrap();
    assert!((l - 1.0 / 0.3f64.cos()).abs() < 1e-12);
    assert!(rangefinder::predict(&tilted(0.6), &params).is_none());
}

#[test]
fn barometer_jacobian() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(5);
    for _ in 0..STATES {
        let x = random_state(&mut rng);
        let (_, h) = barometer::innovation(&x, 3.0);
        check("baro", &x, &h, |y| barometer::innovation(y, 3.0).0);
    }
}

#[test]
fn magnetometer_jacobian() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(6);
    let m_w = Vector3::new(0.4, 0.1, -0.9).normalize();
    for _ in 0..STATES {
        let x = random_state(&mut rng);
        let z = Vector3::new(0.2, 0.3, -0.8);
        let (_, h) = magnetometer::innovation(&x, &m_w, &z).unwrap();
        check("mag", &x, &h, |y| {
            magnetometer::innovation(y, &m_w, &z).unwrap().0
        });
    }
}

#[test]
fn magnetometer_frame() {
    // Yawed +90° (body x = world y), a field along world y reads along body x.
    let x = NominalState {
        q_wb: UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        ..NominalState::default()
    };
    let m_b = magnetometer::predict(&x, &Vector3::y());
    assert!((m_b - Vector3::x()).norm() < 1e-12);
}

#[test]
fn attitude_jacobian() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    for _ in 0..STATES {
        let x = random_state(&mut rng);
        // At the prediction the first-order Jacobian is exact.
        let z = attitude::predict(&x);
        let (nu, h) = attitude::innovation(&x, &z);
        assert!(nu.norm() < 1e-12);
        check("attitude", &x, &h, |y| attitude::innovation(y, &z).0);
    }
}

/// `x ⊖ y`: the error state taking `y` to `x`.
fn boxminus(x: &NominalState, y: &NominalState) -> ErrVec {
    let mut dx = ErrVec::zeros();
    dx.fixed_rows_mut::<3>(idx::ATT)
        .copy_from(&log_so3(&(y.q_wb.inverse() * x.q_wb)));
    dx.fixed_rows_mut::<3>(idx::VEL)
        .copy_from(&(x.v_tb_w - y.v_tb_w));
    dx.fixed_rows_mut::<3>(idx::POS)
        .copy_from(&(x.p_tb_w - y.p_tb_w));
    dx.fixed_rows_mut::<3>(idx::GYRO_BIAS)
        .copy_from(&(x.b_g - y.b_g));
    dx.fixed_rows_mut::<3>(idx::ACCEL_BIAS)
        .copy_from(&(x.b_a - y.b_a));
    dx
}

/// An IMU model without noise: the transition alone.
const NO_IMU_NOISE: imu::ImuNoise = imu::ImuNoise {
    gyro: 0.0,
    accel: 0.0,
    accel_measured_b: [0.0; 2],
    gyro_bias_rw: 0.0,
    accel_bias_rw: 0.0,
    target_accel: 0.0,
};

#[test]
fn imu_covariance_propagation_is_the_dense_f_p_ft() {
    // The strapdown propagation of P (the fast path the engine runs) against
    // the dense product with the transition checked above, with range-bias
    // and target states active so the identity rows are covered too.
    let mut rng = rand::rngs::StdRng::seed_from_u64(9);
    let noise = NO_IMU_NOISE;
    for dim in [idx::TERRAIN + 1, idx::TARGET_VEL + 3, ERR_DIM] {
        for _ in 0..8 {
            let x = random_state(&mut rng);
            let gyro_b = random_vec(&mut rng, 1.0);
            let accel_b = Vector3::new(0.0, 0.0, 9.81) + random_vec(&mut rng, 2.0);
            let dt = rng.gen_range(0.001..0.02);
            let mut a = relnav::state::ErrCov::zeros();
            for r in 0..dim {
                for c in 0..dim {
                    a[(r, c)] = rng.gen_range(-1.0..1.0);
                }
            }
            let p0 = a * a.transpose() + relnav::state::ErrCov::identity() * 0.1;
            let mut p0_active = relnav::state::ErrCov::zeros();
            p0_active
                .view_mut((0, 0), (dim, dim))
                .copy_from(&p0.view((0, 0), (dim, dim)));
            let f = imu::transition(&x, &gyro_b, &accel_b, dt).dense();
            let expected = f * p0_active * f.transpose();
            let mut ekf = relnav::filter::Ekf::new(x.clone(), p0_active);
            ekf.active_dim = dim;
            imu::propagate(
                &mut ekf,
                &gyro_b,
                &accel_b,
                dt,
                &noise,
                &imu::RandomWalks::default(),
            );
            let scale = expected.abs().max();
            assert!(
                (ekf.p - expected).abs().max() < 1e-12 * scale,
                "dim {dim}: {:e}",
                (ekf.p - expected).abs().max()
            );
            assert_eq!(ekf.p, ekf.p.transpose(), "exactly symmetric");
        }
    }
}

#[test]
fn measured_accelerometer_noise_enters_the_velocity_in_the_world_frame() {
    // Noise measured on body x (none on body y) with the vehicle yawed by
    // +90°: body x is world y, so world y's velocity variance takes it and
    // world x's only the white noise; pitched by 90° and then yawed by 90°
    // body x points down and world z takes it (the rotation transposed
    // would give it to world y). An axis measured below the white noise
    // adds nothing.
    let (white, measured, dt) = (0.05, 0.5, 0.01);
    let noise = imu::ImuNoise {
        accel: white,
        accel_measured_b: [measured, 0.01],
        ..NO_IMU_NOISE
    };
    for (q_wb, axis) in [
        (UnitQuaternion::identity(), 0),
        (
            UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2),
            1,
        ),
        (
            UnitQuaternion::from_euler_angles(
                0.0,
                std::f64::consts::FRAC_PI_2,
                std::f64::consts::FRAC_PI_2,
            ),
            2,
        ),
    ] {
        let x = NominalState {
            q_wb,
            ..NominalState::default()
        };
        let mut ekf = relnav::filter::Ekf::new(x, relnav::state::ErrCov::zeros());
        let accel_b = q_wb.inverse() * Vector3::new(0.0, 0.0, 9.81);
        imu::propagate(
            &mut ekf,
            &Vector3::zeros(),
            &accel_b,
            dt,
            &noise,
            &imu::RandomWalks::default(),
        );
        for k in 0..3 {
            let expected = if k == axis {
                measured * measured
            } else {
                white * white
            } * dt;
            let got = ekf.p[(idx::VEL + k, idx::VEL + k)];
            assert!(
                (got - expected).abs() < 1e-12,
                "axis {axis}: P_v[{k}] = {got:e}, expected {expected:e}"
            );
        }
    }
}

#[test]
fn imu_transition_matches_finite_differences() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(8);
    let noise = NO_IMU_NOISE;
    let dt = 0.01;
    for _ in 0..STATES {
        let x = random_state(&mut rng);
        let gyro_b = random_vec(&mut rng, 1.0);
        let accel_b = Vector3::new(0.0, 0.0, 9.81) + random_vec(&mut rng, 2.0);
        let f = imu::transition(&x, &gyro_b, &accel_b, dt).dense();
        let step = |y: &NominalState| {
            let mut ekf = relnav::filter::Ekf::new(y.clone(), relnav::state::ErrCov::zeros());
            imu::propagate(
                &mut ekf,
                &gyro_b,
                &accel_b,
                dt,
                &noise,
                &imu::RandomWalks::default(),
            );
            ekf.x
        };
        let nominal = step(&x);
        for k in 0..idx::BARO_OFFSET {
            let plus = boxminus(&step(&perturbed(&x, k, EPS)), &nominal);
            let minus = boxminus(&step(&perturbed(&x, k, -EPS)), &nominal);
            let column = (plus - minus) / (2.0 * EPS);
            for m in 0..idx::BARO_OFFSET {
                // θ–b_g uses −dt I for −J_r(ω dt) dt: exact to O(|ω| dt²).
                let tolerance = 1e-5 + 1e-3 * dt * dt;
                assert!(
                    (f[(m, k)] - column[m]).abs() < tolerance,
                    "F[{m},{k}] = {} but finite differences give {}",
                    f[(m, k)],
                    column[m]
                );
            }
        }
    }
}

#[test]
fn imu_gravity_sign() {
    // At rest the accelerometer reads +g up (specific force); the velocity
    // must not change.
    let mut ekf = relnav::filter::Ekf::new(NominalState::default(), relnav::state::ErrCov::zeros());
    let noise = NO_IMU_NOISE;
    for _ in 0..100 {
        imu::propagate(
            &mut ekf,
            &Vector3::zeros(),
            &Vector3::new(0.0, 0.0, 9.81),
            0.01,
            &noise,
            &Default::default(),
        );
    }
    assert!(ekf.x.v_tb_w.norm() < 1e-12 && ekf.x.p_tb_w.norm() < 1e-12);
    // Rotating about body z at 0.5 rad/s for 1 s yaws by +0.5 rad (right-multiplied rate).
    for _ in 0..100 {
        imu::propagate(
            &mut ekf,
            &Vector3::new(0.0, 0.0, 0.5),
            &Vector3::new(0.0, 0.0, 9.81),
            0.01,
            &noise,
            &Default::default(),
        );
    }
    let expected = exp_so3(&Vector3::new(0.0, 0.0, 0.5));
    assert!(ekf.x.q_wb.angle_to(&expected) < 1e-9);
}
