//! Correlation flow against images with known motion: integer and sub-pixel
//! shifts of crops of one larger image (not circular shifts, which would
//! flatter any FFT method), their sign, noise and blur, a texture-less
//! frame, rotation and scale steps, the conversion to velocity against a
//! rendered flight of known motion, and a whole simulated flight with
//! rendered frames against the same flight with the ideal flow sensor.

use nalgebra::{UnitQuaternion, Vector3};
use rand::{rngs::StdRng, Rng, SeedableRng};
use rand_distr::StandardNormal;
use relnav::batch;
use relnav::metrics::score;
use relnav_flow::{
    CameraMount, CorrelationFlow, FlowConfig, FlowSensor, Frame, GyroTrack, PSR_VALID,
};
use relnav_sim::camera::{camera_flow, gyro_track, CameraFlowStream, GroundTexture, TextureConfig};
use relnav_sim::synthetic;
use relnav_sim::{
    simulate_trajectory, simulate_trajectory_with_camera, CameraConfig, HarmonicTrajectory,
    SimConfig, Trajectory, TrueState,
};

/// Frame size of the image tests: the default crop.
const WIDTH: usize = 320;
const HEIGHT: usize = 240;
/// Ground metres per frame pixel of the test images (a 277 px focal length
/// at 1.1 m).
const METRES_PER_PIXEL: f32 = 0.004;

/// A greyscale image `width × height` of the default floor texture, each
/// pixel the mean of `oversample²` point samples over its area; pixel
/// `(0, 0)` covers ground `[0, s) × [0, s)`, `s` = [`METRES_PER_PIXEL`].
fn render(
    width: usize,
    height: usize,
    oversample: usize,
    at: impl Fn(f32, f32) -> f32,
) -> Vec<f32> {
    let mut image = Vec::with_capacity(width * height);
    let n = oversample as f32;
    for row in 0..height {
        for column in 0..width {
            let mut sum = 0.0;
            for i in 0..oversample {
                for j in 0..oversample {
                    let x = column as f32 + (j as f32 + 0.5) / n;
                    let y = row as f32 + (i as f32 + 0.5) / n;
                    sum += at(x, y);
                }
            }
            image.push(sum / (n * n));
        }
    }
    image
}

fn floor() -> GroundTexture {
    GroundTexture::new(&TextureConfig::default())
}

/// A large image with `oversample` fine pixels per frame pixel, and crops
/// of it binned to frame pixels: moving the crop origin by one fine pixel
/// moves the content by `1/oversample` frame pixels.
struct LargeImage {
    fine: Vec<f32>,
    fine_width: usize,
    oversample: usize,
}

impl LargeImage {
    fn new(width: usize, height: usize, oversample: usize) -> Self {
        let texture = floor();
        let fine_width = width * oversample;
        let step = METRES_PER_PIXEL / oversample as f32;
        let fine = render(fine_width, height * oversample, 1, |x, y| {
            texture.intensity(x * step, y * step)
        });
        Self {
            fine,
            fine_width,
            oversample,
        }
    }

    /// The `WIDTH × HEIGHT` frame whose top-left corner is at fine pixel
    /// `(x0, y0)`.
    fn crop(&self, x0: usize, y0: usize) -> Vec<f32> {
        let k = self.oversample;
        let mut frame = vec![0.0_f32; WIDTH * HEIGHT];
        for row in 0..HEIGHT {
            for fine_row in 0..k {
                let start = (y0 + row * k + fine_row) * self.fine_width + x0;
                let line = &self.fine[start..start + WIDTH * k];
                for (pixel, block) in frame[row * WIDTH..(row + 1) * WIDTH]
                    .iter_mut()
                    .zip(line.chunks_exact(k))
                {
                    *pixel += block.iter().sum::<f32>();
                }
            }
        }
        let area = (k * k) as f32;
        frame.iter_mut().for_each(|v| *v /= area);
        frame
    }
}

/// The shift found from `first` to `second` with `config`.
fn measure(config: &FlowConfig, first: &[f32], second: &[f32]) -> ([f64; 2], f64) {
    let mut flow = CorrelationFlow::new(config, WIDTH, HEIGHT).unwrap();
    let frame = |pixels| Frame::new(WIDTH, HEIGHT, pixels).unwrap();
    assert!(flow.push(0.0, &frame(first)).unwrap().is_none());
    let sample = flow.push(1.0 / 30.0, &frame(second)).unwrap().unwrap();
    (sample.shift, sample.psr)
}

