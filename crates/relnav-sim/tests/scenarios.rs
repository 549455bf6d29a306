//! The paper's experiments, flown closed loop on relnav's own estimate:
//! determinism per seed, tracking of the setpoint path, estimator
//! consistency (Monte Carlo NEES) on every scenario, and that a frame error
//! in a sensor model or the rig is caught by that consistency check.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use relnav::batch;
use relnav::config::Config;
use relnav::fusion::EstimateRow;
use relnav_sim::scenarios::{scenario, trim_landing, SCENARIOS, SETTLE};
use relnav_sim::synthetic;
use relnav_sim::{fly, FeedbackSource, Flight, SimLog};
use statrs::distribution::{ChiSquared, ContinuousCDF};

/// Monte Carlo runs per scenario for the NEES test.
const RUNS: u64 = 10;
/// Spacing of the instants at which the NEES is averaged over runs, s.
const NEES_SPACING: f64 = 1.0;
/// Fraction of instants whose run-averaged NEES must lie in the 95% band
/// (a consistent filter puts 95% there; 90% leaves room for chance).
const MIN_IN_BAND: f64 = 0.9;
/// Tracking tolerance of the closed-loop flights, m.
const TRACKING_TOLERANCE: f64 = 0.3;

fn closed_loop(name: &str) -> relnav_sim::Scenario {
    scenario(name, None, FeedbackSource::Estimate, None).expect("registry scenario")
}

fn replay(config: &Config, log: &SimLog) -> Vec<EstimateRow> {
    batch::run(config.clone(), synthetic::events(log))
        .expect("valid config")
        .rows
}

/// Position NEES of `rows` at truth time `t` (the first estimate row at or
/// after it), with the truth row `truth`.
fn nees_at(rows: &[EstimateRow], truth: &[f64; 11]) -> Option<f64> {
    let k = rows.partition_point(|r| r[0] < truth[0]);
    let e = rows.get(k)?;
    let error = Vector3::new(truth[1] - e[1], truth[2] - e[2], truth[3] - e[3]);
    let p = Matrix3::new(
        e[11], e[17], e[18], e[17], e[12], e[19], e[18], e[19], e[13],
    );
    Some(error.dot(&p.cholesky()?.solve(&error)))
}

/// Truth rows at least `NEES_SPACING` apart after the settling time.
fn nees_instants(log: &SimLog) -> Vec<[f64; 11]> {
    let mut next = SETTLE;
    let mut picked = Vec::new();
    for row in &log.truth {
        if row[0] >= next {
            picked.push(*row);
            next = row[0] + NEES_SPACING;
        }
    }
    picked
}

/// The 95% band of the mean of `runs` independent χ²(3) samples.
fn band(runs: u64) -> (f64, f64) {
    let chi2 = ChiSquared::new(3.0 * runs as f64).unwrap();
    let n = runs as f64;
    (chi2.inverse_cdf(0.025) / n, chi2.inverse_cdf(0.975) / n)
}

/// Fraction of instants whose NEES averaged over the runs lies in the
/// band, and the grand mean. `estimator` maps a flight to the configuration
/// it is replayed with (to inject an error into the estimator's model).
fn monte_carlo_nees(
    name: &str,
    runs: u64,
    corrupt: impl Fn(&mut Config, &mut SimLog),
) -> (f64, f64) {
    let base = closed_loop(name);
    let mut sums: Vec<f64> = Vec::new();
    for seed in 0..runs {
        let mut log = fly(&base.flight, 1000 + seed).unwrap().log;
        let mut config = base.estimator.clone();
        corrupt(&mut config, &mut log);
        let rows = replay(&config, &log);
        let instants = nees_instants(&log);
        if sums.is_empty() {
            sums = vec![0.0; instants.len()];
        }
        for (sum, truth) in sums.iter_mut().zip(&instants) {
            *sum += nees_at(&rows, truth).unwrap_or(f64::INFINITY);
        }
    }
    let (low, high) = band(runs);
    let means: Vec<f64> = sums.iter().map(|s| s / runs as f64).collect();
    let inside = means.iter().filter(|m| (low..=high).contains(*m)).count();
    let grand = means.iter().sum::<f64>() / means.len() as f64;
    (inside as f64 / means.len() as f64, grand)
}

