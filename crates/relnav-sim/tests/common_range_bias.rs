//! A tag that never moves a metre, ranging eight room anchors, whose ranges
//! carry a large offset common to all of them (the tag's antenna delay)
//! and a small one per anchor. Per-pair biases that wait for the MAV to
//! move stay at their prior all flight, and their uncertainty is the
//! position's; modelled as a requester's common part
//! (`initial.range_bias_common_sigma`), learned from the start as a
//! receiver's clock bias is, and the anchors' own parts, held, the fix is
//! as good as the anchors' parts allow, and its σ still holds.

use relnav::metrics::score;
use relnav::{smoother, Config};
use relnav_sim::synthetic;
use relnav_sim::{simulate_trajectory, HarmonicTrajectory, PathShape, SimConfig};
use relnav_sim::{UwbSchedule, UwbStep};

const SEEDS: [u64; 5] = [1, 2, 3, 4, 5];
const DURATION: f64 = 60.0;
/// Scored from this time on, s.
const SETTLE: f64 = 10.0;
/// The ranges' common offset, m.
const COMMON: f64 = -0.3;
/// σ of each anchor's own offset, m.
const OWN: f64 = 0.06;

/// Eight anchors at the corners of a 7 m × 8 m room, low and high; one tag
/// off the room's centre at 0.3 m, near the low anchors' height (a few
/// centimetres of height wander), ranging them in turn; its ranges over-read by [`COMMON`] plus an offset per anchor
/// drawn from `seed` (σ [`OWN`]).
fn hovering_tag(seed: u64) -> SimConfig {
    let mut sim = SimConfig {
        duration: DURATION,
        ..SimConfig::default()
    };
    sim.rig.requesters_b = vec![[0.0, 0.0, 0.05]];
    let mut anchors = Vec::new();
    for (x, y) in [(-3.5, -4.0), (3.5, -4.0), (3.5, 4.0), (-3.5, 4.0)] {
        anchors.push([x, y, 0.2]);
        anchors.push([x * 0.95, y * 0.95, 2.8]);
    }
    sim.rig.responders_t = anchors;
    let step = 0.116 / 8.0;
    sim.uwb_schedule = UwbSchedule {
        cycle: 0.116,
        steps: (0..8)
            .map(|j| UwbStep {
                offset: j as f64 * step,
                pairs: vec![[0, j]],
            })
            .collect(),
    };
    sim.trajectory.shape = PathShape::Hover;
    sim.trajectory.center = [1.4, 0.0];
    sim.trajectory.altitude = 0.3;
    // A deterministic draw per seed (Box–Muller on a splitmix sequence).
    let mut state = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ 0x0c0f_fee0;
    let mut uniform = || {
        state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    let own: Vec<f64> = (0..8)
        .map(|_| {
            let (u, v) = (uniform().max(1e-12), uniform());
            OWN * (-2.0 * u.ln()).sqrt() * (core::f64::consts::TAU * v).cos()
        })
        .collect();
    sim.systematic.range_bias = vec![own.iter().map(|o| COMMON + o).collect()];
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

/// `(3D RMSE, NEES)` of the filter and the smoother over the seeds.
fn run(config: impl Fn(&SimConfig) -> Config) -> [(f64, f64); 2] {
    let mut out = [(0.0, 0.0); 2];
    for seed in SEEDS {
        let sim = hovering_tag(seed);
        let trajectory = HarmonicTrajectory::from_config(&sim.trajectory);
        let log = simulate_trajectory(&sim, &trajectory, seed);
        let result = smoother::run(config(&sim), synthetic::events(&log)).unwrap();
        for (k, rows) in [&result.filtered, &result.smoothed].into_iter().enumerate() {
            let s = score(rows, &log.truth, SETTLE, DURATION).expect("the filter started");
            out[k].0 += s.rmse.iter().map(|v| v * v).sum::<f64>() / SEEDS.len() as f64;
            out[k].1 += s.nees_mean / SEEDS.len() as f64;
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
    // Held independent, the biases leave the common offset in the fix.
    assert!(f_ind > 0.1, "independent biases: filter {f_ind:.4} m");
    // Learned, the common part leaves the anchors' own parts.
    assert!(f < 0.6 * f_ind, "filter {f:.4} m against {f_ind:.4} m");
    assert!(s < 0.6 * s_ind, "smoother {s:.4} m against {s_ind:.4} m");
    // And the σ holds: neither too small nor much too large.
    assert!((1.5..4.5).contains(&nf), "filter NEES {nf:.2}");
    assert!((1.0..4.5).contains(&ns), "smoother NEES {ns:.2}");
}
