//! The posterior Cramér–Rao bound (`relnav_sim::crlb`): the literal
//! Tichavský recursion equals the covariance form the bound runs; the bound
//! only shrinks when a sensor is added; and on simulated flights with known
//! truth the engine's error is at, not below, the bound.

use nalgebra::{DMatrix, Vector3};
use relnav::batch;
use relnav::metrics::score;
use relnav_sim::crlb::{
    information_step, position_variance, riccati_step, window_bound, BoundModel,
    ConstantVelocityTarget, SampledTrajectory, TargetPrior,
};
use relnav_sim::synthetic;
use relnav_sim::{simulate_trajectory, HarmonicTrajectory, SimConfig};

/// Seconds at the start that scoring skips (the estimator's convergence).
use relnav_sim::scenarios::SETTLE;

/// A deterministic pseudo-random matrix with entries in [-0.5, 0.5).
fn pseudo_random(rows: usize, cols: usize, seed: u64) -> DMatrix<f64> {
    let mut state = seed;
    DMatrix::from_fn(rows, cols, |_, _| {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 33) as f64 / (1u64 << 31) as f64) - 0.5
    })
}

fn spd(n: usize, seed: u64, scale: f64) -> DMatrix<f64> {
    let a = pseudo_random(n, n, seed);
    (&a * a.transpose() + DMatrix::identity(n, n) * 0.1) * scale
}

#[test]
fn tichavsky_recursion_equals_the_covariance_form() {
    // J_{k+1} = D22 − D21 (J_k + D11)⁻¹ D12 and P_{k+1} = update(F P Fᵀ + Q)
    // with P = J⁻¹: the same numbers, over many steps of a random system.
    let (n, m) = (6, 2);
    let mut j = spd(n, 1, 1.0).try_inverse().unwrap();
    let mut p = j.clone().try_inverse().unwrap();
    for step in 0..20 {
        let f = DMatrix::identity(n, n) + pseudo_random(n, n, 100 + step) * 0.2;
        let q = spd(n, 200 + step, 0.01);
        let h = pseudo_random(m, n, 300 + step);
        let r = spd(m, 400 + step, 0.05);
        j = information_step(&j, &f, &q, &h, &r).unwrap();
        p = riccati_step(&p, &f, &q, &h, &r).unwrap();
        let p_from_j = j.clone().try_inverse().unwrap();
        let scale = p.amax();
        assert!(
            (&p_from_j - &p).amax() < 1e-9 * scale,
            "step {step}: {}",
            (&p_from_j - &p).amax()
        );
    }
}

/// The paper's default flight (4 m square at 0.9 m, every sensor), `seconds`
/// long, with the flow switched as given.
fn flight(seconds: f64, flow: bool) -> SimConfig {
    let mut sim = SimConfig {
        duration: seconds,
        ..SimConfig::default()
    };
    sim.sensors.flow = flow;
    sim
}

/// Per axis of one open-loop flight: (engine RMSE, bound, RMS of the
/// engine's own position σ), m, over the scored window.
fn rmse_bound_and_sigma(sim: &SimConfig, seed: u64) -> ([f64; 3], [f64; 3], [f64; 3]) {
    let trajectory = HarmonicTrajectory::from_config(&sim.trajectory);
    let log = simulate_trajectory(sim, &trajectory, seed);
    let events = synthetic::events(&log);
    let config = synthetic::estimator_config(sim);
    let result = batch::run(config.clone(), events.clone()).unwrap();
    let scores = score(&result.rows, &log.truth, SETTLE, sim.duration).unwrap();
    let times: Vec<f64> = log.truth.iter().map(|r| r[0]).collect();
    let model = BoundModel::new(&config, TargetPrior::Static);
    let variances = position_variance(&model, &events, &trajectory, &times).unwrap();
    let bound = window_bound(&times, &variances, SETTLE, sim.duration).unwrap();
    let row_times: Vec<f64> = result.rows.iter().map(|r| r[0]).collect();
    let row_vars: Vec<[f64; 3]> = result.rows.iter().map(|r| [r[11], r[12], r[13]]).collect();
    let sigma = window_bound(&row_times, &row_vars, SETTLE, sim.duration).unwrap();
    (scores.rmse, bound, sigma)
}

#[test]
fn the_engine_is_at_the_bound_on_simulated_flights() {
    // Over a dozen seeds the RMSE of the engine is within 20% of the bound
    // and not below it by more than the seeds' scatter (about 8% here: the
    // errors are correlated over seconds). And, deterministically, the
    // engine's own covariance, linearised at its estimates, is the bound's,
    // linearised at the truth, within 5%: the two recursions are the same
    // model, so the bound adds no information the filter does not have.
    let sim = flight(60.0, true);
    let seeds: Vec<u64> = (1..=12).collect();
    let mut mse = [0.0; 3];
    let mut bound_sq = [0.0; 3];
    for &seed in &seeds {
        let (rmse, bound, sigma) = rmse_bound_and_sigma(&sim, seed);
        for k in 0..3 {
            mse[k] += rmse[k] * rmse[k] / seeds.len() as f64;
            bound_sq[k] += bound[k] * bound[k] / seeds.len() as f64;
            let agreement = sigma[k] / bound[k];
            assert!(
                (0.95..1.05).contains(&agreement),
                "seed {seed} axis {k}: engine sigma / bound = {agreement:.3}"
            );
        }
    }
    for k in 0..3 {
        let ratio = (mse[k] / bound_sq[k]).sqrt();
        assert!(
            (0.85..1.2).contains(&ratio),
            "axis {k}: RMSE / bound = {ratio:.3}"
        );
    }
}

