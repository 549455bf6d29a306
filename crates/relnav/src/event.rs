//! Time-stamped sensor events, the engine's only input.

use nalgebra::Vector3;
#[cfg(not(feature = "std"))]
use num_traits::Float;

/// The sensor streams of the log format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Sensor {
    /// Target orientation message received over UWB (`target.csv`).
    Target,
    /// IMU sample (`imu.csv`).
    Imu,
    /// External attitude (`attitude.csv`).
    Attitude,
    /// UWB range (`uwb.csv`).
    Uwb,
    /// Optical flow (`flow.csv`).
    Flow,
    /// Laser rangefinder (`rangefinder.csv`).
    Rangefinder,
    /// Barometer (`baro.csv`).
    Baro,
    /// Magnetometer (`mag.csv`).
    Mag,
    /// UWB time difference of arrival (`tdoa.csv`).
    Tdoa,
}

impl Sensor {
    /// Number of sensor kinds.
    pub const COUNT: usize = 9;
    /// Every sensor, in the order events with equal timestamps are fused:
    /// target messages and IMU first, so measurements at the same instant see
    /// the newest target attitude and a state propagated with the newest rates.
    pub const ALL: [Sensor; Sensor::COUNT] = [
        Sensor::Target,
        Sensor::Imu,
        Sensor::Attitude,
        Sensor::Uwb,
        Sensor::Flow,
        Sensor::Rangefinder,
        Sensor::Baro,
        Sensor::Mag,
        Sensor::Tdoa,
    ];

    /// The stream's name in the log format (file name without `.csv`).
    pub fn name(self) -> &'static str {
        match self {
            Sensor::Target => "target",
            Sensor::Imu => "imu",
            Sensor::Attitude => "attitude",
            Sensor::Uwb => "uwb",
            Sensor::Flow => "flow",
            Sensor::Rangefinder => "rangefinder",
            Sensor::Baro => "baro",
            Sensor::Mag => "mag",
            Sensor::Tdoa => "tdoa",
        }
    }

    /// The sensor of a stream name, or `None`.
    pub fn from_name(name: &str) -> Option<Sensor> {
        Sensor::ALL.into_iter().find(|s| s.name() == name)
    }

    /// The stream's columns in the log format, time first.
    pub fn columns(self) -> &'static [&'static str] {
        match self {
            Sensor::Target | Sensor::Attitude => &["t", "qw", "qx", "qy", "qz"],
            Sensor::Imu => &["t", "gyro_x", "gyro_y", "gyro_z", "acc_x", "acc_y", "acc_z"],
            Sensor::Uwb => &["t", "requester", "responder", "range"],
            Sensor::Flow => &["t", "flow_x", "flow_y", "quality"],
            Sensor::Rangefinder => &["t", "range"],
            Sensor::Baro => &["t", "altitude"],
            Sensor::Mag => &["t", "mag_x", "mag_y", "mag_z"],
            Sensor::Tdoa => &["t", "requester", "responder_a", "responder_b", "diff"],
        }
    }

    /// Position in [`Sensor::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }
}

/// One measurement, in the units and frames of the log format.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Measurement {
    /// Range between requester antenna `requester` (index into
    /// `requesters_b`) and responder antenna `responder` (index into
    /// `responders_t`), m.
    Uwb {
        /// Requester (MAV antenna) index.
        requester: usize,
        /// Responder (target antenna) index.
        responder: usize,
        /// Measured range, m.
        range: f64,
    },
    /// Gyro rate (rad/s) and specific force (m/s²), body frame.
    Imu {
        /// Angular rate, rad/s, b.
        gyro_b: Vector3<f64>,
        /// Specific force `R_wbᵀ (a_w − g_w)`, m/s², b.
        accel_b: Vector3<f64>,
    },
    /// De-rotated optical flow: body velocity over ground / height, 1/s.
    Flow {
        /// Flow along body x and y, 1/s.
        flow_b: [f64; 2],
        /// The flow sensor's quality value.
        quality: f64,
    },
    /// Laser range along body −z, m.
    Rangefinder {
        /// Range, m.
        range: f64,
    },
    /// Barometric altitude with an unknown offset, m.
    Baro {
        /// Altitude, m.
        altitude: f64,
    },
    /// Magnetic field in the body frame, any unit.
    Mag {
        /// Field, b.
        mag_b: Vector3<f64>,
    },
    /// Attitude `q_wb` from an external AHRS, w-first.
    Attitude {
        /// Quaternion, w-first.
        q_wb: [f64; 4],
    },
    /// The target's attitude `q_wt` as received over UWB, w-first.
    Target {
        /// Quaternion, w-first.
        q_wt: [f64; 4],
    },
    /// Time difference of arrival at requester antenna `requester` of the
    /// messages of responders `responder_a` and `responder_b`, as a
    /// distance: `‖p_a − r_b‖ − ‖p_a − r_a‖`, m.
    Tdoa {
        /// Requester (MAV antenna) index.
        requester: usize,
        /// First responder index.
        responder_a: usize,
        /// Second responder index.
        responder_b: usize,
        /// Distance difference, m.
        diff: f64,
    },
}

