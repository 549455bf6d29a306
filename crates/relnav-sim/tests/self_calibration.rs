//! Defaults that calibrate themselves: simulated flights run with a
//! configuration that gives only the rig's geometry (antennas, the target's
//! height, the field direction, the motion model; every noise, bias and
//! motion setting the engine's default) against the correctly configured
//! run: the same configuration told the one thing under test (the true
//! range offsets, the true range noise, that the target moves). Each must
//! come within a tight factor of the configured run's RMSE with its NEES
//! in band: per-pair range biases of ±0.3 m, a moving target, a declared
//! range noise 2× too high and 2× too low, and a fixed-anchor rig (eight
//! anchors, one tag) with 0.1–0.4 m offsets scored from 20 s of flight on.
//! The runs matched to the simulation in every setting
//! (`synthetic::estimator_config`) are printed beside them.

mod common;

use relnav::config::MotionModel;
use relnav::metrics::{score, Scores};
use relnav::{batch, Config};
use relnav_sim::crlb::ConstantVelocityTarget;
use relnav_sim::robustness::pair_biases;
use relnav_sim::synthetic;
use relnav_sim::{simulate_trajectory, HarmonicTrajectory, PathShape, SimConfig, Trajectory};

const SEEDS: [u64; 5] = [1, 2, 3, 4, 5];
const DURATION: f64 = 60.0;
/// Scored from this time on, s: past the start and the first seconds of
/// learning, for the configured and the self-calibrating run alike.
const SETTLE: f64 = 10.0;
/// Per-pair biases are learned only once the MAV has moved (in a hover
/// they cannot be told from the position): the paper's rig (two responders
/// 1 m apart) is scored from 30 s of flight on, the fixed-anchor rig from
/// [`ANCHORED_SETTLE`].
const BIAS_SETTLE: f64 = 30.0;
/// The fixed-anchor rig is scored from 20 s of flight on.
const ANCHORED_SETTLE: f64 = 20.0;
/// Band of the mean NEES (3 dof) over the seeds' scored rows: the 95%
/// band of a consistent filter's mean over a run's worth of correlated
/// samples (as the other consistency tests of the crate use).
const NEES_BAND: std::ops::Range<f64> = 2.0..4.5;

/// What a user who knows only the antennas writes: the geometry and the
/// world facts of the simulated rig, and the datasheet noise of the IMU
/// (process noise, which the estimator does not learn) and of the flow,
/// rangefinder, barometer and magnetometer (whose noise the estimator
/// raises when the innovations say so, but never lowers: their errors are
/// mostly slow offsets on a real rig, docs/models.md); the ranges' noise
/// and offsets and every target setting the engine's default.
fn geometry_only(sim: &SimConfig) -> Config {
    let mut config =
        Config::with_antennas(sim.rig.requesters_b.clone(), sim.rig.responders_t.clone());
    let datasheet = synthetic::estimator_config(sim).noise;
    let n = &mut config.noise;
    n.gyro = datasheet.gyro;
    n.accel = datasheet.accel;
    n.gyro_bias_rw = datasheet.gyro_bias_rw;
    n.accel_bias_rw = datasheet.accel_bias_rw;
    n.flow = datasheet.flow;
    n.rangefinder = datasheet.rangefinder;
    n.baro = datasheet.baro;
    n.mag = datasheet.mag;
    // The target's acceleration is process noise too: these targets drive
    // at constant velocity (the moving one) or stand still.
    n.target_accel = datasheet.target_accel;
    config.target_height = sim.rig.target_height;
    config.mag_field_w = sim.rig.mag_field_w;
    config.motion_model = if sim.sensors.imu {
        MotionModel::Inertial
    } else {
        MotionModel::Kinematic
    };
    config
}

/// [`geometry_only`] told the rig's true range offsets.
fn with_true_offsets(sim: &SimConfig) -> Config {
    let mut config = geometry_only(sim);
    config.range_offsets = if sim.systematic.range_bias.is_empty() {
        vec![vec![0.0; sim.rig.responders_t.len()]; sim.rig.requesters_b.len()]
    } else {
        sim.systematic.range_bias.clone()
    };
    config
}

