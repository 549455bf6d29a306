//! Proves the synthetic flight is what it claims to be: each stream equals
//! its measurement model evaluated on the truth (computed here
//! independently, from the w-first quaternion by the textbook formula), the
//! inertial streams integrate back to the truth, the ranging schedule is the
//! paper's, and the noise has the configured statistics.

use nalgebra::{UnitQuaternion, Vector3};
use relnav_sim::{
    simulate, simulate_trajectory, HarmonicTrajectory, NoiseConfig, PathShape, SimConfig, SimLog,
    SystematicErrors, Trajectory, TrajectoryConfig, TrueState, FLOW_QUALITY, PAPER_UWB_CYCLE,
};
use std::collections::BTreeSet;

/// Gravity magnitude of `g_w = [0, 0, −9.81]`, m/s².
const G: f64 = 9.81;
/// Agreement expected between two evaluations of the same closed-form
/// model, in the model's unit (rounding only).
const ROUNDING: f64 = 1e-12;
/// Allowed relative deviation of a sample standard deviation from the
/// configured σ. With ≥ 1000 samples the sample σ has a relative spread of
/// at most 1/√2000 ≈ 2.2 %, so 10 % is a 4.5-sigma band.
const SIGMA_TOLERANCE: f64 = 0.10;

// ---------------------------------------------------------------- helpers

/// A paper-setup flight with no random and no systematic error.
fn exact_config() -> SimConfig {
    SimConfig {
        noise: NoiseConfig::zero(),
        systematic: SystematicErrors::none(),
        ..SimConfig::default()
    }
}

fn trajectory_of(config: &SimConfig) -> HarmonicTrajectory {
    HarmonicTrajectory::from_config(&config.trajectory)
}

/// `[w, x, y, z]` of a nalgebra quaternion.
fn w_first(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}

/// Rotation matrix of a unit Hamilton quaternion given w-first.
fn rotation(q: [f64; 4]) -> [[f64; 3]; 3] {
    let [w, x, y, z] = q;
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

fn rotate(r: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|row| (0..3).map(|col| r[row][col] * v[col]).sum())
}

fn rotate_back(r: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|row| (0..3).map(|col| r[col][row] * v[col]).sum())
}

fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|k| a[k] + b[k])
}

fn scale(a: [f64; 3], s: f64) -> [f64; 3] {
    a.map(|x| x * s)
}

fn norm(a: [f64; 3]) -> f64 {
    a.iter().map(|x| x * x).sum::<f64>().sqrt()
}

fn array(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// Hamilton product of w-first quaternions.
fn multiply(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let [aw, ax, ay, az] = a;
    let [bw, bx, by, bz] = b;
    [
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ]
}

/// Angle of the rotation between two w-first unit quaternions, rad.
fn angle_between(a: [f64; 4], b: [f64; 4]) -> f64 {
    let dot: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
    2.0 * dot.abs().min(1.0).acos()
}

/// `q̇ = ½ q ⊗ [0, ω]` for body rate ω (rad/s).
fn quaternion_rate(q: [f64; 4], omega_b: [f64; 3]) -> [f64; 4] {
    multiply(q, [0.0, omega_b[0], omega_b[1], omega_b[2]]).map(|x| 0.5 * x)
}

fn mean_and_sd(samples: &[f64]) -> (f64, f64) {
    let n = samples.len() as f64;
    let mean = samples.iter().sum::<f64>() / n;
    let variance = samples.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, variance.sqrt())
}

fn assert_sigma(name: &str, residuals: &[f64], sigma: f64) {
    assert!(
        residuals.len() >= 1000,
        "{name}: only {} samples",
        residuals.len()
    );
    let (mean, sd) = mean_and_sd(residuals);
    let mean_bound = 5.0 * sigma / (residuals.len() as f64).sqrt();
    assert!(
        (sd / sigma - 1.0).abs() < SIGMA_TOLERANCE,
        "{name}: sample sd {sd} vs configured sigma {sigma}"
    );
    assert!(mean.abs() < mean_bound, "{name}: mean {mean} not zero");
}

fn tilt_of(q: [f64; 4]) -> f64 {
    rotation(q)[2][2].acos()
}

// ----------------------------------------------------------- determinism

