//! Time differences whose tag–anchor links carry, besides the multipath
//! that changes as the tag moves, a constant offset each (the anchor's
//! survey and antenna delay). The smoother averages the changing part down
//! over the flight, but a constant one is in every difference it averages:
//! held as consider states (`noise.tdoa_anchor_offset`), the offsets keep
//! its σ honest; left out, it reports a σ that is too small.

mod common;

use common::{filter_and_smoother, room_flight, tdoa_events_with_errors, TDOA_SIGMA};
use relnav::event::{Event, Sensor};
use relnav::fusion::Engine;
use relnav::Config;
use relnav_sim::scenarios::SETTLE;
use relnav_sim::synthetic;
use relnav_sim::{simulate_trajectory, HarmonicTrajectory, SimLog};

/// The links' changing error: σ, m, and correlation time, s.
const LINKS: (f64, f64) = (0.1, 1.0);
/// σ of each link's constant offset, m.
const OFFSETS: f64 = 0.1;

/// A simulated room flight of `seconds` whose differences carry the links'
/// errors [`LINKS`] and offsets [`OFFSETS`]: its log, its events in time
/// order, and the estimator's configuration, the links modelled and the
/// offsets modelled or not.
fn offsets_flight(seconds: f64, seed: u64, modelled: bool) -> (SimLog, Vec<Event>, Config) {
    let sim = room_flight(seconds);
    let trajectory = HarmonicTrajectory::from_config(&sim.trajectory);
    let log = simulate_trajectory(&sim, &trajectory, seed);
    let mut events = synthetic::events(&log);
    events.extend(tdoa_events_with_errors(
        &sim,
        &trajectory,
        false,
        None,
        Some(LINKS),
        OFFSETS,
        seed,
    ));
    events.sort_by(|a, b| a.order_key().partial_cmp(&b.order_key()).unwrap());
    let mut config = synthetic::estimator_config(&sim);
    config.noise.tdoa = TDOA_SIGMA;
    config.noise.tdoa_link_correlated = LINKS.0;
    config.noise.tdoa_link_correlation_time = LINKS.1;
    if modelled {
        config.noise.tdoa_anchor_offset = OFFSETS;
    }
    (log, events, config)
}

/// (3D RMSE, NEES) of one flight's filter and smoother.
fn run(seed: u64, modelled: bool) -> [(f64, f64); 2] {
    let seconds = 60.0;
    let (log, events, config) = offsets_flight(seconds, seed, modelled);
    filter_and_smoother(&log, events, config, SETTLE, seconds)
}

#[test]
fn constant_link_offsets_are_consider_states_of_the_time_differences() {
    let seeds = [1, 2, 3, 4, 5, 6];
    let mut nees = [[0.0; 2]; 2];
    for seed in seeds {
        let [(f_left, nf_left), (s_left, ns_left)] = run(seed, false);
        let [(f, nf), (s, ns)] = run(seed, true);
        println!(
            "seed {seed}: offsets left out: filter {f_left:.4} m NEES {nf_left:.2}, smoother \
             {s_left:.4} m NEES {ns_left:.2}; modelled: filter {f:.4} m NEES {nf:.2}, smoother \
             {s:.4} m NEES {ns:.2}"
        );
        nees[0][0] += nf_left / seeds.len() as f64;
        nees[0][1] += ns_left / seeds.len() as f64;
        nees[1][0] += nf / seeds.len() as f64;
        nees[1][1] += ns / seeds.len() as f64;
    }
    let [[nf_left, ns_left], [nf, ns]] = nees;
    println!(
        "mean over seeds: left out filter {nf_left:.2} smoother {ns_left:.2}; modelled filter \
         {nf:.2} smoother {ns:.2}"
    );
    assert!(
        ns_left > 5.0,
        "smoother without the offsets: NEES {ns_left:.2}"
    );
    // The smoother reports the offsets' part of the filter's covariance on
    // top of its own, which already holds some of it: a little pessimistic.
    assert!(
        (1.5..4.0).contains(&ns),
        "smoother with the offsets: NEES {ns:.2}"
    );
    assert!(
        (2.0..4.0).contains(&nf),
        "filter with the offsets: NEES {nf:.2}"
    );
}

/// The offsets are consider states of every update: no sensor moves them.
#[test]
fn no_sensor_moves_the_considered_offsets() {
    let (_, events, config) = offsets_flight(20.0, 4, true);
    let mut engine = Engine::new(config).unwrap();
    for event in events {
        engine.push(event);
        let state = engine.state_mut();
        assert!(
            state.anchor_offset.iter().all(|o| *o == 0.0)
                && state.range_bias.iter().all(|g| *g == 0.0),
            "a considered error moved: {:?} {:?}",
            state.anchor_offset,
            state.range_bias
        );
    }
    assert!(engine.counters().get(Sensor::Flow).fused > 100);
    assert!(engine.counters().get(Sensor::Tdoa).fused > 1000);
    // The offsets were modelled: held at zero, not absent.
    assert!(engine.anchor_offsets_considered());
}