fn add_noise(image: &mut [f32], sigma: f32, seed: u64) {
    let mut rng = StdRng::seed_from_u64(seed);
    for v in image.iter_mut() {
        *v = ((*v + sigma * rng.sample::<f32, _>(StandardNormal)) * 255.0).round() / 255.0;
        *v = v.clamp(0.0, 1.0);
    }
}

#[test]
fn integer_shifts_of_crops_are_recovered_with_their_sign() {
    let margin = 24;
    let large = LargeImage::new(WIDTH + 2 * margin, HEIGHT + 2 * margin, 1);
    let first = large.crop(margin, margin);
    for (dx, dy) in [
        (0_i64, 0_i64),
        (1, 0),
        (0, 1),
        (5, -3),
        (-12, 7),
        (20, 15),
        (-17, -21),
    ] {
        // Content moved by (dx, dy): the new frame's window sits (−dx, −dy)
        // from the old one on the large image.
        let second = large.crop((margin as i64 - dx) as usize, (margin as i64 - dy) as usize);
        let (shift, psr) = measure(&FlowConfig::default(), &first, &second);
        assert!(
            (shift[0] - dx as f64).abs() < 0.05 && (shift[1] - dy as f64).abs() < 0.05,
            "moved ({dx}, {dy}), found {shift:?}"
        );
        assert!(psr > PSR_VALID, "moved ({dx}, {dy}): PSR {psr}");
    }
}

/// Worst error over sub-pixel shifts in steps of 0.1 px along both axes.
fn worst_subpixel_error(config: &FlowConfig, noise: f32, blur: bool) -> (f64, f64) {
    let oversample = 10;
    let margin = 3;
    let large = LargeImage::new(WIDTH + 2 * margin, HEIGHT + 2 * margin, oversample);
    let origin = margin * oversample;
    let mut first = large.crop(origin, origin);
    if noise > 0.0 {
        add_noise(&mut first, noise, 1);
    }
    let mut worst: f64 = 0.0;
    let mut lowest_psr = f64::INFINITY;
    for (k, (dx_fine, dy_fine)) in [
        (1_i64, 0_i64),
        (3, 0),
        (5, 0),
        (7, 0),
        (0, 2),
        (0, 4),
        (0, 9),
        (13, -6),
        (-8, 17),
        (-24, -15),
    ]
    .into_iter()
    .enumerate()
    {
        let mut second = large.crop(
            (origin as i64 - dx_fine) as usize,
            (origin as i64 - dy_fine) as usize,
        );
        if blur {
            second = symmetric_blur(&second);
        }
        if noise > 0.0 {
            add_noise(&mut second, noise, 2 + k as u64);
        }
        let (shift, psr) = measure(config, &first, &second);
        let truth = [
            dx_fine as f64 / oversample as f64,
            dy_fine as f64 / oversample as f64,
        ];
        let error = (shift[0] - truth[0]).abs().max((shift[1] - truth[1]).abs());
        worst = worst.max(error);
        lowest_psr = lowest_psr.min(psr);
    }
    (worst, lowest_psr)
}

/// A symmetric blur: a 5-tap box along x (motion blur centred on the
/// exposure's middle) then a [1, 2, 1]/4 kernel along y.
fn symmetric_blur(image: &[f32]) -> Vec<f32> {
    let at = |x: i64, y: i64| {
        let x = x.clamp(0, WIDTH as i64 - 1) as usize;
        let y = y.clamp(0, HEIGHT as i64 - 1) as usize;
        image[y * WIDTH + x]
    };
    let mut along_x = vec![0.0; WIDTH * HEIGHT];
    for y in 0..HEIGHT as i64 {
        for x in 0..WIDTH as i64 {
            along_x[y as usize * WIDTH + x as usize] =
                (-2..=2).map(|d| at(x + d, y)).sum::<f32>() / 5.0;
        }
    }
    let at = |x: usize, y: i64| along_x[y.clamp(0, HEIGHT as i64 - 1) as usize * WIDTH + x];
    let mut out = vec![0.0; WIDTH * HEIGHT];
    for y in 0..HEIGHT as i64 {
        for x in 0..WIDTH {
            out[y as usize * WIDTH + x] =
                0.25 * at(x, y - 1) + 0.5 * at(x, y) + 0.25 * at(x, y + 1);
        }
    }
    out
}

