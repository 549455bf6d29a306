//! The attitude aid sources: the target's attitude received over the UWB
//! link (held, or extrapolated at its rate of turn, for the ranges'
//! geometry), and the MAV's external attitude (AHRS), whose first message
//! after the start switches its yaw offset on and every later one is fused
//! with [`attitude`]'s model.

use nalgebra::UnitQuaternion;

use super::Engine;
use crate::event::Sensor;
use crate::filter::Outcome;
use crate::math::{exp_so3, log_so3, quat_from_wxyz};
use crate::models::attitude;
use crate::state_helper::StateHelper;

/// Target attitude is not extrapolated further than this past its last message, s.
const TARGET_EXTRAPOLATION_LIMIT: f64 = 0.5;

/// Received target attitude messages.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct TargetAttitude {
    pub latest: Option<(f64, UnitQuaternion<f64>)>,
    pub previous: Option<(f64, UnitQuaternion<f64>)>,
}

impl TargetAttitude {
    /// `q_wt` at time `t`: the last message held, or extrapolated from the
    /// last two at their rate of turn; identity before any message.
    pub fn at(&self, t: f64, extrapolate: bool) -> UnitQuaternion<f64> {
        match (self.latest, self.previous) {
            (Some((t2, q2)), Some((t1, q1))) if extrapolate && t2 > t1 => {
                let omega_t = log_so3(&(q1.inverse() * q2)) / (t2 - t1);
                let horizon = (t - t2).clamp(0.0, TARGET_EXTRAPOLATION_LIMIT);
                q2 * exp_so3(&(omega_t * horizon))
            }
            (Some((_, q)), _) => q,
            _ => UnitQuaternion::identity(),
        }
    }
}

impl Engine {
    /// The target attitude aid: a message is used (kept) unless it is not
    /// a rotation.
    pub(super) fn use_target_attitude(&mut self, t: f64, q_wt: [f64; 4]) -> Outcome {
        let Some(q_wt) = quat_from_wxyz(q_wt) else {
            return Outcome::Invalid;
        };
        let target = &mut self.inputs.target;
        target.previous = target.latest;
        target.latest = Some((t, q_wt));
        Outcome::Fused(0.0)
    }

    /// The target's attitude `q_wt` at `t` (`filter.target_extrapolate`).
    pub(super) fn target_attitude(&self, t: f64) -> UnitQuaternion<f64> {
        self.inputs
            .target
            .at(t, self.config.filter.target_extrapolate)
    }

    /// The external attitude (AHRS) aid.
    pub(super) fn fuse_attitude(&mut self, t: f64, q_wb: [f64; 4]) -> Outcome {
        let Some(q_ahrs) = quat_from_wxyz(q_wb) else {
            return Outcome::Invalid;
        };
        self.inputs.attitude = Some(q_ahrs);
        if !self.initialized {
            return Outcome::Skipped;
        }
        self.predict_to(t);
        let layout = self.layout();
        let h = &mut self.primary;
        if !h.blocks.yaw_offset {
            // First message after the start: the offset is whatever
            // rotates our yaw onto the source's.
            let offset = (q_ahrs * h.ekf.x.q_wb.inverse()).euler_angles().2;
            let sigma = self.config.initial.yaw_sigma;
            StateHelper::switch_on_yaw_offset(
                &mut h.ekf,
                &layout,
                &mut h.blocks,
                offset,
                sigma * sigma,
            );
        }
        let (nu, jac) = attitude::innovation(&h.ekf.x, &q_ahrs);
        let n = &self.config.noise;
        let r = attitude::noise(n.attitude_roll_pitch, n.attitude_yaw);
        let gate = self.gates.get(Sensor::Attitude, 3);
        self.adapted_update(Sensor::Attitude, &nu, &jac, &r, gate)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::yaw_rotation;

    #[test]
    fn target_attitude_is_held_or_extrapolated() {
        let yaw = |a: f64| yaw_rotation(a);
        let mut target = TargetAttitude::default();
        assert_eq!(target.at(1.0, true), UnitQuaternion::identity());
        target.latest = Some((0.0, yaw(0.0)));
        target.previous = None;
        assert!(target.at(0.05, true).angle_to(&yaw(0.0)) < 1e-12);
        // Turning at 0.5 rad/s: messages at 0 and 0.1 s.
        target.previous = target.latest;
        target.latest = Some((0.1, yaw(0.05)));
        assert!(target.at(0.15, false).angle_to(&yaw(0.05)) < 1e-12, "held");
        assert!(
            target.at(0.15, true).angle_to(&yaw(0.075)) < 1e-12,
            "extrapolated"
        );
        // Never further than the limit past the last message.
        let far = target.at(10.0, true);
        assert!(far.angle_to(&yaw(0.05 + 0.5 * TARGET_EXTRAPOLATION_LIMIT)) < 1e-12);
    }
}
