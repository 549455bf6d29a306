//! A fixed-anchor room for the integration tests that fly time differences
//! or range to anchors: eight anchors around the flight (the UTIL room's
//! layout), one tag near the body origin, the time differences of a TDoA2
//! ring or TDoA3 pairs along the truth, the two-way ranges' schedule, and
//! the filter's and the smoother's scores.

use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use relnav::event::{Event, Measurement};
use relnav::fusion::EstimateRow;
use relnav::metrics::score;
use relnav::{smoother, Config};
use relnav_sim::{HarmonicTrajectory, SimConfig, SimLog, Trajectory, UwbSchedule, UwbStep};

/// σ of the simulated time differences, m.
pub const TDOA_SIGMA: f64 = 0.1;
/// Time differences per second, all pairs together (the Loco ring's rate).
pub const TDOA_RATE: f64 = 200.0;

/// Eight anchors around the flight, alternately low and high (the UTIL room).
pub fn anchors() -> Vec<[f64; 3]> {
    vec![
        [-3.0, -4.0, 0.2],
        [-3.2, 3.8, 2.9],
        [3.7, 3.7, 0.2],
        [4.1, -4.3, 3.2],
        [-3.0, -4.4, 3.0],
        [3.9, -3.8, 0.2],
        [4.1, 3.9, 3.1],
        [-3.2, 3.3, 0.2],
    ]
}

/// The flight: the paper's square, one tag near the body origin, the anchors
/// as a static target's responders, every sensor but UWB ranging.
// Each test binary compiles this module; not every one calls this.
#[allow(dead_code)]
pub fn room_flight(seconds: f64) -> SimConfig {
    let mut sim = SimConfig {
        duration: seconds,
        ..SimConfig::default()
    };
    sim.rig.requesters_b = vec![[-0.0124, 0.0013, 0.0908]];
    sim.rig.responders_t = anchors();
    sim.sensors.uwb = false;
    sim
}

/// Two-way ranges from the one tag to each of `anchors` anchors in turn,
/// over a 0.116 s cycle (a room-anchored rig's schedule).
#[allow(dead_code)]
pub fn ranging_in_turn(anchors: usize) -> UwbSchedule {
    let cycle = 0.116;
    let step = cycle / anchors as f64;
    UwbSchedule {
        cycle,
        steps: (0..anchors)
            .map(|j| UwbStep {
                offset: j as f64 * step,
                pairs: vec![[0, j]],
            })
            .collect(),
    }
}

/// `(3D RMSE, mean NEES)` of the filter and of the RTS smoother run over
/// `events` with `config`, scored against `log`'s truth over `[from, to]`.
#[allow(dead_code)]
pub fn filter_and_smoother(
    log: &SimLog,
    events: Vec<Event>,
    config: Config,
    from: f64,
    to: f64,
) -> [(f64, f64); 2] {
    let result = smoother::run(config, events).unwrap();
    [&result.filtered, &result.smoothed].map(|rows| {
        let scores = score(rows, &log.truth, from, to).expect("the filter started");
        let rmse = scores.rmse.iter().map(|v| v * v).sum::<f64>().sqrt();
        (rmse, scores.nees_mean)
    })
}

/// A step added to one anchor pair's differences over a time interval.
pub struct TdoaFault {
    /// The pair `(responder_a, responder_b)` as the ring orders it.
    pub pair: (usize, usize),
    /// When the step applies, s.
    pub during: std::ops::Range<f64>,
    /// The step, m.
    pub step: f64,
}

/// Time differences `‖p_a − r_b‖ − ‖p_a − r_a‖` along the truth: the TDoA2
/// ring (7-0, 0-1, …, 6-7) in turn, or (TDoA3) a random pair each time,
/// with white noise of [`TDOA_SIGMA`] and the `fault`'s step, if any.
// Each test binary compiles this module; not every one calls this.
#[allow(dead_code)]
pub fn tdoa_events(
    sim: &SimConfig,
    trajectory: &HarmonicTrajectory,
    ring: bool,
    fault: Option<&TdoaFault>,
    seed: u64,
) -> Vec<Event> {
    tdoa_events_with_links(sim, trajectory, ring, fault, None, seed)
}