/// Matched to the simulation in every setting, its offsets included.
fn matched(sim: &SimConfig) -> Config {
    let mut config = synthetic::estimator_config(sim);
    if !sim.systematic.range_bias.is_empty() {
        config.range_offsets = sim.systematic.range_bias.clone();
    }
    config
}

fn flight() -> SimConfig {
    SimConfig {
        duration: DURATION,
        ..SimConfig::default()
    }
}

struct Outcome {
    rmse_3d: f64,
    nees: f64,
}

fn rmse_3d(s: &Scores) -> f64 {
    (s.rmse[0].powi(2) + s.rmse[1].powi(2) + s.rmse[2].powi(2)).sqrt()
}

/// Every seed's flight through `config`: the RMSE (root of the mean over
/// seeds of the mean square) and the mean NEES over `[from, duration]`.
fn run(
    sim: &SimConfig,
    trajectory: &dyn Trajectory,
    config: impl Fn(&SimConfig) -> Config,
    from: f64,
) -> Outcome {
    let (mut ms, mut nees) = (0.0, 0.0);
    for seed in SEEDS {
        let log = simulate_trajectory(sim, trajectory, seed);
        let events = synthetic::events(&log);
        let result = batch::run(config(sim), events).unwrap();
        let s = score(&result.rows, &log.truth, from, sim.duration).expect("the filter started");
        ms += rmse_3d(&s).powi(2);
        nees += s.nees_mean;
    }
    let n = SEEDS.len() as f64;
    Outcome {
        rmse_3d: (ms / n).sqrt(),
        nees: nees / n,
    }
}

fn compare(
    name: &str,
    sim: &SimConfig,
    trajectory: &dyn Trajectory,
    reference: impl Fn(&SimConfig) -> Config,
    learning: impl Fn(&SimConfig) -> Config,
    from: f64,
    ratio: f64,
) {
    let best = run(sim, trajectory, matched, from);
    let reference = run(sim, trajectory, reference, from);
    let learned = run(sim, trajectory, learning, from);
    let r = learned.rmse_3d / reference.rmse_3d;
    eprintln!(
        "{name}: configured {:.4} m (NEES {:.2}), self-calibrating {:.4} m (NEES {:.2}), \
         ratio {r:.3}; matched in every setting {:.4} m (NEES {:.2})",
        reference.rmse_3d, reference.nees, learned.rmse_3d, learned.nees, best.rmse_3d, best.nees
    );
    assert!(r <= ratio, "{name}: RMSE ratio {r:.3} > {ratio}");
    assert!(
        NEES_BAND.contains(&learned.nees),
        "{name}: self-calibrating NEES {:.2}",
        learned.nees
    );
}

fn harmonic(sim: &SimConfig) -> HarmonicTrajectory {
    HarmonicTrajectory::from_config(&sim.trajectory)
}

#[test]
fn per_pair_biases_are_learned_when_the_rig_gives_no_offsets() {
    let mut sim = flight();
    sim.systematic.range_bias =
        pair_biases(sim.rig.requesters_b.len(), sim.rig.responders_t.len(), 7);
    // Measured 1.17 (1.20 over twenty seeds): with two responders 1 m
    // apart the biases of the pairs and the position along the baseline
    // separate only slowly, as the MAV circles.
    compare(
        "biases ±0.3 m",
        &sim,
        &harmonic(&sim),
        with_true_offsets,
        geometry_only,
        BIAS_SETTLE,
        1.2,
    );
}

#[test]
fn a_moving_target_needs_no_flag() {
    let sim = flight();
    let trajectory = ConstantVelocityTarget::new(harmonic(&sim), [0.5, 0.0, 0.0]);
    // Told that the target moves at a constant velocity: the sweep's
    // setting for such a target.
    let told = |sim: &SimConfig| {
        let mut config = with_true_offsets(sim);
        config.filter.estimate_target_velocity = true;
        config.noise.target_velocity_rw = 0.001;
        config.noise.target_accel = 0.01;
        config
    };
    compare(
        "moving target",
        &sim,
        &trajectory,
        told,
        with_true_offsets,
        SETTLE,
        1.2,
    );
}

