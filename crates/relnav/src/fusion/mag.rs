//! The magnetometer aid source: every valid reading is kept for the
//! start's heading; after the start it is fused with [`magnetometer`]'s
//! model of the configured world field's direction.

use nalgebra::{Matrix3, Vector3};

use super::{is_finite3, Engine};
use crate::event::Sensor;
use crate::filter::Outcome;
use crate::models::magnetometer;

impl Engine {
    /// The magnetometer aid.
    pub(super) fn fuse_mag(&mut self, t: f64, mag_b: Vector3<f64>) -> Outcome {
        if !is_finite3(&mag_b) {
            return Outcome::Invalid;
        }
        self.inputs.mag = Some((t, mag_b));
        if !self.initialized {
            return Outcome::Skipped;
        }
        self.predict_to(t);
        let m_w = self.mag_field_w();
        match magnetometer::innovation(&self.primary.ekf.x, &m_w, &mag_b) {
            Some((nu, h)) => {
                let sigma = self.config.noise.mag;
                let r = Matrix3::identity() * (sigma * sigma);
                let gate = self.gates.get(Sensor::Mag, 3);
                self.adapted_update(Sensor::Mag, &nu, &h, &r, gate)
            }
            None => Outcome::Invalid,
        }
    }

    /// The direction of the world's magnetic field (`mag_field_w`, unit).
    pub(super) fn mag_field_w(&self) -> Vector3<f64> {
        Vector3::from(self.config.mag_field_w).normalize()
    }
}
