//! The link screen of time differences: a tag–anchor link that has lost
//! its direct path reads long, and every difference it takes part in
//! carries that excess, with a plus sign where the link is the second
//! anchor and a minus sign where it is the first. One difference cannot
//! tell the link's excess from the state's error or the other link's;
//! a tenth of a second of differences can.
//!
//! Each pair of links keeps the running mean of its differences'
//! innovations, and each link's error is their least-squares fit (a
//! difference of anchors (a, b) is link b's error minus link a's; the fit
//! is unique up to a constant). A position error `δp` of the state makes
//! every link read `u_k·δp` long, `u_k` the unit vector from link k's
//! anchor to the tag, so the links' errors are in turn fitted with a
//! constant and a `δp`, as RAIM's parity test does; a link whose error is
//! [`crate::config::FilterSettings::tdoa_link_screen`] or more above that
//! fit of the others (its deleted residual) is taken as having lost its
//! direct path, and its differences are skipped until it has not
//! (docs/models.md, "The link screen"). The test is one-sided: a lost
//! path reads long, never short. At most [`SCREEN_MAX_LINKS`] links are
//! left out of the fit, one at a time from the largest, each refit
//! without those already left out, and only while more than
//! [`SCREEN_MIN_FIT`] links are left to fit.
//!
//! A lost path begins at once; a state that drifts makes the links it
//! drifts from read long gradually, and screening them would let it drift
//! further. So a link enters the screen only when its deleted residual
//! has also risen by half the limit above its own running mean of
//! [`SCREEN_ONSET_TIME`]; once in, it stays while the residual is at the
//! limit or beyond.

use nalgebra::{Matrix3, Matrix4, SMatrix, SVector, Vector3, Vector4};
#[cfg(not(feature = "std"))]
use num_traits::Float;

/// Links the screen keeps (pair indices of the rig); the differences of a
/// link beyond them are never screened.
pub const SCREEN_LINKS: usize = 16;
/// Pairs of links whose running means the screen keeps; a new pair takes
/// the place of the one heard from longest ago.
pub const SCREEN_PAIRS: usize = 32;
/// Time constant of a pair's running mean, s: a lost direct path lasts a
/// second or more on the UTIL flights, and a tenth of one holds 5–10
/// differences of every pair at the Loco system's rates, enough to
/// average their white noise (0.10–0.17 m) to a third.
pub const SCREEN_TIME: f64 = 0.1;
/// Time constant of each link's running mean deleted residual, s, which a
/// link's deleted residual must exceed by half the limit to enter the
/// screen: a step of the
/// limit does within the pairs' time constant; a link whose residual
/// grows by less than half the limit per this time (0.3 m/s at the
/// Crazyflie platform's 0.3 m), as one a drifting state drifts from,
/// does not.
pub const SCREEN_ONSET_TIME: f64 = 0.5;
/// A pair not heard from for this long is left out of the fit, s.
pub const SCREEN_LIVE: f64 = 0.5;
/// Links screened at once at most.
pub const SCREEN_MAX_LINKS: usize = 2;
/// Links the parity fit (a constant and a position error, four unknowns)
/// keeps at least: one more than its unknowns, so that a link's excess
/// has the others to be told from.
pub const SCREEN_MIN_FIT: usize = 5;
/// A difference's innovation counts at most this much, m: one metres off
/// (a reset clock, the wrong anchor) moves a pair's mean no further.
pub const SCREEN_CLIP: f64 = 2.0;

/// What the screen decides with: the excess `limit` (m), the links' own
/// error `link_sigma` (m, 1σ; 0 = none known) and the state's position
/// covariance (m²), the prior of the position error the fit may take.
#[derive(Clone, Copy, Debug)]
pub(super) struct ScreenSettings {
    pub limit: f64,
    pub link_sigma: f64,
    pub position_cov: Matrix3<f64>,
}

/// The running mean innovation of one pair of links (a, b), a < b, and
/// when it was last heard from.
#[derive(Clone, Copy, Debug)]
struct PairMean {
    a: usize,
    b: usize,
    mean: f64,
    last: f64,
}

const NO_PAIR: PairMean = PairMean {
    a: usize::MAX,
    b: usize::MAX,
    mean: 0.0,
    last: f64::NEG_INFINITY,
};

/// One hypothesis's link screen: the pairs' running means, each link's
/// latest unit vector from its anchor to the tag (w), and the links
/// screened now (a bit per link).
#[derive(Clone, Copy, Debug)]
pub(super) struct LinkScreen {
    pairs: [PairMean; SCREEN_PAIRS],
    direction: [Vector3<f64>; SCREEN_LINKS],
    /// Each link's deleted residual in the fit of every link (m), and its
    /// running mean of [`SCREEN_ONSET_TIME`], as of `t_onset`.
    residual: [f64; SCREEN_LINKS],
    onset_mean: [f64; SCREEN_LINKS],
    t_onset: f64,
    screened: u32,
}

