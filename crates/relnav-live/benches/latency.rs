//! Latency of the live path, event in to MAVLink out, at the paper's event
//! rates (IMU 100 Hz, UWB 69 Hz over 8 pairs, flow 30 Hz, rangefinder
//! 40 Hz, target attitude 10 Hz), in real time over loopback UDP.
//!
//! A sender replays a simulated flight at its own pace as binary records;
//! the live run (ArduPilot `LANDING_TARGET` + `ODOMETRY` at 100 Hz to a
//! loopback peer) measures, for every estimate row, the time from the
//! arrival of the event that released it from the lag window to the last
//! MAVLink message of the row sent. That is the latency beyond the lag
//! window; the window itself (`filter.lag`) is the estimate's age on top.
//!
//! `cargo bench -p relnav-live --bench latency` (30 s; set
//! `RELNAV_LATENCY_SECONDS` for another length).

use std::net::UdpSocket;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use relnav::event::{Event, Sensor};
use relnav_live::mavout::{Autopilot, MavlinkSettings, TimeBase};
use relnav_live::protocol::encode_binary;
use relnav_live::{run, Input, Options};
use relnav_sim::synthetic;
use relnav_sim::{simulate, SimConfig};

/// The flight's records as `(sensor, row)` in the order a batch run fuses them.
fn records(log: &relnav_sim::SimLog) -> Vec<(Sensor, Vec<f64>)> {
    let mut out: Vec<(Sensor, Vec<f64>)> = Vec::new();
    out.extend(log.uwb.iter().map(|r| (Sensor::Uwb, r.to_vec())));
    out.extend(log.imu.iter().map(|r| (Sensor::Imu, r.to_vec())));
    out.extend(log.flow.iter().map(|r| (Sensor::Flow, r.to_vec())));
    out.extend(
        log.rangefinder
            .iter()
            .map(|r| (Sensor::Rangefinder, r.to_vec())),
    );
    out.extend(log.target.iter().map(|r| (Sensor::Target, r.to_vec())));
    let key = |(sensor, row): &(Sensor, Vec<f64>)| {
        Event::from_row(*sensor, row)
            .expect("the stream's width")
            .order_key()
    };
    out.sort_by(|a, b| key(a).partial_cmp(&key(b)).expect("finite times"));
    out
}

fn main() {
    let seconds: f64 = std::env::var("RELNAV_LATENCY_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(30.0);
    let mut sim = SimConfig {
        duration: seconds,
        ..SimConfig::default()
    };
    sim.sensors.baro = false;
    sim.sensors.mag = false;
    sim.sensors.target = true;
    let log = simulate(&sim, 1);
    let config = synthetic::estimator_config(&sim);
    let lag = config.filter.lag;
    let rate = config.filter.output_rate;
    let events = records(&log);

    let input = Arc::new(UdpSocket::bind("127.0.0.1:0").unwrap());
    let address = input.local_addr().unwrap();
    let peer = UdpSocket::bind("127.0.0.1:0").unwrap();
    peer.set_read_timeout(Some(Duration::from_millis(50)))
        .unwrap();
    let peer_address = peer.local_addr().unwrap();
    let done = Arc::new(AtomicBool::new(false));
    let drain = {
        let done = done.clone();
        std::thread::spawn(move || {
            let mut buffer = [0u8; 2048];
            let mut received = 0u64;
            while !done.load(Ordering::Relaxed) {
                if peer.recv(&mut buffer).is_ok() {
                    received += 1;
                }
            }
            received
        })
    };
    let options = Options {
        input: Input::UdpSocket(input),
        rate,
        queue: 4096,
        csv: None,
        udp_out: None,
        mavlink: Some(MavlinkSettings {
            address: format!("udpout:{peer_address}"),
            autopilot: Autopilot::ArduPilot,
            landing_target: true,
            odometry: true,
            system_id: 1,
            component_id: 191,
            max_sigma: 1.0e9,
        }),
        time_base: TimeBase::Sensor,
        idle_exit: Some(0.5),
        max_runtime: Some(seconds + 60.0),
        max_events: None,
    };
    let count = events.len();
    let sender = std::thread::spawn(move || {
        let client = UdpSocket::bind("127.0.0.1:0").unwrap();
        let t0 = events[0].1[0];
        let start = Instant::now();
        let mut record = Vec::with_capacity(128);
        for (sensor, row) in &events {
            let due = Duration::from_secs_f64((row[0] - t0).max(0.0));
            if let Some(wait) = due.checked_sub(start.elapsed()) {
                std::thread::sleep(wait);
            }
            record.clear();
            encode_binary(*sensor, row, &mut record);
            client.send_to(&record, address).unwrap();
        }
    });
    let stats = run(config, options, &|| false).expect("live run");
    sender.join().unwrap();
    done.store(true, Ordering::Relaxed);
    let received = drain.join().unwrap();
    let p = |q: f64| stats.latency.quantile_us(q).unwrap_or(0);
    println!(
        "live latency, event in -> MAVLink out (beyond the {lag} s lag window), {seconds} s at the \
         paper's rates: {count} events ({:.0}/s), {} rows at {rate} Hz, {} MAVLink messages sent, \
         {received} received by the peer",
        count as f64 / seconds,
        stats.rows,
        stats.mavlink.landing_target + stats.mavlink.odometry,
    );
    println!(
        "p50 {} us, p99 {} us, max {} us (over {} rows; overflow {}, garbage {})",
        p(0.5),
        p(0.99),
        stats.latency.max_us(),
        stats.latency.count(),
        stats.overflow,
        stats.garbage
    );
}
