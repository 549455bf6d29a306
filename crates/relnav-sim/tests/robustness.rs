//! Robustness to what real flights throw at the estimator, on
//! simulated flights with injected faults: NLOS ranges, per-pair biases
//! estimated online, a 5 s loss of all UWB, outages of the other sensors,
//! late events, and a diverged estimate that must restart.

use relnav::fusion::{estimate_row, Engine, EstimateRow};
use relnav::metrics::{score, Scores};
use relnav::Sensor;
use relnav_sim::faults;
use relnav_sim::robustness::{run, scenarios, FaultScenario, FAULT_START};
use relnav_sim::synthetic;
use relnav_sim::SimLog;

use relnav_sim::scenarios::SETTLE;
const SEEDS: u64 = 3;

fn scenario(name: &str) -> FaultScenario {
    scenarios()
        .into_iter()
        .find(|s| s.name == name)
        .unwrap_or_else(|| panic!("no scenario {name}"))
}

/// Mean over seeds of the scores in [from, to].
fn mean_scores(name: &str, from: f64, to: f64) -> (f64, f64) {
    let s = scenario(name);
    let (mut rmse, mut nees) = (0.0, 0.0);
    for seed in 0..SEEDS {
        let (log, result) = run(&s, seed);
        let sc = score(&result.rows, &log.truth, from, to).unwrap();
        rmse += sc.rmse_3d / SEEDS as f64;
        nees += sc.nees_mean / SEEDS as f64;
    }
    (rmse, nees)
}

/// Largest position error over truth samples in [from, to], m.
fn max_error(rows: &[EstimateRow], log: &SimLog, from: f64, to: f64) -> f64 {
    log.truth
        .iter()
        .filter(|r| r[0] >= from && r[0] <= to)
        .filter_map(|tr| score(rows, std::slice::from_ref(tr), 0.0, f64::INFINITY))
        .map(|s: Scores| s.rmse_3d)
        .fold(0.0, f64::max)
}

#[test]
fn ten_percent_nlos_costs_at_most_twenty_percent() {
    let (clean, _) = mean_scores("clean", SETTLE, 120.0);
    let (nlos, nees) = mean_scores("nlos-10", SETTLE, 120.0);
    assert!(
        nlos <= 1.2 * clean,
        "NLOS RMSE {nlos:.4} vs clean {clean:.4}"
    );
    assert!(nees < 6.0, "NLOS NEES {nees:.2}");
}

#[test]
fn a_blocked_responder_is_outvoted() {
    let (clean, _) = mean_scores("clean", SETTLE, 120.0);
    let (blocked, _) = mean_scores("blocked-responder", SETTLE, 120.0);
    assert!(
        blocked <= 1.2 * clean,
        "blocked RMSE {blocked:.4} vs clean {clean:.4}"
    );
}

#[test]
fn online_range_biases_converge_to_the_bias_free_accuracy() {
    // Biases uniform in ±0.3 m per pair, estimated from zero: once the
    // geometry has changed (three laps), as accurate as with no bias.
    let from = 60.0;
    let (clean, _) = mean_scores("clean", from, 120.0);
    let (online, nees) = mean_scores("bias-0.3-online", from, 120.0);
    let (ignored, _) = mean_scores("bias-0.3", from, 120.0);
    assert!(
        online <= 1.2 * clean,
        "online-bias RMSE {online:.4} vs clean {clean:.4}"
    );
    assert!(
        ignored > 2.0 * online,
        "ignoring the biases should hurt: {ignored:.4}"
    );
    assert!(nees < 8.0, "online-bias NEES {nees:.2}");
    // And the bias states themselves approach the truth.
    let s = scenario("bias-0.3-online");
    let mut log = relnav_sim::simulate(&s.sim, 0);
    faults::apply(&mut log, &s.faults, 0);
    let mut engine = Engine::new(relnav_sim::robustness::estimator_config(&s)).unwrap();
    for e in synthetic::events(&log) {
        engine.push(e);
    }
    engine.flush();
    let truth = &s.sim.systematic.range_bias;
    let estimated = engine.filter().x.range_bias;
    let rms: f64 = (0..8)
        .map(|k| (estimated[k] - truth[k / 2][k % 2]).powi(2))
        .sum::<f64>()
        .sqrt()
        / 8f64.sqrt();
    assert!(
        rms < 0.05,
        "bias RMS error {rms:.3}: {estimated:?} vs {truth:?}"
    );
}

