//! Frames per second of the correlation flow at the default 320 × 240 crop,
//! on one core (criterion "elements" = frames): translation only (the
//! default), and with the log-polar rotation and scale correlator.
//!
//! `cargo bench -p relnav --bench flow`

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use relnav::flow::{CorrelationFlow, FlowConfig, Frame};
use relnav::sim::camera::CameraRenderer;
use relnav::sim::{CameraConfig, HarmonicTrajectory, SimConfig};

/// Frames in the benchmarked sequence.
const FRAMES: usize = 60;

/// Rendered frames of the default camera along the default flight, once it
/// is at full speed.
fn frames() -> (CameraConfig, Vec<Vec<f32>>) {
    let sim = SimConfig::default();
    let camera = CameraConfig::default();
    let trajectory = HarmonicTrajectory::from_config(&sim.trajectory);
    let mut renderer = CameraRenderer::new(&camera, &trajectory, 0.0, 1);
    let frames = (0..FRAMES)
        .map(|k| renderer.render(10.0 + k as f64 / camera.rate).to_vec())
        .collect();
    (camera, frames)
}

fn correlation_flow(c: &mut Criterion) {
    let (camera, frames) = frames();
    let mut group = c.benchmark_group("flow");
    group.throughput(Throughput::Elements(FRAMES as u64));
    group.sample_size(20);
    for (name, rotation_scale) in [("320x240", false), ("320x240_rotation_scale", true)] {
        let config = FlowConfig {
            rotation_scale,
            ..FlowConfig::default()
        };
        let mut flow = CorrelationFlow::new(&config, camera.width, camera.height).unwrap();
        let mut t = 0.0;
        group.bench_function(name, |b| {
            b.iter(|| {
                for pixels in &frames {
                    t += 1.0 / camera.rate;
                    let frame = Frame::new(camera.width, camera.height, pixels).unwrap();
                    criterion::black_box(flow.push(t, &frame).unwrap());
                }
            })
        });
    }
    group.finish();
}

criterion_group!(benches, correlation_flow);
criterion_main!(benches);
