//! Target motion: where the target (the ground vehicle carrying the
//! responders) is, how fast it goes and where it points.
//!
//! The paper's experiments have three kinds of target: static (the
//! responders on tripods: the target frame is `w`), translating at up to
//! 0.4 m/s with little change of heading (Table III, rows 1–3), and
//! translating while turning (row 4). A translating target follows a sum of
//! sinusoids in `w` on a flat floor, plus, when [`TargetMotion::random_accel`]
//! is set, a white horizontal acceleration drawn per flight
//! ([`TargetMotion::realize`]): the scenarios of Table III drive their
//! targets that way, a motion the MAV cannot know. The heading is a sinusoid
//! about `w`'s z. Path and heading start from rest and ramp in over
//! [`TargetMotion::ramp`] seconds along a quintic smoothstep of the path's
//! clock, so velocity and acceleration stay continuous; the random part
//! starts after the wait.

use std::f64::consts::TAU;

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Where the target is at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TargetState {
    /// Position of the target frame origin in `w`, m.
    pub p_wt_w: Vector3<f64>,
    /// Its velocity in `w`, m/s.
    pub v_wt_w: Vector3<f64>,
    /// Its acceleration in `w`, m/s².
    pub a_wt_w: Vector3<f64>,
    /// Attitude, rotation taking `t` vectors to `w` (`R_wt`), Hamilton.
    pub q_wt: UnitQuaternion<f64>,
    /// Rate of turn about `w`'s z, rad/s.
    pub yaw_rate: f64,
}

/// One sinusoidal term of the target's path: `amplitude_w · (1 − cos(2π τ /
/// period + phase) ... )`, written as `cos_w (cos(ωτ + φ) − cos φ) + sin_w
/// (sin(ωτ + φ) − sin φ)` so that it is zero at τ = 0.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self", deny_unknown_fields)]
pub struct PathTerm {
    /// Period of the term, s of path time.
    pub period: f64,
    /// Phase φ, rad.
    #[serde(default)]
    pub phase: f64,
    /// Amplitude of the cosine part, `[x, y]` in `w`, m.
    pub cos_w: [f64; 2],
    /// Amplitude of the sine part, `[x, y]` in `w`, m.
    pub sin_w: [f64; 2],
}

impl PathTerm {
    /// `[value, d/dτ, d²/dτ²]`, m, m/s, m/s², in `w` (z = 0).
    fn derivatives(&self, tau: f64) -> [Vector3<f64>; 3] {
        let omega = TAU / self.period;
        let (sin, cos) = (omega * tau + self.phase).sin_cos();
        let (sin0, cos0) = self.phase.sin_cos();
        let c = Vector3::new(self.cos_w[0], self.cos_w[1], 0.0);
        let s = Vector3::new(self.sin_w[0], self.sin_w[1], 0.0);
        [
            c * (cos - cos0) + s * (sin - sin0),
            (s * cos - c * sin) * omega,
            -(c * cos + s * sin) * omega * omega,
        ]
    }

    /// Upper bound of the term's speed, m/s.
    fn speed_bound(&self) -> f64 {
        let norm = |v: [f64; 2]| v[0].hypot(v[1]);
        (norm(self.cos_w) + norm(self.sin_w)) * TAU / self.period
    }
}

/// How the target moves. `Default` is a static target at the world origin
/// with its frame equal to `w`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self", default, deny_unknown_fields)]
pub struct TargetMotion {
    /// Position of the target at the start, `[x, y]` in `w`, m (on the floor).
    pub start_w: [f64; 2],
    /// Heading at the start (yaw of `t` from `w`), rad.
    pub yaw_start: f64,
    /// Sinusoidal terms of the path (none: static).
    pub path: Vec<PathTerm>,
    /// Amplitude of the heading sinusoid, rad (0: fixed heading).
    pub yaw_amplitude: f64,
    /// Period of the heading sinusoid, s of path time.
    pub yaw_period: f64,
    /// Time the target waits before moving, s.
    pub wait: f64,
    /// Time over which it ramps from rest to full speed, s (> 0).
    pub ramp: f64,
    /// Density of a white acceleration added after the wait along `w`'s x
    /// and y, each axis independent, m/s²/√Hz (0: none; z never moves): a
    /// driven vehicle whose motion nobody on the MAV knows, the paper's
    /// process-noise model of the target (its (2)–(4)). Drawn per flight
    /// seed by [`TargetMotion::realize`].
    pub random_accel: f64,
}

