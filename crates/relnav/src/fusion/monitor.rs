//! The integrity monitor: a χ² test of the normalised innovations over
//! windows of [`MONITOR_WINDOW`], which inflates a covariance that the
//! innovations say is too small, or restarts a filter that is lost.

use super::Engine;
use crate::config::FlowModel;
use crate::event::Sensor;
use crate::gating::chi2_threshold;
use crate::state_helper::StateHelper;
#[cfg(not(feature = "std"))]
use num_traits::Float;

/// Span of one window of the fault monitor, s.
pub const MONITOR_WINDOW: f64 = 2.0;
/// False-alarm probability of the fault monitor's χ² test per window.
pub const MONITOR_FALSE_ALARM: f64 = 1.0e-3;
/// A window holding fewer degrees of freedom than this is not tested.
const MONITOR_MIN_DOF: f64 = 10.0;
/// The monitor inflates the covariance at most this many times per alarm;
/// a window whose innovations are larger still (relative to their
/// covariance) says the state is lost, not mis-weighted: the filter restarts.
pub const MONITOR_MAX_INFLATION: f64 = 100.0;

/// The monitor's running window: sums of the normalised innovations
/// squared of every fused measurement and of their degrees of freedom.
#[derive(Clone, Copy, Debug)]
pub(super) struct Monitor {
    from: f64,
    nis: f64,
    dof: f64,
}

impl Default for Monitor {
    fn default() -> Self {
        Self {
            from: f64::NAN,
            nis: 0.0,
            dof: 0.0,
        }
    }
}

impl Monitor {
    fn starting_at(t: f64) -> Self {
        Self {
            from: t,
            ..Self::default()
        }
    }
}

impl Engine {
    /// Adds a fused measurement's normalised innovation squared to the
    /// monitor's window; at the window's end, tests the window's sum
    /// against the χ² quantile of its degrees of freedom at
    /// [`MONITOR_FALSE_ALARM`]. On an alarm the covariance is inflated by
    /// the window's ratio of the sum to its degrees of freedom (the factor
    /// that would have made it consistent); a ratio beyond
    /// [`MONITOR_MAX_INFLATION`] restarts the filter instead.
    pub(super) fn monitor_add(&mut self, sensor: Sensor, nis: f64) {
        let dof = match sensor {
            Sensor::Uwb | Sensor::Tdoa | Sensor::Rangefinder | Sensor::Baro => 1.0,
            Sensor::Flow => match self.config.filter.flow_model {
                FlowModel::Full => 2.0,
                FlowModel::Augmented => 3.0,
            },
            Sensor::Mag | Sensor::Attitude => 3.0,
            _ => return,
        };
        let t = self.primary.t_state;
        if !(self.monitor.from.is_finite() && t >= self.monitor.from) {
            self.monitor = Monitor::starting_at(t);
        }
        self.monitor.nis += nis;
        self.monitor.dof += dof;
        if t - self.monitor.from < MONITOR_WINDOW {
            return;
        }
        let (sum, dof) = (self.monitor.nis, self.monitor.dof);
        if dof >= MONITOR_MIN_DOF
            && sum > chi2_threshold(dof.round() as usize, 1.0 - MONITOR_FALSE_ALARM)
        {
            self.integrity.monitor_alarms += 1;
            let factor = sum / dof;
            if factor > MONITOR_MAX_INFLATION && self.bank.alternatives.is_empty() {
                self.integrity.monitor_restarts += 1;
                self.restart();
                self.monitor = Monitor::default();
                return;
            }
            StateHelper::inflate(&mut self.primary.ekf, factor.min(MONITOR_MAX_INFLATION));
            self.integrity.monitor_inflations += 1;
        }
        self.monitor = Monitor::starting_at(t);
    }
}
