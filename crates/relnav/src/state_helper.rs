//! Every change to the structure of the error-state covariance: the start's
//! blocks with their cross terms, the blocks switched on later (barometer
//! offset, terrain height, flow scale, yaw offset of the attitude source,
//! per-responder TDoA offsets), variances carried over a restart, and the
//! monitor's inflation.
//!
//! The layout itself is fixed ([`crate::state::idx`]); what changes is which
//! optional blocks take part. The blocks the configuration decides are in
//! [`Layout`], those switched on while the filter runs in [`Blocks`], and
//! [`StateHelper::active_dim`] turns both into the filter's
//! [`Ekf::active_dim`]. The fusion code never writes covariance entries by
//! index itself; it asks [`StateHelper`].

use alloc::vec::Vec;
use core::ops::Range;

use nalgebra::{DMatrix, Matrix4, SMatrix};
#[cfg(not(feature = "std"))]
use num_traits::Float;

use crate::config::{Config, MotionModel};
use crate::filter::{Ekf, Held};
use crate::rig::Rig;
use crate::state::{idx, ErrCov, ERR_DIM, MAX_BIAS_PAIRS};

/// The optional error-state blocks the configuration decides, for the whole
/// run: derived from the [`Config`] and the [`Rig`] when needed, never stored.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Layout {
    /// The inertial motion model: the IMU biases are states.
    pub inertial: bool,
    /// The target's velocity over ground is a state.
    pub target_velocity: bool,
    /// The terrain height may become a state (at the first rangefinder
    /// reading).
    pub terrain: bool,
    /// The flow scale factor may become a state (at the first flow
    /// reading).
    pub flow_scale: bool,
    /// The per-pair range biases are learned (`filter.estimate_range_bias`).
    pub range_bias: bool,
    /// Time-correlated errors `(σ, τ)` per pair, when modelled: of the
    /// ranges (`noise.uwb_range_correlated` > 0), or of the links of the
    /// time differences (`noise.tdoa_link_correlated` > 0).
    pub range_markov: Option<(f64, f64)>,
    /// The per-responder TDoA offsets may become states (asked for, and the
    /// rig's pairs fit the slots).
    pub tdoa_offsets: bool,
    /// σ of the time differences' constant per-link offsets, held as
    /// consider states in the anchor-offset slots, when modelled
    /// (`noise.tdoa_anchor_offset` > 0 on a TDoA rig).
    pub anchor_offset: Option<f64>,
    /// `(σ, responders)` of the learned range biases' part common to every
    /// range of one requester antenna, when modelled
    /// (`initial.range_bias_common_sigma` > 0 on a ranging rig whose biases
    /// are learned): the pair slots fall in groups of `responders`, one
    /// group per requester.
    pub range_bias_common: Option<(f64, usize)>,
    /// Antenna pairs of the rig, one slot each.
    pub pairs: usize,
}

impl Layout {
    /// The layout a configuration asks for, on a rig whose UWB is two-way
    /// ranges, or (`tdoa`) time differences. With time differences the
    /// pair slots are no automatic range biases (nothing would learn them):
    /// they hold the TDoA offsets when those are asked for, else the links'
    /// correlated errors when `noise.tdoa_link_correlated` models them.
    pub fn of(config: &Config, rig: &Rig, tdoa: bool) -> Self {
        let n = &config.noise;
        let f = &config.filter;
        let pairs = rig.pair_count();
        let tdoa_offsets = f.estimate_tdoa_offsets && pairs <= MAX_BIAS_PAIRS;
        let (range_bias, range_markov) = if tdoa {
            let range_bias = f.estimate_range_bias == Some(true);
            let links = n.tdoa_link_correlated > 0.0
                && !range_bias
                && !tdoa_offsets
                && pairs <= MAX_BIAS_PAIRS;
            let markov = links.then_some((n.tdoa_link_correlated, n.tdoa_link_correlation_time));
            (range_bias, markov)
        } else {
            let markov = (n.uwb_range_correlated > 0.0)
                .then_some((n.uwb_range_correlated, n.uwb_range_correlation_time));
            (config.range_biases_estimated(), markov)
        };
        let anchor_offset = (tdoa
            && n.tdoa_anchor_offset > 0.0
            && f.estimate_range_bias != Some(true)
            && !tdoa_offsets
            && pairs <= MAX_BIAS_PAIRS)
            .then_some(n.tdoa_anchor_offset);
        let range_bias_common =
            (!tdoa && range_bias && config.initial.range_bias_common_sigma > 0.0).then_some((
                config.initial.range_bias_common_sigma,
                rig.responders_t.len(),
            ));
        Self {
            inertial: config.motion_model == MotionModel::Inertial,
            target_velocity: f.estimate_target_velocity,
            terrain: f.estimate_terrain,
            flow_scale: f.estimate_flow_scale,
            range_bias,
            range_markov,
            tdoa_offsets,
            anchor_offset,
            range_bias_common,
            pairs,
        }
    }

