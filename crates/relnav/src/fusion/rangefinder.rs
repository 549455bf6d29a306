//! The rangefinder aid source: every valid reading is kept for the start's
//! height prior; after the start it is fused with [`rangefinder`]'s model,
//! skipped where the model does not hold (too much tilt). The first reading
//! after a start switches the terrain height on (`filter.estimate_terrain`).

use nalgebra::SMatrix;

use super::Engine;
use crate::event::Sensor;
use crate::filter::Outcome;
use crate::models::rangefinder::{self, RangefinderParams};
use crate::state::idx;
use crate::state_helper::StateHelper;

impl Engine {
    /// The rangefinder aid.
    pub(super) fn fuse_rangefinder(&mut self, t: f64, range: f64) -> Outcome {
        let f = &self.config.filter;
        if !range.is_finite() || range <= 0.0 || range > f.rangefinder_max_range {
            return Outcome::Invalid;
        }
        self.inputs.rangefinder = Some((t, range));
        if !self.initialized {
            return Outcome::Skipped;
        }
        self.predict_to(t);
        let layout = self.layout();
        let primary = &mut self.primary;
        let terrain_on =
            primary.blocks.terrain && primary.ekf.p[(idx::TERRAIN, idx::TERRAIN)] > 0.0;
        if layout.terrain && !terrain_on {
            let sigma = self.config.initial.terrain_sigma;
            StateHelper::switch_on_terrain(
                &mut primary.ekf,
                &layout,
                &mut primary.blocks,
                sigma * sigma,
            );
        }
        let params = RangefinderParams {
            target_height: self.config.target_height,
            max_tilt: self.config.filter.rangefinder_max_tilt,
        };
        match rangefinder::innovation(&self.primary.ekf.x, &params, range) {
            Some((nu, h)) => {
                let sigma = self.config.noise.rangefinder;
                let r = SMatrix::<f64, 1, 1>::new(sigma * sigma);
                let gate = self.gates.get(Sensor::Rangefinder, 1);
                self.adapted_update(Sensor::Rangefinder, &nu, &h, &r, gate)
            }
            None => Outcome::Skipped,
        }
    }
}
