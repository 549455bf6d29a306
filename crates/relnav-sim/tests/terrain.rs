//! The terrain height: a rig whose `target_height` is 5 cm off (the pad's
//! antenna height measured wrong, or a floor that is not where the target
//! says) puts the rangefinder's ground 5 cm from where the ranges' target
//! implies it. With the terrain state the estimate takes the offset there
//! and its height stays honest; held exact, the offset goes into the height
//! with a covariance that does not know of it.

use relnav::{batch, Config};
use relnav_sim::{simulate, synthetic, SimConfig};

/// The configured `target_height` is this far above the true one, m.
const HEIGHT_ERROR: f64 = 0.05;
const FROM: f64 = 20.0;

fn flight() -> SimConfig {
    SimConfig {
        duration: 60.0,
        ..SimConfig::default()
    }
}

/// Mean vertical error (truth − estimate) and the vertical NEES over the
/// scored rows, per seed.
fn vertical(config: &Config, seed: u64) -> (f64, f64) {
    let sim = flight();
    let log = simulate(&sim, seed);
    let rows = batch::run(config.clone(), synthetic::events(&log))
        .unwrap()
        .rows;
    let (mut sum, mut nees, mut n) = (0.0, 0.0, 0.0);
    for truth in log.truth.iter().filter(|r| r[0] >= FROM) {
        // The latest estimate row at or before the truth sample (rows every
        // 10 ms; the height moves by well under a millimetre in between).
        let k = rows.partition_point(|r| r[0] <= truth[0]);
        let Some(row) = k.checked_sub(1).map(|k| &rows[k]) else {
            continue;
        };
        let e_z = truth[3] - row[3];
        sum += e_z;
        nees += e_z * e_z / row[13];
        n += 1.0;
    }
    assert!(n > 1000.0, "scored {n} rows");
    (sum / n, nees / n)
}

#[test]
fn a_wrong_target_height_goes_into_the_terrain_not_the_height() {
    let sim = flight();
    let mut told = synthetic::estimator_config(&sim);
    told.target_height += HEIGHT_ERROR;
    let mut with_terrain = told.clone();
    with_terrain.filter.estimate_terrain = true;
    for seed in 1..=3 {
        let (bias_held, nees_held) = vertical(&told, seed);
        let (bias_free, nees_free) = vertical(&with_terrain, seed);
        eprintln!(
            "seed {seed}: mean z error held {bias_held:+.4} m (NEES_z {nees_held:.1}), \
             with terrain {bias_free:+.4} m (NEES_z {nees_free:.1})"
        );
        // The wrong height lands in z when it is held exact …
        assert!(
            bias_held.abs() > 0.6 * HEIGHT_ERROR,
            "seed {seed}: {bias_held}"
        );
        assert!(nees_held > 4.0, "seed {seed}: {nees_held}");
        // … and mostly in the terrain with the state, whose σ covers the rest.
        assert!(
            bias_free.abs() < 0.5 * bias_held.abs(),
            "seed {seed}: {bias_free}"
        );
        assert!(nees_free < 2.0, "seed {seed}: {nees_free}");
    }
}