impl Default for LinkScreen {
    fn default() -> Self {
        Self {
            pairs: [NO_PAIR; SCREEN_PAIRS],
            direction: [Vector3::zeros(); SCREEN_LINKS],
            residual: [0.0; SCREEN_LINKS],
            onset_mean: [0.0; SCREEN_LINKS],
            t_onset: f64::NEG_INFINITY,
            screened: 0,
        }
    }
}

/// The weight of a new value in a running mean of time constant `tau` last
/// updated `since` ago (1 for the first value, `since` infinite).
fn running_weight(since: f64, tau: f64) -> f64 {
    if since.is_finite() {
        1.0 - (-since.max(0.0) / tau).exp()
    } else {
        1.0
    }
}

impl LinkScreen {
    /// Adds the innovation `nu` (measured − predicted, m) of a difference
    /// of links `a` and `b` at `t` (the difference is link b's distance
    /// minus link a's), with the links' unit vectors `u_a`, `u_b` from
    /// their anchors to the tag, and decides again which links are
    /// screened, with the excess `limit`, m.
    pub fn observe(
        &mut self,
        t: f64,
        (a, u_a): (usize, Vector3<f64>),
        (b, u_b): (usize, Vector3<f64>),
        nu: f64,
        settings: &ScreenSettings,
    ) {
        if !nu.is_finite() || a >= SCREEN_LINKS || b >= SCREEN_LINKS || a == b {
            return;
        }
        self.direction[a] = u_a;
        self.direction[b] = u_b;
        let nu = nu.clamp(-SCREEN_CLIP, SCREEN_CLIP);
        let (a, b, nu) = if a < b { (a, b, nu) } else { (b, a, -nu) };
        let slot = match self.pairs.iter().position(|p| p.a == a && p.b == b) {
            Some(slot) => slot,
            None => {
                let oldest = (0..SCREEN_PAIRS)
                    .min_by(|&i, &j| self.pairs[i].last.total_cmp(&self.pairs[j].last))
                    .unwrap_or(0);
                self.pairs[oldest] = PairMean { a, b, ..NO_PAIR };
                oldest
            }
        };
        let pair = &mut self.pairs[slot];
        pair.mean += running_weight(t - pair.last, SCREEN_TIME) * (nu - pair.mean);
        pair.last = t;
        let (candidates, excess) = self.decide(t, settings);
        let limit = settings.limit;
        let mut screened = 0;
        for k in (0..SCREEN_LINKS).filter(|k| candidates & (1 << k) != 0) {
            let staying = self.screened & (1 << k) != 0;
            if staying || excess[k] - self.onset_mean[k] >= 0.5 * limit {
                screened |= 1 << k;
            }
        }
        self.screened = screened;
        let weight = running_weight(t - self.t_onset, SCREEN_ONSET_TIME);
        for k in 0..SCREEN_LINKS {
            self.onset_mean[k] += weight * (self.residual[k] - self.onset_mean[k]);
        }
        self.t_onset = t;
    }

    /// The least-squares fit of the links' errors to the live pairs'
    /// means (up to a constant) and the links in it, a bit per link.
    fn link_errors(&self, t: f64) -> Option<(SVector<f64, SCREEN_LINKS>, u32)> {
        let mut normal = SMatrix::<f64, SCREEN_LINKS, SCREEN_LINKS>::zeros();
        let mut rhs = SVector::<f64, SCREEN_LINKS>::zeros();
        let mut seen = 0u32;
        for p in self.pairs.iter().filter(|p| t - p.last <= SCREEN_LIVE) {
            normal[(p.a, p.a)] += 1.0;
            normal[(p.b, p.b)] += 1.0;
            normal[(p.a, p.b)] -= 1.0;
            normal[(p.b, p.a)] -= 1.0;
            rhs[p.b] += p.mean;
            rhs[p.a] -= p.mean;
            seen |= (1 << p.a) | (1 << p.b);
        }
        let n = seen.count_ones() as usize;
        if n < SCREEN_MIN_FIT + 1 {
            return None;
        }
        // The differences fix the links up to a constant per connected
        // set of links: the constant's direction gets a unit weight (and
        // an unseen link's row its own), which leaves the fit unchanged.
        for i in 0..SCREEN_LINKS {
            let in_i = seen & (1 << i) != 0;
            for j in 0..SCREEN_LINKS {
                if in_i && seen & (1 << j) != 0 {
                    normal[(i, j)] += 1.0 / n as f64;
                }
            }
            if !in_i {
                normal[(i, i)] = 1.0;
            }
            normal[(i, i)] += 1.0e-9;
        }
        Some((normal.cholesky()?.solve(&rhs), seen))
    }