#[test]
fn same_seed_gives_the_same_log_and_another_seed_a_different_one() {
    let config = SimConfig {
        duration: 10.0,
        ..SimConfig::default()
    };
    let first = simulate(&config, 42);
    assert_eq!(first, simulate(&config, 42));

    let other = simulate(&config, 43);
    assert_eq!(
        first.truth, other.truth,
        "truth does not depend on the seed"
    );
    let differing =
        |a: &[[f64; 4]], b: &[[f64; 4]]| a.iter().zip(b).filter(|(x, y)| x[3] != y[3]).count();
    assert_eq!(differing(&first.uwb, &other.uwb), first.uwb.len());
    assert_ne!(first.imu, other.imu);
    assert_ne!(first.flow, other.flow);
    assert_ne!(first.rangefinder, other.rangefinder);
    assert_ne!(first.baro, other.baro);
    assert_ne!(first.mag, other.mag);
}

#[test]
fn switching_a_stream_off_leaves_the_others_noise_unchanged() {
    let config = SimConfig {
        duration: 5.0,
        ..SimConfig::default()
    };
    let mut without_mag = config.clone();
    without_mag.sensors.mag = false;
    without_mag.rates.imu = 200.0;
    let (all, fewer) = (simulate(&config, 9), simulate(&without_mag, 9));
    assert!(fewer.mag.is_empty() && !all.mag.is_empty());
    assert_eq!(all.uwb, fewer.uwb);
    assert_eq!(all.flow, fewer.flow);
    assert_eq!(all.baro, fewer.baro);
}

// ------------------------------------------------------- stream structure

#[test]
fn streams_start_at_zero_run_at_their_rates_and_are_time_ordered() {
    let config = SimConfig::default();
    let log = simulate(&config, 1);
    let duration = config.duration;
    let check = |name: &str, times: Vec<f64>, rate: f64| {
        assert_eq!(times[0], 0.0, "{name}");
        assert!(
            times.windows(2).all(|w| w[1] > w[0]),
            "{name} not increasing"
        );
        assert!(*times.last().unwrap() < duration, "{name}");
        assert_eq!(times.len(), (rate * duration).round() as usize, "{name}");
    };
    let rates = &config.rates;
    check("imu", log.imu.iter().map(|r| r[0]).collect(), rates.imu);
    check("flow", log.flow.iter().map(|r| r[0]).collect(), rates.flow);
    check(
        "rangefinder",
        log.rangefinder.iter().map(|r| r[0]).collect(),
        rates.rangefinder,
    );
    check("baro", log.baro.iter().map(|r| r[0]).collect(), rates.baro);
    check("mag", log.mag.iter().map(|r| r[0]).collect(), rates.mag);
    check(
        "truth",
        log.truth.iter().map(|r| r[0]).collect(),
        rates.truth,
    );
    assert!(
        log.target.is_empty(),
        "static target: no target.csv by default"
    );
    assert!(log.flow.iter().all(|r| r[3] == FLOW_QUALITY));
    assert_eq!(log.rig, config.rig);

    let uwb_rate = log.uwb.len() as f64 / duration;
    assert!(
        (uwb_rate - 8.0 / PAPER_UWB_CYCLE).abs() < 0.5,
        "UWB at {uwb_rate} Hz"
    );
    assert!(log.uwb.windows(2).all(|w| w[1][0] >= w[0][0]));
}

#[test]
fn switched_off_streams_are_empty() {
    let mut config = SimConfig {
        duration: 2.0,
        ..SimConfig::default()
    };
    config.sensors.imu = false;
    config.sensors.flow = false;
    config.sensors.target = true;
    let log = simulate(&config, 3);
    assert!(log.imu.is_empty() && log.imu_bias.is_empty() && log.flow.is_empty());
    assert_eq!(log.target.len(), 20, "10 Hz target attitude for 2 s");
    assert!(log.target.iter().all(|r| r[1..] == [1.0, 0.0, 0.0, 0.0]));
    assert!(!log.uwb.is_empty() && !log.baro.is_empty());
}

