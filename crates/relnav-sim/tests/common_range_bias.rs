//! A tag that never moves a metre, ranging eight room anchors, whose ranges
//! carry a large offset common to all of them (the tag's antenna delay)
//! and a small one per anchor. Per-pair biases that wait for the MAV to
//! move stay at their prior all flight, and their uncertainty is the
//! position's; modelled as a requester's common part
//! (`initial.range_bias_common_sigma`), learned from the start as a
//! receiver's clock bias is, and the anchors' own parts, held, the fix is
//! as good as the anchors' parts allow, and its σ still holds.

mod common;

use common::{anchors, filter_and_smoother, ranging_in_turn, room_flight};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use relnav::Config;
use relnav_sim::synthetic;
use relnav_sim::{simulate_trajectory, HarmonicTrajectory, PathShape, SimConfig};

const SEEDS: [u64; 5] = [1, 2, 3, 4, 5];
const DURATION: f64 = 60.0;
/// Scored from this time on, s.
const SETTLE: f64 = 10.0;
/// The ranges' common offset, m.
const COMMON: f64 = -0.3;
/// σ of each anchor's own offset, m.
const OWN: f64 = 0.06;

/// The room's tag hovering at 0.3 m, off the room's centre and near the
/// low anchors' height (a grounded tag's geometry), ranging the anchors in
/// turn; its ranges over-read by [`COMMON`] plus an offset per anchor drawn
/// from `seed` (σ [`OWN`]).
fn hovering_tag(seed: u64) -> SimConfig {
    let mut sim = room_flight(DURATION);
    sim.sensors.uwb = true;
    sim.uwb_schedule = ranging_in_turn(anchors().len());
    sim.trajectory.shape = PathShape::Hover;
    sim.trajectory.center = [1.4, 0.0];
    sim.trajectory.altitude = 0.3;
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed ^ 0xb1a5);
    let own = Normal::new(0.0, OWN).unwrap();
    sim.systematic.range_bias = vec![(0..anchors().len())
        .map(|_| COMMON + own.sample(&mut rng))
        .collect()];
    sim
}

/// The estimator told the rig's geometry and the simulated sensors' noise,
/// not the ranges' offsets: it learns them.
fn learning(sim: &SimConfig) -> Config {
    let mut config = synthetic::estimator_config(sim);
    config.range_offsets.clear();
    config.filter.estimate_range_bias = Some(true);
    config
}

/// `(3D RMSE, NEES)` of the filter and the smoother over the seeds (the
/// RMSE the root of the seeds' mean square).
fn run(config: impl Fn(&SimConfig) -> Config) -> [(f64, f64); 2] {
    let mut out = [(0.0, 0.0); 2];
    for seed in SEEDS {
        let sim = hovering_tag(seed);
        let trajectory = HarmonicTrajectory::from_config(&sim.trajectory);
        let log = simulate_trajectory(&sim, &trajectory, seed);
        let scores = filter_and_smoother(
            &log,
            synthetic::events(&log),
            config(&sim),
            SETTLE,
            DURATION,
        );
        for (k, (rmse, nees)) in scores.into_iter().enumerate() {
            out[k].0 += rmse * rmse / SEEDS.len() as f64;
            out[k].1 += nees / SEEDS.len() as f64;
        }
    }
    out.map(|(ms, nees)| (ms.sqrt(), nees))
}

#[test]
fn a_common_range_offset_is_learned_while_the_anchors_own_wait() {
    let independent = run(learning);
    let common = run(|sim| {
        let mut config = learning(sim);
        config.initial.range_bias_common_sigma = 0.5;
        config.initial.range_bias_sigma = 0.07;
        config
    });
    for (name, [(f, nf), (s, ns)]) in [("independent", independent), ("common", common)] {
        eprintln!("{name}: filter {f:.4} m NEES {nf:.2}, smoother {s:.4} m NEES {ns:.2}");
    }
    let [(f_ind, _), (s_ind, _)] = independent;
    let [(f, nf), (s, ns)] = common;
    // Held independent, the biases leave the common offset in the fix:
    // more than the anchors' own parts would.
    assert!(f_ind > OWN, "independent biases: filter {f_ind:.4} m");
    // Learned, the common part leaves the anchors' own parts.
    assert!(f < 0.6 * f_ind, "filter {f:.4} m against {f_ind:.4} m");
    assert!(s < 0.6 * s_ind, "smoother {s:.4} m against {s_ind:.4} m");
    // And the σ holds: neither too small nor much too large.
    assert!((1.5..4.5).contains(&nf), "filter NEES {nf:.2}");
    assert!((1.0..4.5).contains(&ns), "smoother NEES {ns:.2}");
}
