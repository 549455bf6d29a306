//! Prediction: the IMU as the inertial model's input (its samples are held
//! and integrated up to the next event), the kinematic model over IMU gaps
//! or as the motion model, and the smoother's record of each prediction.

use nalgebra::{Matrix3, Vector2, Vector3};

#[cfg(not(feature = "std"))]
use num_traits::Float;

use super::{is_finite3, Engine};
use crate::config::MotionModel;
use crate::filter::{BlockTransition, Ekf, Outcome};
use crate::models::imu::{self, ImuNoise, RandomWalks};
use crate::models::kinematic::{self, KinematicNoise};
use crate::state::{idx, ErrCov, ERR_DIM};

/// Gyro readings beyond this are not a multirotor's, rad/s (≈ 5700°/s).
const MAX_GYRO_RATE: f64 = 100.0;
/// Specific force beyond this is not a flight's, m/s² (≈ 100 g).
const MAX_SPECIFIC_FORCE: f64 = 1000.0;
/// The IMU is not held longer than this over a gap; the prediction waits, s.
const IMU_HOLD_LIMIT: f64 = 0.1;

/// The accelerometer's integrated readings are kept this far apart, s.
const ACCEL_STEP: f64 = 0.05;
/// Steps in the window whose velocity change measures the noise: 0.5 s.
const ACCEL_SLOTS: usize = 10;
/// Time constant of the readings' mean, about which the window's velocity
/// change is taken (slower than this is the bias state's), s.
const ACCEL_MEAN_TIME: f64 = 2.0;
/// Time constant of the average of the windows' squared velocity changes, s.
const ACCEL_NOISE_TIME: f64 = 1.0;

/// The accelerometer's noise below about 1 Hz in body x and y, measured
/// from its own readings: on a multirotor the specific force there is
/// rotor drag alone (a fraction of a m/s², changing with the airspeed), so
/// the velocity change the readings integrate to over [`ACCEL_SLOTS`] ×
/// [`ACCEL_STEP`] about their [`ACCEL_MEAN_TIME`] mean is their own error
/// (with the drag's change, which only makes it larger). Its square over
/// the window's length, averaged over [`ACCEL_NOISE_TIME`], is the squared
/// density of a white noise that grows the velocity's variance as fast (a
/// white noise measures its own).
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct AccelNoise {
    /// The latest reading's time, s.
    t: Option<f64>,
    /// The readings' mean, m/s².
    mean_b: Vector2<f64>,
    /// The readings less their mean, integrated since the first, m/s.
    dv_b: Vector2<f64>,
    /// `(t, dv_b)` every [`ACCEL_STEP`], oldest at `head` once full.
    ring: [(f64, Vector2<f64>); ACCEL_SLOTS],
    filled: usize,
    head: usize,
    /// The squared density, (m/s²)²/Hz per axis.
    q_b: Vector2<f64>,
}

impl AccelNoise {
    fn add(&mut self, t: f64, accel_b: &Vector3<f64>) {
        let accel_xy = Vector2::new(accel_b.x, accel_b.y);
        let t_last = match self.t {
            // A gap or a step back: the window starts again (the density
            // measured so far stays).
            Some(t_last) if t >= t_last && t - t_last <= IMU_HOLD_LIMIT => t_last,
            _ => {
                *self = Self {
                    t: Some(t),
                    mean_b: accel_xy,
                    q_b: self.q_b,
                    ..Self::default()
                };
                self.ring[0] = (t, Vector2::zeros());
                self.filled = 1;
                return;
            }
        };
        let dt = t - t_last;
        self.t = Some(t);
        self.dv_b += (accel_xy - self.mean_b) * dt;
        self.mean_b += (accel_xy - self.mean_b) * (1.0 - (-dt / ACCEL_MEAN_TIME).exp());
        let newest = (self.head + self.filled - 1) % ACCEL_SLOTS;
        if t - self.ring[newest].0 < ACCEL_STEP {
            return;
        }
        if self.filled == ACCEL_SLOTS {
            let (t_old, dv_old) = self.ring[self.head];
            let change = self.dv_b - dv_old;
            // The mean follows the window's own readings a little: a white
            // noise's change over T about it has the variance q T (1 − T/2τ).
            let span = t - t_old;
            let sample =
                change.component_mul(&change) / (span * (1.0 - span / (2.0 * ACCEL_MEAN_TIME)));
            let w = 1.0 - (-ACCEL_STEP / ACCEL_NOISE_TIME).exp();
            self.q_b += (sample - self.q_b) * w;
            self.ring[self.head] = (t, self.dv_b);
            self.head = (self.head + 1) % ACCEL_SLOTS;
        } else {
            self.ring[(self.head + self.filled) % ACCEL_SLOTS] = (t, self.dv_b);
            self.filled += 1;
        }
    }