impl Default for TargetMotion {
    fn default() -> Self {
        Self {
            start_w: [0.0, 0.0],
            yaw_start: 0.0,
            path: Vec::new(),
            yaw_amplitude: 0.0,
            yaw_period: 60.0,
            wait: 0.0,
            ramp: 5.0,
            random_accel: 0.0,
        }
    }
}

/// The quintic smoothstep ramp of path time: `[τ, dτ/dt, d²τ/dt²]` at time
/// `since` (s) after the wait, over a ramp of `ramp` s.
fn path_time(since: f64, ramp: f64) -> [f64; 3] {
    if since <= 0.0 {
        return [0.0; 3];
    }
    if since >= ramp {
        return [0.5 * ramp + since - ramp, 1.0, 0.0];
    }
    let u = since / ramp;
    [
        ramp * u.powi(4) * (2.5 - 3.0 * u + u * u),
        u.powi(3) * (10.0 - 15.0 * u + 6.0 * u * u),
        30.0 * u * u * (1.0 - u).powi(2) / ramp,
    ]
}

impl TargetMotion {
    /// A target that never moves, its frame `w`.
    pub fn stationary() -> Self {
        Self::default()
    }

    /// True when the target never moves nor turns.
    pub fn is_static(&self) -> bool {
        self.path.is_empty() && self.yaw_amplitude == 0.0 && self.random_accel == 0.0
    }

    /// One realisation over `[0, duration]` s: the path, plus the random
    /// acceleration drawn from `seed` as a constant per
    /// [`RANDOM_ACCEL_STEP`] (variance `q²/Δ`, white of density `q` below
    /// 1/(2Δ)), integrated exactly.
    pub fn realize(&self, duration: f64, seed: u64) -> RealizedTarget {
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        let mut knots = Vec::new();
        if self.random_accel > 0.0 {
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed ^ 0x7A26_E7A6_C0DE_0001);
            let sigma = self.random_accel / RANDOM_ACCEL_STEP.sqrt();
            let steps = ((duration - self.wait).max(0.0) / RANDOM_ACCEL_STEP).ceil() as usize + 1;
            let (mut p, mut v) = (Vector3::zeros(), Vector3::zeros());
            for _ in 0..steps {
                let ax: f64 = StandardNormal.sample(&mut rng);
                let ay: f64 = StandardNormal.sample(&mut rng);
                let a = Vector3::new(ax, ay, 0.0) * sigma;
                knots.push(Knot { p, v, a });
                let h = RANDOM_ACCEL_STEP;
                p += v * h + a * (0.5 * h * h);
                v += a * h;
            }
        }
        RealizedTarget {
            motion: self.clone(),
            knots,
        }
    }

    /// Upper bound of the target's speed over the ground, m/s.
    pub fn speed_bound(&self) -> f64 {
        self.path.iter().map(PathTerm::speed_bound).sum()
    }

    /// Upper bound of the target's acceleration at full speed, m/s²
    /// (the ramp adds at most `1.875 · speed_bound / ramp`).
    pub fn acceleration_bound(&self) -> f64 {
        self.path
            .iter()
            .map(|term| term.speed_bound() * TAU / term.period)
            .sum()
    }

    /// The target's state at time `t`, s.
    pub fn state(&self, t: f64) -> TargetState {
        let [tau, tau_1, tau_2] = path_time(t - self.wait, self.ramp.max(1e-9));
        let mut p = Vector3::new(self.start_w[0], self.start_w[1], 0.0);
        let (mut v, mut a) = (Vector3::zeros(), Vector3::zeros());
        for term in &self.path {
            let [value, rate, acceleration] = term.derivatives(tau);
            p += value;
            v += rate * tau_1;
            a += acceleration * tau_1 * tau_1 + rate * tau_2;
        }
        let (yaw, yaw_rate) = if self.yaw_amplitude != 0.0 {
            let omega = TAU / self.yaw_period;
            let (sin, cos) = (omega * tau).sin_cos();
            (
                self.yaw_start + self.yaw_amplitude * sin,
                self.yaw_amplitude * omega * cos * tau_1,
            )
        } else {
            (self.yaw_start, 0.0)
        };
        TargetState {
            p_wt_w: p,
            v_wt_w: v,
            a_wt_w: a,
            q_wt: UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
            yaw_rate,
        }
    }
}