#[test]
fn uwb_schedule_is_the_papers_eight_pairs_per_cycle() {
    let log = simulate(&SimConfig::default(), 5);
    // Offsets within a cycle (s) and the pairs of each step (the paper's ranging schedule).
    let expected_steps: [(f64, [(usize, usize); 2]); 4] = [
        (0.000, [(0, 0), (2, 1)]),
        (0.025, [(0, 1), (2, 0)]),
        (0.050, [(1, 0), (3, 1)]),
        (0.075, [(1, 1), (3, 0)]),
    ];
    let full_cycles = (60.0 / PAPER_UWB_CYCLE).floor() as usize;
    for cycle in 0..full_cycles {
        let cycle_start = cycle as f64 * PAPER_UWB_CYCLE;
        let rows = &log.uwb[8 * cycle..8 * (cycle + 1)];
        let pairs: BTreeSet<(usize, usize)> = rows
            .iter()
            .map(|r| (r[1] as usize, r[2] as usize))
            .collect();
        assert_eq!(pairs.len(), 8, "cycle {cycle}: every pair once");
        for (step, (offset, step_pairs)) in expected_steps.iter().enumerate() {
            for (row, pair) in rows[2 * step..2 * step + 2].iter().zip(step_pairs) {
                assert!(
                    (row[0] - cycle_start - offset).abs() < 1e-9,
                    "cycle {cycle}"
                );
                assert_eq!((row[1] as usize, row[2] as usize), *pair, "cycle {cycle}");
            }
        }
    }
    // The gap from the last step to the next cycle is 41 ms.
    assert!((log.uwb[8][0] - log.uwb[7][0] - 0.041).abs() < 1e-9);
}

// ------------------------------------------------------------ trajectory

#[test]
fn trajectory_derivatives_and_attitude_are_mutually_consistent() {
    let config = SimConfig::default();
    let trajectory = trajectory_of(&config);
    let step = 1e-4;
    let mut max_tilt: f64 = 0.0;
    // Sample the hover, the ramp and the laps.
    for k in 0..600 {
        let t = 0.1 * k as f64 + 0.0123;
        let state = trajectory.state(t);
        let (ahead, behind) = (trajectory.state(t + step), trajectory.state(t - step));
        let velocity_fd = (ahead.p_tb_w - behind.p_tb_w) / (2.0 * step);
        let acceleration_fd = (ahead.v_tb_w - behind.v_tb_w) / (2.0 * step);
        assert!((velocity_fd - state.v_tb_w).norm() < 1e-7, "t={t}");
        assert!((acceleration_fd - state.a_tb_w).norm() < 1e-6, "t={t}");
        // ω_b against the attitude's own central difference:
        // ω ≈ log(q(t−h)⁻¹ q(t+h)) / 2h.
        let rotation_fd = (behind.q_wb.inverse() * ahead.q_wb).scaled_axis() / (2.0 * step);
        assert!((rotation_fd - state.omega_b).norm() < 1e-7, "t={t}");

        // Thrust along body z: R_wb e_z is parallel to a − g_w.
        let r = rotation(w_first(&state.q_wb));
        let z_b_w = [r[0][2], r[1][2], r[2][2]];
        let specific_force_w = add(array(&state.a_tb_w), [0.0, 0.0, G]);
        let along = scale(specific_force_w, 1.0 / norm(specific_force_w));
        assert!(norm(add(z_b_w, scale(along, -1.0))) < 1e-12, "t={t}");
        // Heading: ZYX yaw of body x follows the profile.
        let yaw = r[1][0].atan2(r[0][0]);
        max_tilt = max_tilt.max(tilt_of(w_first(&state.q_wb)));
        if t > config.trajectory.hover + config.trajectory.ramp {
            assert!(yaw.abs() <= config.trajectory.yaw_amplitude + 1e-12);
        }
    }
    let degrees = max_tilt.to_degrees();
    assert!(
        (1.0..10.0).contains(&degrees),
        "tilt of a few degrees, got {degrees}°"
    );

    // At rest during the initial hover, then moving.
    let at_rest = trajectory.state(0.5 * config.trajectory.hover);
    assert_eq!(at_rest.v_tb_w, Vector3::zeros());
    assert_eq!(at_rest.omega_b, Vector3::zeros());
    assert!(trajectory.state(20.0).v_tb_w.norm() > 0.4);
    let start = trajectory.state(0.0).p_tb_w;
    assert_eq!([start.x, start.y, start.z], [2.0, 0.0, 0.9]);
}

