//! The true motion that the synthetic sensors observe.
//!
//! A [`Trajectory`] gives the full kinematic state at any time: position,
//! velocity and acceleration of the MAV relative to the target, and the
//! MAV's attitude and body rates. Sensors are then pure functions of that
//! state, so every stream is exactly consistent with every other one.
//!
//! [`HarmonicTrajectory`] is the built-in flight: a sum of sinusoids in `w`
//! (a rounded square, a circle, or a hover), all derivatives analytic. Its
//! attitude is that of a multirotor, which can only push along its body z
//! axis: the tilt follows from the acceleration, the heading is prescribed
//! ([`multirotor_attitude`]). The body rates are the exact time derivative
//! of that attitude, so integrating the synthesized gyro reproduces it.
//! A closed-loop vehicle model can provide states by implementing the trait.

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// Shape of the horizontal path flown around the target.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PathShape {
    /// A square with rounded corners, from a sum of two sinusoids (the
    /// first and third harmonic of a circle), so every derivative is smooth:
    /// the flat sides' midpoints lie `side / 2` from the centre, the corners
    /// `1.25 · side / 2`. The MAV slows down to half its side speed in the
    /// corners, as it does when it follows the paper's square setpoints.
    RoundedSquare,
    /// A circle of diameter `side`, flown at constant speed.
    Circle,
    /// No horizontal motion: hover at the centre (yaw and vertical motion
    /// still apply).
    Hover,
}

/// The MAV's flight relative to the target, in the world frame `w`.
///
/// The flight starts with a hover at the path's starting point, then the
/// motion ramps in smoothly (the path's clock accelerates from standstill to
/// real time), so the first samples see a MAV at rest as a real take-off
/// would. Heading follows a slow sinusoid; attitude follows from the
/// acceleration ([`multirotor_attitude`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self", default, deny_unknown_fields)]
pub struct TrajectoryConfig {
    /// Horizontal path shape. Default: rounded square (the paper's Table I
    /// flights follow a 4 m × 4 m square).
    pub shape: PathShape,
    /// Centre of the path, `[x, y]` of `p_tb_w`, m. Default [0, 0]: around
    /// the target, as in the paper's near-responder flights.
    pub center: [f64; 2],
    /// Mean `p_tb_w.z`, m (the height above ground when `target_height` is
    /// 0). Default 0.9, the paper's Fig. 3 flight.
    pub altitude: f64,
    /// Path size, m: side of the square, diameter of the circle. Default 4.
    pub side: f64,
    /// Time for one lap of the path once at full speed, s. Default 20 s:
    /// 0.47–0.94 m/s along the square and a tilt of about 2.6°.
    pub lap_period: f64,
    /// Amplitude of a vertical sinusoid added to the altitude, m. Default
    /// 0.05, the height wander of a real hover, so that the vertical axis is
    /// excited.
    pub vertical_amplitude: f64,
    /// Period of that vertical sinusoid, s. Default 8.
    pub vertical_period: f64,
    /// Mean yaw (heading of body x from world x, about world z), rad.
    /// Default 0.
    pub yaw_mean: f64,
    /// Amplitude of the yaw sinusoid, rad. Default 0.3.
    pub yaw_amplitude: f64,
    /// Period of the yaw sinusoid, s. Default 30.
    pub yaw_period: f64,
    /// Initial hover at the path's starting point, s. Default 2.
    pub hover: f64,
    /// Time over which the motion ramps from standstill to full speed after
    /// the hover, s. Must be positive if `hover` is. Default 4.
    pub ramp: f64,
}

impl Default for TrajectoryConfig {
    fn default() -> Self {
        Self {
            shape: PathShape::RoundedSquare,
            center: [0.0, 0.0],
            altitude: 0.9,
            side: 4.0,
            lap_period: 20.0,
            vertical_amplitude: 0.05,
            vertical_period: 8.0,
            yaw_mean: 0.0,
            yaw_amplitude: 0.3,
            yaw_period: 30.0,
            hover: 2.0,
            ramp: 4.0,
        }
    }
}

/// Gravity in the world frame `w` (z up), m/s²: `g_w = [0, 0, −9.81]`.
pub const GRAVITY_W: Vector3<f64> = Vector3::new(0.0, 0.0, -9.81);

/// Weight of the third harmonic that turns a circle into a rounded square.
/// With `x = cos θ − c cos 3θ`, `y = sin θ + c sin 3θ` the curvature at the
/// side midpoints is `(1 + 3c)(1 − 9c)`: `c = 1/9` makes the sides exactly
/// flat there, the squarest path that is still convex.
const ROUNDED_SQUARE_THIRD_HARMONIC: f64 = 1.0 / 9.0;