    /// The prior covariance of pair slots `k` and `l` whose own parts have
    /// variance `own`: with a common part per requester
    /// ([`Layout::range_bias_common`]) the slots of one requester share its
    /// variance.
    pub fn pair_prior(&self, k: usize, l: usize, own: f64) -> f64 {
        let common = match self.range_bias_common {
            Some((sigma, responders)) if k / responders == l / responders => sigma * sigma,
            _ => 0.0,
        };
        if k == l {
            own + common
        } else {
            common
        }
    }

    /// The anchor-offset slots of the rig's pairs.
    pub fn anchor_slots(&self) -> Range<usize> {
        idx::ANCHOR_OFFSET..idx::ANCHOR_OFFSET + self.pairs
    }

    /// The slots every update holds as consider states: the time
    /// differences' link errors and anchor offsets (from the first pair
    /// slot to the last anchor-offset slot in use), or none.
    pub fn considered_by_every_update(&self, tdoa: bool) -> Range<usize> {
        if self.anchor_offset.is_some() {
            idx::RANGE_BIAS..idx::ANCHOR_OFFSET + self.pairs
        } else if tdoa && self.range_markov_considered().is_some() {
            self.pair_slots()
        } else {
            0..0
        }
    }

    /// The per-pair slots hold something from the start: learned biases,
    /// or the time-correlated range errors.
    pub fn uses_pair_slots(&self) -> bool {
        self.range_bias || self.range_markov.is_some()
    }

    /// The time-correlated range errors `(σ, τ)` when the pair slots hold
    /// them as Gauss–Markov consider states (modelled, but the biases are
    /// not learned); `None` otherwise.
    pub fn range_markov_considered(&self) -> Option<(f64, f64)> {
        self.range_markov.filter(|_| !self.range_bias)
    }

    /// The error states of the pair slots.
    pub fn pair_slots(&self) -> Range<usize> {
        idx::RANGE_BIAS..idx::RANGE_BIAS + self.pairs
    }

    /// The pair slots as held until the MAV has moved: every one of them,
    /// but each requester's common part learned when it is modelled (it
    /// trades with no position when enough responders surround the
    /// requester, as a receiver's clock bias does not).
    pub fn held_pair_slots(&self) -> Held {
        Held {
            slots: self.pair_slots(),
            common_group: self
                .range_bias_common
                .map_or(0, |(_, responders)| responders),
        }
    }
}

/// The optional blocks switched on while a filter runs (each hypothesis of
/// the bank has its own).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Blocks {
    /// The barometer offset has its prior (since the first reading).
    pub baro_offset: bool,
    /// The terrain height is a state (since the first rangefinder reading
    /// after a start).
    pub terrain: bool,
    /// The flow scale factor is a state (since the first flow reading after
    /// a start).
    pub flow_scale: bool,
    /// The attitude source's yaw offset is a state (since its first message
    /// after a start, or from the start with an AHRS and the kinematic model).
    pub yaw_offset: bool,
    /// The pair slots hold the per-responder TDoA offsets (since the first
    /// time difference after the start).
    pub tdoa_offsets: bool,
}

/// The covariance-structure operations (a namespace, after OpenVINS's
/// `StateHelper`).
pub struct StateHelper;

impl StateHelper {
    /// One past the last error state in use: the optional blocks sit at the
    /// end of the layout, so everything beyond is zero and can be skipped.
    pub fn active_dim(layout: &Layout, blocks: &Blocks) -> usize {
        if layout.anchor_offset.is_some() {
            idx::ANCHOR_OFFSET + layout.pairs
        } else if layout.uses_pair_slots() || blocks.tdoa_offsets {
            idx::RANGE_BIAS + layout.pairs
        } else if blocks.yaw_offset {
            idx::YAW_OFFSET + 1
        } else if layout.target_velocity {
            idx::TARGET_VEL + 3
        } else if blocks.flow_scale {
            idx::FLOW_SCALE + 1
        } else if blocks.terrain {
            idx::TERRAIN + 1
        } else {
            idx::BARO_OFFSET + 1
        }
    }

