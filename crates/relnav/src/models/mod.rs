//! Motion and measurement models, one file each.
//!
//! Every measurement model gives the innovation `ν = z − h(x̂)` and the
//! Jacobian `H = ∂h/∂δx` on the error state (attitude error local,
//! right-multiplied, see [`crate::state`]), or `None` in its singular cases.
//! Every Jacobian is checked against central finite differences on the
//! error-state manifold in `tests/jacobians.rs`.

pub mod attitude;
pub mod barometer;
pub mod imu;
pub mod kinematic;
pub mod magnetometer;
pub mod optical_flow;
pub mod rangefinder;
pub mod tdoa;
pub mod uwb_range;

/// Height of the MAV above the ground under it, m: `p_tb_w.z` plus the
/// height of the target frame's origin (the log format's convention: the
/// target's origin lies on the ground unless the rig gives its height),
/// less the terrain's height there ([`crate::state::NominalState::terrain`]).
/// Its error-state derivatives are `+1` on `δp_z` and `−1` on `δg`.
pub fn height_above_ground(x: &crate::state::NominalState, target_height: f64) -> f64 {
    x.p_tb_w.z + target_height - x.terrain
}