#[test]
fn a_static_target_costs_at_most_five_percent_with_its_velocity_estimated() {
    let sim = flight();
    let told_static = |sim: &SimConfig| {
        let mut config = with_true_offsets(sim);
        config.filter.estimate_target_velocity = false;
        config
    };
    let reference = run(&sim, &harmonic(&sim), told_static, SETTLE);
    let estimated = run(&sim, &harmonic(&sim), with_true_offsets, SETTLE);
    let r = estimated.rmse_3d / reference.rmse_3d;
    eprintln!(
        "static target: told {:.4} m, its velocity estimated {:.4} m (NEES {:.2}), ratio {r:.3}",
        reference.rmse_3d, estimated.rmse_3d, estimated.nees
    );
    assert!(r <= 1.05, "static target: RMSE ratio {r:.3}");
    assert!(
        NEES_BAND.contains(&estimated.nees),
        "NEES {:.2}",
        estimated.nees
    );
}

/// [`with_true_offsets`] with the simulation's range noise.
fn true_range_noise(sim: &SimConfig) -> Config {
    let mut config = with_true_offsets(sim);
    config.noise.uwb_range = sim.noise.uwb_range;
    config
}

fn declared_range_noise(factor: f64) -> impl Fn(&SimConfig) -> Config {
    move |sim: &SimConfig| {
        let mut config = with_true_offsets(sim);
        config.noise.uwb_range = factor * sim.noise.uwb_range;
        config
    }
}

#[test]
fn a_declared_noise_twice_too_high_is_corrected() {
    let sim = flight();
    compare(
        "noise 2x too high",
        &sim,
        &harmonic(&sim),
        true_range_noise,
        declared_range_noise(2.0),
        SETTLE,
        1.2,
    );
}

#[test]
fn a_declared_noise_twice_too_low_is_corrected() {
    let sim = flight();
    compare(
        "noise 2x too low",
        &sim,
        &harmonic(&sim),
        true_range_noise,
        declared_range_noise(0.5),
        SETTLE,
        1.2,
    );
}

/// Eight anchors at the corners of a 7 m × 8 m room (low and high), one
/// tag at the body origin ranging them in turn, as a room-anchored rig
/// does; the anchors' offsets 0.1–0.4 m of either sign.
fn anchored_room() -> SimConfig {
    let mut sim = flight();
    sim.rig.requesters_b = vec![[0.0, 0.0, 0.05]];
    let mut anchors = Vec::new();
    for (x, y) in [(-3.5, -4.0), (3.5, -4.0), (3.5, 4.0), (-3.5, 4.0)] {
        anchors.push([x, y, 0.2]);
        anchors.push([x * 0.95, y * 0.95, 2.8]);
    }
    sim.rig.responders_t = anchors;
    sim.uwb_schedule = common::ranging_in_turn(8);
    sim.trajectory.shape = PathShape::RoundedSquare;
    sim.trajectory.center = [0.5, -0.5];
    sim.trajectory.altitude = 1.2;
    let magnitudes = [0.1, 0.35, 0.2, 0.4, 0.15, 0.3, 0.25, 0.12];
    let signs = [-1.0, -1.0, 1.0, -1.0, 1.0, -1.0, -1.0, 1.0];
    sim.systematic.range_bias = vec![magnitudes.iter().zip(signs).map(|(m, s)| m * s).collect()];
    sim
}

#[test]
fn a_fixed_anchor_rig_learns_its_offsets_within_twenty_seconds() {
    let sim = anchored_room();
    compare(
        "eight anchors, offsets 0.1-0.4 m",
        &sim,
        &harmonic(&sim),
        with_true_offsets,
        geometry_only,
        ANCHORED_SETTLE,
        1.3,
    );
}
