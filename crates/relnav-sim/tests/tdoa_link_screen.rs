//! Time differences whose tag–anchor links lose their direct path now and
//! then: for a second or two a link reads 0.4–1.0 m long, and both
//! differences it takes part in carry it. The robust loss weighs each
//! difference alone, and the pull of a lost path lasts as long as the
//! path is lost; the link screen (`filter.tdoa_link_screen`) fits each
//! link's error to a tenth of a second of differences and skips a long
//! link's differences while it is long.

mod common;

use common::{room_flight, tdoa_events_with_links, TDOA_SIGMA};
use rand::{Rng, SeedableRng};
use relnav::event::{Event, Measurement};
use relnav::metrics::score;
use relnav::smoother;
use relnav::Config;
use relnav_sim::scenarios::SETTLE;
use relnav_sim::{simulate_trajectory, synthetic, HarmonicTrajectory, SimLog};

/// The links' error: σ, m, and correlation time, s.
const LINKS: (f64, f64) = (0.1, 1.0);
/// A link loses its direct path this often, 1/s, ...
const LOSS_RATE: f64 = 0.05;
/// ... for this long, s, ...
const LOSS_SPAN: (f64, f64) = (1.0, 2.0);
/// ... reading this much long, m.
const LOSS_EXCESS: (f64, f64) = (0.4, 1.0);
const ANCHORS: usize = 8;

/// Each link's lost paths: (from, to, excess), drawn from its own stream.
fn losses(seconds: f64, seed: u64) -> Vec<Vec<(f64, f64, f64)>> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed ^ 0x1055);
    (0..ANCHORS)
        .map(|_| {
            let mut out = Vec::new();
            let mut t = 0.0;
            loop {
                t += -rng.gen::<f64>().ln() / LOSS_RATE;
                if t >= seconds {
                    break out;
                }
                let span = rng.gen_range(LOSS_SPAN.0..LOSS_SPAN.1);
                out.push((t, t + span, rng.gen_range(LOSS_EXCESS.0..LOSS_EXCESS.1)));
                t += span;
            }
        })
        .collect()
}

/// A room flight of `seconds` (TDoA2 ring or TDoA3) whose links carry the
/// errors [`LINKS`] and, with `lost`, the lost paths of [`losses`]; the
/// estimator's configuration models the links, with the screen or not.
fn flight(
    seconds: f64,
    seed: u64,
    ring: bool,
    lost: bool,
    screen: bool,
) -> (SimLog, Vec<Event>, Config) {
    let sim = room_flight(seconds);
    let trajectory = HarmonicTrajectory::from_config(&sim.trajectory);
    let log = simulate_trajectory(&sim, &trajectory, seed);
    let mut events = synthetic::events(&log);
    let losses = losses(seconds, seed);
    let excess = |link: usize, t: f64| -> f64 {
        losses[link]
            .iter()
            .filter(|(from, to, _)| (*from..*to).contains(&t))
            .map(|(_, _, e)| e)
            .sum()
    };
    let mut tdoa = tdoa_events_with_links(&sim, &trajectory, ring, None, Some(LINKS), seed);
    if lost {
        for event in &mut tdoa {
            let t = event.t;
            if let Measurement::Tdoa {
                responder_a,
                responder_b,
                diff,
                ..
            } = &mut event.measurement
            {
                *diff += excess(*responder_b, t) - excess(*responder_a, t);
            }
        }
    }
    events.extend(tdoa);
    events.sort_by(|a, b| a.order_key().partial_cmp(&b.order_key()).unwrap());
    let mut config = synthetic::estimator_config(&sim);
    config.noise.tdoa = TDOA_SIGMA;
    config.noise.tdoa_link_correlated = LINKS.0;
    config.noise.tdoa_link_correlation_time = LINKS.1;
    if screen {
        config.filter.tdoa_link_screen = 0.3;
    }
    (log, events, config)
}

/// The filter's and the smoother's (3D RMSE, NEES), and the share of the
/// time differences the screen skipped.
fn run(seed: u64, ring: bool, lost: bool, screen: bool) -> ([(f64, f64); 2], f64) {
    let seconds = 60.0;
    let (log, events, config) = flight(seconds, seed, ring, lost, screen);
    let n_tdoa = events
        .iter()
        .filter(|e| matches!(e.measurement, Measurement::Tdoa { .. }))
        .count();
    let result = smoother::run(config, events).unwrap();
    let scores = [&result.filtered, &result.smoothed].map(|rows| {
        let s = score(rows, &log.truth, SETTLE, seconds).expect("the filter started");
        (
            s.rmse.iter().map(|v| v * v).sum::<f64>().sqrt(),
            s.nees_mean,
        )
    });
    (
        scores,
        result.integrity.tdoa_screened as f64 / n_tdoa as f64,
    )
}

#[test]
fn the_screen_skips_lost_paths_and_places_the_mav_better() {
    let mut gains = Vec::new();
    for (seed, ring) in [(1, true), (2, true), (3, false), (4, false)] {
        let ([(off, off_nees), (off_s, _)], _) = run(seed, ring, true, false);
        let ([(on, nees), (on_s, s_nees)], skipped) = run(seed, ring, true, true);
        println!(
            "seed {seed} ring {ring}: without the screen RMSE {off:.4} m NEES {off_nees:.2} \
             (smoother {off_s:.4} m); with it {on:.4} m NEES {nees:.2} (smoother {on_s:.4} m, \
             NEES {s_nees:.2}), {:.1}% of the differences skipped",
            100.0 * skipped
        );
        // Measured (`cargo test --release -p relnav-sim --test
        // tdoa_link_screen -- --nocapture`): 8–24% lower for the filter,
        // 6–24% for the smoother, on every seed.
        assert!(
            on < 0.95 * off,
            "seed {seed}: filter {on:.4} against {off:.4}"
        );
        assert!(
            on_s < 0.95 * off_s,
            "seed {seed}: smoother {on_s:.4} against {off_s:.4}"
        );
        gains.push(1.0 - on / off);
        // The lost paths no longer make the σ too small.
        assert!(
            nees < off_nees && (1.6..4.0).contains(&nees),
            "seed {seed}: NEES {nees:.2} against {off_nees:.2}"
        );
        // A path is lost 5–7% of the time per link, and each link is in a
        // quarter of the differences (the ring's two in eight; TDoA3's on
        // average).
        assert!(
            (0.04..0.25).contains(&skipped),
            "seed {seed}: skipped {skipped:.3}"
        );
    }
    let mean_gain = gains.iter().sum::<f64>() / gains.len() as f64;
    assert!(
        mean_gain > 0.1,
        "the filter's RMSE {:.0}% lower on average",
        100.0 * mean_gain
    );
}

#[test]
fn without_lost_paths_the_screen_skips_little_and_changes_nothing_much() {
    for (seed, ring) in [(5, true), (6, false)] {
        let ([(off, off_nees), _], _) = run(seed, ring, false, false);
        let ([(on, nees), _], skipped) = run(seed, ring, false, true);
        println!(
            "seed {seed} ring {ring}: without the screen RMSE {off:.4} m NEES {off_nees:.2}; \
             with it {on:.4} m NEES {nees:.2}, {:.2}% of the differences skipped",
            100.0 * skipped
        );
        assert!(skipped < 0.01, "seed {seed}: skipped {skipped:.4}");
        assert!(on < 1.1 * off, "seed {seed}: {on:.4} against {off:.4}");
        assert!(
            (nees - off_nees).abs() < 0.3 * off_nees,
            "seed {seed}: NEES {nees:.2} against {off_nees:.2}"
        );
    }
}