#[test]
fn adding_a_sensor_never_loosens_the_bound() {
    // The same trajectory and measurement times with and without flow: more
    // information, so the bound's covariance is smaller at every sample.
    let with_flow = flight(30.0, true);
    let trajectory = HarmonicTrajectory::from_config(&with_flow.trajectory);
    let log = simulate_trajectory(&with_flow, &trajectory, 3);
    let all = synthetic::events(&log);
    let without: Vec<_> = all
        .iter()
        .copied()
        .filter(|e| e.measurement.sensor() != relnav::Sensor::Flow)
        .collect();
    let times: Vec<f64> = log.truth.iter().map(|r| r[0]).collect();
    let model = BoundModel::new(
        &synthetic::estimator_config(&with_flow),
        TargetPrior::Static,
    );
    let more = position_variance(&model, &all, &trajectory, &times).unwrap();
    let less = position_variance(&model, &without, &trajectory, &times).unwrap();
    let mut strictly_better = 0;
    for (a, b) in more.iter().zip(&less) {
        for k in 0..3 {
            if a[k].is_finite() {
                assert!(a[k] <= b[k] * (1.0 + 1e-9), "{a:?} vs {b:?}");
                if a[k] < 0.99 * b[k] {
                    strictly_better += 1;
                }
            }
        }
    }
    assert!(strictly_better > 0, "flow added no information at all");
}

#[test]
fn the_bound_scales_with_the_range_noise() {
    // With ranging the dominant horizontal information, halving its noise
    // shrinks the horizontal bound, by at most the factor two of the noise.
    let mut sim = flight(30.0, false);
    let trajectory = HarmonicTrajectory::from_config(&sim.trajectory);
    let bound_at = |sim: &SimConfig| {
        let log = simulate_trajectory(sim, &trajectory, 2);
        let events = synthetic::events(&log);
        let times: Vec<f64> = log.truth.iter().map(|r| r[0]).collect();
        let model = BoundModel::new(&synthetic::estimator_config(sim), TargetPrior::Static);
        let var = position_variance(&model, &events, &trajectory, &times).unwrap();
        window_bound(&times, &var, SETTLE, sim.duration).unwrap()
    };
    sim.noise.uwb_range = 0.06;
    let loose = bound_at(&sim);
    sim.noise.uwb_range = 0.03;
    let tight = bound_at(&sim);
    for k in 0..2 {
        let shrink = loose[k] / tight[k];
        assert!((1.2..=2.0 + 1e-6).contains(&shrink), "axis {k}: {shrink}");
    }
}

#[test]
fn a_sampled_trajectory_reproduces_the_analytic_one() {
    // The closed-loop flights give only 35 Hz truth rows: interpolating
    // them must give the same bound as the analytic trajectory, within 2%.
    let sim = flight(30.0, true);
    let trajectory = HarmonicTrajectory::from_config(&sim.trajectory);
    let log = simulate_trajectory(&sim, &trajectory, 4);
    let sampled = SampledTrajectory::new(&log.truth, None).unwrap();
    let events = synthetic::events(&log);
    let times: Vec<f64> = log.truth.iter().map(|r| r[0]).collect();
    let model = BoundModel::new(&synthetic::estimator_config(&sim), TargetPrior::Static);
    let exact = position_variance(&model, &events, &trajectory, &times).unwrap();
    let approx = position_variance(&model, &events, &sampled, &times).unwrap();
    let a = window_bound(&times, &exact, SETTLE, sim.duration).unwrap();
    let b = window_bound(&times, &approx, SETTLE, sim.duration).unwrap();
    for k in 0..3 {
        assert!(
            (a[k] / b[k] - 1.0).abs() < 0.02,
            "axis {k}: {} vs {}",
            a[k],
            b[k]
        );
    }
}

#[test]
fn a_target_driving_at_constant_velocity_moves_only_the_flow() {
    let sim = flight(5.0, true);
    let inner = HarmonicTrajectory::from_config(&sim.trajectory);
    let moving = ConstantVelocityTarget {
        inner: inner.clone(),
        v_wt_w: Vector3::new(0.3, 0.0, 0.0),
    };
    let still = simulate_trajectory(&sim, &inner, 5);
    let driving = simulate_trajectory(&sim, &moving, 5);
    assert_eq!(still.uwb, driving.uwb);
    assert_eq!(still.imu, driving.imu);
    assert_eq!(still.truth, driving.truth);
    assert_ne!(still.flow, driving.flow);
}