/// Largest distance of the true `p_tb_w` from the setpoint of its instant,
/// after the settling time, m.
fn worst_tracking_error(flight: &Flight) -> f64 {
    flight
        .log
        .truth
        .iter()
        .zip(&flight.reference)
        .filter(|(truth, _)| truth[0] >= SETTLE)
        .map(|(truth, reference)| {
            Vector3::new(
                truth[1] - reference[1],
                truth[2] - reference[2],
                truth[3] - reference[3],
            )
            .norm()
        })
        .fold(0.0, f64::max)
}

#[test]
fn same_seed_gives_the_same_flight_and_another_seed_a_different_one() {
    for name in ["static-square-0.9", "rotating"] {
        let sc = closed_loop(name);
        let (a, b, c) = (
            fly(&sc.flight, 5).unwrap(),
            fly(&sc.flight, 5).unwrap(),
            fly(&sc.flight, 6).unwrap(),
        );
        assert_eq!(a.log, b.log, "{name}");
        assert_eq!(a.reference, b.reference, "{name}");
        assert_ne!(a.log.uwb, c.log.uwb, "{name}");
        assert_ne!(
            a.log.truth, c.log.truth,
            "{name}: the estimate steers the flight"
        );
    }
}

#[test]
fn every_closed_loop_flight_stays_within_30_cm_of_its_setpoints_with_little_tilt() {
    for info in SCENARIOS.iter() {
        let sc = closed_loop(info.name);
        for seed in 0..2 {
            let flight = fly(&sc.flight, seed).unwrap();
            let from = flight
                .estimate_feedback_from
                .expect("the estimate took over");
            assert!(from < 1.0, "{}: estimate feedback from {from} s", info.name);
            let worst = worst_tracking_error(&flight);
            assert!(
                worst < TRACKING_TOLERANCE,
                "{} seed {seed}: {worst:.3} m from the setpoint",
                info.name
            );
            // The paper's flights stay below 5° of roll and pitch.
            assert!(
                flight.max_tilt < 5f64.to_radians(),
                "{}: tilt {:.1}°",
                info.name,
                flight.max_tilt.to_degrees()
            );
        }
    }
}