/// Largest acceleration a built-in trajectory may demand, as a fraction of
/// gravity: keeps the tilt below about 45° and the thrust far from the
/// horizontal, where the attitude would be undefined.
const MAX_ACCELERATION_OVER_G: f64 = 0.7;

/// Peak of the quintic smoothstep's derivative, `max S'(u)` on `[0, 1]`.
const SMOOTHSTEP_PEAK_SLOPE: f64 = 1.875;

/// The true state of MAV and target at one instant.
///
/// The target is static for the built-in trajectory (`q_wt` identity, its
/// velocity and acceleration zero); the fields exist so that a moving
/// target changes what the sensors see without changing their code.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrueState {
    /// Position of the MAV body origin relative to the target frame origin,
    /// in `w`, m (the paper's q^E_QM).
    pub p_tb_w: Vector3<f64>,
    /// Time derivative of `p_tb_w`, in `w`, m/s (v^E_QM).
    pub v_tb_w: Vector3<f64>,
    /// Time derivative of `v_tb_w`, in `w`, m/s².
    pub a_tb_w: Vector3<f64>,
    /// MAV attitude, rotation taking `b` vectors to `w` (`R_wb`). Hamilton
    /// convention (written w-first wherever it is logged).
    pub q_wb: UnitQuaternion<f64>,
    /// Angular velocity of `b` relative to `w`, in `b`, rad/s: what an ideal
    /// gyroscope reads (Earth rotation neglected).
    pub omega_b: Vector3<f64>,
    /// Target attitude, rotation taking `t` vectors to `w` (`R_wt`).
    pub q_wt: UnitQuaternion<f64>,
    /// Target velocity relative to the ground, in `w`, m/s.
    pub v_wt_w: Vector3<f64>,
    /// Target acceleration relative to the ground, in `w`, m/s².
    pub a_wt_w: Vector3<f64>,
}

impl TrueState {
    /// The MAV's velocity over the ground, in `w`, m/s: what optical flow
    /// sees (equal to `v_tb_w` for a static target).
    pub fn v_wb_w(&self) -> Vector3<f64> {
        self.v_tb_w + self.v_wt_w
    }

    /// The MAV's inertial acceleration, in `w`, m/s²: what the accelerometer
    /// sees, with gravity (equal to `a_tb_w` for a static target).
    pub fn a_wb_w(&self) -> Vector3<f64> {
        self.a_tb_w + self.a_wt_w
    }
}

/// Anything that can say where the MAV and the target are at time `t`.
pub trait Trajectory {
    /// The true state at time `t`, s (the log's clock, starting at 0).
    fn state(&self, t: f64) -> TrueState;
}

/// One sinusoidal term of a path: `cos_w · cos(ω τ) + sin_w · sin(ω τ)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Harmonic {
    /// Angular frequency ω, rad/s of path time τ.
    pub angular_frequency: f64,
    /// Amplitude of the cosine part, in `w`, m.
    pub cos_w: Vector3<f64>,
    /// Amplitude of the sine part, in `w`, m.
    pub sin_w: Vector3<f64>,
}

impl Harmonic {
    /// The term and its first three derivatives with respect to τ:
    /// `[value (m), d/dτ (m/s), d²/dτ² (m/s²), d³/dτ³ (m/s³)]`.
    fn derivatives(&self, tau: f64) -> [Vector3<f64>; 4] {
        let omega = self.angular_frequency;
        let (sin, cos) = (omega * tau).sin_cos();
        let (c, s) = (self.cos_w, self.sin_w);
        [
            c * cos + s * sin,
            (s * cos - c * sin) * omega,
            -(c * cos + s * sin) * omega.powi(2),
            (c * sin - s * cos) * omega.powi(3),
        ]
    }

    /// Upper bound of `|d^k/dτ^k|` of the term, in m/s^k.
    fn derivative_bound(&self, order: i32) -> f64 {
        (self.cos_w.norm() + self.sin_w.norm()) * self.angular_frequency.abs().powi(order)
    }
}

/// Heading as a slow sinusoid of path time: `ψ(τ) = mean + amplitude ·
/// sin(ω τ)`, ψ the ZYX (yaw–pitch–roll) yaw of `q_wb`, rad.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct YawProfile {
    /// Mean yaw, rad.
    pub mean: f64,
    /// Amplitude, rad.
    pub amplitude: f64,
    /// Angular frequency ω, rad/s of path time τ.
    pub angular_frequency: f64,
}

