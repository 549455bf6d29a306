//! The fault scenarios of the robustness study: each a simulated flight with
//! one kind of trouble injected (sim::faults), run through the estimator and
//! scored against truth, beside the clean flight with the same seed.

use crate::faults::{self, Blockage, FaultConfig, Interval, LateBursts, Outage};
use crate::synthetic;
use crate::{simulate, SimConfig, SimLog};
use relnav::batch::BatchResult;
use relnav::config::Config;
use relnav::fusion::{estimate_row, Engine};

/// One fault scenario: what is simulated, what is injected, how the
/// estimator is configured.
#[derive(Clone, Debug)]
pub struct FaultScenario {
    /// Short name (`nlos-10`, `uwb-outage-5s`, ...).
    pub name: &'static str,
    /// What it shows.
    pub description: &'static str,
    /// The flight.
    pub sim: SimConfig,
    /// The faults.
    pub faults: FaultConfig,
    /// Estimate per-pair range biases online.
    pub estimate_range_bias: bool,
}

/// Flight length of the fault scenarios, s.
pub const FAULT_FLIGHT_DURATION: f64 = 120.0;
/// Start of the outages and blockages, s.
pub const FAULT_START: f64 = 30.0;

fn outage(stream: &str, duration: f64) -> Outage {
    Outage {
        stream: stream.into(),
        interval: Interval {
            start: FAULT_START,
            duration,
        },
    }
}

/// Largest per-pair range bias of the bias scenarios, m (biases uniform in ±0.3 m).
pub const MAX_PAIR_BIAS: f64 = 0.3;

/// Per-pair range biases drawn uniformly in ±[`MAX_PAIR_BIAS`], the same for
/// a given `seed`, rows per requester.
pub fn pair_biases(n_requesters: usize, n_responders: usize, seed: u64) -> Vec<Vec<f64>> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed ^ 0xB1A5);
    (0..n_requesters)
        .map(|_| {
            (0..n_responders)
                .map(|_| rng.gen_range(-MAX_PAIR_BIAS..MAX_PAIR_BIAS))
                .collect()
        })
        .collect()
}

/// Every fault scenario, the clean reference first.
pub fn scenarios() -> Vec<FaultScenario> {
    let sim = SimConfig {
        duration: FAULT_FLIGHT_DURATION,
        ..SimConfig::default()
    };
    let mut biased = sim.clone();
    biased.systematic.range_bias =
        pair_biases(sim.rig.requesters_b.len(), sim.rig.responders_t.len(), 0);
    let scenario =
        |name, description, sim: &SimConfig, faults, estimate_range_bias| FaultScenario {
            name,
            description,
            sim: sim.clone(),
            faults,
            estimate_range_bias,
        };
    vec![
        scenario("clean", "no faults", &sim, FaultConfig::default(), false),
        scenario(
            "nlos-10",
            "10% of ranges NLOS, +0.3..3 m",
            &sim,
            FaultConfig {
                nlos_fraction: 0.1,
                ..FaultConfig::default()
            },
            false,
        ),
        scenario(
            "blocked-responder",
            "responder 0 blocked (NLOS) for 5 s",
            &sim,
            FaultConfig {
                blocked: vec![Blockage {
                    responder: 0,
                    interval: Interval {
                        start: FAULT_START,
                        duration: 5.0,
                    },
                }],
                ..FaultConfig::default()
            },
            false,
        ),
        scenario(
            "bias-0.3",
            "per-pair range biases, uniform in ±0.3 m, not estimated",
            &biased,
            FaultConfig::default(),
            false,
        ),
        scenario(
            "bias-0.3-online",
            "per-pair range biases, uniform in ±0.3 m, estimated online",
            &biased,
            FaultConfig::default(),
            true,
        ),
        scenario(
            "uwb-outage-5s",
            "all UWB lost for 5 s",
            &sim,
            FaultConfig {
                outages: vec![outage("uwb", 5.0)],
                ..FaultConfig::default()
            },
            false,
        ),
        scenario(
            "flow-outage-10s",
            "flow lost for 10 s",
            &sim,
            FaultConfig {
                outages: vec![outage("flow", 10.0)],
                ..FaultConfig::default()
            },
            false,
        ),
        scenario(
            "rangefinder-outage-10s",
            "rangefinder lost for 10 s",
            &sim,
            FaultConfig {
                outages: vec![outage("rangefinder", 10.0)],
                ..FaultConfig::default()
            },
            false,
        ),
        scenario(
            "late-bursts",
            "every 2 s, 0.3 s of events arrive 0.15 s late (inside the 0.2 s window)",
            &sim,
            FaultConfig {
                late_bursts: Some(LateBursts {
                    period: 2.0,
                    duration: 0.3,
                    delay: 0.15,
                }),
                ..FaultConfig::default()
            },
            false,
        ),
        scenario(
            "late-beyond-window",
            "every 2 s, 0.3 s of events arrive 0.5 s late (beyond the window: dropped, counted)",
            &sim,
            FaultConfig {
                late_bursts: Some(LateBursts {
                    period: 2.0,
                    duration: 0.3,
                    delay: 0.5,
                }),
                ..FaultConfig::default()
            },
            false,
        ),
    ]
}

/// The estimator configuration of a scenario.
pub fn estimator_config(scenario: &FaultScenario) -> Config {
    let mut config = synthetic::estimator_config(&scenario.sim);
    config.filter.estimate_range_bias = Some(scenario.estimate_range_bias);
    config
}

/// Simulates a scenario (faults applied) and runs the estimator on its
/// events in arrival order. Returns the log (with truth) and the result.
pub fn run(scenario: &FaultScenario, seed: u64) -> (SimLog, BatchResult) {
    let (log, result, _) = run_with_restarts(scenario, seed);
    (log, result)
}

/// As [`run`], also returning how often the filter restarted.
pub fn run_with_restarts(scenario: &FaultScenario, seed: u64) -> (SimLog, BatchResult, u32) {
    let mut log = simulate(&scenario.sim, seed);
    faults::apply(&mut log, &scenario.faults, seed);
    let config = estimator_config(scenario);
    let period = 1.0 / config.filter.output_rate;
    let events = faults::arrival_order(&synthetic::events(&log), &scenario.faults);
    let mut engine = Engine::new(config).expect("scenario configurations are valid");
    let mut rows = Vec::new();
    let mut next_output = f64::NEG_INFINITY;
    let mut observer = |t: f64, ekf: &relnav::filter::Ekf| {
        if t >= next_output {
            rows.push(estimate_row(t, ekf));
            next_output = t + period;
        }
    };
    for e in events {
        engine.push_observed(e, &mut observer);
    }
    engine.flush_observed(&mut observer);
    let result = BatchResult {
        rows,
        counters: *engine.counters(),
        integrity: *engine.integrity(),
        learned: engine.learned(),
    };
    let restarts = engine.restarts();
    (log, result, restarts)
}