    /// Sets the filter's active dimension to [`StateHelper::active_dim`].
    pub fn update_active_dim(ekf: &mut Ekf, layout: &Layout, blocks: &Blocks) {
        ekf.active_dim = Self::active_dim(layout, blocks);
    }

    /// Error state `i` gets variance `variance`, uncorrelated with the rest
    /// (the covariance is built from zero).
    pub fn set_variance(p: &mut ErrCov, i: usize, variance: f64) {
        p[(i, i)] = variance;
    }

    /// Error states `states` (in order) get the joint covariance `joint`
    /// (its diagonal as given, or clamped by the caller beforehand).
    pub fn set_joint(p: &mut ErrCov, states: &[usize; 4], joint: &Matrix4<f64>) {
        for (r, &i) in states.iter().enumerate() {
            for (c, &j) in states.iter().enumerate() {
                p[(i, j)] = joint[(r, c)];
            }
        }
    }

    /// The cross covariance of error states `states` (rows) with the pair
    /// slots `slots` (columns, in order), both halves.
    pub fn set_cross_with_slots(
        p: &mut ErrCov,
        states: &[usize; 4],
        slots: Range<usize>,
        cross: &SMatrix<f64, 4, MAX_BIAS_PAIRS>,
    ) {
        for (r, &i) in states.iter().enumerate() {
            for (k, j) in slots.clone().enumerate() {
                p[(i, j)] = cross[(r, k)];
                p[(j, i)] = cross[(r, k)];
            }
        }
    }

    /// The slowly changing states (IMU biases, barometer offset, terrain
    /// height, flow scale, pair and anchor-offset slots) keep their values
    /// and their joint covariance from `previous` over a restart. The new
    /// start's position and yaw are independent of them except through the
    /// slots `coupled` (the errors its burst carried, whose block in
    /// `ekf.p` the start was coupled to): a slow state correlated with
    /// those slots is correlated with the start through them,
    /// `Cov[s, f] = Cov[s, c] Σ_cc⁻¹ Σ_cf` (the regression of `f` on the
    /// slots, its residual independent of the start), which keeps the
    /// joint covariance positive semi-definite. Dropping the carried cross
    /// terms instead would keep each variance but not the variance of a
    /// combination: two biases known to cancel would be reported known
    /// only one at a time, two known to add up known too well.
    pub fn carry_slow_states(ekf: &mut Ekf, previous: &Ekf, coupled: &[usize]) {
        ekf.x.b_g = previous.x.b_g;
        ekf.x.b_a = previous.x.b_a;
        ekf.x.b0 = previous.x.b0;
        ekf.x.terrain = previous.x.terrain;
        ekf.x.flow_scale = previous.x.flow_scale;
        ekf.x.range_bias = previous.x.range_bias;
        ekf.x.anchor_offset = previous.x.anchor_offset;
        let slow: Vec<usize> = (idx::GYRO_BIAS..idx::FLOW_SCALE + 1)
            .chain(idx::RANGE_BIAS..ERR_DIM)
            .collect();
        // The start was coupled to the slots' block in `ekf.p`; the carried
        // cross terms belong with the carried block, so they are carried
        // only where the two agree (learned biases carried, consider
        // states at their prior), else the slots keep the start's block.
        let same_block = coupled.iter().all(|&i| {
            coupled.iter().all(|&j| {
                let (a, b) = (ekf.p[(i, j)], previous.p[(i, j)]);
                (a - b).abs() <= 1e-9 * (ekf.p[(i, i)] * ekf.p[(j, j)]).sqrt()
            })
        });
        let free: Vec<usize> = slow
            .iter()
            .copied()
            .filter(|k| !coupled.contains(k))
            .collect();
        let kept: &[usize] = if same_block { &slow } else { &free };
        for &i in kept {
            for &j in kept {
                ekf.p[(i, j)] = previous.p[(i, j)];
            }
        }
        if coupled.is_empty() || !same_block {
            return;
        }
        let n = coupled.len();
        let s_cc = DMatrix::from_fn(n, n, |r, c| previous.p[(coupled[r], coupled[c])]);
        let s_cf = DMatrix::from_fn(n, free.len(), |r, c| previous.p[(coupled[r], free[c])]);
        let Some(chol) = s_cc.cholesky() else {
            // Slots that determine one another: their cross terms with the
            // other slow states are dropped, as before a restart kept none.
            for &i in &free {
                for &j in coupled {
                    ekf.p[(i, j)] = 0.0;
                    ekf.p[(j, i)] = 0.0;
                }
            }
            return;
        };
        let states = Self::START_STATES;
        let p_sc = DMatrix::from_fn(states.len(), n, |r, c| ekf.p[(states[r], coupled[c])]);
        let cross = p_sc * chol.solve(&s_cf);
        for (r, &i) in states.iter().enumerate() {
            for (c, &j) in free.iter().enumerate() {
                ekf.p[(i, j)] = cross[(r, c)];
                ekf.p[(j, i)] = cross[(r, c)];
            }
        }
    }

