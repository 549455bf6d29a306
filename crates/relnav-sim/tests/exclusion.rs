//! The fault monitor's pair exclusion against simulated truth: a flight in
//! which one antenna pair's ranges go wrong mid-flight (an NLOS-like step
//! or a drifting bias) has that pair, and only that pair, excluded, with
//! an estimate as accurate and as honest as without the fault; with the
//! exclusion switched off the monitor can only inflate, and the estimate
//! is worse. Clean flights exclude nothing.
//!
//! The UWB gate is off (`filter.gate.uwb: 1`) in the faulty flights: with
//! the simulator's 3 cm range noise the default gate rejects a +0.7 m step
//! outright, and a fault that slips under it is too small to trip the
//! window's test; the exclusion is for the faults the gate lets through.

use relnav::fusion::{estimate_row, Engine, IntegrityCounters, UwbPair};
use relnav::metrics::{score, Scores};
use relnav_sim::{simulate, synthetic, SimConfig, SimLog};

const SEEDS: u64 = 3;
/// The faulty pair's antennas (pair index 2 · 2 + 1 on the paper's rig of
/// four requesters and two responders).
const REQUESTER: usize = 2;
const RESPONDER: usize = 1;
/// When the fault lasts, s.
const FAULT: std::ops::Range<f64> = 40.0..80.0;
/// Scored from here (the start has settled) to the end, s.
const FROM: f64 = 20.0;

fn sim() -> SimConfig {
    SimConfig {
        duration: 120.0,
        ..SimConfig::default()
    }
}

struct Run {
    scores: Scores,
    integrity: IntegrityCounters,
    /// Every pair the monitor excluded at some time.
    excluded: Vec<UwbPair>,
}

fn run(log: &SimLog, gate: bool, exclusion: bool) -> Run {
    let mut config = synthetic::estimator_config(&sim());
    if !gate {
        config.filter.gate.uwb = 1.0;
    }
    let period = 1.0 / config.filter.output_rate;
    let mut engine = Engine::new(config).unwrap();
    engine.set_monitor_exclusion(exclusion);
    let (mut rows, mut excluded) = (Vec::new(), Vec::new());
    let mut next = f64::NEG_INFINITY;
    for event in synthetic::events(log) {
        engine.push_observed(event, |t, ekf| {
            if t >= next {
                rows.push(estimate_row(t, ekf));
                next = t + period;
            }
        });
        for (pair, _) in engine.monitor_exclusions() {
            if !excluded.contains(&pair) {
                excluded.push(pair);
            }
        }
    }
    Run {
        scores: score(&rows, &log.truth, FROM, sim().duration).unwrap(),
        integrity: *engine.integrity(),
        excluded,
    }
}

/// `log` with `fault(t)` added to the faulty pair's ranges.
fn faulty(log: &SimLog, fault: impl Fn(f64) -> f64) -> SimLog {
    let mut log = log.clone();
    for row in log.uwb.iter_mut() {
        if row[1] == REQUESTER as f64 && row[2] == RESPONDER as f64 && FAULT.contains(&row[0]) {
            row[3] += fault(row[0]);
        }
    }
    log
}

#[test]
fn a_faulty_pair_is_excluded_and_the_estimate_stays_right() {
    let pair = UwbPair::Range(REQUESTER * sim().rig.responders_t.len() + RESPONDER);
    let faults: [(&str, &dyn Fn(f64) -> f64); 2] = [
        ("+0.7 m step", &|_| 0.7),
        ("bias drifting 2 cm/s", &|t| 0.02 * (t - FAULT.start)),
    ];
    for seed in 0..SEEDS {
        let clean = simulate(&sim(), seed);
        let reference = run(&clean, false, true).scores;
        for (name, fault) in faults {
            let log = faulty(&clean, fault);
            let on = run(&log, false, true);
            let off = run(&log, false, false);
            let what = format!("seed {seed}, {name}");
            assert_eq!(
                on.excluded,
                vec![pair],
                "{what}: excluded {:?}",
                on.excluded
            );
            let i = &on.integrity;
            assert!(
                i.monitor_exclusions >= 1 && i.monitor_excluded > 0,
                "{what}: {i:?}"
            );
            assert_eq!(
                i.monitor_inflations + i.monitor_restarts,
                0,
                "{what}: {i:?}"
            );
            // Its ranges are skipped for the fault's 40 s but for the
            // windows that detect it again after each readmission.
            let faulty_ranges = log
                .uwb
                .iter()
                .filter(|r| r[1] == REQUESTER as f64 && r[2] == RESPONDER as f64)
                .filter(|r| FAULT.contains(&r[0]))
                .count();
            let skipped = i.monitor_excluded as f64 / faulty_ranges as f64;
            assert!(
                skipped > 0.7,
                "{what}: {skipped:.2} of the faulty ranges skipped"
            );
            let (rmse, nees) = (on.scores.rmse_3d, on.scores.nees_mean);
            assert!(
                rmse < 1.5 * reference.rmse_3d && nees < 5.5,
                "{what}: RMSE {rmse:.4} (clean {:.4}), NEES {nees:.2}",
                reference.rmse_3d
            );
            // Without the exclusion the monitor inflates, again and again,
            // and the estimate follows the faulty pair part of the way.
            assert!(
                off.integrity.monitor_inflations >= 5,
                "{what}: {:?}",
                off.integrity
            );
            assert!(off.excluded.is_empty());
            assert!(
                off.scores.rmse_3d > 1.8 * rmse && off.scores.nees_mean > 2.0 * nees,
                "{what}: without exclusion RMSE {:.4}, NEES {:.2}",
                off.scores.rmse_3d,
                off.scores.nees_mean
            );
        }
    }
}

#[test]
fn clean_flights_exclude_nothing() {
    for seed in 0..SEEDS {
        let log = simulate(&sim(), seed);
        for gate in [true, false] {
            let i = run(&log, gate, true).integrity;
            assert_eq!(
                (i.monitor_exclusions, i.monitor_excluded, i.monitor_alarms),
                (0, 0, 0),
                "seed {seed}, gate {gate}: {i:?}"
            );
        }
    }
}
