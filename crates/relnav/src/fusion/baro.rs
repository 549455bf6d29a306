//! The barometer aid source: the first reading after the start switches
//! the barometer offset on (its value and covariance from that reading);
//! every later one is fused with [`barometer`]'s model.

use nalgebra::SMatrix;

use super::Engine;
use crate::event::Sensor;
use crate::filter::Outcome;
use crate::models::barometer;
use crate::state_helper::StateHelper;

/// Barometric altitude beyond this is not the Earth's, m.
const MAX_ALTITUDE: f64 = 1.0e5;

impl Engine {
    /// The barometer aid.
    pub(super) fn fuse_baro(&mut self, t: f64, altitude: f64) -> Outcome {
        if !altitude.is_finite() || altitude.abs() > MAX_ALTITUDE {
            return Outcome::Invalid;
        }
        if !self.initialized {
            return Outcome::Skipped;
        }
        self.predict_to(t);
        let sigma = self.config.noise.baro;
        let h = &mut self.primary;
        if !h.blocks.baro_offset {
            // The offset is unknown until the first reading: start it
            // there, as uncertain as the height and the reading.
            StateHelper::switch_on_baro_offset(&mut h.ekf, &mut h.blocks, altitude, sigma * sigma);
            return Outcome::Fused(0.0);
        }
        let (nu, jac) = barometer::innovation(&h.ekf.x, altitude);
        let r = SMatrix::<f64, 1, 1>::new(sigma * sigma);
        let gate = self.gates.get(Sensor::Baro, 1);
        self.adapted_update(Sensor::Baro, &nu, &jac, &r, gate)
    }
}
