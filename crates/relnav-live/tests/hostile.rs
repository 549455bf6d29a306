//! Hostile input over loopback: random bytes, truncated and bit-flipped
//! records, huge datagrams. Every one is counted (as garbage or as an event)
//! and the run ends by itself, with no panic.

use std::net::UdpSocket;
use std::sync::Arc;
use std::time::Duration;

use relnav::event::Sensor;
use relnav::Config;
use relnav_live::mavout::TimeBase;
use relnav_live::protocol::{encode_binary, encode_json};
use relnav_live::{run, Input, Options};

fn config() -> Config {
    serde_json::from_str(
        r#"{"requesters_b": [[0.3, 0, 0], [-0.3, 0, 0]],
            "responders_t": [[0.5, 0, 0], [-0.5, 0, 0]]}"#,
    )
    .unwrap()
}

/// A small deterministic generator (no dependency for a test's noise).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        self.0 >> 33
    }
}

#[test]
fn hostile_datagrams_are_counted_and_never_stop_the_run() {
    let socket = Arc::new(UdpSocket::bind("127.0.0.1:0").unwrap());
    let address = socket.local_addr().unwrap();
    let folder = std::env::temp_dir().join(format!("relnav-live-hostile-{}", std::process::id()));
    std::fs::create_dir_all(&folder).unwrap();
    let csv = folder.join("estimate.csv");
    let options = Options {
        input: Input::UdpSocket(socket),
        rate: 50.0,
        queue: 1 << 16,
        csv: Some(csv.clone()),
        udp_out: None,
        mavlink: None,
        time_base: TimeBase::Sensor,
        idle_exit: Some(1.0),
        max_runtime: Some(60.0),
        max_events: None,
    };
    let sender = std::thread::spawn(move || {
        let client = UdpSocket::bind("127.0.0.1:0").unwrap();
        let mut rng = Lcg(7);
        let mut sent = 0u64;
        for k in 0..3000u64 {
            let sensor = Sensor::ALL[(rng.next() as usize) % Sensor::COUNT];
            let row: Vec<f64> = (0..sensor.columns().len())
                .map(|c| {
                    if c == 0 {
                        k as f64 * 0.01
                    } else {
                        (rng.next() % 7) as f64
                    }
                })
                .collect();
            let mut record = Vec::new();
            if k % 2 == 0 {
                encode_binary(sensor, &row, &mut record);
            } else {
                record.extend_from_slice(encode_json(sensor, &row).as_bytes());
            }
            match rng.next() % 5 {
                0 => record.truncate((rng.next() as usize) % record.len()),
                1 => {
                    let at = (rng.next() as usize) % record.len();
                    record[at] ^= 1 << (rng.next() % 8);
                }
                2 => record = (0..(rng.next() % 200)).map(|_| rng.next() as u8).collect(),
                3 if k % 100 == 3 => record = vec![b'{'; 60_000],
                _ => {}
            }
            client.send_to(&record, address).unwrap();
            sent += 1;
            if k % 50 == 49 {
                std::thread::sleep(Duration::from_millis(2));
            }
        }
        sent
    });
    let stats = run(config(), options, &|| false).expect("the run starts");
    let sent = sender.join().unwrap();
    assert_eq!(stats.ended_by, "idle");
    assert_eq!(stats.received, sent, "loopback lost datagrams");
    assert_eq!(stats.overflow, 0);
    assert_eq!(stats.events + stats.garbage, stats.received);
    assert!(stats.garbage > 500, "{} garbage", stats.garbage);
    assert!(stats.events > 500, "{} events", stats.events);
    assert!(csv.exists(), "the estimate file is in place after the run");
    std::fs::remove_dir_all(&folder).ok();
}