    /// The measured density in body x and y, m/s²/√Hz (0 before a window).
    pub(super) fn density_b(&self) -> [f64; 2] {
        [self.q_b.x.sqrt(), self.q_b.y.sqrt()]
    }
}

/// What the smoother needs of the predictions (kept only when asked for).
#[derive(Clone, Debug)]
pub(super) struct Record {
    /// Keep [`Record::last_prior`] and [`Record::transition`] up to date.
    pub on: bool,
    /// The time of the latest prediction and the filter right after it.
    pub last_prior: Option<(f64, Ekf)>,
    /// The product of the error-state transitions of every prediction
    /// since [`Engine::reset_transition`].
    pub transition: ErrCov,
}

impl Default for Record {
    fn default() -> Self {
        Self {
            on: false,
            last_prior: None,
            transition: ErrCov::identity(),
        }
    }
}

impl Engine {
    /// The IMU aid: an implausible sample is invalid; with the kinematic
    /// model it is not used; otherwise the state is predicted to it with
    /// the previous sample, and it is held for the next prediction.
    pub(super) fn fuse_imu(
        &mut self,
        t: f64,
        gyro_b: Vector3<f64>,
        accel_b: Vector3<f64>,
    ) -> Outcome {
        if !is_finite3(&gyro_b)
            || !is_finite3(&accel_b)
            || gyro_b.amax() > MAX_GYRO_RATE
            || accel_b.amax() > MAX_SPECIFIC_FORCE
        {
            return Outcome::Invalid;
        }
        if self.config.motion_model == MotionModel::Kinematic {
            return Outcome::Skipped;
        }
        self.predict_to(t);
        self.inputs.last_imu = Some((t, gyro_b, accel_b));
        if self.config.noise.accel_measured {
            self.inputs.accel_noise.add(t, &accel_b);
        }
        Outcome::Fused(0.0)
    }

    /// The process noise of the blocks in use.
    fn random_walks(&self) -> RandomWalks {
        let n = &self.config.noise;
        let layout = self.layout();
        let blocks = &self.primary.blocks;
        RandomWalks {
            baro_offset: if blocks.baro_offset {
                n.baro_offset_rw
            } else {
                0.0
            },
            // The ground changes under the MAV as it moves over it: a
            // random walk in the distance flown over the ground.
            terrain: if blocks.terrain {
                let x = &self.primary.ekf.x;
                let v_w = x.v_tb_w + x.v_wt_w;
                n.terrain_roughness * v_w.xy().norm().sqrt()
            } else {
                0.0
            },
            flow_scale: if blocks.flow_scale {
                n.flow_scale_rw
            } else {
                0.0
            },
            target_velocity: if layout.target_velocity {
                n.target_velocity_rw
            } else {
                0.0
            },
            yaw_offset: if blocks.yaw_offset {
                n.yaw_offset_rw
            } else {
                0.0
            },
            // A learned bias also carries the correlated error: the
            // Gauss–Markov process's short-lag growth 2σ²/τ.
            range_bias: if layout.range_bias {
                let markov = layout
                    .range_markov
                    .map_or(0.0, |(sigma, tau)| 2.0 * sigma * sigma / tau);
                (n.range_bias_rw * n.range_bias_rw + markov).sqrt()
            } else if blocks.tdoa_offsets {
                n.range_bias_rw
            } else {
                0.0
            },
            range_bias_slots: if layout.uses_pair_slots() || blocks.tdoa_offsets {
                layout.pairs
            } else {
                0
            },
            range_markov: layout.range_markov_considered(),
        }
    }

    /// Predicts the state to `t` with the motion model.
    pub(super) fn predict_to(&mut self, t: f64) {
        if !self.initialized || t <= self.primary.t_state {
            return;
        }
        let walks = self.random_walks();
        let n = &self.config.noise;
        let kinematic_noise = KinematicNoise {
            accel: n.kinematic_accel,
            attitude: n.kinematic_attitude,
        };
        let t_state = self.primary.t_state;
        match self.config.motion_model {
            MotionModel::Kinematic => {
                self.record_kinematic_transition(t - t_state);
                kinematic::propagate(&mut self.primary.ekf, t - t_state, &kinematic_noise, &walks);
            }
            MotionModel::Inertial => {
                let imu_noise = ImuNoise {
                    gyro: n.gyro,
                    accel: n.accel,
                    accel_measured_b: self.inputs.accel_noise.density_b(),
                    gyro_bias_rw: n.gyro_bias_rw,
                    accel_bias_rw: n.accel_bias_rw,
                    target_accel: n.target_accel,
                };
                let mut from = t_state;
                if let Some((t_imu, gyro_b, accel_b)) = self.inputs.last_imu {
                    // Hold the last sample over at most IMU_HOLD_LIMIT past it.
                    let until = t.min(t_imu + IMU_HOLD_LIMIT);
                    if until > from {
                        let ekf = &mut self.primary.ekf;
                        if self.record.on {
                            let f = imu::transition(&ekf.x, &gyro_b, &accel_b, until - from);
                            f.apply_left(&mut self.record.transition, ERR_DIM);
                        }
                        imu::propagate(ekf, &gyro_b, &accel_b, until - from, &imu_noise, &walks);
                        from = until;
                    }
                }
                if t > from {
                    // An IMU gap (lost or late samples): coast at constant
                    // velocity, the covariance growing as the kinematic
                    // model's, so the estimate stays honest until it returns.
                    self.record_kinematic_transition(t - from);
                    kinematic::propagate(&mut self.primary.ekf, t - from, &kinematic_noise, &walks);
                }
            }
        }
        self.primary.t_state = t;
        if self.record.on {
            self.record.last_prior = Some((t, self.primary.ekf.clone()));
        }
    }