#[test]
fn nees_is_inside_its_95_percent_band_on_every_scenario() {
    let (low, high) = band(RUNS);
    let mut failures = Vec::new();
    for info in SCENARIOS.iter() {
        let (fraction, grand) = monte_carlo_nees(info.name, RUNS, |_, _| {});
        let verdict = format!(
            "{}: {:.0}% of instants in [{low:.2}, {high:.2}], mean NEES {grand:.2}",
            info.name,
            100.0 * fraction
        );
        println!("{verdict}");
        if fraction < MIN_IN_BAND || !(low..=high).contains(&grand) {
            failures.push(verdict);
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn a_flipped_lever_arm_in_the_rig_fails_the_consistency_check() {
    // Requester antennas mirrored left-right (y → −y) in the estimator's rig:
    // a frame error of the UWB model's lever arm R_wb a_i_b.
    let (fraction, grand) = monte_carlo_nees("static-square-0.9", 4, |config, _| {
        for a_i_b in &mut config.requesters_b {
            a_i_b[1] = -a_i_b[1];
        }
    });
    assert!(
        fraction < MIN_IN_BAND,
        "flipped lever arm passed: {:.0}% in band, mean {grand:.2}",
        100.0 * fraction
    );
}

#[test]
fn a_transposed_target_attitude_fails_the_consistency_check() {
    // The target messages carry q_tw instead of q_wt (R_wtᵀ for R_wt): the
    // classic convention error of the rotating-target experiment.
    let (fraction, grand) = monte_carlo_nees("rotating", 4, |_, log| {
        for row in &mut log.target {
            let q_wt = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                row[1], row[2], row[3], row[4],
            ));
            let q_tw = q_wt.inverse();
            row[1..5].copy_from_slice(&[q_tw.w, q_tw.i, q_tw.j, q_tw.k]);
        }
    });
    println!("transposed: {fraction} {grand}");
    assert!(
        fraction < MIN_IN_BAND,
        "transposed R_wt passed: {:.0}% in band, mean {grand:.2}",
        100.0 * fraction
    );
    // ...while the correct convention passes (the same check, same seeds).
    let (fraction, grand) = monte_carlo_nees("rotating", 4, |_, _| {});
    assert!(fraction >= MIN_IN_BAND, "correct R_wt: {fraction} {grand}");
}

#[test]
fn open_loop_flights_follow_truth_and_never_hand_over() {
    let sc = scenario("moving-3", None, FeedbackSource::Truth, None).unwrap();
    let flight = fly(&sc.flight, 3).unwrap();
    assert_eq!(flight.estimate_feedback_from, None);
    assert!(worst_tracking_error(&flight) < TRACKING_TOLERANCE);
}

#[test]
fn imu_of_a_flown_flight_integrates_to_its_truth() {
    // The quadrotor's specific force and body rates are those of its motion:
    // dead-reckoning the exact IMU (noise off) over 10 s stays on truth.
    let mut sc = closed_loop("rotating");
    sc.flight.sim.noise = relnav_sim::NoiseConfig::zero();
    sc.flight.feedback = FeedbackSource::Truth;
    sc.flight.sim.duration = 20.0;
    let flight = fly(&sc.flight, 0).unwrap();
    let (imu, truth) = (&flight.log.imu, &flight.log.truth);
    let dt = 0.01;
    let q0 = &truth[0];
    let mut q_wb =
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q0[7], q0[8], q0[9], q0[10]));
    let mut v_wb_w = Vector3::zeros(); // hovering at rest at t = 0
    let mut p_wb_w = Vector3::zeros();
    for pair in imu.windows(2).take(1000) {
        let (now, next) = (&pair[0], &pair[1]);
        let omega =
            (Vector3::new(now[1], now[2], now[3]) + Vector3::new(next[1], next[2], next[3])) * 0.5;
        let f_now = q_wb * Vector3::new(now[4], now[5], now[6]);
        let q_next = q_wb * UnitQuaternion::from_scaled_axis(omega * dt);
        let f_next = q_next * Vector3::new(next[4], next[5], next[6]);
        let a = (f_now + f_next) * 0.5 + relnav_sim::GRAVITY_W;
        p_wb_w += v_wb_w * dt + a * (0.5 * dt * dt);
        v_wb_w += a * dt;
        q_wb = q_next;
    }
    // Truth at t = 10 s: MAV over ground = p_tb_w + p_wt_w.
    let k = truth.iter().position(|r| r[0] >= 10.0).unwrap();
    let target = &flight.target_path[k];
    let start = Vector3::new(truth[0][1], truth[0][2], truth[0][3]);
    let p_truth = Vector3::new(
        truth[k][1] + target[1],
        truth[k][2] + target[2],
        truth[k][3] + target[3],
    );
    let drift = (p_wb_w + start - p_truth).norm();
    let q_truth = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        truth[k][7],
        truth[k][8],
        truth[k][9],
        truth[k][10],
    ));
    assert!(drift < 0.05, "dead reckoning drifted {drift} m in 10 s");
    assert!(q_wb.angle_to(&q_truth) < 1e-3);
}

#[test]
fn setpoint_files_fly_and_their_landing_is_dropped() {
    let square: Vec<[f64; 3]> = (0..400)
        .map(|k| [0.01 * k as f64, -2.0, 0.9])
        .chain((0..10).map(|k| [4.0, -2.0, 0.9 - 0.1 * k as f64]))
        .collect();
    assert_eq!(trim_landing(&square).len(), 401);
    let sc = scenario(
        "static-square-1.2",
        Some(&square),
        FeedbackSource::Estimate,
        None,
    )
    .unwrap();
    assert!(sc.from_file);
    // Flown at the scenario's altitude, whatever the file's.
    assert!(sc.flight.setpoints.points.iter().all(|p| p[2] == 1.2));
    assert!((sc.flight.sim.duration - (3.0 + 400.0 / 20.0 + 3.0)).abs() < 1e-9);
    assert!(scenario("moving-1", Some(&square), FeedbackSource::Estimate, None).is_err());
    assert!(scenario("far-X", None, FeedbackSource::Estimate, None).is_err());
}
