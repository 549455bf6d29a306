//! The fault monitor's pair exclusion against simulated truth: a flight in
//! which one antenna pair's ranges (or one anchor pair's time differences)
//! go wrong mid-flight, by an NLOS-like step or a drifting bias, has that
//! pair, and only that pair, excluded, with an estimate close to the clean
//! flight's in error and NEES; with the exclusion switched off the monitor
//! can only inflate, and the estimate follows the faulty pair part of the
//! way, overconfident. Clean flights exclude nothing.
//!
//! The UWB gate is off (`filter.gate.uwb: 1`) in the faulty flights: with
//! the simulator's 3 cm range noise the default gate rejects a +0.7 m step
//! outright, and a fault that slips under it is too small to trip the
//! window's test; the exclusion is for the faults the gate lets through.

mod common;

use common::{room_flight, tdoa_events, TdoaFault, TDOA_SIGMA};
use relnav::config::Config;
use relnav::event::Event;
use relnav::fusion::{estimate_row, Engine, IntegrityCounters, UwbPair};
use relnav::metrics::{score, Scores};
use relnav_sim::{simulate, simulate_trajectory, synthetic, HarmonicTrajectory, SimConfig, SimLog};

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
    run_events(log, synthetic::events(log), config, exclusion)
}

fn run_events(log: &SimLog, events: Vec<Event>, config: Config, exclusion: bool) -> Run {
    let duration = log.truth.last().map_or(0.0, |r| r[0]);
    let period = 1.0 / config.filter.output_rate;
    let mut engine = Engine::new(config).unwrap();
    engine.set_monitor_exclusion(exclusion);
    let (mut rows, mut excluded) = (Vec::new(), Vec::new());
    let mut next = f64::NEG_INFINITY;
    for event in events {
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
        scores: score(&rows, &log.truth, FROM, duration).unwrap(),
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
                i.monitor_exclusions >= 1 && i.monitor_excluded_measurements > 0,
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
            let skipped = i.monitor_excluded_measurements as f64 / faulty_ranges as f64;
            assert!(
                skipped > 0.7,
                "{what}: {skipped:.2} of the faulty ranges skipped"
            );
            let (rmse, nees) = (on.scores.rmse_3d, on.scores.nees_mean);
            eprintln!(
                "{what}: excluded RMSE {rmse:.4} m NEES {nees:.2}; \
                 not excluded {:.4} m NEES {:.2}; clean {:.4} m NEES {:.2}",
                off.scores.rmse_3d, off.scores.nees_mean, reference.rmse_3d, reference.nees_mean
            );
            assert!(
                rmse < 1.35 * reference.rmse_3d && nees < 5.0,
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
                off.scores.rmse_3d > 1.7 * rmse && off.scores.nees_mean > 2.0 * nees,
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
                (
                    i.monitor_exclusions,
                    i.monitor_excluded_measurements,
                    i.monitor_alarms
                ),
                (0, 0, 0),
                "seed {seed}, gate {gate}: {i:?}"
            );
        }
    }
}

/// The faulty difference's anchors: the ring's pair 2–3.
const TDOA_FAULTY: (usize, usize) = (2, 3);
/// When the faulty difference is wrong, s.
const TDOA_FAULT: std::ops::Range<f64> = 25.0..40.0;

#[test]
fn a_faulty_time_difference_pair_is_excluded() {
    // The anchors as a static target's responders, one tag, every sensor
    // but UWB ranging; the TDoA gate off, as the range gate above.
    let sim = room_flight(60.0);
    let trajectory = HarmonicTrajectory::from_config(&sim.trajectory);
    let pair = UwbPair::Tdoa(TDOA_FAULTY.0, TDOA_FAULTY.1);
    for seed in 1..=2u64 {
        let log = simulate_trajectory(&sim, &trajectory, seed);
        let mut config = synthetic::estimator_config(&sim);
        config.noise.tdoa = TDOA_SIGMA;
        config.filter.gate.tdoa = 1.0;
        let flight = |step: f64, exclusion: bool| {
            let mut events = synthetic::events(&log);
            let fault = TdoaFault {
                pair: TDOA_FAULTY,
                during: TDOA_FAULT,
                step,
            };
            events.extend(tdoa_events(&sim, &trajectory, true, Some(&fault), seed));
            events.sort_by(|a, b| a.order_key().partial_cmp(&b.order_key()).unwrap());
            run_events(&log, events, config.clone(), exclusion)
        };
        let clean = flight(0.0, true);
        assert_eq!(
            clean.integrity.monitor_exclusions, 0,
            "seed {seed}: {:?}",
            clean.integrity
        );
        let on = flight(0.5, true);
        let off = flight(0.5, false);
        assert_eq!(
            on.excluded,
            vec![pair],
            "seed {seed}: excluded {:?}",
            on.excluded
        );
        assert!(on.integrity.monitor_excluded_measurements > 0);
        let (rmse, clean_rmse) = (on.scores.rmse_3d, clean.scores.rmse_3d);
        eprintln!(
            "seed {seed}, TDoA pair +0.5 m: excluded RMSE {rmse:.4} m NEES {:.2}; \
             not excluded {:.4} m NEES {:.2}; clean {clean_rmse:.4} m NEES {:.2}",
            on.scores.nees_mean, off.scores.rmse_3d, off.scores.nees_mean, clean.scores.nees_mean
        );
        assert!(
            rmse < 1.7 * clean_rmse && on.scores.nees_mean < 7.0,
            "seed {seed}: RMSE {rmse:.4} (clean {clean_rmse:.4}), NEES {:.2}",
            on.scores.nees_mean
        );
        assert!(off.excluded.is_empty() && off.integrity.monitor_inflations >= 5);
        assert!(
            off.scores.rmse_3d > 1.9 * rmse && off.scores.nees_mean > 3.5 * on.scores.nees_mean,
            "seed {seed}: without exclusion RMSE {:.4}, NEES {:.2}",
            off.scores.rmse_3d,
            off.scores.nees_mean
        );
    }
}