    /// Switches the barometer offset on at the first reading `altitude` with
    /// noise variance `r`: `b0 = altitude − p_z`, so its error is the
    /// reading's minus the height's, `Var = P_zz + r`, and it is correlated
    /// with every state as the height is, negated (`Cov[b0, x] = −Cov[p_z,
    /// x]`): without those terms the joint covariance is not positive
    /// semi-definite once the height is correlated with other states (with
    /// the ranges' biases, say). The offset lies in the base block, so the
    /// active dimension stays.
    pub fn switch_on_baro_offset(ekf: &mut Ekf, blocks: &mut Blocks, altitude: f64, r: f64) {
        blocks.baro_offset = true;
        ekf.x.b0 = altitude - ekf.x.p_tb_w.z;
        let (z, b) = (idx::POS + 2, idx::BARO_OFFSET);
        let p_zz = ekf.p[(z, z)];
        for j in 0..ERR_DIM {
            if j != b {
                let cross = -ekf.p[(z, j)];
                ekf.p[(b, j)] = cross;
                ekf.p[(j, b)] = cross;
            }
        }
        ekf.p[(b, b)] = p_zz + r;
    }

    /// Switches the terrain height on at zero (the ground under the MAV is
    /// the target's until the measurements say otherwise) with variance
    /// `variance`, uncorrelated with the rest; a value carried over a
    /// restart keeps its own.
    pub fn switch_on_terrain(ekf: &mut Ekf, layout: &Layout, blocks: &mut Blocks, variance: f64) {
        blocks.terrain = true;
        if ekf.p[(idx::TERRAIN, idx::TERRAIN)] <= 0.0 {
            ekf.x.terrain = 0.0;
            ekf.p[(idx::TERRAIN, idx::TERRAIN)] = variance;
        }
        Self::update_active_dim(ekf, layout, blocks);
    }

    /// Switches the flow scale factor on at 1 (the rig's `flow_scale` until
    /// the measurements say otherwise) with variance `variance`,
    /// uncorrelated with the rest; a value carried over a restart keeps its
    /// own.
    pub fn switch_on_flow_scale(
        ekf: &mut Ekf,
        layout: &Layout,
        blocks: &mut Blocks,
        variance: f64,
    ) {
        blocks.flow_scale = true;
        if ekf.p[(idx::FLOW_SCALE, idx::FLOW_SCALE)] <= 0.0 {
            ekf.x.flow_scale = 1.0;
            ekf.p[(idx::FLOW_SCALE, idx::FLOW_SCALE)] = variance;
        }
        Self::update_active_dim(ekf, layout, blocks);
    }

    /// Switches the attitude source's yaw offset on at `offset` (rad) with
    /// variance `variance`, uncorrelated with the rest.
    pub fn switch_on_yaw_offset(
        ekf: &mut Ekf,
        layout: &Layout,
        blocks: &mut Blocks,
        offset: f64,
        variance: f64,
    ) {
        ekf.x.yaw_offset = offset;
        ekf.p[(idx::YAW_OFFSET, idx::YAW_OFFSET)] = variance;
        blocks.yaw_offset = true;
        Self::update_active_dim(ekf, layout, blocks);
    }

    /// Switches the pair slots on as TDoA offsets: every slot without a
    /// variance yet (one carried over a restart keeps its own) gets
    /// `variance`.
    pub fn switch_on_tdoa_offsets(
        ekf: &mut Ekf,
        layout: &Layout,
        blocks: &mut Blocks,
        variance: f64,
    ) {
        blocks.tdoa_offsets = true;
        for i in layout.pair_slots() {
            if ekf.p[(i, i)] == 0.0 {
                ekf.p[(i, i)] = variance;
            }
        }
        Self::update_active_dim(ekf, layout, blocks);
    }