#[test]
fn subpixel_shifts_are_recovered_to_a_tenth_of_a_pixel() {
    let (worst, psr) = worst_subpixel_error(&FlowConfig::default(), 0.0, false);
    println!("sub-pixel: worst error {worst:.4} px, lowest PSR {psr:.0}");
    assert!(worst < 0.1, "worst sub-pixel error {worst} px");
    assert!(psr > PSR_VALID);
}

#[test]
fn the_reference_without_window_and_subpixel_is_quantised() {
    // What the three changes buy: the reference's settings report whole
    // pixels, so a 0.5 px shift is off by half a pixel.
    let reference = FlowConfig {
        window: false,
        subpixel: false,
        label_sigma: 0.0,
        ..FlowConfig::default()
    };
    let (worst, _) = worst_subpixel_error(&reference, 0.0, false);
    println!("reference settings: worst error {worst:.3} px");
    assert!(worst >= 0.4, "{worst}");
}

#[test]
fn noise_and_symmetric_blur_are_tolerated() {
    let (worst, psr) = worst_subpixel_error(&FlowConfig::default(), 0.03, true);
    println!("noise σ 0.03 + blur: worst error {worst:.4} px, lowest PSR {psr:.0}");
    assert!(worst < 0.15, "worst error {worst} px");
    assert!(psr > PSR_VALID, "PSR {psr}");
}

#[test]
fn a_texture_less_frame_falls_below_the_psr_threshold() {
    let margin = 8;
    let large = LargeImage::new(WIDTH + 2 * margin, HEIGHT + 2 * margin, 1);
    let textured = large.crop(margin, margin);
    let mut blank = vec![0.5_f32; WIDTH * HEIGHT];
    add_noise(&mut blank, 0.01, 3);
    let mut blank_too = vec![0.5_f32; WIDTH * HEIGHT];
    add_noise(&mut blank_too, 0.01, 4);
    let (_, psr_after_texture) = measure(&FlowConfig::default(), &textured, &blank);
    let (_, psr_blank) = measure(&FlowConfig::default(), &blank, &blank_too);
    let flat = vec![0.5_f32; WIDTH * HEIGHT];
    let (_, psr_flat) = measure(&FlowConfig::default(), &flat, &flat);
    println!(
        "PSR: texture→blank {psr_after_texture:.1}, blank→blank {psr_blank:.1}, flat {psr_flat}"
    );
    for psr in [psr_after_texture, psr_blank, psr_flat] {
        assert!(psr < PSR_VALID, "PSR {psr}");
    }
}

/// The frame of the floor seen after the content rotated by `rotation`
/// (rad, image +x towards +y) and grew by `scale` about the frame centre,
/// then moved by `shift` px.
fn transformed(rotation: f32, scale: f32, shift: [f32; 2]) -> Vec<f32> {
    let texture = floor();
    let (cx, cy) = (0.5 * WIDTH as f32, 0.5 * HEIGHT as f32);
    let (sin, cos) = rotation.sin_cos();
    render(WIDTH, HEIGHT, 3, |x, y| {
        // Invert p' = c + s R (p − c) + shift.
        let (u, v) = (x - cx - shift[0], y - cy - shift[1]);
        let (px, py) = ((cos * u + sin * v) / scale, (-sin * u + cos * v) / scale);
        texture.intensity((px + cx) * METRES_PER_PIXEL, (py + cy) * METRES_PER_PIXEL)
    })
}

