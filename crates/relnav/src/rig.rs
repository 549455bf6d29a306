//! Antenna geometry and per-pair constants, checked once from the configuration.

use alloc::vec;
use alloc::vec::Vec;
use nalgebra::Vector3;

use crate::config::Config;

/// The UWB antennas of the MAV and the target.
#[derive(Clone, Debug, PartialEq)]
pub struct Rig {
    /// Requester antennas `a_i_b`, body frame, m.
    pub requesters_b: Vec<Vector3<f64>>,
    /// Responder antennas `a_j_t`, target frame, m.
    pub responders_t: Vec<Vector3<f64>>,
    /// Known range offsets, row-major `[requester][responder]`, m.
    range_offsets: Vec<f64>,
    /// Height of the target frame origin above the ground, m.
    pub target_height: f64,
}

impl Rig {
    /// The rig of a (validated) configuration.
    pub fn from_config(config: &Config) -> Self {
        let n_resp = config.responders_t.len();
        let n_req = config.requesters_b.len();
        let range_offsets = if config.range_offsets.is_empty() {
            vec![0.0; n_req * n_resp]
        } else {
            config.range_offsets.iter().flatten().copied().collect()
        };
        Self {
            requesters_b: config
                .requesters_b
                .iter()
                .map(|a| Vector3::from(*a))
                .collect(),
            responders_t: config
                .responders_t
                .iter()
                .map(|a| Vector3::from(*a))
                .collect(),
            range_offsets,
            target_height: config.target_height,
        }
    }

    /// Number of antenna pairs.
    pub fn pair_count(&self) -> usize {
        self.requesters_b.len() * self.responders_t.len()
    }

    /// Index of the pair (requester, responder), or `None` if either index
    /// is unknown. Pair indices are also the range-bias slots.
    pub fn pair(&self, requester: usize, responder: usize) -> Option<usize> {
        (requester < self.requesters_b.len() && responder < self.responders_t.len())
            .then(|| requester * self.responders_t.len() + responder)
    }

    /// Known range offset of a pair, m.
    pub fn range_offset(&self, pair: usize) -> f64 {
        self.range_offsets[pair]
    }
}