    /// Scales the covariance of the active states by `factor` (the fault
    /// monitor's answer to innovations larger than their covariance says).
    pub fn inflate(ekf: &mut Ekf, factor: f64) {
        let dim = ekf.active_dim;
        for r in 0..dim {
            for c in 0..dim {
                ekf.p[(r, c)] *= factor;
            }
        }
    }

    /// The error states the start's position and yaw occupy, in the order
    /// of [`crate::init::Start::covariance`].
    pub const START_STATES: [usize; 4] = [idx::POS, idx::POS + 1, idx::POS + 2, idx::ATT + 2];
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::state::NominalState;

    fn layout(pairs: usize) -> Layout {
        Layout {
            inertial: true,
            target_velocity: false,
            terrain: false,
            flow_scale: false,
            range_bias: false,
            range_markov: None,
            tdoa_offsets: true,
            anchor_offset: None,
            range_bias_common: None,
            pairs,
        }
    }

    /// The layout of a rig of one tag and `anchors` anchors, edited by `edit`.
    fn layout_of(anchors: usize, tdoa: bool, edit: impl Fn(&mut Config)) -> Layout {
        let responders = (0..anchors).map(|k| [k as f64, 0.0, 0.0]).collect();
        let mut config = Config::with_antennas(alloc::vec![[0.0; 3]], responders);
        edit(&mut config);
        Layout::of(&config, &Rig::from_config(&config), tdoa)
    }

    #[test]
    fn what_the_pair_slots_hold_follows_the_rigs_uwb() {
        // Ranges without offsets: the slots are learned biases.
        let ranging = layout_of(8, false, |_| {});
        assert!(ranging.range_bias && ranging.range_markov.is_none());
        // Time differences: nothing would learn range biases.
        let tdoa = layout_of(8, true, |_| {});
        assert!(!tdoa.range_bias && tdoa.range_markov.is_none() && !tdoa.uses_pair_slots());
        // The links' correlated errors, when modelled, as consider states.
        let links = |c: &mut Config| c.noise.tdoa_link_correlated = 0.16;
        let linked = layout_of(8, true, links);
        assert_eq!(linked.range_markov_considered(), Some((0.16, 1.0)));
        assert_eq!(linked.pair_slots(), idx::RANGE_BIAS..idx::RANGE_BIAS + 8);
        // ... not for a ranging rig, and not where the slots hold something
        // else or do not fit.
        assert!(layout_of(8, false, links).range_markov.is_none());
        let offsets = layout_of(8, true, |c| {
            links(c);
            c.filter.estimate_tdoa_offsets = true;
        });
        assert!(offsets.tdoa_offsets && offsets.range_markov.is_none());
        let biases = layout_of(8, true, |c| {
            links(c);
            c.filter.estimate_range_bias = Some(true);
        });
        assert!(biases.range_bias && biases.range_markov_considered().is_none());
        assert!(layout_of(9, true, links).range_markov.is_none());
        // The links' constant offsets: consider states of every update in
        // their own slots, beside the links' changing errors.
        let both = layout_of(8, true, |c| {
            links(c);
            c.noise.tdoa_anchor_offset = 0.07;
        });
        assert_eq!(both.anchor_offset, Some(0.07));
        assert_eq!(
            both.anchor_slots(),
            idx::ANCHOR_OFFSET..idx::ANCHOR_OFFSET + 8
        );
        assert_eq!(
            both.considered_by_every_update(true),
            idx::RANGE_BIAS..idx::ANCHOR_OFFSET + 8
        );
        assert_eq!(linked.considered_by_every_update(true), linked.pair_slots());
        assert!(ranging.considered_by_every_update(false).is_empty());
        let offsets_only = layout_of(5, true, |c| c.noise.tdoa_anchor_offset = 0.07);
        assert_eq!(
            StateHelper::active_dim(&offsets_only, &Blocks::default()),
            idx::ANCHOR_OFFSET + 5
        );
        // Two-way ranges have no time differences' offsets.
        assert!(layout_of(8, false, |c| c.noise.tdoa_anchor_offset = 0.07)
            .anchor_offset
            .is_none());
    }