impl YawProfile {
    /// `[ψ (rad), dψ/dτ (rad/s)]`.
    fn derivatives(&self, tau: f64) -> [f64; 2] {
        let (sin, cos) = (self.angular_frequency * tau).sin_cos();
        [
            self.mean + self.amplitude * sin,
            self.amplitude * self.angular_frequency * cos,
        ]
    }
}

/// How the flight starts: a hover, then a smooth ramp of the path's clock.
///
/// The path is evaluated at path time τ(t): τ = 0 during the hover; over the
/// ramp dτ/dt rises from 0 to 1 along the quintic smoothstep
/// `S(u) = 10u³ − 15u⁴ + 6u⁵`, `u = (t − hover)/ramp`; after it τ advances
/// with t. Velocity, acceleration and jerk stay continuous, so the attitude
/// and body rates do too.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StartRamp {
    /// Duration of the initial hover, s.
    pub hover: f64,
    /// Duration of the ramp to full speed, s. With 0 the path runs at full
    /// speed from `t = hover` on; only meaningful without a hover.
    pub ramp: f64,
}

impl StartRamp {
    /// `[τ (s), dτ/dt (1), d²τ/dt² (1/s), d³τ/dt³ (1/s²)]` at time `t`, s.
    fn path_time(&self, t: f64) -> [f64; 4] {
        let since_hover = t - self.hover;
        if self.ramp <= 0.0 {
            // No ramp: the path runs on real time from the start (a hover
            // without a ramp is refused by validation: its velocity jumps).
            return [since_hover, 1.0, 0.0, 0.0];
        }
        if since_hover <= 0.0 {
            return [0.0; 4];
        }
        if since_hover >= self.ramp {
            // The ramp covers half its duration in path time: ∫₀¹ S = 1/2.
            return [0.5 * self.ramp + since_hover - self.ramp, 1.0, 0.0, 0.0];
        }
        let u = since_hover / self.ramp;
        let integral = u.powi(4) * (2.5 - 3.0 * u + u * u);
        let slope = u.powi(3) * (10.0 - 15.0 * u + 6.0 * u * u);
        let slope_rate = 30.0 * u * u * (1.0 - u).powi(2);
        let slope_acceleration = 60.0 * u * (1.0 - 3.0 * u + 2.0 * u * u);
        [
            self.ramp * integral,
            slope,
            slope_rate / self.ramp,
            slope_acceleration / self.ramp.powi(2),
        ]
    }

    /// Upper bound of `|d²τ/dt²|`, 1/s.
    fn max_path_time_acceleration(&self) -> f64 {
        if self.ramp > 0.0 {
            SMOOTHSTEP_PEAK_SLOPE / self.ramp
        } else {
            0.0
        }
    }
}

/// A smooth flight around a static target: `p_tb_w(t) = center_w +
/// Σ harmonics(τ(t))`, heading from a [`YawProfile`], attitude from
/// [`multirotor_attitude`]. Target frame = `w`.
#[derive(Clone, Debug, PartialEq)]
pub struct HarmonicTrajectory {
    /// Constant part of `p_tb_w`, in `w`, m.
    pub center_w: Vector3<f64>,
    /// Sinusoidal terms of `p_tb_w`, in `w`.
    pub harmonics: Vec<Harmonic>,
    /// Heading profile.
    pub yaw: YawProfile,
    /// Hover and ramp at the start.
    pub start: StartRamp,
}

impl HarmonicTrajectory {
    /// A motionless hover at `p_tb_w` (m, in `w`) with heading `yaw`, rad.
    pub fn hover(p_tb_w: Vector3<f64>, yaw: f64) -> Self {
        Self {
            center_w: p_tb_w,
            harmonics: Vec::new(),
            yaw: YawProfile {
                mean: yaw,
                amplitude: 0.0,
                angular_frequency: 0.0,
            },
            start: StartRamp {
                hover: 0.0,
                ramp: 0.0,
            },
        }
    }