impl Measurement {
    /// The sensor this measurement comes from.
    pub fn sensor(&self) -> Sensor {
        match self {
            Measurement::Uwb { .. } => Sensor::Uwb,
            Measurement::Imu { .. } => Sensor::Imu,
            Measurement::Flow { .. } => Sensor::Flow,
            Measurement::Rangefinder { .. } => Sensor::Rangefinder,
            Measurement::Baro { .. } => Sensor::Baro,
            Measurement::Mag { .. } => Sensor::Mag,
            Measurement::Attitude { .. } => Sensor::Attitude,
            Measurement::Target { .. } => Sensor::Target,
            Measurement::Tdoa { .. } => Sensor::Tdoa,
        }
    }
}

/// A measurement with its timestamp (s, the log's clock).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Event {
    /// Time of validity, s.
    pub t: f64,
    /// What was measured.
    pub measurement: Measurement,
}

/// Turns a non-negative integral value into an index; anything else becomes
/// an index no rig has, so the engine rejects and counts the sample.
fn antenna_index(value: f64) -> usize {
    if value >= 0.0 && value.fract() == 0.0 && value < u32::MAX as f64 {
        value as usize
    } else {
        usize::MAX
    }
}

impl Event {
    /// The event of one row of a stream in the log format (columns as
    /// [`Sensor::columns`]), or `None` when the row has the wrong length.
    /// Values are not checked here: the engine rejects and counts bad ones.
    pub fn from_row(sensor: Sensor, row: &[f64]) -> Option<Event> {
        if row.len() != sensor.columns().len() {
            return None;
        }
        let v3 = |k: usize| Vector3::new(row[k], row[k + 1], row[k + 2]);
        let measurement = match sensor {
            Sensor::Uwb => Measurement::Uwb {
                requester: antenna_index(row[1]),
                responder: antenna_index(row[2]),
                range: row[3],
            },
            Sensor::Imu => Measurement::Imu {
                gyro_b: v3(1),
                accel_b: v3(4),
            },
            Sensor::Flow => Measurement::Flow {
                flow_b: [row[1], row[2]],
                quality: row[3],
            },
            Sensor::Rangefinder => Measurement::Rangefinder { range: row[1] },
            Sensor::Baro => Measurement::Baro { altitude: row[1] },
            Sensor::Mag => Measurement::Mag { mag_b: v3(1) },
            Sensor::Attitude => Measurement::Attitude {
                q_wb: [row[1], row[2], row[3], row[4]],
            },
            Sensor::Target => Measurement::Target {
                q_wt: [row[1], row[2], row[3], row[4]],
            },
            Sensor::Tdoa => Measurement::Tdoa {
                requester: antenna_index(row[1]),
                responder_a: antenna_index(row[2]),
                responder_b: antenna_index(row[3]),
                diff: row[4],
            },
        };
        Some(Event::new(row[0], measurement))
    }

    /// A new event.
    pub fn new(t: f64, measurement: Measurement) -> Self {
        Self { t, measurement }
    }

    /// The key that orders events: time, then sensor, then antenna pair, so
    /// that the fused order does not depend on the order of arrival.
    pub fn order_key(&self) -> (f64, usize, usize, usize) {
        let (requester, responder) = match self.measurement {
            Measurement::Uwb {
                requester,
                responder,
                ..
            } => (requester, responder),
            Measurement::Tdoa {
                requester,
                responder_a,
                responder_b,
                ..
            } => (
                requester,
                responder_a
                    .saturating_mul(1 << 16)
                    .saturating_add(responder_b),
            ),
            _ => (0, 0),
        };
        (
            self.t,
            self.measurement.sensor().index(),
            requester,
            responder,
        )
    }
}
