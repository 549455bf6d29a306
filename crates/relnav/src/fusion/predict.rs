//! Prediction: the IMU as the inertial model's input (its samples are held
//! and integrated up to the next event), the kinematic model over IMU gaps
//! or as the motion model, and the smoother's record of each prediction.

use nalgebra::{Matrix3, Vector3};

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
