//! MAVLink output through the `mavlink` crate: `LANDING_TARGET` in the form
//! each autopilot reads, and `ODOMETRY` with its covariance for an
//! external-vision feed (docs/live.md has the field tables).

use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use mavlink::dialects::common::{
    LandingTargetType, MavBool, MavEstimatorType, MavFrame, MavMessage, LANDING_TARGET_DATA,
    ODOMETRY_DATA,
};
use mavlink::{MavConnection, MavHeader, MavlinkVersion};

use crate::frames::{upper_triangle, Snapshot};

/// Which autopilot reads the messages.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Autopilot {
    /// PX4: `LANDING_TARGET` with `position_valid = 1` in `MAV_FRAME_LOCAL_NED`,
    /// the target's position in the autopilot's local frame.
    Px4,
    /// ArduPilot: `LANDING_TARGET` in `MAV_FRAME_BODY_FRD`, the target
    /// relative to the vehicle.
    ArduPilot,
}

impl std::str::FromStr for Autopilot {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "px4" => Ok(Autopilot::Px4),
            "ardupilot" => Ok(Autopilot::ArduPilot),
            _ => Err(format!("unknown autopilot '{s}' (px4 or ardupilot)")),
        }
    }
}

/// How `time_usec` is filled.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TimeBase {
    /// The sensors' clock, `t` in µs: right when the sensors are stamped
    /// with the autopilot's boot time.
    Sensor,
    /// Unix time: `t` plus the clock offset, the smallest `arrival − t` seen
    /// (the transport's least delay), so the stamp is the time of validity.
    Unix,
}

impl std::str::FromStr for TimeBase {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "sensor" => Ok(TimeBase::Sensor),
            "unix" => Ok(TimeBase::Unix),
            _ => Err(format!("unknown time base '{s}' (sensor or unix)")),
        }
    }
}

/// MAVLink settings.
#[derive(Clone, Debug)]
pub struct MavlinkSettings {
    /// `udpout:HOST:PORT`, `udpin:HOST:PORT` or `serial:DEVICE:BAUD`.
    pub address: String,
    /// The autopilot's flavour of `LANDING_TARGET`.
    pub autopilot: Autopilot,
    /// Send `LANDING_TARGET`.
    pub landing_target: bool,
    /// Send `ODOMETRY`.
    pub odometry: bool,
    /// Our system id (the vehicle's).
    pub system_id: u8,
    /// Our component id (191, onboard computer, by default).
    pub component_id: u8,
    /// `LANDING_TARGET` is withheld while the horizontal 1σ exceeds this, m.
    pub max_sigma: f64,
}

/// What the MAVLink side has done.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MavlinkCounters {
    /// `LANDING_TARGET` messages sent.
    pub landing_target: u64,
    /// `ODOMETRY` messages sent.
    pub odometry: u64,
    /// `LANDING_TARGET` withheld: horizontal σ above `max_sigma`.
    pub withheld_uncertain: u64,
    /// PX4 `LANDING_TARGET` withheld: no `LOCAL_POSITION_NED` received yet.
    pub withheld_no_local_position: u64,
    /// Sends that failed (the link's error; the process goes on).
    pub send_errors: u64,
}

/// An open MAVLink link.
pub struct MavlinkOut {
    settings: MavlinkSettings,
    link: Arc<mavlink::Connection<MavMessage>>,
    sequence: u8,
    /// The vehicle's latest local position (NED, m), from the autopilot.
    local_position: Arc<Mutex<Option<[f32; 3]>>>,
    stop: Arc<AtomicBool>,
    reader: Option<JoinHandle<()>>,
    /// Counters.
    pub counters: MavlinkCounters,
}