#[test]
fn rotation_and_scale_steps_are_recovered_when_enabled() {
    let config = FlowConfig {
        rotation_scale: true,
        ..FlowConfig::default()
    };
    let first = transformed(0.0, 1.0, [0.0, 0.0]);
    let mut worst_rotation: f64 = 0.0;
    let mut worst_scale: f64 = 0.0;
    for (degrees, scale, shift) in [
        (3.0_f32, 1.0_f32, [0.0_f32, 0.0_f32]),
        (-5.0, 1.0, [0.0, 0.0]),
        (0.0, 1.04, [0.0, 0.0]),
        (0.0, 0.95, [0.0, 0.0]),
        (2.0, 1.03, [3.5, -2.0]),
        (-1.5, 0.97, [-4.0, 6.0]),
    ] {
        let rotation = degrees.to_radians();
        let second = transformed(rotation, scale, shift);
        let mut flow = CorrelationFlow::new(&config, WIDTH, HEIGHT).unwrap();
        flow.push(0.0, &Frame::new(WIDTH, HEIGHT, &first).unwrap())
            .unwrap();
        let sample = flow
            .push(0.1, &Frame::new(WIDTH, HEIGHT, &second).unwrap())
            .unwrap()
            .unwrap();
        let rs = sample.rotation_scale.expect("enabled");
        let rotation_error = (rs.rotation - f64::from(rotation)).abs().to_degrees();
        let scale_error = (rs.scale / f64::from(scale) - 1.0).abs();
        println!(
            "rotation {degrees}° scale {scale} shift {shift:?}: found {:.2}° {:.4} (PSR {:.0}), shift {:?}",
            rs.rotation.to_degrees(),
            rs.scale,
            rs.psr,
            sample.shift
        );
        worst_rotation = worst_rotation.max(rotation_error);
        worst_scale = worst_scale.max(scale_error);
        assert!(rs.psr > PSR_VALID, "log-polar PSR {}", rs.psr);
        for (found, moved) in sample.shift.iter().zip(shift) {
            assert!(
                (found - f64::from(moved)).abs() < 1.0,
                "shift {found} vs {moved}"
            );
        }
    }
    assert!(
        worst_rotation < 0.25,
        "worst rotation error {worst_rotation}°"
    );
    assert!(worst_scale < 0.005, "worst scale error {worst_scale}");
}

/// A level flight at constant velocity and height, with a small roll
/// oscillation (body rate about body x only, since pitch is 0 and yaw
/// constant).
struct RollingCruise {
    start_w: Vector3<f64>,
    velocity_w: Vector3<f64>,
    yaw: f64,
    roll_amplitude: f64,
    roll_frequency: f64,
}

impl Trajectory for RollingCruise {
    fn state(&self, t: f64) -> TrueState {
        let (sin, cos) = (self.roll_frequency * t).sin_cos();
        let roll = self.roll_amplitude * sin;
        TrueState {
            p_tb_w: self.start_w + self.velocity_w * t,
            v_tb_w: self.velocity_w,
            a_tb_w: Vector3::zeros(),
            q_wb: UnitQuaternion::from_euler_angles(roll, 0.0, self.yaw),
            omega_b: Vector3::new(self.roll_amplitude * self.roll_frequency * cos, 0.0, 0.0),
            q_wt: UnitQuaternion::identity(),
            v_wt_w: Vector3::zeros(),
            a_wt_w: Vector3::zeros(),
        }
    }
}

#[test]
fn shift_to_velocity_matches_a_known_motion() {
    let height = 1.2;
    let flight = RollingCruise {
        start_w: Vector3::new(0.0, 0.0, height),
        velocity_w: Vector3::new(0.6, -0.25, 0.0),
        yaw: 0.4,
        roll_amplitude: 0.05,
        roll_frequency: 4.0,
    };
    let camera = CameraConfig {
        exposure: 0.0,
        ..CameraConfig::default()
    };
    let sim = SimConfig {
        duration: 2.0,
        ..SimConfig::default()
    };
    let gyro: Vec<[f64; 4]> = (0..=250)
        .map(|k| {
            let t = f64::from(k) * 0.01 - 0.25;
            let omega_b = flight.state(t).omega_b;
            [t, omega_b.x, omega_b.y, omega_b.z]
        })
        .collect();
    let derotated = camera_flow(
        &sim,
        &flight,
        &camera,
        Some(GyroTrack::new(gyro).unwrap()),
        5,
    );
    let raw = camera_flow(&sim, &flight, &camera, None, 5);
    let q_wb = |t: f64| flight.state(t).q_wb;
    let mut worst_derotated: f64 = 0.0;
    let mut worst_raw: f64 = 0.0;
    for (row, raw_row) in derotated.iter().zip(&raw) {
        assert!(row.derotated && !raw_row.derotated);
        let v_b = q_wb(row.t).inverse_transform_vector(&flight.velocity_w);
        let expected = [v_b.x / height, v_b.y / height];
        let error = |flow: [f64; 2]| (flow[0] - expected[0]).hypot(flow[1] - expected[1]);
        worst_derotated = worst_derotated.max(error(row.flow_b));
        worst_raw = worst_raw.max(error(raw_row.flow_b));
        assert!(row.psr > PSR_VALID);
    }
    let speed_over_height = flight.velocity_w.norm() / height;
    println!(
        "known motion: worst flow error {:.4} 1/s de-rotated, {:.4} 1/s raw (v/h = {:.3} 1/s)",
        worst_derotated, worst_raw, speed_over_height
    );
    // Within 3 % of v/h de-rotated; the roll alone makes the raw flow
    // worse than that many times over.
    assert!(
        worst_derotated < 0.03 * speed_over_height,
        "{worst_derotated}"
    );
    assert!(worst_raw > 5.0 * worst_derotated, "{worst_raw}");
}