#[test]
fn rounded_square_spans_the_configured_side() {
    let config = TrajectoryConfig {
        vertical_amplitude: 0.0,
        ..TrajectoryConfig::default()
    };
    let trajectory = HarmonicTrajectory::from_config(&config);
    let (mut max_x, mut max_y, mut max_radius) = (0.0_f64, 0.0_f64, 0.0_f64);
    for k in 0..4000 {
        let p = trajectory.state(10.0 + 0.01 * k as f64).p_tb_w;
        max_x = max_x.max(p.x.abs());
        max_y = max_y.max(p.y.abs());
        max_radius = max_radius.max(p.xy().norm());
        assert!((p.z - config.altitude).abs() < ROUNDING);
    }
    // Sides at ±2 m (a 4 m × 4 m square), corners rounded at 2.5 m.
    assert!(
        (max_x - 2.0).abs() < 1e-3 && (max_y - 2.0).abs() < 1e-3,
        "{max_x} {max_y}"
    );
    assert!((max_radius - 2.5).abs() < 1e-3, "{max_radius}");
}

// ------------------------------------------------------ inertial streams

#[test]
fn hovering_imu_reads_gravity_up_and_no_rotation() {
    let mut config = exact_config();
    config.duration = 1.0;
    config.trajectory = TrajectoryConfig {
        shape: PathShape::Hover,
        vertical_amplitude: 0.0,
        yaw_amplitude: 0.0,
        yaw_mean: 1.0,
        ..TrajectoryConfig::default()
    };
    for row in simulate(&config, 0).imu {
        let expected = [0.0, 0.0, 0.0, 0.0, 0.0, G];
        for (value, expected) in row[1..].iter().zip(expected) {
            assert!((value - expected).abs() < ROUNDING, "{row:?}");
        }
    }
}