fn open(address: &str) -> std::io::Result<mavlink::Connection<MavMessage>> {
    let timeout = Duration::from_millis(100);
    if let Some(rest) = address.strip_prefix("udpout:") {
        let dest: SocketAddr = rest
            .to_socket_addrs()?
            .next()
            .ok_or_else(|| std::io::Error::new(std::io::ErrorKind::InvalidInput, "no address"))?;
        // Bind on the interface family (and, for loopback, the interface)
        // of the destination, never on every interface for a local peer.
        let bind: SocketAddr = match dest {
            SocketAddr::V4(a) if a.ip().is_loopback() => "127.0.0.1:0".parse().expect("literal"),
            SocketAddr::V4(_) => "0.0.0.0:0".parse().expect("literal"),
            SocketAddr::V6(a) if a.ip().is_loopback() => "[::1]:0".parse().expect("literal"),
            SocketAddr::V6(_) => "[::]:0".parse().expect("literal"),
        };
        let socket = UdpSocket::bind(bind)?;
        socket.connect(dest)?;
        let config = mavlink::UdpConfig::from_socket(socket, mavlink::UdpMode::Udpout)?
            .read_timeout(timeout);
        return mavlink::Connectable::connect::<MavMessage>(&config);
    }
    if let Some(rest) = address.strip_prefix("udpin:") {
        let config = mavlink::UdpConfig::new(rest.to_string(), mavlink::UdpMode::Udpin)
            .read_timeout(timeout);
        return mavlink::Connectable::connect::<MavMessage>(&config);
    }
    if let Some(rest) = address.strip_prefix("serial:") {
        let (device, baud) = rest.rsplit_once(':').ok_or_else(|| {
            std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "expected serial:DEVICE:BAUD",
            )
        })?;
        let baud: u32 = baud.parse().map_err(|_| {
            std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "the baud rate is not a number",
            )
        })?;
        let config = mavlink::SerialConfig::new(device.to_string(), baud).timeout(timeout);
        return mavlink::Connectable::connect::<MavMessage>(&config);
    }
    Err(std::io::Error::new(
        std::io::ErrorKind::InvalidInput,
        "expected udpout:HOST:PORT, udpin:HOST:PORT or serial:DEVICE:BAUD",
    ))
}

impl MavlinkOut {
    /// Opens the link; for PX4 a thread reads the autopilot's
    /// `LOCAL_POSITION_NED` from it.
    pub fn open(settings: MavlinkSettings) -> Result<Self, String> {
        let mut link =
            open(&settings.address).map_err(|e| format!("mavlink {}: {e}", settings.address))?;
        // ODOMETRY (id 331) exists only in MAVLink 2.
        link.set_protocol_version(MavlinkVersion::V2);
        link.set_allow_recv_any_version(true);
        let link = Arc::new(link);
        let local_position = Arc::new(Mutex::new(None));
        let stop = Arc::new(AtomicBool::new(false));
        let reader = (settings.autopilot == Autopilot::Px4 && settings.landing_target).then(|| {
            let (link, local, stop) = (link.clone(), local_position.clone(), stop.clone());
            std::thread::spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    match link.recv() {
                        Ok((_, MavMessage::LOCAL_POSITION_NED(p))) => {
                            *local.lock().expect("not poisoned") = Some([p.x, p.y, p.z]);
                        }
                        Ok(_) => {}
                        // Timeouts, garbage on the link, a closed peer: keep
                        // listening, a little later.
                        Err(_) => std::thread::sleep(Duration::from_millis(5)),
                    }
                }
            })
        });
        Ok(Self {
            settings,
            link,
            sequence: 0,
            local_position,
            stop,
            reader,
            counters: MavlinkCounters::default(),
        })
    }

    fn send(&mut self, message: &MavMessage) {
        let header = MavHeader {
            system_id: u32::from(self.settings.system_id),
            component_id: self.settings.component_id,
            sequence: self.sequence,
        };
        self.sequence = self.sequence.wrapping_add(1);
        if self.link.send(&header, message).is_err() {
            self.counters.send_errors += 1;
        } else {
            match message {
                MavMessage::LANDING_TARGET(_) => self.counters.landing_target += 1,
                MavMessage::ODOMETRY(_) => self.counters.odometry += 1,
                _ => {}
            }
        }
    }

    /// Sends the messages of one estimate; `time_usec` per the time base,
    /// `reset_counter` the engine's restart count.
    pub fn emit(&mut self, snapshot: &Snapshot, time_usec: u64, reset_counter: u8) {
        if self.settings.landing_target {
            if let Some(message) = self.landing_target(snapshot, time_usec) {
                self.send(&message);
            }
        }
        if self.settings.odometry {
            let message = odometry(snapshot, time_usec, reset_counter, self.settings.max_sigma);
            self.send(&message);
        }
    }

    fn landing_target(&mut self, snapshot: &Snapshot, time_usec: u64) -> Option<MavMessage> {
        let sigma = snapshot.horizontal_sigma();
        if sigma.is_nan() || sigma > self.settings.max_sigma {
            self.counters.withheld_uncertain += 1;
            return None;
        }
        let local = match self.settings.autopilot {
            Autopilot::Px4 => {
                let Some(local) = *self.local_position.lock().expect("not poisoned") else {
                    self.counters.withheld_no_local_position += 1;
                    return None;
                };
                Some(local)
            }
            Autopilot::ArduPilot => None,
        };
        Some(landing_target(
            snapshot,
            time_usec,
            self.settings.autopilot,
            local,
        ))
    }
}