    /// The flight a [`TrajectoryConfig`] describes. The path starts at the
    /// middle of its +x side (`center + [side/2, 0]`) and runs
    /// counter-clockwise seen from above.
    pub fn from_config(config: &TrajectoryConfig) -> Self {
        let lap_frequency = TAU / config.lap_period;
        let half_side = 0.5 * config.side;
        let planar = |amplitude: f64, harmonic: f64, y_sign: f64| Harmonic {
            angular_frequency: harmonic * lap_frequency,
            cos_w: Vector3::new(amplitude, 0.0, 0.0),
            sin_w: Vector3::new(0.0, y_sign * amplitude, 0.0),
        };
        let mut harmonics = match config.shape {
            PathShape::Hover => Vec::new(),
            PathShape::Circle => vec![planar(half_side, 1.0, 1.0)],
            PathShape::RoundedSquare => {
                let c = ROUNDED_SQUARE_THIRD_HARMONIC;
                // Scaled so that the flat sides' midpoints are at ±side/2.
                let radius = half_side / (1.0 - c);
                vec![planar(radius, 1.0, 1.0), planar(-c * radius, 3.0, -1.0)]
            }
        };
        if config.vertical_amplitude > 0.0 {
            harmonics.push(Harmonic {
                angular_frequency: TAU / config.vertical_period,
                cos_w: Vector3::zeros(),
                sin_w: Vector3::new(0.0, 0.0, config.vertical_amplitude),
            });
        }
        Self {
            center_w: Vector3::new(config.center[0], config.center[1], config.altitude),
            harmonics,
            yaw: YawProfile {
                mean: config.yaw_mean,
                amplitude: config.yaw_amplitude,
                angular_frequency: TAU / config.yaw_period,
            },
            start: StartRamp {
                hover: config.hover,
                ramp: config.ramp,
            },
        }
    }

    /// Upper bound of `|a_tb_w|` over the whole flight, m/s²:
    /// `|a| ≤ |P''| (dτ/dt)² + |P'| |d²τ/dt²|` with `dτ/dt ≤ 1`.
    pub fn acceleration_bound(&self) -> f64 {
        let path_time_acceleration = self.start.max_path_time_acceleration();
        self.harmonics
            .iter()
            .map(|h| h.derivative_bound(2) + h.derivative_bound(1) * path_time_acceleration)
            .sum()
    }

    /// Whether the flight stays within what a multirotor can fly without
    /// its thrust approaching the horizontal (|a| ≤ 0.7 g throughout).
    pub fn is_flyable(&self) -> bool {
        self.acceleration_bound() <= MAX_ACCELERATION_OVER_G * GRAVITY_W.norm()
    }

    /// Path position and its first three derivatives with respect to τ.
    fn path(&self, tau: f64) -> [Vector3<f64>; 4] {
        let mut derivatives = [
            self.center_w,
            Vector3::zeros(),
            Vector3::zeros(),
            Vector3::zeros(),
        ];
        for harmonic in &self.harmonics {
            for (total, term) in derivatives.iter_mut().zip(harmonic.derivatives(tau)) {
                *total += term;
            }
        }
        derivatives
    }
}

impl Trajectory for HarmonicTrajectory {
    fn state(&self, t: f64) -> TrueState {
        let [tau, tau_1, tau_2, tau_3] = self.start.path_time(t);
        let [p, p_1, p_2, p_3] = self.path(tau);
        // Chain rule through τ(t) (Faà di Bruno up to the third order).
        let v_tb_w = p_1 * tau_1;
        let a_tb_w = p_2 * tau_1.powi(2) + p_1 * tau_2;
        let j_tb_w = p_3 * tau_1.powi(3) + p_2 * (3.0 * tau_1 * tau_2) + p_1 * tau_3;
        let [yaw, yaw_1] = self.yaw.derivatives(tau);
        let (q_wb, omega_b) = multirotor_attitude(&a_tb_w, &j_tb_w, yaw, yaw_1 * tau_1);
        TrueState {
            p_tb_w: p,
            v_tb_w,
            a_tb_w,
            q_wb,
            omega_b,
            q_wt: UnitQuaternion::identity(),
            v_wt_w: Vector3::zeros(),
            a_wt_w: Vector3::zeros(),
        }
    }
}