#[test]
fn integrating_the_exact_gyro_reproduces_the_truth_attitude_over_60_s() {
    // Truth and IMU at the same 200 Hz, so every gyro sample has a truth
    // attitude to compare with.
    const RATE: f64 = 200.0;
    // rad over the whole 60 s (measured: 3e-7, from the linear
    // interpolation of the rate between samples).
    const ATTITUDE_TOLERANCE: f64 = 1e-5;
    let mut config = exact_config();
    config.rates.imu = RATE;
    config.rates.truth = RATE;
    let log = simulate(&config, 0);
    assert_eq!(log.imu.len(), 12_000);

    let truth_q = |row: &[f64; 11]| [row[7], row[8], row[9], row[10]];
    let mut q = truth_q(&log.truth[0]);
    let dt = 1.0 / RATE;
    let mut max_error: f64 = 0.0;
    for (k, pair) in log.imu.windows(2).enumerate() {
        let (omega_0, omega_1) = (
            [pair[0][1], pair[0][2], pair[0][3]],
            [pair[1][1], pair[1][2], pair[1][3]],
        );
        // RK4 with the rate interpolated linearly between samples.
        let omega_mid = scale(add(omega_0, omega_1), 0.5);
        let advance = |q: [f64; 4], rate: [f64; 4], h: f64| -> [f64; 4] {
            std::array::from_fn(|i| q[i] + h * rate[i])
        };
        let k1 = quaternion_rate(q, omega_0);
        let k2 = quaternion_rate(advance(q, k1, 0.5 * dt), omega_mid);
        let k3 = quaternion_rate(advance(q, k2, 0.5 * dt), omega_mid);
        let k4 = quaternion_rate(advance(q, k3, dt), omega_1);
        q = std::array::from_fn(|i| q[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
        let length = q.iter().map(|x| x * x).sum::<f64>().sqrt();
        q = q.map(|x| x / length);

        let truth = &log.truth[k + 1];
        assert_eq!(truth[0], pair[1][0]);
        max_error = max_error.max(angle_between(q, truth_q(truth)));
    }
    assert!(
        max_error < ATTITUDE_TOLERANCE,
        "attitude drift {max_error} rad"
    );
}

#[test]
fn integrating_the_exact_specific_force_reproduces_truth_velocity_and_position() {
    // a_w = R_wb f_b + g_w. A gravity sign error is off by 196 m/s after
    // 10 s; using R_wbᵀ for R_wb by ~2 g·sin(tilt) ≈ 1 m/s² (≈ 9 m/s).
    const RATE: f64 = 200.0;
    const SPAN: f64 = 10.0; // s
    const VELOCITY_TOLERANCE: f64 = 1e-4; // m/s
    const POSITION_TOLERANCE: f64 = 1e-4; // m
    let mut config = exact_config();
    config.duration = SPAN;
    config.rates.imu = RATE;
    config.rates.truth = RATE;
    let log = simulate(&config, 0);

    let acceleration_w = |k: usize| {
        let r = rotation([
            log.truth[k][7],
            log.truth[k][8],
            log.truth[k][9],
            log.truth[k][10],
        ]);
        let imu = &log.imu[k];
        add(rotate(&r, [imu[4], imu[5], imu[6]]), [0.0, 0.0, -G])
    };
    let truth = |k: usize, first: usize| {
        [
            log.truth[k][first],
            log.truth[k][first + 1],
            log.truth[k][first + 2],
        ]
    };
    let dt = 1.0 / RATE;
    let (mut v, mut p) = (truth(0, 4), truth(0, 1));
    let (mut max_velocity_error, mut max_position_error) = (0.0_f64, 0.0_f64);
    for k in 0..log.imu.len() - 1 {
        assert_eq!(log.imu[k][0], log.truth[k][0]);
        let (a0, a1) = (acceleration_w(k), acceleration_w(k + 1));
        let v_next = add(v, scale(add(a0, a1), 0.5 * dt));
        // Trapezoid on v with its end-slope correction (exact for cubic p).
        p = add(
            add(p, scale(add(v, v_next), 0.5 * dt)),
            scale(add(a0, scale(a1, -1.0)), dt * dt / 12.0),
        );
        v = v_next;
        max_velocity_error = max_velocity_error.max(norm(add(v, scale(truth(k + 1, 4), -1.0))));
        max_position_error = max_position_error.max(norm(add(p, scale(truth(k + 1, 1), -1.0))));
    }
    assert!(
        max_velocity_error < VELOCITY_TOLERANCE,
        "velocity error {max_velocity_error} m/s"
    );
    assert!(
        max_position_error < POSITION_TOLERANCE,
        "position error {max_position_error} m"
    );
    // The flight moved: the check is not trivially met by a hover.
    assert!(norm(add(p, scale(truth(0, 1), -1.0))) > 1.0);
}

// ------------------------------------------------------ exteroceptive streams

#[test]
fn exact_uwb_ranges_equal_the_antenna_distance_plus_the_pair_bias() {
    let mut config = exact_config();
    config.duration = 20.0;
    let bias = vec![
        vec![0.01, -0.02],
        vec![0.03, 0.0],
        vec![-0.04, 0.05],
        vec![0.0, 0.06],
    ];
    let trajectory = trajectory_of(&config);
    for with_bias in [false, true] {
        if with_bias {
            config.systematic.range_bias = bias.clone();
        }
        let log = simulate(&config, 0);
        for row in &log.uwb {
            let (requester, responder) = (row[1] as usize, row[2] as usize);
            let state = trajectory.state(row[0]);
            let r_wb = rotation(w_first(&state.q_wb));
            let antenna_b_w = add(
                array(&state.p_tb_w),
                rotate(&r_wb, config.rig.requesters_b[requester]),
            );
            // Static target: its frame is w.
            let antenna_t_w = config.rig.responders_t[responder];
            let distance = norm(add(antenna_b_w, scale(antenna_t_w, -1.0)));
            let expected = distance
                + if with_bias {
                    bias[requester][responder]
                } else {
                    0.0
                };
            assert!(
                (row[3] - expected).abs() < ROUNDING,
                "{row:?} vs {expected}"
            );
        }
    }
}

#[test]
fn truth_rows_are_the_trajectory_state() {
    let config = SimConfig::default();
    let trajectory = trajectory_of(&config);
    for row in simulate(&config, 0).truth {
        let state = trajectory.state(row[0]);
        let q = w_first(&state.q_wb);
        let expected = [state.p_tb_w.as_slice(), state.v_tb_w.as_slice(), &q].concat();
        assert_eq!(row[1..], expected[..]);
        assert!(
            row[7] > 0.0,
            "small attitudes: scalar part positive, no sign flips"
        );
    }
}

#[test]
fn exact_flow_is_body_velocity_over_height() {
    let mut config = exact_config();
    config.rig.target_height = 0.4;
    config.systematic.flow_scale = 0.98;
    let trajectory = trajectory_of(&config);
    let log = simulate(&config, 0);
    let mut max_flow: f64 = 0.0;
    for row in &log.flow {
        let state = trajectory.state(row[0]);
        let v_b = rotate_back(&rotation(w_first(&state.q_wb)), array(&state.v_tb_w));
        let height = state.p_tb_w.z + 0.4;
        let expected = [0.98 * v_b[0] / height, 0.98 * v_b[1] / height];
        assert!((row[1] - expected[0]).abs() < ROUNDING && (row[2] - expected[1]).abs() < ROUNDING);
        max_flow = max_flow.max(row[1].abs());
    }
    assert!(max_flow > 0.3, "the flight produces flow");
}

#[test]
fn exact_altimeters_and_magnetometer_follow_their_models() {
    let mut config = exact_config();
    config.rig.target_height = 0.2;
    config.rig.mag_field_w = [0.4, 0.1, -0.9];
    config.systematic.baro_offset = 0.3;
    let trajectory = trajectory_of(&config);
    let log = simulate(&config, 0);

    for row in &log.rangefinder {
        let state = trajectory.state(row[0]);
        let q = w_first(&state.q_wb);
        let cos_tilt = q[0] * q[0] - q[1] * q[1] - q[2] * q[2] + q[3] * q[3];
        let expected = (state.p_tb_w.z + 0.2) / cos_tilt;
        assert!((row[1] - expected).abs() < ROUNDING);
        assert!(
            row[1] >= state.p_tb_w.z + 0.2 - ROUNDING,
            "a tilted beam is longer"
        );
    }
    for row in &log.baro {
        let expected = trajectory.state(row[0]).p_tb_w.z + 0.2 + 0.3;
        assert!((row[1] - expected).abs() < ROUNDING);
    }
    for row in &log.mag {
        let r = rotation(w_first(&trajectory.state(row[0]).q_wb));
        let expected = rotate_back(&r, config.rig.mag_field_w);
        for axis in 0..3 {
            assert!((row[1 + axis] - expected[axis]).abs() < ROUNDING);
        }
    }
}

/// A MAV hovering level, 1 m up and 2 m behind a target yawed by 90° that
/// accelerates along world x at 0.5 m/s² from 1 m/s: the MAV keeps its
/// relative position, so it accelerates with the target.
struct DrivingTarget;

/// Acceleration of [`DrivingTarget`] along world x, m/s².
const TARGET_ACCELERATION: f64 = 0.5;

impl Trajectory for DrivingTarget {
    fn state(&self, t: f64) -> TrueState {
        TrueState {
            p_tb_w: Vector3::new(-2.0, 0.0, 1.0),
            v_tb_w: Vector3::zeros(),
            a_tb_w: Vector3::zeros(),
            q_wb: UnitQuaternion::identity(),
            omega_b: Vector3::zeros(),
            q_wt: UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2),
            v_wt_w: Vector3::new(1.0 + TARGET_ACCELERATION * t, 0.0, 0.0),
            a_wt_w: Vector3::new(TARGET_ACCELERATION, 0.0, 0.0),
        }
    }
}

#[test]
fn a_moving_rotated_target_drives_flow_accelerometer_and_responder_positions() {
    let mut config = exact_config();
    config.duration = 1.0;
    config.sensors.target = true;
    let log = simulate_trajectory(&config, &DrivingTarget, 0);
    // Flow sees the velocity over the ground (height 1 m), not the relative one.
    for row in &log.flow {
        let expected = 1.0 + TARGET_ACCELERATION * row[0];
        assert!(
            (row[1] - expected).abs() < ROUNDING && row[2].abs() < ROUNDING,
            "{row:?}"
        );
    }
    // The accelerometer sees the inertial acceleration.
    for row in &log.imu {
        assert!((row[4] - TARGET_ACCELERATION).abs() < ROUNDING && (row[6] - G).abs() < ROUNDING);
    }
    // Yawed by 90°, responders (±0.5, 0, 1.75) in t lie at (0, ±0.5, 1.75) in w.
    let responders_w = [[0.0, 0.5, 1.75], [0.0, -0.5, 1.75]];
    for row in &log.uwb {
        let requester_w = add([-2.0, 0.0, 1.0], config.rig.requesters_b[row[1] as usize]);
        let expected = norm(add(requester_w, scale(responders_w[row[2] as usize], -1.0)));
        assert!((row[3] - expected).abs() < ROUNDING, "{row:?}");
    }
    let half = std::f64::consts::FRAC_1_SQRT_2;
    assert_eq!(log.target.len(), 10);
    assert!(log
        .target
        .iter()
        .all(|r| (r[1] - half).abs() < ROUNDING && (r[4] - half).abs() < ROUNDING));
}

// ------------------------------------------------------------------ noise

#[test]
fn noise_has_the_configured_standard_deviations() {
    let noisy_config = SimConfig::default();
    let exact = SimConfig {
        noise: NoiseConfig::zero(),
        ..noisy_config.clone()
    };
    let (noisy, clean) = (simulate(&noisy_config, 2024), simulate(&exact, 2024));
    let noise = &noisy_config.noise;
    let residuals =
        |a: &[f64], b: &[f64]| -> Vec<f64> { a.iter().zip(b).map(|(x, y)| x - y).collect() };
    let column = |rows: &[[f64; 4]], c: usize| -> Vec<f64> { rows.iter().map(|r| r[c]).collect() };

    assert_sigma(
        "uwb",
        &residuals(&column(&noisy.uwb, 3), &column(&clean.uwb, 3)),
        noise.uwb_range,
    );
    for axis in [1, 2] {
        assert_sigma(
            "flow",
            &residuals(&column(&noisy.flow, axis), &column(&clean.flow, axis)),
            noise.flow,
        );
    }
    for axis in [1, 2, 3] {
        assert_sigma(
            "mag",
            &residuals(&column(&noisy.mag, axis), &column(&clean.mag, axis)),
            noise.mag,
        );
    }
    let scalar = |rows: &[[f64; 2]]| -> Vec<f64> { rows.iter().map(|r| r[1]).collect() };
    assert_sigma(
        "rangefinder",
        &residuals(&scalar(&noisy.rangefinder), &scalar(&clean.rangefinder)),
        noise.rangefinder,
    );
    assert_sigma(
        "baro",
        &residuals(&scalar(&noisy.baro), &scalar(&clean.baro)),
        noise.baro,
    );

    // IMU: white noise per sample is density · √rate once the bias (whose
    // truth is logged) is removed.
    let rate = noisy_config.rates.imu;
    for (axis, sigma) in [
        (1, noise.gyro),
        (2, noise.gyro),
        (3, noise.gyro),
        (4, noise.accel),
        (5, noise.accel),
        (6, noise.accel),
    ] {
        let white: Vec<f64> = (0..noisy.imu.len())
            .map(|k| {
                noisy.imu[k][axis]
                    - clean.imu[k][axis]
                    - (noisy.imu_bias[k][axis] - clean.imu_bias[k][axis])
            })
            .collect();
        assert_sigma("imu", &white, sigma * rate.sqrt());
        // Bias random walk: increments of σ_rw √Δt per sample.
        let walk_sigma = if axis <= 3 {
            noise.gyro_bias_rw
        } else {
            noise.accel_bias_rw
        } / rate.sqrt();
        let increments: Vec<f64> = noisy
            .imu_bias
            .windows(2)
            .map(|w| w[1][axis] - w[0][axis])
            .collect();
        assert_sigma("imu bias walk", &increments, walk_sigma);
    }
    assert_eq!(
        noisy.imu_bias[0][1..],
        [0.0; 6],
        "bias starts at the configured value"
    );
}

// ---------------------------------------------------------- configuration

#[test]
fn config_deserializes_partially_rejects_unknown_keys_and_validates() {
    // A document's absent keys take their defaults: the paper's setup,
    // except the noise, whose keys default to the estimator's (the paper's
    // setup states the smaller scatter of the paper's logs).
    let empty: SimConfig = serde_json::from_str("{}").unwrap();
    assert_eq!(
        empty,
        SimConfig {
            noise: NoiseConfig::default(),
            ..SimConfig::default()
        }
    );
    assert_eq!(SimConfig::default().noise, NoiseConfig::paper_logs());
    assert!(empty.validate().is_ok());
    let engine = relnav::config::Noise::default();
    let noise = NoiseConfig::default();
    for (sim, estimator) in [
        (noise.uwb_range, engine.uwb_range),
        (noise.uwb_range_correlated, engine.uwb_range_correlated),
        (
            noise.uwb_range_correlation_time,
            engine.uwb_range_correlation_time,
        ),
        (noise.flow, engine.flow),
        (noise.rangefinder, engine.rangefinder),
        (noise.baro, engine.baro),
        (noise.mag, engine.mag),
        (noise.gyro, engine.gyro),
        (noise.accel, engine.accel),
        (noise.gyro_bias_rw, engine.gyro_bias_rw),
        (noise.accel_bias_rw, engine.accel_bias_rw),
        (noise.baro_offset_rw, engine.baro_offset_rw),
    ] {
        assert_eq!(sim, estimator);
    }

    let partial: SimConfig = serde_json::from_str(
        r#"{"duration": 10, "trajectory": {"altitude": 1.2, "shape": "circle"}, "noise": {"uwb_range": 0.1}}"#,
    )
    .unwrap();
    assert_eq!(partial.duration, 10.0);
    assert_eq!(partial.trajectory.altitude, 1.2);
    assert_eq!(partial.trajectory.shape, PathShape::Circle);
    assert_eq!(partial.trajectory.side, 4.0);
    assert_eq!(partial.noise.uwb_range, 0.1);
    assert_eq!(partial.noise.flow, relnav::config::Noise::default().flow);

    assert!(serde_json::from_str::<SimConfig>(r#"{"noise": {"uwb": 0.1}}"#).is_err());
    // A list where a mapping belongs would be read field by field, in order.
    for (json, section) in [
        (r#"{"rig": [[[0.3, 0.3, 0]], [[0.5, 0, 1.75]]]}"#, "rig"),
        (r#"{"trajectory": ["square", [1, 1]]}"#, "trajectory"),
        (r#"{"noise": [0.1]}"#, "noise"),
        (
            r#"{"uwb_schedule": {"steps": [[0.01, [[0, 0]]]]}}"#,
            "uwb_schedule.steps[0]",
        ),
    ] {
        let deserializer = &mut serde_json::Deserializer::from_str(json);
        let error = serde_path_to_error::deserialize::<_, SimConfig>(deserializer).expect_err(json);
        assert_eq!(error.path().to_string(), section, "{json}");
        assert!(
            error
                .inner()
                .to_string()
                .starts_with("expected a mapping of keys, got a list of"),
            "{json}: {error}"
        );
    }

    let invalid = |edit: fn(&mut SimConfig), key: &str| {
        let mut config = SimConfig::default();
        edit(&mut config);
        let error = config.validate().expect_err(key);
        assert!(error.key.starts_with(key), "{error}");
    };
    invalid(|c| c.rates.imu = 0.0, "rates.imu");
    invalid(|c| c.noise.baro = -1.0, "noise.baro");
    invalid(
        |c| c.systematic.range_bias = vec![vec![0.0; 2]; 3],
        "systematic.range_bias",
    );
    invalid(
        |c| c.uwb_schedule.steps[0].pairs[0] = [4, 0],
        "uwb_schedule.steps",
    );
    invalid(
        |c| c.uwb_schedule.steps[3].offset = 0.2,
        "uwb_schedule.steps",
    );
    invalid(|c| c.trajectory.lap_period = 2.0, "trajectory");
    invalid(|c| c.trajectory.ramp = 0.0, "trajectory.ramp");
    invalid(|c| c.duration = f64::NAN, "duration");
}

#[test]
#[should_panic(expected = "config: rates.flow")]
fn simulate_refuses_an_invalid_config() {
    let mut config = SimConfig::default();
    config.rates.flow = -30.0;
    let _: SimLog = simulate(&config, 0);
}