impl Drop for MavlinkOut {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(reader) = self.reader.take() {
            let _ = reader.join();
        }
    }
}

/// `LANDING_TARGET` of an estimate. PX4 (`local` = the vehicle's
/// `LOCAL_POSITION_NED`): the target's position in the local NED frame,
/// `MAV_FRAME_LOCAL_NED`. ArduPilot: the target relative to the vehicle in
/// `MAV_FRAME_BODY_FRD`. Both: `position_valid = 1`, type radio beacon;
/// `angle_x, angle_y, distance` the line of sight in body FRD
/// (`angle_x = atan2(y, z)`, `angle_y = atan2(−x, z)`, ArduPilot's
/// convention); `size_x, size_y` the horizontal 1σ seen from the vehicle,
/// `2 atan(σ / distance)` rad (relnav's accuracy: the message has no
/// covariance field); `q` all zeros: no orientation given (the target's
/// attitude is not output; ArduPilot takes any non-zero `q` as its yaw).
pub fn landing_target(
    snapshot: &Snapshot,
    time_usec: u64,
    autopilot: Autopilot,
    local: Option<[f32; 3]>,
) -> MavMessage {
    let los = snapshot.target_in_body_frd();
    let distance = los.norm();
    let angular = |sigma: f64| (2.0 * (sigma / distance.max(1e-3)).atan()) as f32;
    let (frame, position) = match (autopilot, local) {
        (Autopilot::Px4, Some(l)) => {
            // p_wt − p_wb = −p_tb_w, in NED, from the vehicle's local position.
            let offset = -snapshot.position_ned();
            (
                MavFrame::MAV_FRAME_LOCAL_NED,
                [
                    l[0] + offset.x as f32,
                    l[1] + offset.y as f32,
                    l[2] + offset.z as f32,
                ],
            )
        }
        _ => (
            MavFrame::MAV_FRAME_BODY_FRD,
            [los.x as f32, los.y as f32, los.z as f32],
        ),
    };
    MavMessage::LANDING_TARGET(LANDING_TARGET_DATA {
        time_usec,
        angle_x: los.y.atan2(los.z) as f32,
        angle_y: (-los.x).atan2(los.z) as f32,
        distance: distance as f32,
        size_x: angular(snapshot.horizontal_sigma()),
        size_y: angular(snapshot.horizontal_sigma()),
        target_num: 0,
        frame,
        x: position[0],
        y: position[1],
        z: position[2],
        // All zeros: no orientation given (an identity would claim the
        // target's heading is north; ArduPilot reads a non-zero q as yaw).
        q: [0.0; 4],
        mavtype: LandingTargetType::LANDING_TARGET_TYPE_RADIO_BEACON,
        position_valid: MavBool::MAV_BOOL_TRUE,
    })
}

/// `ODOMETRY` of an estimate: the MAV relative to the target in NED
/// (`MAV_FRAME_LOCAL_NED`, origin at the target), attitude `q_ned_frd`,
/// velocity in body FRD (`MAV_FRAME_BODY_FRD`), the pose and velocity
/// covariance (upper triangles; angular rates unknown: NaN with NaN
/// variances), `reset_counter` the engine's restarts, `quality` from the
/// horizontal σ (100 at 0, 1 at `max_sigma` and beyond), estimator type
/// vision: the type both autopilots route to their external-vision input.
pub fn odometry(
    snapshot: &Snapshot,
    time_usec: u64,
    reset_counter: u8,
    max_sigma: f64,
) -> MavMessage {
    let p = snapshot.position_ned();
    let v = snapshot.velocity_body_frd();
    let q = snapshot.q_ned_frd();
    let mut velocity = nalgebra::Matrix6::zeros();
    velocity
        .fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&snapshot.velocity_covariance_frd());
    for k in 3..6 {
        velocity[(k, k)] = f64::NAN;
    }
    let fraction = (snapshot.horizontal_sigma() / max_sigma).clamp(0.0, 1.0);
    let quality = (100.0 - 99.0 * fraction).round() as i8;
    MavMessage::ODOMETRY(ODOMETRY_DATA {
        time_usec,
        x: p.x as f32,
        y: p.y as f32,
        z: p.z as f32,
        q: q.map(|c| c as f32),
        vx: v.x as f32,
        vy: v.y as f32,
        vz: v.z as f32,
        rollspeed: f32::NAN,
        pitchspeed: f32::NAN,
        yawspeed: f32::NAN,
        pose_covariance: upper_triangle(&snapshot.pose_covariance_ned_frd()),
        velocity_covariance: upper_triangle(&velocity),
        frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        reset_counter,
        estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_VISION,
        quality,
    })
}
