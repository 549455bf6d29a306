//! The flow scale factor: a flow sensor that reads 0.85 of the true flow
//! (an uncalibrated lens or deck) on a rig that says 1. Held at the rig's
//! scale, the flow drags the velocity 15% low and the estimate does not know
//! it; with `filter.estimate_flow_scale` the factor is learned, and the
//! position is as accurate and as honest as with the true scale.

use relnav::metrics::score;
use relnav::{batch, Config};
use relnav_sim::{simulate, synthetic, SimConfig};

/// What the simulated flow sensor reads of the true flow.
const TRUE_SCALE: f64 = 0.85;
/// Rows scored from this time on, s.
const FROM: f64 = 20.0;

fn flight() -> SimConfig {
    let mut sim = SimConfig {
        duration: 60.0,
        ..SimConfig::default()
    };
    sim.systematic.flow_scale = TRUE_SCALE;
    sim
}

struct Run {
    rmse: f64,
    nees: f64,
    /// The learned factor and its σ, when it is a state.
    factor: Option<(f64, f64)>,
}

fn run(config: &Config, seed: u64) -> Run {
    let log = simulate(&flight(), seed);
    let result = batch::run(config.clone(), synthetic::events(&log)).unwrap();
    let scores = score(&result.rows, &log.truth, FROM, f64::INFINITY).unwrap();
    Run {
        rmse: scores.rmse_3d,
        nees: scores.nees_mean,
        factor: result.learned.flow_scale,
    }
}

#[test]
fn a_flow_sensor_that_reads_low_is_learned_not_believed() {
    let sim = flight();
    // The rig says the flow is calibrated (scale 1), as a user who never
    // measured it would.
    let mut told = synthetic::estimator_config(&sim);
    told.flow_scale = 1.0;
    let mut learning = told.clone();
    learning.filter.estimate_flow_scale = true;
    let mut calibrated = told.clone();
    calibrated.flow_scale = TRUE_SCALE;
    for seed in 1..=3 {
        let held = run(&told, seed);
        let learned = run(&learning, seed);
        let truth = run(&calibrated, seed);
        let (factor, sigma) = learned.factor.expect("the factor is a state");
        eprintln!(
            "seed {seed}: held RMSE {:.4} m NEES {:.2}; learned factor {factor:.4} ± {sigma:.4}, \
             RMSE {:.4} m NEES {:.2}; calibrated RMSE {:.4} m NEES {:.2}",
            held.rmse, held.nees, learned.rmse, learned.nees, truth.rmse, truth.nees
        );
        assert!(held.factor.is_none());
        // The factor is found, to within its own σ's measure …
        assert!(
            (factor - TRUE_SCALE).abs() < 3.0 * sigma && sigma < 0.02,
            "seed {seed}: {factor} ± {sigma}"
        );
        // … the believed wrong scale is confidently wrong …
        assert!(held.nees > 2.0 * truth.nees, "seed {seed}");
        // … and the learned one is as good as the true one.
        assert!(learned.rmse < 1.1 * truth.rmse, "seed {seed}");
        assert!(learned.nees < 1.3 * truth.nees, "seed {seed}");
        assert!(learned.rmse < held.rmse, "seed {seed}");
    }
}