/// Attitude and body rates of a multirotor flying acceleration `a_wb_w`
/// (m/s², in `w`, its time derivative `j_wb_w` in m/s³) with heading `yaw`
/// (rad) changing at `yaw_rate` (rad/s).
///
/// The rotors push along body z, so body z is the specific-force direction
/// `z_b = (a − g_w)/‖a − g_w‖`; the attitude is the ZYX rotation
/// `R_wb = Rz(yaw) Ry(pitch) Rx(roll)` whose z column is `z_b`. In the
/// yaw-aligned frame `z' = Rz(yaw)ᵀ z_b = [sin θ cos φ, −sin φ, cos θ cos φ]`,
/// so `θ = atan2(z'x, z'z)`, `φ = asin(−z'y)`. Differentiating
/// (`ż_b = (j − z_b (z_b·j))/‖a − g_w‖`, `ż' = Rzᵀ ż_b − ψ̇ e_z × z'`) gives
/// the Euler rates, and the ZYX kinematics give the body rates
/// `ω_b = [φ̇ − ψ̇ sin θ, θ̇ cos φ + ψ̇ sin φ cos θ, ψ̇ cos φ cos θ − θ̇ sin φ]`.
///
/// Returns `(q_wb, ω_b)`, `ω_b` in rad/s in `b`. Singular when the specific
/// force vanishes (free fall) or lies in the horizontal plane (roll ±90°);
/// [`HarmonicTrajectory::is_flyable`] keeps the built-in flight far from both.
pub fn multirotor_attitude(
    a_wb_w: &Vector3<f64>,
    j_wb_w: &Vector3<f64>,
    yaw: f64,
    yaw_rate: f64,
) -> (UnitQuaternion<f64>, Vector3<f64>) {
    let specific_force_w = a_wb_w - GRAVITY_W;
    let thrust_per_mass = specific_force_w.norm();
    let z_b_w = specific_force_w / thrust_per_mass;
    let z_b_rate_w = (j_wb_w - z_b_w * z_b_w.dot(j_wb_w)) / thrust_per_mass;

    let (sin_yaw, cos_yaw) = yaw.sin_cos();
    let unyaw = |v: &Vector3<f64>| {
        Vector3::new(
            cos_yaw * v.x + sin_yaw * v.y,
            -sin_yaw * v.x + cos_yaw * v.y,
            v.z,
        )
    };
    let z_yawed = unyaw(&z_b_w);
    let z_yawed_rate = unyaw(&z_b_rate_w) + Vector3::new(z_yawed.y, -z_yawed.x, 0.0) * yaw_rate;

    let cos_roll = z_yawed.x.hypot(z_yawed.z);
    let pitch = z_yawed.x.atan2(z_yawed.z);
    let roll = (-z_yawed.y).atan2(cos_roll);
    let pitch_rate = (z_yawed.z * z_yawed_rate.x - z_yawed.x * z_yawed_rate.z) / cos_roll.powi(2);
    let roll_rate = -z_yawed_rate.y / cos_roll;

    let (sin_roll, _) = roll.sin_cos();
    let (sin_pitch, cos_pitch) = pitch.sin_cos();
    let omega_b = Vector3::new(
        roll_rate - yaw_rate * sin_pitch,
        pitch_rate * cos_roll + yaw_rate * sin_roll * cos_pitch,
        yaw_rate * cos_roll * cos_pitch - pitch_rate * sin_roll,
    );
    (UnitQuaternion::from_euler_angles(roll, pitch, yaw), omega_b)
}

// A list where one of these belongs would be read field by field, in order.
relnav::mapping_only!(TrajectoryConfig);

#[cfg(test)]
mod tests {
    use super::*;

    /// Central-difference step for the derivative checks, s.
    const STEP: f64 = 1e-4;

    #[test]
    fn path_time_derivatives_match_finite_differences_through_the_ramp() {
        let start = StartRamp {
            hover: 1.0,
            ramp: 2.0,
        };
        for t in [0.5, 1.0 + 1e-3, 1.3, 2.0, 2.7, 3.0 - 1e-3, 4.0] {
            let [_, d1, d2, d3] = start.path_time(t);
            let ahead = start.path_time(t + STEP);
            let behind = start.path_time(t - STEP);
            assert!(
                ((ahead[0] - behind[0]) / (2.0 * STEP) - d1).abs() < 1e-6,
                "t={t}"
            );
            assert!(
                ((ahead[1] - behind[1]) / (2.0 * STEP) - d2).abs() < 1e-6,
                "t={t}"
            );
            assert!(
                ((ahead[2] - behind[2]) / (2.0 * STEP) - d3).abs() < 1e-5,
                "t={t}"
            );
        }
        // Continuity at both ends of the ramp.
        let after = start.path_time(3.0 + 1e-9);
        assert!((after[0] - 1.0).abs() < 1e-8 && (after[1] - 1.0).abs() < 1e-8);
    }

    #[test]
    fn rounded_square_sides_are_at_half_the_side() {
        let config = TrajectoryConfig {
            vertical_amplitude: 0.0,
            ..TrajectoryConfig::default()
        };
        let trajectory = HarmonicTrajectory::from_config(&config);
        let quarter = 0.25 * config.lap_period;
        let tau_at_side = |k: f64| k * quarter;
        for (k, expected) in [(0.0, [2.0, 0.0]), (1.0, [0.0, 2.0]), (2.0, [-2.0, 0.0])] {
            let [p, ..] = trajectory.path(tau_at_side(k));
            assert!((p.x - expected[0]).abs() < 1e-12 && (p.y - expected[1]).abs() < 1e-12);
        }
    }
}
