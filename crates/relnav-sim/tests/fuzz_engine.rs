//! Property-based fuzzing of the engine's event API: whatever events arrive
//! — non-finite or absurd values, unknown antennas, time running backwards,
//! any order — the engine does not panic, counts every event exactly once,
//! and its estimate stays finite.
//!
//! The suite runs a short campaign; a longer one:
//! `PROPTEST_CASES=5000 cargo test --release -p relnav-sim --test fuzz_engine`

use nalgebra::Vector3;
use proptest::prelude::*;
use proptest::test_runner::RngSeed;
use relnav::event::{Event, Measurement, Sensor};
use relnav::fusion::Engine;
use relnav_sim::synthetic;
use relnav_sim::{simulate, SimConfig};

/// Any f64, special values included, weighted towards the troublesome ones.
/// Good events between two junk events at most.
const JUNK_SPACING: usize = 20;

fn any_value() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -10.0..10.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(0.0),
        1 => Just(1.0e300),
        1 => Just(-1.0e300),
        1 => Just(f64::MIN_POSITIVE),
        2 => any::<f64>(),
    ]
}

fn any_measurement() -> impl Strategy<Value = Measurement> {
    let v3 = || (any_value(), any_value(), any_value()).prop_map(|(x, y, z)| Vector3::new(x, y, z));
    let q = || {
        (any_value(), any_value(), any_value(), any_value()).prop_map(|(w, x, y, z)| [w, x, y, z])
    };
    prop_oneof![
        (0usize..6, 0usize..4, any_value()).prop_map(|(requester, responder, range)| {
            Measurement::Uwb {
                requester,
                responder,
                range,
            }
        }),
        (v3(), v3()).prop_map(|(gyro_b, accel_b)| Measurement::Imu { gyro_b, accel_b }),
        (any_value(), any_value(), any_value()).prop_map(|(x, y, quality)| Measurement::Flow {
            flow_b: [x, y],
            quality
        }),
        any_value().prop_map(|range| Measurement::Rangefinder { range }),
        any_value().prop_map(|altitude| Measurement::Baro { altitude }),
        v3().prop_map(|mag_b| Measurement::Mag { mag_b }),
        q().prop_map(|q_wb| Measurement::Attitude { q_wb }),
        q().prop_map(|q_wt| Measurement::Target { q_wt }),
    ]
}

fn any_event() -> impl Strategy<Value = Event> {
    let time = prop_oneof![8 => 0.0..20.0f64, 1 => any_value()];
    (time, any_measurement()).prop_map(|(t, m)| Event::new(t, m))
}

fn total(engine: &Engine) -> u64 {
    Sensor::ALL
        .iter()
        .map(|&s| {
            let c = engine.counters().get(s);
            c.fused + c.gated + c.late + c.invalid + c.skipped
        })
        .sum()
}

proptest! {
    // A fixed seed keeps the suite's short campaign the same on every run
    // (CI must not fail by chance); PROPTEST_RNG_SEED picks another one,
    // PROPTEST_CASES a longer campaign.
    #![proptest_config(ProptestConfig {
        cases: std::env::var("PROPTEST_CASES")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(48),
        rng_seed: std::env::var("PROPTEST_RNG_SEED")
            .ok()
            .and_then(|s| s.parse().ok())
            .map_or(RngSeed::Fixed(0x5EED), RngSeed::Fixed),
        ..ProptestConfig::default()
    })]

    /// Sporadic junk: at most one bad event per `JUNK_SPACING` good ones,
    /// anywhere in that slot. (Junk denser than half of the last arrivals
    /// can legitimately move the reorder window's front: see fusion/reorder.rs.)
    #[test]
    fn junk_mixed_into_a_good_flight_is_survived(
        junk in proptest::collection::vec((0usize..150, 0usize..JUNK_SPACING, any_event()), 0..150),
        lag in 0.0..0.5f64,
    ) {
        let sim = SimConfig { duration: 12.0, ..SimConfig::default() };
        let log = simulate(&sim, 3);
        let mut events = synthetic::events(&log);
        let mut slots: Vec<(usize, Event)> = junk
            .iter()
            .map(|(slot, offset, event)| (slot * JUNK_SPACING + offset, *event))
            .collect();
        slots.sort_by_key(|(position, _)| std::cmp::Reverse(*position));
        slots.dedup_by_key(|(position, _)| *position / JUNK_SPACING);
        for (position, event) in slots {
            let k = position.min(events.len());
            events.insert(k, event);
        }
        let mut config = synthetic::estimator_config(&sim);
        config.filter.lag = lag;
        let mut engine = Engine::new(config).unwrap();
        let mut all_finite = true;
        let mut estimates = 0usize;
        let mut check = |_: f64, ekf: &relnav::filter::Ekf| {
            estimates += 1;
            all_finite &= ekf.x.is_finite() && ekf.p.iter().all(|v| v.is_finite());
        };
        for e in &events {
            engine.push_observed(*e, &mut check);
        }
        engine.flush_observed(&mut check);
        prop_assert_eq!(total(&engine), events.len() as u64);
        prop_assert!(all_finite);
        // Junk cannot stop the good flight from being estimated (a junk
        // timestamp far ahead may restart the filter at the very end).
        prop_assert!(estimates > 1000, "only {} estimates", estimates);
        if let Some(row) = engine.estimate() {
            prop_assert!(row.iter().all(|v| v.is_finite()), "estimate {:?}", row);
        }
    }

    #[test]
    fn pure_junk_never_panics(events in proptest::collection::vec(any_event(), 0..400)) {
        let sim = SimConfig::default();
        let mut engine = Engine::new(synthetic::estimator_config(&sim)).unwrap();
        for e in &events {
            engine.push(*e);
        }
        engine.flush();
        prop_assert_eq!(total(&engine), events.len() as u64);
        if let Some(row) = engine.estimate() {
            prop_assert!(row.iter().all(|v| v.is_finite()), "estimate {:?}", row);
        }
    }
}
