//! Time differences whose tag–anchor links carry slowly changing errors
//! (multipath that follows the tag): the white-noise model averages them
//! down and reports a σ that is too small; with the links' Gauss–Markov
//! model (`noise.tdoa_link_correlated`, `noise.tdoa_link_correlation_time`)
//! as consider states in the pair slots, the σ is honest. The rig's UWB is
//! time differences, so the slots hold the links, not range biases.

mod common;

use common::{filter_and_smoother, room_flight, tdoa_events_with_links, TDOA_SIGMA};
use relnav::event::{Event, Sensor};
use relnav::fusion::Engine;
use relnav::Config;
use relnav_sim::scenarios::SETTLE;
use relnav_sim::synthetic;
use relnav_sim::{simulate_trajectory, HarmonicTrajectory, SimLog};

/// The links' error: σ, m, and correlation time, s.
const LINKS: (f64, f64) = (0.1, 1.0);

/// A simulated room flight of `seconds` whose differences carry the links'
/// errors [`LINKS`]: its log, its events in time order, and the estimator's
/// configuration, with the links modelled or not.
fn links_flight(seconds: f64, seed: u64, modelled: bool) -> (SimLog, Vec<Event>, Config) {
    let sim = room_flight(seconds);
    let trajectory = HarmonicTrajectory::from_config(&sim.trajectory);
    let log = simulate_trajectory(&sim, &trajectory, seed);
    let mut events = synthetic::events(&log);
    events.extend(tdoa_events_with_links(
        &sim,
        &trajectory,
        false,
        None,
        Some(LINKS),
        seed,
    ));
    events.sort_by(|a, b| a.order_key().partial_cmp(&b.order_key()).unwrap());
    let mut config = synthetic::estimator_config(&sim);
    config.noise.tdoa = TDOA_SIGMA;
    if modelled {
        config.noise.tdoa_link_correlated = LINKS.0;
        config.noise.tdoa_link_correlation_time = LINKS.1;
    }
    (log, events, config)
}

/// (3D RMSE, NEES) of one flight's filter and smoother, with or without
/// the links modelled.
fn run(seed: u64, modelled: bool) -> [(f64, f64); 2] {
    let seconds = 60.0;
    let (log, events, config) = links_flight(seconds, seed, modelled);
    filter_and_smoother(&log, events, config, SETTLE, seconds)
}

#[test]
fn correlated_link_errors_are_consider_states_of_the_time_differences() {
    for seed in [1, 2, 3] {
        let [(white_rmse, white_nees), (white_s_rmse, white_s_nees)] = run(seed, false);
        let [(rmse, nees), (s_rmse, s_nees)] = run(seed, true);
        println!(
            "seed {seed}: white model RMSE {white_rmse:.4} m NEES {white_nees:.2} \
             (smoother {white_s_rmse:.4} m, {white_s_nees:.2}); links modelled RMSE \
             {rmse:.4} m NEES {nees:.2} (smoother {s_rmse:.4} m, {s_nees:.2})"
        );
        assert!(white_nees > 6.0, "seed {seed}: white NEES {white_nees:.2}");
        assert!((1.6..4.5).contains(&nees), "seed {seed}: NEES {nees:.2}");
        // Weighted for what they are, the differences also place the MAV
        // better than under the white model.
        assert!(
            rmse < white_rmse,
            "seed {seed}: {rmse:.4} against {white_rmse:.4}"
        );
        // The smoother is honest, and with the links' errors held by every
        // update (their mean zero throughout, as its backward pass takes
        // it) it averages them down over the flight.
        assert!(
            (1.6..4.5).contains(&s_nees),
            "seed {seed}: smoother NEES {s_nees:.2}"
        );
        assert!(
            s_rmse < 0.9 * rmse,
            "seed {seed}: smoother {s_rmse:.4} against {rmse:.4}"
        );
    }
}

/// The links' errors are consider states of every update, not only of the
/// time differences: the flow, rangefinder, barometer and magnetometer of
/// the simulated flight never move them (their mean stays exactly zero),
/// since no difference would ever correct a link error they moved.
#[test]
fn no_sensor_moves_the_considered_link_errors() {
    let sensors = room_flight(20.0).sensors;
    assert!(sensors.flow && sensors.rangefinder && sensors.baro);
    let (_, events, config) = links_flight(20.0, 4, true);
    let mut engine = Engine::new(config).unwrap();
    let mut fused_others = 0;
    for event in events {
        engine.push(event);
        let moved = engine.state_mut().range_bias.iter().any(|b| *b != 0.0);
        assert!(
            !moved,
            "a link error moved: {:?}",
            engine.state_mut().range_bias
        );
        fused_others = [Sensor::Flow, Sensor::Rangefinder, Sensor::Baro]
            .iter()
            .map(|s| engine.counters().get(*s).fused)
            .sum::<u64>();
    }
    assert!(fused_others > 100, "other sensors fused: {fused_others}");
    assert!(engine.counters().get(Sensor::Tdoa).fused > 1000);
}
