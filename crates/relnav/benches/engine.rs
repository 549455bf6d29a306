//! Throughput of the engine on the paper's sensor mix: IMU 100 Hz, UWB
//! 69 Hz (8 pairs per 0.116 s), flow 30 Hz, rangefinder 40 Hz, target
//! attitude 10 Hz. Reports fused events per second (criterion "elements").
//!
//! The events come from a closed-form flight written here (this crate has
//! no simulator): a 4 m circle around a static target at 0.9 m, level, with
//! a slow yaw sinusoid, the paper's rig, and small deterministic noise on
//! every stream.
//!
//! `cargo bench -p relnav --bench engine`

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use nalgebra::{UnitQuaternion, Vector3};
use relnav::event::{Event, Measurement};
use relnav::fusion::Engine;
use relnav::math::{quat_to_wxyz, yaw_rotation};
use relnav::Config;
use std::f64::consts::TAU;

/// Length of the benchmarked flight, s.
const DURATION: f64 = 120.0;
/// The paper's UWB cycle: every requester-responder pair once, s.
const UWB_CYCLE: f64 = 0.116;
/// Gravity in `w`, m/s².
const GRAVITY_W: Vector3<f64> = Vector3::new(0.0, 0.0, -9.81);

/// The MAV's true state at `t`: `p_tb_w`, `v_tb_w`, `a_tb_w`, `q_wb` and
/// the body rate `ω_b`. Circle of radius 2 m in 20 s at 0.9 m; yaw
/// 0.3 sin(2π t / 30); level.
fn truth(t: f64) -> [Vector3<f64>; 4] {
    let (radius, omega) = (2.0, TAU / 20.0);
    let (s, c) = (omega * t).sin_cos();
    let p = Vector3::new(radius * c, radius * s, 0.9);
    let v = Vector3::new(-radius * omega * s, radius * omega * c, 0.0);
    let a = Vector3::new(
        -radius * omega * omega * c,
        -radius * omega * omega * s,
        0.0,
    );
    let yaw_rate = 0.3 * (TAU / 30.0) * (TAU * t / 30.0).cos();
    [p, v, a, Vector3::new(0.0, 0.0, yaw_rate)]
}

fn attitude(t: f64) -> UnitQuaternion<f64> {
    yaw_rotation(0.3 * (TAU * t / 30.0).sin())
}

/// Deterministic noise of unit variance (sum of four uniforms, scaled).
struct Noise(u64);

impl Noise {
    fn next(&mut self) -> f64 {
        let mut sum = 0.0;
        for _ in 0..4 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            sum += (self.0 >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
        }
        sum * 3.0f64.sqrt()
    }

    fn vector(&mut self, sigma: f64) -> Vector3<f64> {
        Vector3::new(self.next(), self.next(), self.next()) * sigma
    }
}

/// Every event of times `k / rate` in `[0, DURATION)`.
fn periodic(rate: f64, mut event: impl FnMut(f64) -> Measurement) -> Vec<Event> {
    (0..(DURATION * rate) as usize)
        .map(|k| {
            let t = k as f64 / rate;
            Event {
                t,
                measurement: event(t),
            }
        })
        .collect()
}

fn paper_mix() -> (Config, Vec<Event>) {
    let s = 0.275;
    let requesters_b = vec![[s, s, 0.0], [s, -s, 0.0], [-s, -s, 0.0], [-s, s, 0.0]];
    let responders_t = vec![[0.5, 0.0, 1.75], [-0.5, 0.0, 1.75]];
    // The paper's rig as it flew: calibrated (its offsets are known, here
    // zero) and a static target, so no bias or target-velocity states.
    let mut config = Config::with_antennas(requesters_b.clone(), responders_t.clone());
    config.range_offsets = vec![vec![0.0; responders_t.len()]; requesters_b.len()];
    config.filter.estimate_target_velocity = false;
    let mut noise = Noise(1);
    let mut events = periodic(100.0, |t| {
        let [_, _, a, w] = truth(t);
        let q_wb = attitude(t);
        Measurement::Imu {
            gyro_b: w + noise.vector(0.005),
            accel_b: q_wb.inverse_transform_vector(&(a - GRAVITY_W)) + noise.vector(0.05),
        }
    });
    let pairs = requesters_b.len() * responders_t.len();
    for cycle in 0..(DURATION / UWB_CYCLE) as usize {
        for k in 0..pairs {
            let t = (cycle as f64 + k as f64 / pairs as f64) * UWB_CYCLE;
            let (requester, responder) = (k % requesters_b.len(), k / requesters_b.len());
            let [p, ..] = truth(t);
            let antenna_w = p + attitude(t) * Vector3::from(requesters_b[requester]);
            let range = (antenna_w - Vector3::from(responders_t[responder])).norm();
            events.push(Event {
                t,
                measurement: Measurement::Uwb {
                    requester,
                    responder,
                    range: range + 0.05 * noise.next(),
                },
            });
        }
    }
    events.extend(periodic(30.0, |t| {
        let [p, v, ..] = truth(t);
        let v_b = attitude(t).inverse_transform_vector(&v);
        Measurement::Flow {
            flow_b: [
                v_b.x / p.z + 0.05 * noise.next(),
                v_b.y / p.z + 0.05 * noise.next(),
            ],
            quality: 255.0,
        }
    }));
    events.extend(periodic(40.0, |t| Measurement::Rangefinder {
        range: truth(t)[0].z + 0.01 * noise.next(),
    }));
    events.extend(periodic(10.0, |_| Measurement::Target {
        q_wt: quat_to_wxyz(&UnitQuaternion::identity()),
    }));
    events.sort_by(|a, b| a.order_key().partial_cmp(&b.order_key()).unwrap());
    (config, events)
}

/// Runs the flight once and checks that the engine follows it (started
/// once, never restarted, ending within 0.3 m of the truth), so that the
/// figure is the cost of tracking, not of repeated starts.
fn check_tracking(config: &Config, events: &[Event]) {
    let mut engine = Engine::new(config.clone()).unwrap();
    for e in events {
        engine.push(*e);
    }
    engine.flush();
    let row = engine.estimate().expect("the engine started");
    let [p, ..] = truth(row[0]);
    let error = (Vector3::new(row[1], row[2], row[3]) - p).norm();
    assert!(
        engine.starts() == 1 && engine.restarts() == 0 && error < 0.3,
        "the benchmark flight is not tracked: {} starts, {} restarts, final error {error:.2} m",
        engine.starts(),
        engine.restarts()
    );
}

fn engine_throughput(c: &mut Criterion) {
    let (config, events) = paper_mix();
    // The same flight with only the geometry given: the defaults then learn
    // the eight per-pair range biases and estimate the target's velocity,
    // eleven more error states.
    let mut self_calibrating = config.clone();
    self_calibrating.range_offsets = Vec::new();
    self_calibrating.filter.estimate_target_velocity = true;
    let mut group = c.benchmark_group("engine");
    group.throughput(Throughput::Elements(events.len() as u64));
    group.sample_size(20);
    for (name, config) in [
        ("paper_mix_120s", &config),
        ("paper_mix_120s_geometry_only", &self_calibrating),
    ] {
        check_tracking(config, &events);
        group.bench_function(name, |b| {
            b.iter_batched(
                || Engine::new(config.clone()).unwrap(),
                |mut engine| {
                    for e in &events {
                        engine.push(*e);
                    }
                    engine.flush();
                    engine
                },
                BatchSize::LargeInput,
            )
        });
    }
    group.finish();
}

criterion_group!(benches, engine_throughput);
criterion_main!(benches);