    /// With [`Engine::record_priors`]: multiplies the kinematic step's
    /// transition (`δp += δv dt`) into [`Engine::transition`].
    fn record_kinematic_transition(&mut self, dt: f64) {
        if self.record.on && dt > 0.0 {
            let mut f = BlockTransition::default();
            f.add(idx::POS, idx::VEL, Matrix3::identity() * dt);
            f.apply_left(&mut self.record.transition, ERR_DIM);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    const RATE: f64 = 1000.0;

    /// Feeds `AccelNoise` from `t0` for `seconds` at [`RATE`] with
    /// `accel_b(t)`, and the mean of its squared density over the last
    /// `mean_over` seconds.
    fn run(
        noise: &mut AccelNoise,
        t0: f64,
        seconds: f64,
        mean_over: f64,
        mut accel_b: impl FnMut(f64) -> Vector3<f64>,
    ) -> Vector2<f64> {
        let n = (seconds * RATE) as usize;
        let mut sum = Vector2::zeros();
        let mut count = 0.0;
        for k in 0..n {
            let t = t0 + k as f64 / RATE;
            noise.add(t, &accel_b(t));
            if t >= t0 + seconds - mean_over {
                let d = noise.density_b();
                sum += Vector2::new(d[0] * d[0], d[1] * d[1]);
                count += 1.0;
            }
        }
        sum / count
    }

    #[test]
    fn white_readings_measure_their_density() {
        // Densities 0.1 and 0.4 m/s²/√Hz on body x and y, about offsets of
        // 1 and −2 m/s² (the mean, which the measure leaves out): measured
        // within 10% in the mean over 200 s.
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let (x, y) = (
            Normal::new(1.0, 0.1 * RATE.sqrt()).unwrap(),
            Normal::new(-2.0, 0.4 * RATE.sqrt()).unwrap(),
        );
        let mut noise = AccelNoise::default();
        let q = run(&mut noise, 0.0, 210.0, 200.0, |_| {
            Vector3::new(x.sample(&mut rng), y.sample(&mut rng), 9.81)
        });
        for (got, want) in [(q.x.sqrt(), 0.1), (q.y.sqrt(), 0.4)] {
            assert!((got / want - 1.0).abs() < 0.1, "{got} against {want}");
        }
    }

    #[test]
    fn an_offset_that_goes_is_noise_until_the_mean_follows() {
        // An offset of −2.4 m/s² in body x that vanishes at once (motors
        // stopping): within 1 s the measured density is the velocity the
        // stale offset integrates to over the window (about 1 m/s over
        // 0.5 s: ~1.4 m/s²/√Hz), body y stays quiet, and once the mean has
        // followed it falls back.
        let mut noise = AccelNoise::default();
        run(&mut noise, 0.0, 10.0, 0.1, |_| {
            Vector3::new(-2.4, 0.0, 9.81)
        });
        let quiet = noise.density_b();
        assert!(quiet[0] < 1e-9 && quiet[1] < 1e-9, "{quiet:?}");
        run(&mut noise, 10.0, 1.0, 0.0, |_| Vector3::new(0.0, 0.0, 9.81));
        let after = noise.density_b();
        assert!(after[0] > 0.8 && after[1] < 1e-9, "{after:?}");
        run(&mut noise, 11.0, 15.0, 0.0, |_| {
            Vector3::new(0.0, 0.0, 9.81)
        });
        assert!(noise.density_b()[0] < 0.05, "{:?}", noise.density_b());
    }

    #[test]
    fn a_gap_starts_the_window_again_and_keeps_the_density() {
        let mut noise = AccelNoise::default();
        run(&mut noise, 0.0, 10.0, 0.1, |t| {
            Vector3::new(if t < 5.0 { -2.0 } else { 0.0 }, 0.0, 9.81)
        });
        let before = noise.density_b();
        assert!(before[0] > 0.1);
        // Readings again after 1 s without any: no window spans the gap.
        noise.add(11.0, &Vector3::new(5.0, 0.0, 9.81));
        assert_eq!(noise.density_b(), before);
        assert_eq!(noise.filled, 1);
    }
}
