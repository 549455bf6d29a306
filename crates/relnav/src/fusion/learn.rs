//! What the engine learns while it runs: every sensor's noise scale
//! ([`crate::adapt`]) through the updates of the aid sources, and the
//! report of it and of the per-pair range biases.

use nalgebra::{SMatrix, SVector};
#[cfg(not(feature = "std"))]
use num_traits::Float;

use super::Engine;
use crate::adapt::{self, BiasMode, Learned};
use crate::event::Sensor;
use crate::filter::{Held, Outcome, RobustLoss};
use crate::state::{idx, ErrJac, MAX_BIAS_PAIRS};

impl Engine {
    /// A measurement update of the primary with `sensor`'s learned noise
    /// scale (`adapt::update`), the noise learned from it when
    /// [`Engine::learning_noise`]. Biases held until the MAV has moved are
    /// held in every update, not only the ranges': another sensor
    /// correlated with them through the position must not learn them in a
    /// hover either. The time differences' link errors are consider states
    /// of every update: no difference ever corrects them, so a link error
    /// that another sensor moved through its correlation with the position
    /// would stay wrong, and the smoother takes their mean as zero
    /// throughout. The two-way ranges' correlated errors are considered by
    /// the ranges alone, the other sensors moving them (docs/models.md
    /// gives what each choice measured on the recorded flights).
    pub(super) fn adapted_update<const M: usize>(
        &mut self,
        sensor: Sensor,
        nu: &SVector<f64, M>,
        h: &ErrJac<M>,
        r: &SMatrix<f64, M, M>,
        gate: f64,
    ) -> Outcome {
        let ranges_markov =
            self.range_markov_considered().is_some() && !self.considered_by_every_update();
        let held = if ranges_markov {
            Held::none()
        } else {
            self.held_biases()
        };
        self.adapted_update_with(
            sensor,
            nu,
            h,
            r,
            &SMatrix::zeros(),
            gate,
            RobustLoss::None,
            held,
        )
    }

    /// [`Engine::adapted_update`] with a variance `extra` that is not the
    /// sensor's noise (the range's second-order term), a robust loss and the
    /// bias slots `held` as consider states.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn adapted_update_with<const M: usize>(
        &mut self,
        sensor: Sensor,
        nu: &SVector<f64, M>,
        h: &ErrJac<M>,
        r: &SMatrix<f64, M, M>,
        extra: &SMatrix<f64, M, M>,
        gate: f64,
        loss: RobustLoss,
        held: Held,
    ) -> Outcome {
        let learn = self.learning_noise();
        adapt::update(
            &mut self.primary.ekf,
            &mut self.noise,
            learn,
            sensor,
            nu,
            h,
            r,
            extra,
            gate,
            loss,
            &held,
        )
    }

    /// The noise scales learn from this update: past the start's settling,
    /// with one hypothesis (an ambiguous start's innovations say more about
    /// the hypotheses than about the noise).
    fn learning_noise(&self) -> bool {
        self.bank.alternatives.is_empty()
            && !self.bank.running_alternative
            && self.primary.t_state >= self.noise.frozen_until
    }

    /// What the engine has learned so far: the per-pair range biases (with
    /// their σ) and how they were handled, and every sensor's noise scale.
    pub fn learned(&self) -> Learned {
        let layout = self.layout();
        let pairs = self.rig.pair_count();
        let ranged = self.counters.get(Sensor::Uwb).fused > 0;
        let bias_mode = if layout.range_bias && ranged {
            if self.primary.bias_hold_from.is_some() {
                BiasMode::Held
            } else {
                BiasMode::Learned
            }
        } else if self.config.range_offsets.is_empty() {
            BiasMode::Off
        } else {
            BiasMode::Calibrated
        };
        let mut biases = [(0.0, 0.0); MAX_BIAS_PAIRS];
        if layout.range_bias && ranged {
            let ekf = &self.primary.ekf;
            for (k, b) in biases.iter_mut().enumerate().take(pairs) {
                let i = idx::RANGE_BIAS + k;
                *b = (ekf.x.range_bias[k], ekf.p[(i, i)].max(0.0).sqrt());
            }
        }
        let mut noise = [(1.0, 0); Sensor::COUNT];
        for sensor in Sensor::ALL {
            let e = self.noise.estimate(sensor);
            noise[sensor.index()] = (e.scale.sqrt(), e.count);
        }
        Learned {
            bias_mode,
            pairs,
            biases,
            common_learned: layout.range_bias_common.is_some() && layout.range_bias && ranged,
            noise_enabled: self.noise.enabled,
            noise,
            target_velocity: layout.target_velocity,
            flow_scale: self.primary.blocks.flow_scale.then(|| {
                let ekf = &self.primary.ekf;
                let variance = ekf.p[(idx::FLOW_SCALE, idx::FLOW_SCALE)];
                (ekf.x.flow_scale, variance.max(0.0).sqrt())
            }),
        }
    }
}