#[test]
fn the_covariance_stays_honest_while_the_biases_are_learned() {
    // NEES window by window from take-off, not only once the biases have
    // converged: held as consider states until the MAV has moved, they keep
    // the hover from splitting position and biases overconfidently (mean
    // NEES 15-47 over 5-15 s before).
    let s = scenario("bias-0.3-online");
    let runs: Vec<_> = (0..SEEDS).map(|seed| run(&s, seed)).collect();
    let mut from = SETTLE;
    while from < 120.0 {
        let to = (from + 20.0).min(120.0);
        let nees = runs
            .iter()
            .map(|(log, result)| score(&result.rows, &log.truth, from, to).unwrap().nees_mean)
            .sum::<f64>()
            / SEEDS as f64;
        assert!(
            (1.5..5.0).contains(&nees),
            "NEES {nees:.2} over {from}-{to} s"
        );
        from = to;
    }
}

#[test]
fn a_five_second_uwb_outage_stays_bounded_and_recovers_within_two_seconds() {
    let s = scenario("uwb-outage-5s");
    for seed in 0..SEEDS {
        let (log, result) = run(&s, seed);
        let during = max_error(&result.rows, &log, FAULT_START, FAULT_START + 5.0);
        let after = max_error(&result.rows, &log, FAULT_START + 5.0 + 2.0, 120.0);
        assert!(during < 0.5, "error during the outage {during:.3} m");
        assert!(after < 0.15, "error 2 s after the outage {after:.3} m");
        let outage = score(&result.rows, &log.truth, FAULT_START, FAULT_START + 7.0).unwrap();
        assert!(
            outage.nees_mean < 8.0,
            "NEES over the outage {:.2}",
            outage.nees_mean
        );
    }
}

#[test]
fn losing_flow_or_the_rangefinder_keeps_the_estimate() {
    let (clean, _) = mean_scores("clean", SETTLE, 120.0);
    for name in ["flow-outage-10s", "rangefinder-outage-10s"] {
        let (rmse, nees) = mean_scores(name, SETTLE, 120.0);
        assert!(
            rmse < 2.0 * clean,
            "{name}: RMSE {rmse:.4} vs clean {clean:.4}"
        );
        assert!(nees < 6.0, "{name}: NEES {nees:.2}");
    }
}

#[test]
fn late_events_inside_the_window_change_nothing_and_beyond_it_are_counted() {
    let clean = scenario("clean");
    let inside = scenario("late-bursts");
    let beyond = scenario("late-beyond-window");
    let (_, a) = run(&clean, 1);
    let (_, b) = run(&inside, 1);
    assert_eq!(
        a.rows, b.rows,
        "reordering within the lag window must be exact"
    );
    let (log, c) = run(&beyond, 1);
    assert!(c.counters.get(Sensor::Uwb).late > 0 && c.counters.get(Sensor::Imu).late > 0);
    let sc = score(&c.rows, &log.truth, SETTLE, 120.0).unwrap();
    assert!(
        sc.rmse_3d < 0.05,
        "RMSE with dropped late events {:.3}",
        sc.rmse_3d
    );
}

#[test]
fn a_diverged_estimate_restarts_from_multilateration() {
    // Knock the estimate 3 m off at t = 20 s, as a bad update or a bug
    // upstream might: the ranges then fail the gate, the filter restarts
    // from a burst of ranges and is back within 2 s.
    let s = scenario("clean");
    let log = relnav_sim::simulate(&s.sim, 2);
    let mut engine = Engine::new(relnav_sim::robustness::estimator_config(&s)).unwrap();
    let mut rows = Vec::new();
    let mut kicked = false;
    for e in synthetic::events(&log) {
        if !kicked && e.t >= 20.0 {
            engine.state_mut().p_tb_w.x += 3.0;
            kicked = true;
        }
        engine.push_observed(e, |t, ekf| rows.push(estimate_row(t, ekf)));
    }
    assert!(engine.restarts() >= 1, "no restart");
    let after = max_error(&rows, &log, 22.0, 120.0);
    assert!(after < 0.15, "error after the restart {after:.3} m");
    assert!(rows.iter().all(|r| r.iter().all(|v| v.is_finite())));
}
