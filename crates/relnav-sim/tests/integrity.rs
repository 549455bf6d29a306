//! The ambiguity-aware start and the protection levels, against simulated
//! truth: a start that the ranges cannot decide is run as a bank of
//! hypotheses whose mixture covers every one of them until motion decides,
//! and the protection levels are the stated quantiles of the covariance.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use relnav::event::Event;
use relnav::fusion::{
    estimate_row, protection_levels, Engine, EstimateRow, HPL_SIGMAS, INTEGRITY_RISK, VPL_SIGMAS,
};
use relnav::state::{idx, ErrCov};
use relnav_sim::synthetic;
use relnav_sim::{simulate_trajectory, RigConfig, SimConfig, Trajectory, TrueState};
use statrs::distribution::{ChiSquared, ContinuousCDF, Normal};

/// When the MAV starts to move, s.
const MOVE_AT: f64 = 12.0;
/// How long the move takes, s.
const MOVE_FOR: f64 = 3.0;
/// Where it hovers first: 2 m from the vertical plane through the
/// responders' baseline (the x axis).
const HOVER: [f64; 3] = [0.3, 2.0, 0.9];
/// How far it moves towards that plane, m.
const MOVE_Y: f64 = -1.0;
/// Heading, rad.
const YAW: f64 = 0.3;

/// Hovers at [`HOVER`], then moves [`MOVE_Y`] along y with a smooth
/// (raised-cosine velocity) profile, level, at a constant heading.
struct HoverThenMove;

impl Trajectory for HoverThenMove {
    fn state(&self, t: f64) -> TrueState {
        let s = ((t - MOVE_AT) / MOVE_FOR).clamp(0.0, 1.0);
        let w = std::f64::consts::PI / MOVE_FOR;
        let moving = (0.0..1.0).contains(&s) && t > MOVE_AT;
        let (y, vy, ay) = (
            MOVE_Y * (s - (std::f64::consts::TAU * s).sin() / std::f64::consts::TAU),
            if moving {
                MOVE_Y / MOVE_FOR * (1.0 - (std::f64::consts::TAU * s).cos())
            } else {
                0.0
            },
            if moving {
                MOVE_Y / MOVE_FOR * 2.0 * w * (std::f64::consts::TAU * s).sin()
            } else {
                0.0
            },
        );
        TrueState {
            p_tb_w: Vector3::new(HOVER[0], HOVER[1] + y, HOVER[2]),
            v_tb_w: Vector3::new(0.0, vy, 0.0),
            a_tb_w: Vector3::new(0.0, ay, 0.0),
            q_wb: UnitQuaternion::from_euler_angles(0.0, 0.0, YAW),
            omega_b: Vector3::zeros(),
            q_wt: UnitQuaternion::identity(),
            v_wt_w: Vector3::zeros(),
            a_wt_w: Vector3::zeros(),
        }
    }
}

/// The paper's level responders, with every MAV antenna on the body z
/// axis: then the ranges, the height and the heading of a MAV and of its
/// mirror image across the vertical plane through the baseline are
/// exactly equal, and only motion across that plane tells them apart.
fn mirror_sim() -> SimConfig {
    let default = RigConfig::default();
    SimConfig {
        duration: 24.0,
        rig: RigConfig {
            requesters_b: vec![
                [0.0, 0.0, 0.05],
                [0.0, 0.0, -0.05],
                [0.0, 0.0, 0.12],
                [0.0, 0.0, -0.12],
            ],
            ..default
        },
        ..SimConfig::default()
    }
}

fn mirror(p: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(p.x, -p.y, p.z)
}

fn position_covariance(row: &EstimateRow) -> Matrix3<f64> {
    Matrix3::new(
        row[11], row[17], row[18], row[17], row[12], row[19], row[18], row[19], row[13],
    )
}

fn nees(row: &EstimateRow, p: &Vector3<f64>) -> f64 {
    let e = p - Vector3::new(row[1], row[2], row[3]);
    let inverse = position_covariance(row).try_inverse().expect("invertible");
    (e.transpose() * inverse * e)[(0, 0)]
}

