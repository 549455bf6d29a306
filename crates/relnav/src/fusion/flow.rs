//! The optical-flow aid source: a reading below the quality threshold is
//! skipped; otherwise it is fused with [`optical_flow`]'s full model (flow
//! against the predicted flow) or its augmented form (a velocity), each
//! skipping where the model does not hold (too low, too tilted). The first
//! reading after a start switches the flow scale factor on
//! (`filter.estimate_flow_scale`).

use nalgebra::SMatrix;

use super::Engine;
use crate::config::FlowModel;
use crate::event::Sensor;
use crate::filter::Outcome;
use crate::models::optical_flow::{self, FlowParams};
use crate::state::idx;
use crate::state_helper::StateHelper;

/// Flow beyond this is not a camera's, 1/s.
const MAX_FLOW: f64 = 1000.0;

impl Engine {
    /// The optical-flow aid.
    pub(super) fn fuse_flow(&mut self, t: f64, flow_b: [f64; 2], quality: f64) -> Outcome {
        if !flow_b.iter().all(|c| c.is_finite() && c.abs() <= MAX_FLOW) || !quality.is_finite() {
            return Outcome::Invalid;
        }
        if quality < self.config.filter.flow_min_quality {
            return Outcome::Skipped;
        }
        if !self.initialized {
            return Outcome::Skipped;
        }
        self.predict_to(t);
        let layout = self.layout();
        let primary = &mut self.primary;
        let scale_on =
            primary.blocks.flow_scale && primary.ekf.p[(idx::FLOW_SCALE, idx::FLOW_SCALE)] > 0.0;
        if layout.flow_scale && !scale_on {
            let sigma = self.config.initial.flow_scale_sigma;
            StateHelper::switch_on_flow_scale(
                &mut primary.ekf,
                &layout,
                &mut primary.blocks,
                sigma * sigma,
            );
        }
        let params = FlowParams {
            target_height: self.config.target_height,
            scale: self.config.flow_scale,
            min_height: self.config.filter.flow_min_height,
        };
        let sigma = self.config.noise.flow;
        let x = &self.primary.ekf.x;
        match self.config.filter.flow_model {
            FlowModel::Full => match optical_flow::innovation(x, &params, flow_b) {
                Some((nu, h)) => {
                    let r = SMatrix::<f64, 2, 2>::identity() * (sigma * sigma);
                    let gate = self.gates.get(Sensor::Flow, 2);
                    self.adapted_update(Sensor::Flow, &nu, &h, &r, gate)
                }
                None => Outcome::Skipped,
            },
            FlowModel::Augmented => {
                match optical_flow::augmented_velocity(x, &params, flow_b, sigma) {
                    Some((nu, h, r)) => {
                        let gate = self.gates.get(Sensor::Flow, 3);
                        self.adapted_update(Sensor::Flow, &nu, &h, &r, gate)
                    }
                    None => Outcome::Skipped,
                }
            }
        }
    }
}
