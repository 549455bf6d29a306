//! NEES while online range biases are learned (diagnostics).
//! `cargo run --release -p relnav --example bias_nees`
use relnav::config::RobustKind;
use relnav::fusion::{estimate_row, Engine};
use relnav::metrics::score;
use relnav::robustness::{estimator_config, scenarios};
use relnav::sim::{faults, simulate};
use relnav::synthetic;

fn main() {
    let s = scenarios()
        .into_iter()
        .find(|s| s.name == "bias-0.3-online")
        .unwrap();
    for variant in ["default", "rw-0.002", "rw-0.005", "rw-0.01"] {
        for seed in 0..3 {
            let mut log = simulate(&s.sim, seed);
            faults::apply(&mut log, &s.faults, seed);
            let mut config = estimator_config(&s);
            match variant {
                "no-robust" => config.filter.robust = RobustKind::None,
                "bias-sigma-0.5" => config.initial.range_bias_sigma = 0.5,
                "uwb-sigma-x1.5" => config.noise.uwb_range *= 1.5,
                "rw-0.002" => config.noise.range_bias_rw = 0.002,
                "rw-0.005" => config.noise.range_bias_rw = 0.005,
                "rw-0.01" => config.noise.range_bias_rw = 0.01,
                _ => {}
            }
            let mut engine = Engine::new(config).unwrap();
            let mut rows = Vec::new();
            let mut next = 0.0;
            let mut fixed = false;
            for e in synthetic::events(&log) {
                if variant == "truth-start" && !fixed && engine.is_initialized() {
                    let k = log.truth.partition_point(|r| r[0] < engine.time());
                    let tr = log.truth[k.min(log.truth.len() - 1)];
                    engine.state_mut().p_tb_w = nalgebra::Vector3::new(tr[1], tr[2], tr[3]);
                    fixed = true;
                }
                engine.push_observed(e, |t, ekf| {
                    if t >= next {
                        rows.push(estimate_row(t, ekf));
                        next = t + 0.01;
                    }
                });
            }
            let mut line = format!("{variant:16} seed {seed}:");
            for w in [5.0, 10.0, 20.0, 60.0, 100.0] {
                let sc = score(&rows, &log.truth, w, w + 10.0).unwrap();
                line += &format!("  [{w:.0}+10] {:.3} m nees {:.1}", sc.rmse_3d, sc.nees_mean);
            }
            println!("{line}");
        }
    }
}