#[test]
fn an_exactly_ambiguous_start_covers_both_images_until_motion_decides() {
    let sim = mirror_sim();
    let log = simulate_trajectory(&sim, &HoverThenMove, 7);
    let events: Vec<Event> = synthetic::events(&log);
    let mut engine = Engine::new(synthetic::estimator_config(&sim)).unwrap();
    // (time, row, live hypotheses after the event)
    let mut rows: Vec<(f64, EstimateRow, usize)> = Vec::new();
    for event in events {
        let mut latest = None;
        engine.push_observed(event, |t, ekf| latest = Some(estimate_row(t, ekf)));
        if let Some(row) = latest {
            rows.push((row[0], row, engine.hypotheses()));
        }
    }
    assert!(engine.integrity().ambiguous_starts >= 1, "no bank started");
    let truth_at = |t: f64| HoverThenMove.state(t).p_tb_w;
    let limit = ChiSquared::new(3.0).unwrap().inverse_cdf(0.999);

    // Hovering: the output covers the truth and its mirror image.
    let hover: Vec<_> = rows
        .iter()
        .filter(|(t, _, _)| *t > 1.0 && *t < MOVE_AT)
        .collect();
    assert!(hover.len() > 100);
    for (t, row, live) in &hover {
        let truth = truth_at(*t);
        assert!(*live >= 2, "t = {t:.2}: the bank collapsed while hovering");
        let (n_truth, n_mirror) = (nees(row, &truth), nees(row, &mirror(&truth)));
        assert!(
            n_truth < limit && n_mirror < limit,
            "t = {t:.2}: NEES of the truth {n_truth:.1}, of its mirror {n_mirror:.1}"
        );
        // The protection level bounds the distance to either image.
        let centre = Vector3::new(row[1], row[2], row[3]);
        for p in [truth, mirror(&truth)] {
            assert!(
                (p - centre).xy().norm() < row[20],
                "t = {t:.2}: HPL {}",
                row[20]
            );
        }
    }

    // Moving: the right image wins within a few seconds, and stays right.
    let decided_by = MOVE_AT + 4.0;
    let after: Vec<_> = rows.iter().filter(|(t, _, _)| *t > decided_by).collect();
    assert!(after.len() > 100);
    for (t, row, live) in &after {
        let truth = truth_at(*t);
        let error = (truth - Vector3::new(row[1], row[2], row[3])).norm();
        assert_eq!(*live, 1, "t = {t:.2}: still {live} hypotheses");
        assert!(error < 0.1, "t = {t:.2}: error {error:.3} m");
    }
    let overconfident = after
        .iter()
        .filter(|(t, row, _)| nees(row, &truth_at(*t)) > limit)
        .count();
    assert!(
        overconfident * 100 <= after.len(),
        "{overconfident} of {} rows outside their 99.9% ellipsoid",
        after.len()
    );
}

#[test]
fn protection_levels_are_the_stated_quantiles_of_the_covariance() {
    let normal = Normal::new(0.0, 1.0).unwrap();
    assert!((VPL_SIGMAS - normal.inverse_cdf(1.0 - INTEGRITY_RISK / 4.0)).abs() < 1e-9);
    assert!((HPL_SIGMAS - (-2.0 * (INTEGRITY_RISK / 2.0).ln()).sqrt()).abs() < 1e-9);
    // A horizontal covariance with axes 0.2 m and 0.05 m, turned 30°;
    // vertical σ 0.1 m.
    let (a, b) = (0.2f64, 0.05f64);
    let angle = 0.5f64;
    let (c, s) = (angle.cos(), angle.sin());
    let mut p = ErrCov::zeros();
    p[(idx::POS, idx::POS)] = a * a * c * c + b * b * s * s;
    p[(idx::POS + 1, idx::POS + 1)] = a * a * s * s + b * b * c * c;
    p[(idx::POS, idx::POS + 1)] = (a * a - b * b) * c * s;
    p[(idx::POS + 1, idx::POS)] = p[(idx::POS, idx::POS + 1)];
    p[(idx::POS + 2, idx::POS + 2)] = 0.01;
    let (hpl, vpl) = protection_levels(&p);
    assert!((hpl - HPL_SIGMAS * a).abs() < 1e-12, "hpl {hpl}");
    assert!((vpl - VPL_SIGMAS * 0.1).abs() < 1e-12, "vpl {vpl}");
    // The horizontal level holds for the worst direction: the probability
    // that a 2D Gaussian with these axes leaves the circle is below the
    // horizontal half of the risk (exp(−k²/2) bounds it, with equality for
    // a circular one).
    let mut rng_state = 1u64;
    let mut uniform = || {
        rng_state = rng_state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((rng_state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    };
    let samples = 400_000;
    let mut outside = 0;
    for _ in 0..samples {
        // Box–Muller, circular case (the bound is tight there).
        let (u1, u2) = (uniform(), uniform());
        let r = (-2.0 * u1.ln()).sqrt();
        let (x, y) = (
            r * (std::f64::consts::TAU * u2).cos(),
            r * (std::f64::consts::TAU * u2).sin(),
        );
        if (x * x + y * y).sqrt() > HPL_SIGMAS {
            outside += 1;
        }
    }
    let share = outside as f64 / samples as f64;
    assert!(
        (share - INTEGRITY_RISK / 2.0).abs() < 0.2 * INTEGRITY_RISK / 2.0,
        "share outside {share}"
    );
}