#[test]
fn the_streaming_camera_agrees_with_the_offline_renderer() {
    // A closed-loop flight can only give the state at the frame time; the
    // stream extrapolates the exposure from it and de-rotates with the
    // gyro samples offered so far.
    let flight = RollingCruise {
        start_w: Vector3::new(0.3, -0.2, 0.9),
        velocity_w: Vector3::new(-0.4, 0.5, 0.0),
        yaw: -1.0,
        roll_amplitude: 0.04,
        roll_frequency: 3.0,
    };
    let camera = CameraConfig::default();
    let sim = SimConfig {
        duration: 1.0,
        ..SimConfig::default()
    };
    let gyro_rows: Vec<[f64; 4]> = (0..=100)
        .map(|k| {
            let t = f64::from(k) * 0.01;
            let omega_b = flight.state(t).omega_b;
            [t, omega_b.x, omega_b.y, omega_b.z]
        })
        .collect();
    let offline = camera_flow(
        &sim,
        &flight,
        &camera,
        Some(GyroTrack::new(gyro_rows.clone()).unwrap()),
        9,
    );
    let mut stream = CameraFlowStream::new(&camera, 0.0, 9);
    let mut gyro = gyro_rows.iter().peekable();
    let mut streamed = Vec::new();
    while stream.next_time() < sim.duration {
        let t = stream.next_time();
        while let Some(row) = gyro.next_if(|row| row[0] <= t) {
            stream.push_gyro(*row);
        }
        streamed.extend(stream.sample(t, &flight.state(t), &Vector3::zeros()));
    }
    assert_eq!(streamed.len(), offline.len());
    let mut worst: f64 = 0.0;
    for (a, b) in streamed.iter().zip(&offline) {
        assert!((a.t - b.t).abs() < 1e-12 && a.derotated);
        worst = worst.max((a.flow_b[0] - b.flow_b[0]).hypot(a.flow_b[1] - b.flow_b[1]));
    }
    println!("stream vs offline: largest flow difference {worst:.5} 1/s");
    // The gyro is only known up to the frame time (held for the rest of a
    // 10 ms sample interval): well under a percent of the 0.7 1/s flow.
    assert!(worst < 0.003, "{worst}");
}

/// The flow-sensor wrapper reports rows at the middle of each frame
/// interval, in the log format.
#[test]
fn rows_are_stamped_at_the_middle_of_the_frame_interval() {
    let margin = 4;
    let large = LargeImage::new(WIDTH + 2 * margin, HEIGHT + 2 * margin, 1);
    let mut sensor = FlowSensor::new(
        &FlowConfig::default(),
        CameraMount::downward(300.0),
        None,
        WIDTH,
        HEIGHT,
    )
    .unwrap();
    let a = large.crop(margin, margin);
    let b = large.crop(margin, margin - 2);
    assert!(sensor
        .push(10.0, &Frame::new(WIDTH, HEIGHT, &a).unwrap())
        .unwrap()
        .is_none());
    let row = sensor
        .push(10.1, &Frame::new(WIDTH, HEIGHT, &b).unwrap())
        .unwrap()
        .unwrap();
    assert!((row.t - 10.05).abs() < 1e-12);
    // Content 2 px down the image in 0.1 s at f = 300: forward at 2/30 1/s.
    assert!((row.flow_b[0] - 2.0 / 30.0).abs() < 1e-3 && row.flow_b[1].abs() < 1e-3);
    assert_eq!(
        row.log_row(),
        [row.t, row.flow_b[0], row.flow_b[1], row.psr]
    );
}