/// As [`tdoa_events`], plus (with `links` = `(σ, τ)`) an error on each
/// tag–anchor link that is a first-order Gauss–Markov process of
/// stationary σ and correlation time τ (multipath that changes as the tag
/// moves): the difference of anchors (a, b) carries `g_b − g_a`.
#[allow(dead_code)]
pub fn tdoa_events_with_links(
    sim: &SimConfig,
    trajectory: &HarmonicTrajectory,
    ring: bool,
    fault: Option<&TdoaFault>,
    links: Option<(f64, f64)>,
    seed: u64,
) -> Vec<Event> {
    tdoa_events_with_errors(sim, trajectory, ring, fault, links, 0.0, seed)
}

/// As [`tdoa_events_with_links`], plus a constant offset on each link
/// (the anchor's survey and antenna delay), drawn once per anchor with σ
/// `offsets` from its own stream: the difference of anchors (a, b)
/// carries `o_b − o_a`.
pub fn tdoa_events_with_errors(
    sim: &SimConfig,
    trajectory: &HarmonicTrajectory,
    ring: bool,
    fault: Option<&TdoaFault>,
    links: Option<(f64, f64)>,
    offsets: f64,
    seed: u64,
) -> Vec<Event> {
    let offset: Vec<f64> = {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed ^ 0x0ff5);
        let unit = Normal::new(0.0, 1.0).unwrap();
        (0..anchors().len())
            .map(|_| offsets * unit.sample(&mut rng))
            .collect()
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed ^ 0x7d0a);
    let noise = Normal::new(0.0, TDOA_SIGMA).unwrap();
    let unit = Normal::new(0.0, 1.0).unwrap();
    let mut link = vec![0.0f64; anchors().len()];
    if let Some((sigma, _)) = links {
        for g in &mut link {
            *g = sigma * unit.sample(&mut rng);
        }
    }
    let dt = 1.0 / TDOA_RATE;
    let tag = Vector3::from(sim.rig.requesters_b[0]);
    let r: Vec<Vector3<f64>> = anchors().into_iter().map(Vector3::from).collect();
    let n = r.len();
    let mut out = Vec::new();
    let (mut k, mut t) = (0usize, 0.01);
    while t < sim.duration {
        let state = trajectory.state(t);
        let p_a = state.p_tb_w + state.q_wb * tag;
        let (a, b) = if ring {
            ((k + n - 1) % n, k % n)
        } else {
            let a = rng.gen_range(0..n);
            (a, (a + rng.gen_range(1..n)) % n)
        };
        if let Some((sigma, tau)) = links {
            let phi = (-dt / tau).exp();
            for g in &mut link {
                *g = phi * *g + sigma * (1.0 - phi * phi).sqrt() * unit.sample(&mut rng);
            }
        }
        let mut diff = (p_a - r[b]).norm() - (p_a - r[a]).norm() + noise.sample(&mut rng);
        diff += link[b] - link[a] + offset[b] - offset[a];
        if let Some(f) = fault {
            if (a, b) == f.pair && f.during.contains(&t) {
                diff += f.step;
            }
        }
        let measurement = Measurement::Tdoa {
            requester: 0,
            responder_a: a,
            responder_b: b,
            diff,
        };
        out.push(Event::new(t, measurement));
        k += 1;
        t += dt;
    }
    out
}

/// χ²₃ at 0.999: a position error outside its 99.9% ellipsoid.
pub const ELLIPSOID_999: f64 = 16.266;

/// Over the output rows inside `during`: the share more than 0.3 m off the
/// truth and outside their own 99.9% ellipsoid (confidently wrong), and
/// the largest error, m.
#[allow(dead_code)]
pub fn confidently_wrong(
    log: &SimLog,
    rows: &[EstimateRow],
    during: &std::ops::Range<f64>,
) -> (f64, f64) {
    let (mut wrong, mut n, mut worst) = (0usize, 0usize, 0.0f64);
    for row in rows.iter().filter(|r| during.contains(&r[0])) {
        let k = log
            .truth
            .partition_point(|tr| tr[0] < row[0])
            .min(log.truth.len() - 1);
        let tr = log.truth[k];
        let e = Vector3::new(row[1] - tr[1], row[2] - tr[2], row[3] - tr[3]);
        let p = Matrix3::new(
            row[11], row[17], row[18], row[17], row[12], row[19], row[18], row[19], row[13],
        );
        let nees = p.cholesky().map_or(f64::INFINITY, |c| e.dot(&c.solve(&e)));
        n += 1;
        worst = worst.max(e.norm());
        if e.norm() > 0.3 && nees > ELLIPSOID_999 {
            wrong += 1;
        }
    }
    (wrong as f64 / n as f64, worst)
}
