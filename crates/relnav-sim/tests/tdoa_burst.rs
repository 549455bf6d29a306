//! A burst of time differences far outside their model, as a Crazyflie
//! sees on landing beside anchors on the floor: the differences with a
//! floor anchor grow by the ceiling echo's extra path, all together, and
//! agree with each other on a wrong place. A lone filter follows them there
//! with a σ of centimetres; the split (one hypothesis fusing them, one
//! coasting without them) keeps the truth inside the output's ellipsoid on
//! many more of the rows, though not on all: a jump that grows over 2 s has
//! pulled the filter part of the way before the burst is seen.

mod common;

use common::{anchors, confidently_wrong, room_flight, tdoa_events_with_links, TDOA_SIGMA};
use relnav::event::{Event, Measurement};
use relnav::fusion::{estimate_row, Engine, IntegrityCounters};
use relnav::metrics::score;
use relnav::Config;
use relnav_sim::scenarios::SETTLE;
use relnav_sim::synthetic;
use relnav_sim::{simulate_trajectory, HarmonicTrajectory, SimLog};

/// The links' error: σ, m, and correlation time, s.
const LINKS: (f64, f64) = (0.1, 1.0);
/// The flight, s, and when the floor anchors' links jump.
const SECONDS: f64 = 40.0;
const FAULT: std::ops::Range<f64> = 25.0..31.0;
/// The jump of a floor anchor's link, m (the UTIL landings: 3–4 m), and
/// how long it takes to grow to it, s: slow enough that the filter follows
/// rather than gates the first differences, as the UTIL landings' filter
/// does.
const STEP: f64 = 3.0;
const RAMP: f64 = 2.0;

/// The flight's log and events, the floor anchors' links (z < 1 m) longer
/// by [`STEP`] during [`FAULT`] if `jump`, and the estimator's
/// configuration. The MAV has what the UTIL flights without a flow deck
/// have: an IMU, a barometer, the time differences (and a magnetometer).
fn flight(seed: u64, jump: bool) -> (SimLog, Vec<Event>, Config) {
    let mut sim = room_flight(SECONDS);
    sim.sensors.flow = false;
    sim.sensors.rangefinder = false;
    let trajectory = HarmonicTrajectory::from_config(&sim.trajectory);
    let log = simulate_trajectory(&sim, &trajectory, seed);
    let floor: Vec<bool> = anchors().iter().map(|a| a[2] < 1.0).collect();
    let mut events = synthetic::events(&log);
    for mut event in tdoa_events_with_links(&sim, &trajectory, true, None, Some(LINKS), seed) {
        if let Measurement::Tdoa {
            responder_a,
            responder_b,
            ref mut diff,
            ..
        } = event.measurement
        {
            if jump && FAULT.contains(&event.t) {
                // The difference is the distance to b minus that to a.
                let step = STEP * ((event.t - FAULT.start) / RAMP).min(1.0);
                let longer = |k: usize| if floor[k] { step } else { 0.0 };
                *diff += longer(responder_b) - longer(responder_a);
            }
        }
        events.push(event);
    }
    events.sort_by(|a, b| a.order_key().partial_cmp(&b.order_key()).unwrap());
    let mut config = synthetic::estimator_config(&sim);
    // The Crazyflie platform's settings: the differences' core widened
    // for their position-dependent errors (the engine's default, 0.5 m,
    // five times the simulated white noise), the links as modelled.
    config.noise.tdoa = relnav::config::Noise::default().tdoa;
    config.noise.tdoa_link_correlated = LINKS.0;
    config.noise.tdoa_link_correlation_time = LINKS.1;
    (log, events, config)
}

/// Over the fault and the 4 s after it: the share of output rows more than
/// 0.3 m off and outside their own 99.9% ellipsoid, the largest error, m,
/// and what the integrity machinery did.
fn run(seed: u64, split: bool) -> (f64, f64, IntegrityCounters) {
    let (log, events, config) = flight(seed, true);
    let mut engine = Engine::new(config).unwrap();
    engine.set_tdoa_split(split);
    let mut rows = Vec::new();
    for event in events {
        engine.push_observed(event, |t, ekf| rows.push(estimate_row(t, ekf)));
    }
    engine.flush_observed(|t, ekf| rows.push(estimate_row(t, ekf)));
    let (share, worst) = confidently_wrong(&log, &rows, &(FAULT.start..FAULT.end + 4.0));
    (share, worst, *engine.integrity())
}

#[test]
fn a_burst_of_jumped_differences_splits_the_filter_and_far_fewer_rows_are_confidently_wrong() {
    for seed in [1, 2, 3] {
        let (lone, lone_worst, _) = run(seed, false);
        let (split, worst, integrity) = run(seed, true);
        println!(
            "seed {seed}: confidently wrong {:.1}% (worst {lone_worst:.2} m) alone, \
             {:.1}% (worst {worst:.2} m) split; bursts {}, pruned {}",
            100.0 * lone,
            100.0 * split,
            integrity.tdoa_bursts,
            integrity.hypotheses_pruned,
        );
        // The case is hard: alone, the filter follows the jumped differences.
        assert!(lone > 0.5, "seed {seed}: alone {lone:.3}");
        assert!(integrity.tdoa_bursts >= 1, "seed {seed}");
        assert!(
            split < 0.6 * lone,
            "seed {seed}: split {split:.3} against {lone:.3}"
        );
    }
}

#[test]
fn a_flight_without_a_jump_loses_nothing_to_the_split() {
    // With the differences' noise as simulated (the model right, not
    // widened): consecutive differences share their links, whose errors
    // are correlated over a second, so a window holds fewer independent
    // samples than its 32, and the model's own differences now and then
    // make a burst. The split then costs nothing that matters.
    let mut bursts_seen = 0;
    for seed in [1, 2, 3] {
        let (log, events, mut config) = flight(seed, false);
        config.noise.tdoa = TDOA_SIGMA;
        let scored = |split: bool| {
            let mut engine = Engine::new(config.clone()).unwrap();
            engine.set_tdoa_split(split);
            let mut rows = Vec::new();
            for event in events.iter() {
                engine.push_observed(*event, |t, ekf| rows.push(estimate_row(t, ekf)));
            }
            engine.flush_observed(|t, ekf| rows.push(estimate_row(t, ekf)));
            let scores = score(&rows, &log.truth, SETTLE, SECONDS).unwrap();
            (
                scores.rmse_3d,
                scores.nees_mean,
                engine.integrity().tdoa_bursts,
            )
        };
        let (alone, alone_nees, _) = scored(false);
        let (split, split_nees, bursts) = scored(true);
        println!(
            "seed {seed}: RMSE {alone:.4} m NEES {alone_nees:.2} alone, {split:.4} m \
             {split_nees:.2} split ({bursts} bursts)"
        );
        bursts_seen += bursts;
        assert!(
            split < 1.02 * alone,
            "seed {seed}: {split:.4} against {alone:.4}"
        );
        assert!(
            (split_nees / alone_nees - 1.0).abs() < 0.1,
            "seed {seed}: NEES {split_nees:.2} against {alone_nees:.2}"
        );
    }
    assert!(bursts_seen > 0, "no burst: the comparison tests nothing");
}