fn rmse_3d(sim: &SimConfig, log: &relnav_sim::SimLog) -> f64 {
    let result = batch::run(synthetic::estimator_config(sim), synthetic::events(log)).unwrap();
    score(&result.rows, &log.truth, 5.0, sim.duration)
        .expect("estimate overlaps truth")
        .rmse_3d
}

/// Flies `sim` twice with the same seed, ideal flow and rendered flow, and
/// returns (camera flow RMS error per axis (1/s), rendered RMSE, ideal
/// RMSE (m)) after checking that nearly every frame gave a valid row.
fn rendered_against_ideal(sim: &SimConfig, camera: &CameraConfig, seed: u64) -> (f64, f64, f64) {
    let trajectory = HarmonicTrajectory::from_config(&sim.trajectory);
    let ideal = simulate_trajectory(sim, &trajectory, seed);
    let rendered = simulate_trajectory_with_camera(sim, &trajectory, camera, seed);
    assert!(
        rendered.flow.len() as f64 > 0.95 * ideal.flow.len() as f64,
        "{} valid camera flow rows, {} ideal",
        rendered.flow.len(),
        ideal.flow.len()
    );
    assert!(gyro_track(&rendered.imu).is_some());
    let mut sum_sq = 0.0;
    for row in &rendered.flow {
        let truth = relnav_sim::optical_flow(&trajectory.state(row[0]), 0.0).unwrap();
        sum_sq += (row[1] - truth[0]).powi(2) + (row[2] - truth[1]).powi(2);
    }
    let flow_rms = (sum_sq / (2.0 * rendered.flow.len() as f64)).sqrt();
    let (rendered_rmse, ideal_rmse) = (rmse_3d(sim, &rendered), rmse_3d(sim, &ideal));
    println!(
        "{} s at {}x{}: camera flow RMS error {flow_rms:.4} 1/s per axis (ideal sensor σ {}); \
         position RMSE {rendered_rmse:.4} m rendered vs {ideal_rmse:.4} m ideal",
        sim.duration, camera.width, camera.height, sim.noise.flow
    );
    (flow_rms, rendered_rmse, ideal_rmse)
}

/// The test flight: 25 s of the paper's square at 160 × 120 (the same
/// field of view as the default 320 × 240 camera), to keep test time low.
/// The full-size run is [`full_size_flight_with_rendered_frames`].
#[test]
fn a_flight_with_rendered_frames_is_as_accurate_as_with_ideal_flow() {
    let sim = SimConfig {
        duration: 25.0,
        ..SimConfig::default()
    };
    let camera = CameraConfig {
        width: 160,
        height: 120,
        focal_px: 0.5 * relnav_sim::camera::DEFAULT_FOCAL_PX,
        ..CameraConfig::default()
    };
    let (flow_rms, rendered, ideal) = rendered_against_ideal(&sim, &camera, 11);
    assert!(
        flow_rms < sim.noise.flow,
        "camera flow error {flow_rms} 1/s"
    );
    assert!(
        rendered <= 1.2 * ideal,
        "rendered {rendered} m vs ideal {ideal} m"
    );
}

/// The full-size run, about a minute: the default 60 s flight with the
/// default 320 × 240 camera.
/// `cargo test --release -p relnav-sim --test flow -- --ignored --nocapture`
#[test]
#[ignore = "a minute of rendering; run with --ignored"]
fn full_size_flight_with_rendered_frames() {
    let sim = SimConfig::default();
    let (flow_rms, rendered, ideal) = rendered_against_ideal(&sim, &CameraConfig::default(), 1);
    assert!(
        flow_rms < sim.noise.flow,
        "camera flow error {flow_rms} 1/s"
    );
    assert!(
        rendered <= 1.2 * ideal,
        "rendered {rendered} m vs ideal {ideal} m"
    );
}

/// Flies `built` (closed loop) and replays its log with the scenario's
/// estimator: (log, 3D position RMSE (m) after the settling time).
fn fly_and_score(built: &relnav_sim::Scenario, seed: u64) -> (relnav_sim::SimLog, f64) {
    let flight = relnav_sim::fly(&built.flight, seed).expect("valid scenario");
    assert!(
        flight.estimate_feedback_from.is_some(),
        "never closed the loop"
    );
    let log = flight.log;
    let result = batch::run(built.estimator.clone(), synthetic::events(&log)).unwrap();
    let rmse = score(
        &result.rows,
        &log.truth,
        relnav_sim::scenarios::SETTLE,
        built.flight.sim.duration,
    )
    .expect("estimate overlaps truth")
    .rmse_3d;
    (log, rmse)
}

