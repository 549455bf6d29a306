//! Frames per second of the correlation flow at the default 320 × 240 crop,
//! on one core (criterion "elements" = frames): translation only (the
//! default), and with the log-polar rotation and scale correlator.
//!
//! The frames are a textured floor (value noise at three scales) moving
//! 2.3 px right and 0.7 px down per frame at 30 Hz.
//!
//! `cargo bench -p relnav-flow --bench flow`

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use relnav_flow::{CorrelationFlow, FlowConfig, Frame};

/// Frames in the benchmarked sequence.
const FRAMES: usize = 60;
/// Image size, px: the default crop.
const WIDTH: usize = 320;
const HEIGHT: usize = 240;
/// Frame rate, Hz.
const RATE: f64 = 30.0;

/// Intensity in [0, 1] of a lattice point (an integer hash).
fn lattice(x: i32, y: i32) -> f32 {
    let mut h = (x as u32).wrapping_mul(0x9e37_79b1) ^ (y as u32).wrapping_mul(0x85eb_ca77);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2c1b_3c6d);
    h ^= h >> 12;
    (h & 0xffff) as f32 / 65535.0
}

/// Value noise: the lattice bilinearly interpolated at three scales, px.
fn floor(x: f32, y: f32) -> f32 {
    [4.0f32, 9.0, 23.0]
        .iter()
        .map(|scale| {
            let (u, v) = (x / scale, y / scale);
            let (i, j) = (u.floor() as i32, v.floor() as i32);
            let (fu, fv) = (u - u.floor(), v - v.floor());
            let top = lattice(i, j) * (1.0 - fu) + lattice(i + 1, j) * fu;
            let bottom = lattice(i, j + 1) * (1.0 - fu) + lattice(i + 1, j + 1) * fu;
            top * (1.0 - fv) + bottom * fv
        })
        .sum::<f32>()
        / 3.0
}

/// The frames: the floor seen after `k` frames of motion.
fn frames() -> Vec<Vec<f32>> {
    (0..FRAMES)
        .map(|k| {
            let (dx, dy) = (2.3 * k as f32, 0.7 * k as f32);
            (0..WIDTH * HEIGHT)
                .map(|i| floor((i % WIDTH) as f32 - dx, (i / WIDTH) as f32 - dy))
                .collect()
        })
        .collect()
}

/// Checks that the flow measures the frames' motion (so that the figure is
/// the cost of tracking real texture).
fn check_shift(frames: &[Vec<f32>]) {
    let mut flow = CorrelationFlow::new(&FlowConfig::default(), WIDTH, HEIGHT).unwrap();
    for (k, pixels) in frames.iter().enumerate() {
        let frame = Frame::new(WIDTH, HEIGHT, pixels).unwrap();
        if let Some(sample) = flow.push(k as f64 / RATE, &frame).unwrap() {
            let error = ((sample.shift[0] - 2.3).powi(2) + (sample.shift[1] - 0.7).powi(2)).sqrt();
            assert!(error < 0.1, "frame {k}: shift {:?}", sample.shift);
        }
    }
}

fn correlation_flow(c: &mut Criterion) {
    let frames = frames();
    check_shift(&frames);
    let mut group = c.benchmark_group("flow");
    group.throughput(Throughput::Elements(FRAMES as u64));
    group.sample_size(20);
    for (name, rotation_scale) in [("320x240", false), ("320x240_rotation_scale", true)] {
        let config = FlowConfig {
            rotation_scale,
            ..FlowConfig::default()
        };
        let mut flow = CorrelationFlow::new(&config, WIDTH, HEIGHT).unwrap();
        let mut t = 0.0;
        group.bench_function(name, |b| {
            b.iter(|| {
                for pixels in &frames {
                    t += 1.0 / RATE;
                    let frame = Frame::new(WIDTH, HEIGHT, pixels).unwrap();
                    criterion::black_box(flow.push(t, &frame).unwrap());
                }
            })
        });
    }
    group.finish();
}

criterion_group!(benches, correlation_flow);
criterion_main!(benches);