/// Step of the realised random acceleration, s.
pub const RANDOM_ACCEL_STEP: f64 = 0.01;

#[derive(Clone, Copy, Debug)]
struct Knot {
    p: Vector3<f64>,
    v: Vector3<f64>,
    a: Vector3<f64>,
}

/// A [`TargetMotion`] with its random acceleration drawn: what one flight's
/// target does.
#[derive(Clone, Debug)]
pub struct RealizedTarget {
    motion: TargetMotion,
    knots: Vec<Knot>,
}

impl RealizedTarget {
    /// The target's state at time `t`, s.
    pub fn state(&self, t: f64) -> TargetState {
        let mut state = self.motion.state(t);
        let since = t - self.motion.wait;
        if self.knots.is_empty() || since <= 0.0 {
            return state;
        }
        let k = ((since / RANDOM_ACCEL_STEP) as usize).min(self.knots.len() - 1);
        let knot = &self.knots[k];
        let h = since - k as f64 * RANDOM_ACCEL_STEP;
        state.p_wt_w += knot.p + knot.v * h + knot.a * (0.5 * h * h);
        state.v_wt_w += knot.v + knot.a * h;
        state.a_wt_w += knot.a;
        state
    }
}

// A list where one of these belongs would be read field by field, in order.
relnav::mapping_only!(PathTerm, TargetMotion);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_driven_target_has_the_velocity_spread_of_its_white_acceleration() {
        // v(T) of white acceleration of density q is N(0, q² T) per axis;
        // over 400 seeds the sample variance is within 15% of it, the path
        // is continuous and the same seed draws the same path.
        let (q, t_end) = (0.03, 40.0);
        let motion = TargetMotion {
            random_accel: q,
            wait: 5.0,
            ..TargetMotion::default()
        };
        let mut sum_sq = 0.0;
        for seed in 0..400 {
            let target = motion.realize(t_end + 1.0, seed);
            let v = target.state(t_end).v_wt_w;
            assert_eq!(v.z, 0.0);
            sum_sq += v.x * v.x + v.y * v.y;
            assert_eq!(target.state(3.0).p_wt_w, Vector3::zeros(), "still waiting");
            let (a, b) = (target.state(20.0 - 1e-9), target.state(20.0 + 1e-9));
            assert!((a.p_wt_w - b.p_wt_w).norm() < 1e-9 && (a.v_wt_w - b.v_wt_w).norm() < 1e-6);
        }
        let variance = sum_sq / 800.0;
        let expected = q * q * (t_end - 5.0);
        assert!(
            (variance / expected - 1.0).abs() < 0.15,
            "{variance} vs {expected}"
        );
        let (one, again) = (motion.realize(50.0, 7), motion.realize(50.0, 7));
        assert_eq!(one.state(33.3), again.state(33.3));
        assert_ne!(one.state(33.3), motion.realize(50.0, 8).state(33.3));
    }

    #[test]
    fn velocity_and_acceleration_are_the_derivatives_of_the_path() {
        let motion = TargetMotion {
            path: vec![PathTerm {
                period: 30.0,
                phase: 0.3,
                cos_w: [1.0, 0.5],
                sin_w: [0.2, -1.0],
            }],
            yaw_amplitude: 0.5,
            wait: 1.0,
            ramp: 4.0,
            ..TargetMotion::default()
        };
        let h = 1e-4;
        for t in [0.5, 1.5, 3.0, 4.9, 7.0, 20.0] {
            let (ahead, here, behind) = (motion.state(t + h), motion.state(t), motion.state(t - h));
            let v = (ahead.p_wt_w - behind.p_wt_w) / (2.0 * h);
            let a = (ahead.v_wt_w - behind.v_wt_w) / (2.0 * h);
            assert!((v - here.v_wt_w).norm() < 1e-6, "t={t}");
            assert!((a - here.a_wt_w).norm() < 1e-5, "t={t}");
            let turn = (behind.q_wt.inverse() * ahead.q_wt).scaled_axis().z / (2.0 * h);
            assert!((turn - here.yaw_rate).abs() < 1e-6, "t={t}");
        }
        assert_eq!(motion.state(0.0).p_wt_w, Vector3::zeros());
    }
}