/// The flow of eq. (8) without noise at time `t`, from the truth rows
/// (static target: the velocity over the ground is `v_tb_w`), linearly
/// interpolated between the two rows around `t`.
fn true_flow(truth: &[[f64; 11]], target_height: f64, t: f64) -> [f64; 2] {
    let flow_of = |row: &[f64; 11]| {
        let q_wb = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            row[7], row[8], row[9], row[10],
        ));
        let v_b = q_wb.inverse_transform_vector(&Vector3::new(row[4], row[5], row[6]));
        let height = row[3] + target_height;
        [v_b.x / height, v_b.y / height]
    };
    let k = truth
        .partition_point(|row| row[0] < t)
        .clamp(1, truth.len() - 1);
    let (a, b) = (&truth[k - 1], &truth[k]);
    let s = (t - a[0]) / (b[0] - a[0]);
    let (fa, fb) = (flow_of(a), flow_of(b));
    [fa[0] + s * (fb[0] - fa[0]), fa[1] + s * (fb[1] - fa[1])]
}

/// `relnav simulate static-square-0.9 --camera`: the closed-loop scenario
/// with its flow from rendered frames through the correlation flow. 20 s at
/// 160 × 120 (the default field of view) to keep the test short. Every
/// flow row comes from a frame (PSR-valid, stamped mid-interval), agrees
/// with the true flow to well below the ideal sensor's σ, and the estimate
/// is within 20 % of the same flight with the ideal flow sensor.
#[test]
fn a_closed_loop_scenario_flown_with_the_camera_matches_the_ideal_flow_sensor() {
    let seed = 1;
    let ideal = relnav_sim::scenario(
        "static-square-0.9",
        None,
        relnav_sim::FeedbackSource::Estimate,
        Some(20.0),
    )
    .unwrap();
    let mut rendered = ideal.clone();
    let camera = CameraConfig {
        width: 160,
        height: 120,
        focal_px: 0.5 * relnav_sim::camera::DEFAULT_FOCAL_PX,
        ..CameraConfig::default()
    };
    rendered.flight.camera = Some(camera.clone());
    let (ideal_log, ideal_rmse) = fly_and_score(&ideal, seed);
    let (log, rendered_rmse) = fly_and_score(&rendered, seed);

    // Rendered rows: PSR-valid quality (the ideal sensor's is a constant),
    // stamped half a frame before the frame times, nearly every frame.
    let sim = &rendered.flight.sim;
    let half_frame = 0.5 / camera.rate;
    assert!(
        log.flow.len() as f64 > 0.95 * ideal_log.flow.len() as f64,
        "{} camera flow rows, {} ideal",
        log.flow.len(),
        ideal_log.flow.len()
    );
    let mut sum_sq = 0.0;
    let mut worst: f64 = 0.0;
    for row in &log.flow {
        assert!(
            row[3] >= PSR_VALID && row[3] != relnav_sim::FLOW_QUALITY,
            "{row:?}"
        );
        let frames = (row[0] + half_frame) * camera.rate;
        assert!((frames - frames.round()).abs() < 1e-6, "{row:?}");
        let truth = true_flow(&log.truth, sim.rig.target_height, row[0]);
        let error = (row[1] - truth[0]).hypot(row[2] - truth[1]);
        sum_sq += error * error;
        worst = worst.max(error);
    }
    let flow_rms = (sum_sq / (2.0 * log.flow.len() as f64)).sqrt();
    println!(
        "closed loop, {} s at {}x{}: {} camera flow rows ({} ideal), flow RMS error \
         {flow_rms:.4} 1/s per axis (worst {worst:.3}; ideal sensor σ {}); position RMSE \
         {rendered_rmse:.4} m rendered vs {ideal_rmse:.4} m ideal",
        sim.duration,
        camera.width,
        camera.height,
        log.flow.len(),
        ideal_log.flow.len(),
        sim.noise.flow
    );
    assert!(
        flow_rms < 0.5 * sim.noise.flow,
        "camera flow error {flow_rms} 1/s"
    );
    assert!(
        rendered_rmse <= 1.2 * ideal_rmse,
        "rendered {rendered_rmse} m vs ideal {ideal_rmse} m"
    );
}
