//! Time-stamped sensor events, the engine's only input.

use nalgebra::Vector3;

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
}

impl Sensor {
    /// Number of sensor kinds.
    pub const COUNT: usize = 8;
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

impl Event {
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