    /// The links that may be screened now, with their deleted residuals
    /// where they were dropped (and each link's deleted residual in the
    /// fit of all, kept for the onset). The parity fit of the links'
    /// errors drops
    /// the link of the largest deleted residual, in size, while it is at
    /// or beyond `limit`, at most [`SCREEN_MAX_LINKS`] of them and while
    /// more than [`SCREEN_MIN_FIT`] remain; those dropped for reading long
    /// are screened (one that reads short is left out of the fit only:
    /// no lost path does that, an anchor's survey error might).
    fn decide(&mut self, t: f64, settings: &ScreenSettings) -> (u32, [f64; SCREEN_LINKS]) {
        let mut excess = [0.0; SCREEN_LINKS];
        let Some((errors, seen)) = self.link_errors(t) else {
            return (0, excess);
        };
        let limit = settings.limit;
        // Each link's error is its own (σ_g) plus the position error's
        // share; the position error has the state's covariance as its
        // prior, so that the fit gives it only what the state could be
        // off by.
        let (weight, prior) = match settings.position_cov.try_inverse() {
            Some(information) if settings.link_sigma > 0.0 => {
                let mut prior = Matrix4::zeros();
                prior.fixed_view_mut::<3, 3>(1, 1).copy_from(&information);
                (settings.link_sigma.powi(-2), prior)
            }
            _ => (1.0, Matrix4::zeros()),
        };
        let row = |k: usize| {
            let u = self.direction[k];
            Vector4::new(1.0, u.x, u.y, u.z)
        };
        let mut dropped = 0u32;
        let mut screened = 0u32;
        while (dropped.count_ones() as usize) < SCREEN_MAX_LINKS {
            let fit = seen & !dropped;
            if (fit.count_ones() as usize) <= SCREEN_MIN_FIT {
                break;
            }
            let links = || (0..SCREEN_LINKS).filter(move |k| fit & (1 << k) != 0);
            let mut normal = prior;
            let mut rhs = Vector4::<f64>::zeros();
            for k in links() {
                let x = row(k);
                normal += x * x.transpose() * weight;
                rhs += x * (errors[k] * weight);
            }
            let Some(inverse) = normal.try_inverse() else {
                break;
            };
            let beta = inverse * rhs;
            let mut worst: Option<(usize, f64)> = None;
            for k in links() {
                let x = row(k);
                let leverage = x.dot(&(inverse * x)) * weight;
                if leverage >= 0.99 {
                    continue;
                }
                let deleted = (errors[k] - x.dot(&beta)) / (1.0 - leverage);
                if dropped == 0 {
                    self.residual[k] = deleted;
                }
                if deleted.abs() >= limit && worst.is_none_or(|(_, d)| deleted.abs() > d.abs()) {
                    worst = Some((k, deleted));
                }
            }
            let Some((k, deleted)) = worst else {
                break;
            };
            dropped |= 1 << k;
            if deleted > 0.0 {
                screened |= 1 << k;
                excess[k] = deleted;
            }
        }
        (screened, excess)
    }