    #[test]
    fn blocks_switched_on_set_their_covariance_and_the_active_dimension() {
        let layout = layout(4);
        let mut blocks = Blocks::default();
        let mut ekf = Ekf::new(NominalState::default(), ErrCov::identity() * 0.04);
        ekf.x.p_tb_w.z = 1.5;
        StateHelper::update_active_dim(&mut ekf, &layout, &blocks);
        assert_eq!(ekf.active_dim, idx::BARO_OFFSET + 1);
        // b0 = altitude − p_z: its error is the reading's minus the height's.
        StateHelper::switch_on_baro_offset(&mut ekf, &mut blocks, 11.5, 0.01);
        assert_eq!(ekf.x.b0, 10.0);
        let (z, b) = (idx::POS + 2, idx::BARO_OFFSET);
        assert_eq!(
            [ekf.p[(b, b)], ekf.p[(b, z)], ekf.p[(z, b)]],
            [0.05, -0.04, -0.04]
        );
        assert_eq!(ekf.active_dim, idx::BARO_OFFSET + 1);
        // With the height correlated with other states the offset is too,
        // and the joint covariance stays positive semi-definite.
        let mut correlated = Ekf::new(NominalState::default(), ErrCov::identity() * 0.04);
        for (i, c) in [
            (idx::POS, 0.015),
            (idx::RANGE_BIAS, -0.02),
            (idx::VEL + 2, 0.01),
        ] {
            correlated.p[(idx::POS + 2, i)] = c;
            correlated.p[(i, idx::POS + 2)] = c;
        }
        StateHelper::switch_on_baro_offset(&mut correlated, &mut Blocks::default(), 11.5, 0.01);
        assert_eq!(correlated.p[(b, idx::RANGE_BIAS)], 0.02);
        assert_eq!(correlated.p[(idx::POS, b)], -0.015);
        let dense = nalgebra::DMatrix::from_fn(ERR_DIM, ERR_DIM, |r, c| correlated.p[(r, c)]);
        let smallest = dense.symmetric_eigen().eigenvalues.min();
        assert!(smallest > -1e-12, "smallest eigenvalue {smallest}");
        StateHelper::switch_on_yaw_offset(&mut ekf, &layout, &mut blocks, 0.3, 0.02);
        assert_eq!(ekf.x.yaw_offset, 0.3);
        assert_eq!(ekf.p[(idx::YAW_OFFSET, idx::YAW_OFFSET)], 0.02);
        assert_eq!(ekf.active_dim, idx::YAW_OFFSET + 1);
        // A slot carried over a restart keeps its variance.
        ekf.p[(idx::RANGE_BIAS, idx::RANGE_BIAS)] = 0.0;
        ekf.p[(idx::RANGE_BIAS + 1, idx::RANGE_BIAS + 1)] = 0.001;
        StateHelper::switch_on_tdoa_offsets(&mut ekf, &layout, &mut blocks, 0.09);
        assert_eq!(ekf.p[(idx::RANGE_BIAS, idx::RANGE_BIAS)], 0.09);
        assert_eq!(ekf.p[(idx::RANGE_BIAS + 1, idx::RANGE_BIAS + 1)], 0.001);
        assert_eq!(ekf.active_dim, idx::RANGE_BIAS + 4);
        assert!(blocks.baro_offset && blocks.yaw_offset && blocks.tdoa_offsets);
    }

    #[test]
    fn the_start_block_and_its_cross_terms_are_symmetric() {
        let mut p = ErrCov::zeros();
        let joint = Matrix4::new(
            1.0, 0.1, 0.2, 0.3, 0.1, 2.0, 0.4, 0.5, 0.2, 0.4, 3.0, 0.6, 0.3, 0.5, 0.6, 4.0,
        );
        let mut cross = SMatrix::<f64, 4, MAX_BIAS_PAIRS>::zeros();
        for r in 0..4 {
            for k in 0..2 {
                cross[(r, k)] = -0.01 * (r + 1) as f64 * (k + 1) as f64;
            }
        }
        let states = StateHelper::START_STATES;
        StateHelper::set_joint(&mut p, &states, &joint);
        StateHelper::set_cross_with_slots(&mut p, &states, layout(2).pair_slots(), &cross);
        assert_eq!(p, p.transpose());
        assert_eq!(p[(idx::ATT + 2, idx::ATT + 2)], 4.0);
        assert_eq!(p[(idx::POS, idx::ATT + 2)], 0.3);
        assert_eq!(p[(idx::POS + 2, idx::RANGE_BIAS + 1)], -0.06);
        assert_eq!(
            p[(idx::RANGE_BIAS + 2, idx::POS)],
            0.0,
            "only the rig's slots"
        );
    }
}