    /// True when link `a` or link `b` is screened.
    pub fn screens(&self, a: usize, b: usize) -> bool {
        let bit = |link: usize| link < SCREEN_LINKS && self.screened & (1 << link) != 0;
        bit(a) || bit(b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Eight anchors placed about as the UTIL room's (w, m), and a tag near
    /// its middle.
    const ANCHORS: [[f64; 3]; 8] = [
        [-3.04, -4.04, 0.21],
        [-3.23, 3.76, 2.95],
        [3.68, 3.71, 0.17],
        [4.10, -4.27, 3.20],
        [-3.04, -4.41, 3.04],
        [3.92, -3.79, 0.20],
        [4.06, 3.85, 3.12],
        [-3.17, 3.35, 0.18],
    ];
    const TAG: [f64; 3] = [0.4, -0.3, 1.5];
    /// The Crazyflie platform's links (σ 0.16 m) and a state whose
    /// position is known to 0.3 m.
    const SETTINGS: ScreenSettings = ScreenSettings {
        limit: 0.3,
        link_sigma: 0.16,
        position_cov: Matrix3::new(0.09, 0.0, 0.0, 0.0, 0.09, 0.0, 0.0, 0.0, 0.09),
    };

    fn direction(k: usize) -> Vector3<f64> {
        (Vector3::from(TAG) - Vector3::from(ANCHORS[k])).normalize()
    }

    /// The Loco system's TDoA2 ring, (0, 1), (1, 2), …, (7, 0), one
    /// difference every 2.5 ms for `seconds` from `t`, each link reading
    /// its error plus the state's position error `dp` along its direction.
    fn ring(screen: &mut LinkScreen, t: f64, seconds: f64, errors: [f64; 8], dp: [f64; 3]) {
        let dp = Vector3::from(dp);
        let link = |k: usize| errors[k] + direction(k).dot(&dp);
        let mut k = 0;
        while (k as f64) * 0.0025 < seconds {
            let (a, b) = (k % 8, (k + 1) % 8);
            let nu = link(b) - link(a);
            screen.observe(
                t + k as f64 * 0.0025,
                (a, direction(a)),
                (b, direction(b)),
                nu,
                &SETTINGS,
            );
            k += 1;
        }
    }

    fn after(errors: [f64; 8], dp: [f64; 3]) -> LinkScreen {
        let mut screen = LinkScreen::default();
        ring(&mut screen, 0.0, 0.5, errors, dp);
        screen
    }

    #[test]
    fn a_long_link_is_screened_with_both_its_differences() {
        let mut errors = [0.0; 8];
        errors[3] = 0.6;
        let screen = after(errors, [0.0; 3]);
        assert!(screen.screens(2, 3) && screen.screens(3, 4));
        assert!(!screen.screens(4, 5) && !screen.screens(1, 2));
        assert_eq!(screen.screened, 1 << 3);
    }

    #[test]
    fn a_long_link_is_told_from_the_states_position_error() {
        let mut errors = [0.0; 8];
        errors[6] = 0.6;
        let screen = after(errors, [0.3, -0.2, 0.4]);
        assert_eq!(screen.screened, 1 << 6);
    }

    #[test]
    fn a_position_error_alone_screens_nothing() {
        for dp in [
            [0.5, 0.0, 0.0],
            [0.0, -0.6, 0.0],
            [0.0, 0.0, 0.7],
            [0.4, 0.4, -0.4],
        ] {
            assert_eq!(after([0.0; 8], dp).screened, 0, "{dp:?}");
        }
    }

    #[test]
    fn a_short_link_or_an_excess_below_the_limit_is_not_screened() {
        let mut errors = [0.0; 8];
        errors[3] = 0.2;
        errors[5] = -0.8;
        assert_eq!(after(errors, [0.0; 3]).screened, 0);
        // A constant of every link cancels in the differences.
        assert_eq!(after([0.5; 8], [0.0; 3]).screened, 0);
    }

    #[test]
    fn two_long_links_are_screened_and_no_more() {
        let mut errors = [0.0; 8];
        errors[1] = 0.9;
        errors[4] = 0.7;
        assert_eq!(after(errors, [0.0; 3]).screened, (1 << 1) | (1 << 4));
        errors[6] = 0.8;
        assert!(after(errors, [0.0; 3]).screened.count_ones() <= 2);
    }

    #[test]
    fn a_link_that_grows_long_slowly_is_not_screened() {
        // Link 5 reads 0.6 m long after growing over 4 s (a state drifting
        // from its anchor, or a slow multipath): it lags its running mean
        // by 0.15 m/s × 0.5 s, under half the limit.
        let mut screen = LinkScreen::default();
        let mut errors = [0.0; 8];
        for step in 0..40 {
            errors[5] = 0.015 * (step + 1) as f64;
            ring(&mut screen, 0.1 * step as f64, 0.1, errors, [0.0; 3]);
        }
        assert_eq!(screen.screened, 0);
        // The same excess at once is screened.
        let mut errors = [0.0; 8];
        ring(&mut screen, 4.0, 2.0, errors, [0.0; 3]);
        errors[5] = 0.6;
        ring(&mut screen, 6.0, 0.3, errors, [0.0; 3]);
        assert_eq!(screen.screened, 1 << 5);
    }

    #[test]
    fn the_screen_lifts_when_the_path_returns() {
        let mut errors = [0.0; 8];
        errors[6] = 0.8;
        let mut screen = after(errors, [0.0; 3]);
        assert!(screen.screens(6, 7));
        ring(&mut screen, 0.5, 0.3, [0.0; 8], [0.0; 3]);
        assert_eq!(screen.screened, 0);
    }

    #[test]
    fn too_few_links_screen_nothing() {
        // Only pairs (0, 1) … (3, 4) are heard from after the first 0.2 s:
        // five links, too few to tell one from a position error.
        let mut screen = LinkScreen::default();
        ring(&mut screen, 0.0, 0.2, [0.0; 8], [0.0; 3]);
        let mut k = 0;
        while k < 400 {
            let (a, b) = (k % 4, k % 4 + 1);
            let nu = if a == 2 {
                -0.9
            } else if b == 2 {
                0.9
            } else {
                0.0
            };
            screen.observe(
                0.2 + k as f64 * 0.0025,
                (a, direction(a)),
                (b, direction(b)),
                nu,
                &SETTINGS,
            );
            k += 1;
        }
        assert_eq!(screen.screened, 0);
    }
}
