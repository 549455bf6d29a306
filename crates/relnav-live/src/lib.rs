//! relnav in real time: sensor events in over UDP or stdin, the engine's
//! estimate out at a set rate to CSV, UDP and MAVLink (docs/live.md).
//!
//! The estimator is [`relnav::fusion::Engine`] itself, sampled on the same
//! regular output grid, [`relnav::batch::Grid`], as a batch run: events offered in the order
//! a batch run sorts them give the rows of `relnav run`, bit for bit. The lag
//! window is the only delay; late and out-of-order events are handled by
//! the engine exactly as in a batch run.
//!
//! Threads: one reads the input (parses, counts garbage, and offers events
//! to a bounded queue: UDP drops and counts what does not fit, stdin waits,
//! which is back-pressure on its writer); the caller's thread runs the
//! engine and the outputs. Nothing in the input can stop the loop; it ends
//! on end of input (stdin), after an idle time, a run time, an event count,
//! or when the caller's `stop` says so.
#![deny(missing_docs)]
#![forbid(unsafe_code)]

pub mod cli;
pub mod frames;
pub mod mavout;
pub mod protocol;

use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Read, Write};
use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use relnav::batch::Grid;
use relnav::event::{Event, Sensor};
use relnav::fusion::{Engine, ESTIMATE_COLUMNS};
use relnav::Config;

use frames::Snapshot;
use mavout::{MavlinkCounters, MavlinkOut, MavlinkSettings, TimeBase};
use protocol::{parse_binary, parse_record, Garbage, MAGIC, MAX_RECORD};

/// Where events come from.
#[derive(Clone, Debug)]
pub enum Input {
    /// A UDP socket bound to this address, one record per datagram.
    Udp(SocketAddr),
    /// An already bound socket (tests, embeddings).
    UdpSocket(Arc<UdpSocket>),
    /// Standard input: JSON lines, or binary records back to back.
    Stdin {
        /// Binary records instead of JSON lines.
        binary: bool,
    },
}

/// Everything a live run needs besides the engine's configuration.
#[derive(Clone, Debug)]
pub struct Options {
    /// The input.
    pub input: Input,
    /// Estimate rows per second (on the grid of batch runs).
    pub rate: f64,
    /// Capacity of the queue between the input and the engine, events.
    pub queue: usize,
    /// Estimate rows to this CSV file (written as `FILE.part`, renamed on exit).
    pub csv: Option<PathBuf>,
    /// Estimate rows as JSON datagrams to this address.
    pub udp_out: Option<SocketAddr>,
    /// MAVLink output.
    pub mavlink: Option<MavlinkSettings>,
    /// How MAVLink `time_usec` is filled.
    pub time_base: TimeBase,
    /// Stop after this long with no input (once something has arrived), s.
    pub idle_exit: Option<f64>,
    /// Stop after this long in all, s.
    pub max_runtime: Option<f64>,
    /// Stop after this many events.
    pub max_events: Option<u64>,
}

/// Latency histogram: 1 µs bins up to 100 ms, one overflow bin.
#[derive(Clone, Debug)]
pub struct Latency {
    bins: Vec<u64>,
    count: u64,
    max_us: u64,
}

const LATENCY_BINS: usize = 100_000;

impl Default for Latency {
    fn default() -> Self {
        Self {
            bins: vec![0; LATENCY_BINS + 1],
            count: 0,
            max_us: 0,
        }
    }
}

impl Latency {
    /// Records one latency.
    pub fn record(&mut self, elapsed: Duration) {
        let us = elapsed.as_micros().min(u64::MAX as u128) as u64;
        self.bins[(us as usize).min(LATENCY_BINS)] += 1;
        self.count += 1;
        self.max_us = self.max_us.max(us);
    }

    /// Samples recorded.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The `q`-quantile (0..1), µs (upper edge of its bin), or `None`.
    pub fn quantile_us(&self, q: f64) -> Option<u64> {
        if self.count == 0 {
            return None;
        }
        let rank = ((q * self.count as f64).ceil() as u64).clamp(1, self.count);
        let mut seen = 0;
        for (us, n) in self.bins.iter().enumerate() {
            seen += n;
            if seen >= rank {
                return Some(if us == LATENCY_BINS {
                    self.max_us
                } else {
                    us as u64 + 1
                });
            }
        }
        Some(self.max_us)
    }

    /// Largest latency, µs.
    pub fn max_us(&self) -> u64 {
        self.max_us
    }
}

/// What a live run did.
#[derive(Clone, Debug, Default)]
pub struct Stats {
    /// Records read (datagrams or stdin records).
    pub received: u64,
    /// Records dropped as garbage.
    pub garbage: u64,
    /// The latest garbage's reason.
    pub last_garbage: Option<String>,
    /// Events dropped because the queue was full.
    pub overflow: u64,
    /// Events offered to the engine.
    pub events: u64,
    /// Estimate rows produced.
    pub rows: u64,
    /// UDP estimate datagrams that could not be sent.
    pub udp_send_errors: u64,
    /// MAVLink counters.
    pub mavlink: MavlinkCounters,
    /// Event in (arrival) to every output of its row written, µs.
    pub latency: Latency,
    /// The engine's per-sensor counters.
    pub counters: relnav::Counters,
    /// The engine's restarts.
    pub restarts: u32,
    /// Why the run ended.
    pub ended_by: String,
}

impl Stats {
    /// The statistics as a JSON object.
    pub fn to_json(&self) -> serde_json::Value {
        let mut sensors = serde_json::Map::new();
        for sensor in Sensor::ALL {
            let c = self.counters.get(sensor);
            sensors.insert(
                sensor.name().into(),
                serde_json::json!({
                    "fused": c.fused, "gated": c.gated, "late": c.late,
                    "invalid": c.invalid, "skipped": c.skipped,
                }),
            );
        }
        let m = &self.mavlink;
        serde_json::json!({
            "received": self.received,
            "garbage": self.garbage,
            "last_garbage": self.last_garbage,
            "overflow": self.overflow,
            "events": self.events,
            "rows": self.rows,
            "udp_send_errors": self.udp_send_errors,
            "mavlink": {
                "landing_target": m.landing_target,
                "odometry": m.odometry,
                "withheld_uncertain": m.withheld_uncertain,
                "withheld_no_local_position": m.withheld_no_local_position,
                "send_errors": m.send_errors,
            },
            "latency_us": {
                "count": self.latency.count(),
                "p50": self.latency.quantile_us(0.5),
                "p99": self.latency.quantile_us(0.99),
                "max": (self.latency.count() > 0).then_some(self.latency.max_us()),
            },
            "sensors": sensors,
            "restarts": self.restarts,
            "ended_by": self.ended_by,
        })
    }
}

/// One parsed event with its arrival time.
struct Arrival {
    event: Event,
    at: Instant,
    unix: f64,
}

enum Message {
    Event(Arrival),
    End,
}

/// Counters shared with the input thread.
#[derive(Default)]
struct Shared {
    received: AtomicU64,
    garbage: AtomicU64,
    overflow: AtomicU64,
    last_garbage: Mutex<Option<String>>,
    stop: AtomicBool,
}

impl Shared {
    fn garbage(&self, why: Garbage) {
        self.garbage.fetch_add(1, Ordering::Relaxed);
        *self.last_garbage.lock().expect("not poisoned") = Some(why.to_string());
    }
}

fn unix_now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

fn spawn_udp(socket: Arc<UdpSocket>, queue: SyncSender<Message>, shared: Arc<Shared>) {
    std::thread::spawn(move || {
        let mut buffer = vec![0u8; MAX_RECORD + 1];
        // A read timeout so the thread sees the stop flag.
        let _ = socket.set_read_timeout(Some(Duration::from_millis(50)));
        while !shared.stop.load(Ordering::Relaxed) {
            let n = match socket.recv(&mut buffer) {
                Ok(n) => n,
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    continue
                }
                // ICMP errors and the like: keep listening.
                Err(_) => continue,
            };
            let at = Instant::now();
            shared.received.fetch_add(1, Ordering::Relaxed);
            match parse_record(&buffer[..n]) {
                Ok(event) => {
                    let arrival = Arrival {
                        event,
                        at,
                        unix: unix_now(),
                    };
                    match queue.try_send(Message::Event(arrival)) {
                        Ok(()) => {}
                        Err(TrySendError::Full(_)) => {
                            shared.overflow.fetch_add(1, Ordering::Relaxed);
                        }
                        Err(TrySendError::Disconnected(_)) => return,
                    }
                }
                Err(why) => shared.garbage(why),
            }
        }
    });
}

fn offer(queue: &SyncSender<Message>, event: Event, at: Instant) -> bool {
    let arrival = Arrival {
        event,
        at,
        unix: unix_now(),
    };
    // Blocking: a full queue holds the reader, and with it the writer.
    queue.send(Message::Event(arrival)).is_ok()
}

fn spawn_stdin(binary: bool, queue: SyncSender<Message>, shared: Arc<Shared>) {
    std::thread::spawn(move || {
        let stdin = std::io::stdin();
        let mut reader = BufReader::with_capacity(1 << 16, stdin.lock());
        if binary {
            read_binary_stream(&mut reader, &queue, &shared);
        } else {
            let mut line = Vec::with_capacity(256);
            loop {
                line.clear();
                // A line is read only up to MAX_RECORD bytes: longer is garbage.
                let read = (&mut reader)
                    .take(MAX_RECORD as u64 + 1)
                    .read_until(b'\n', &mut line);
                match read {
                    Ok(0) | Err(_) => break,
                    Ok(_) => {}
                }
                let at = Instant::now();
                if line.len() > MAX_RECORD && line.last() != Some(&b'\n') {
                    shared.received.fetch_add(1, Ordering::Relaxed);
                    shared.garbage(Garbage::BadFields("line longer than 65507 bytes".into()));
                    // Skip the rest of the line.
                    let mut rest = Vec::new();
                    if reader.read_until(b'\n', &mut rest).is_err() {
                        break;
                    }
                    continue;
                }
                if line.iter().all(u8::is_ascii_whitespace) {
                    continue;
                }
                shared.received.fetch_add(1, Ordering::Relaxed);
                match parse_record(&line) {
                    Ok(event) => {
                        if !offer(&queue, event, at) {
                            return;
                        }
                    }
                    Err(why) => shared.garbage(why),
                }
            }
        }
        let _ = queue.send(Message::End);
    });
}

/// Binary records back to back; after garbage, the stream is searched for
/// the next magic.
fn read_binary_stream(reader: &mut impl BufRead, queue: &SyncSender<Message>, shared: &Shared) {
    let mut pending: Vec<u8> = Vec::with_capacity(1 << 16);
    let mut chunk = vec![0u8; 1 << 16];
    let mut eof = false;
    loop {
        // Parse every whole record in `pending`.
        let mut start = 0;
        while start < pending.len() {
            let view = &pending[start..];
            if !view.starts_with(&MAGIC[..view.len().min(2)]) {
                // Resynchronise on the next magic.
                let skip = view[1..]
                    .windows(2)
                    .position(|w| w == MAGIC)
                    .map_or(view.len(), |p| p + 1);
                shared.received.fetch_add(1, Ordering::Relaxed);
                shared.garbage(Garbage::Unrecognised);
                start += skip;
                continue;
            }
            match parse_binary(view) {
                Ok((event, used)) => {
                    shared.received.fetch_add(1, Ordering::Relaxed);
                    start += used;
                    if !offer(queue, event, Instant::now()) {
                        return;
                    }
                }
                Err(Garbage::Truncated) if !eof => break, // wait for more bytes
                Err(why) => {
                    shared.received.fetch_add(1, Ordering::Relaxed);
                    shared.garbage(why);
                    start += 2; // past this magic; search on
                    if start > pending.len() {
                        start = pending.len();
                    }
                }
            }
        }
        pending.drain(..start);
        if eof {
            return;
        }
        match reader.read(&mut chunk) {
            Ok(0) | Err(_) => eof = true,
            Ok(n) => pending.extend_from_slice(&chunk[..n]),
        }
    }
}

/// The outputs of a run.
struct Outputs {
    csv: Option<(BufWriter<File>, PathBuf, PathBuf)>,
    udp: Option<(UdpSocket, SocketAddr)>,
    mavlink: Option<MavlinkOut>,
    time_base: TimeBase,
    rows: u64,
    udp_send_errors: u64,
    latency: Latency,
    line: String,
}

fn write_row(line: &mut String, row: &[f64]) {
    use std::fmt::Write as _;
    line.clear();
    for (k, value) in row.iter().enumerate() {
        if k > 0 {
            line.push(',');
        }
        // Shortest representation that reads back to the same f64.
        let _ = write!(line, "{value:?}");
    }
    line.push('\n');
}

impl Outputs {
    fn open(options: &Options) -> Result<Self, String> {
        let csv = match &options.csv {
            Some(path) => {
                let mut part = path.clone().into_os_string();
                part.push(".part");
                let part = PathBuf::from(part);
                let file = File::create(&part)
                    .map_err(|e| format!("{}: cannot write: {e}", part.display()))?;
                let mut writer = BufWriter::new(file);
                writeln!(writer, "{}", ESTIMATE_COLUMNS.join(","))
                    .map_err(|e| format!("{}: {e}", part.display()))?;
                Some((writer, part, path.clone()))
            }
            None => None,
        };
        let udp = match options.udp_out {
            Some(dest) => {
                let bind: SocketAddr = if dest.ip().is_loopback() {
                    if dest.is_ipv4() {
                        "127.0.0.1:0"
                    } else {
                        "[::1]:0"
                    }
                } else if dest.is_ipv4() {
                    "0.0.0.0:0"
                } else {
                    "[::]:0"
                }
                .parse()
                .expect("literal");
                let socket = UdpSocket::bind(bind).map_err(|e| format!("udp out: {e}"))?;
                Some((socket, dest))
            }
            None => None,
        };
        let mavlink = match &options.mavlink {
            Some(settings) => Some(MavlinkOut::open(settings.clone())?),
            None => None,
        };
        Ok(Self {
            csv,
            udp,
            mavlink,
            time_base: options.time_base,
            rows: 0,
            udp_send_errors: 0,
            latency: Latency::default(),
            line: String::with_capacity(512),
        })
    }

    fn emit(&mut self, row: &[f64], snapshot: Option<&Snapshot>, clock_offset: f64, restarts: u32) {
        self.rows += 1;
        if let Some((writer, _, _)) = &mut self.csv {
            write_row(&mut self.line, row);
            let _ = writer.write_all(self.line.as_bytes());
            let _ = writer.flush();
        }
        if let Some((socket, dest)) = &self.udp {
            let mut map = serde_json::Map::new();
            for (name, value) in ESTIMATE_COLUMNS.iter().zip(row) {
                map.insert((*name).into(), (*value).into());
            }
            let text = serde_json::Value::Object(map).to_string();
            if socket.send_to(text.as_bytes(), dest).is_err() {
                self.udp_send_errors += 1;
            }
        }
        if let (Some(mavlink), Some(snapshot)) = (&mut self.mavlink, snapshot) {
            let stamp = match self.time_base {
                TimeBase::Sensor => snapshot.t,
                TimeBase::Unix => snapshot.t + clock_offset,
            };
            let time_usec = (stamp * 1e6).round().clamp(0.0, u64::MAX as f64) as u64;
            mavlink.emit(snapshot, time_usec, restarts.min(255) as u8);
        }
    }

    fn close(mut self) -> Result<(u64, u64, Latency, MavlinkCounters), String> {
        if let Some((mut writer, part, path)) = self.csv.take() {
            writer
                .flush()
                .map_err(|e| format!("{}: {e}", part.display()))?;
            drop(writer);
            std::fs::rename(&part, &path).map_err(|e| format!("{}: {e}", path.display()))?;
        }
        let counters = self
            .mavlink
            .as_ref()
            .map(|m| m.counters)
            .unwrap_or_default();
        Ok((self.rows, self.udp_send_errors, self.latency, counters))
    }
}

/// Runs live until the input ends or a limit or `stop` says so; returns the
/// statistics, or a one-line reason the run could not start.
pub fn run(config: Config, options: Options, stop: &dyn Fn() -> bool) -> Result<Stats, String> {
    if !(options.rate > 0.0 && options.rate.is_finite()) {
        return Err(format!(
            "rate: {} is not a positive number of rows per second",
            options.rate
        ));
    }
    if options.queue == 0 {
        return Err("queue: must hold at least one event".into());
    }
    let mut engine = Engine::new(config).map_err(|e| format!("config: {e}"))?;
    let shared = Arc::new(Shared::default());
    let (sender, receiver) = std::sync::mpsc::sync_channel(options.queue);
    let mut outputs = Outputs::open(&options)?;
    let source = match &options.input {
        Input::Udp(address) => {
            let socket = UdpSocket::bind(address).map_err(|e| format!("listen {address}: {e}"))?;
            let bound = socket
                .local_addr()
                .map_or(address.to_string(), |a| a.to_string());
            grow_receive_buffer(&socket);
            spawn_udp(Arc::new(socket), sender, shared.clone());
            format!("udp {bound}")
        }
        Input::UdpSocket(socket) => {
            grow_receive_buffer(socket);
            spawn_udp(socket.clone(), sender, shared.clone());
            "udp socket".to_string()
        }
        Input::Stdin { binary } => {
            spawn_stdin(*binary, sender, shared.clone());
            format!("stdin ({})", if *binary { "binary" } else { "JSON lines" })
        }
    };
    // The line a supervisor (or a test) waits for: inputs and outputs are open.
    eprintln!("relnav-live: ready, reading {source}");
    let ended_by = drive(&mut engine, &mut outputs, &receiver, &options, stop);
    shared.stop.store(true, Ordering::Relaxed);
    let (rows, udp_send_errors, latency, mavlink) = outputs.close()?;
    let last_garbage = shared.last_garbage.lock().expect("not poisoned").clone();
    Ok(Stats {
        received: shared.received.load(Ordering::Relaxed),
        garbage: shared.garbage.load(Ordering::Relaxed),
        last_garbage,
        overflow: shared.overflow.load(Ordering::Relaxed),
        events: 0,
        rows,
        udp_send_errors,
        mavlink,
        latency,
        counters: *engine.counters(),
        restarts: engine.restarts(),
        ended_by,
    })
    .map(|mut stats| {
        stats.events = stats
            .counters
            .0
            .iter()
            .map(|c| c.fused + c.gated + c.late + c.invalid + c.skipped)
            .sum();
        stats
    })
}

fn grow_receive_buffer(socket: &UdpSocket) {
    // Up to 4 MB of datagrams wait in the kernel while the engine works
    // (the system's limit, net.core.rmem_max, may cap it).
    let socket = socket2::SockRef::from(socket);
    let _ = socket.set_recv_buffer_size(4 << 20);
}

fn drive(
    engine: &mut Engine,
    outputs: &mut Outputs,
    receiver: &Receiver<Message>,
    options: &Options,
    stop: &dyn Fn() -> bool,
) -> String {
    let started = Instant::now();
    let mut last_input: Option<Instant> = None;
    let mut grid = Grid::new(options.rate);
    // The filter state the grid's pending rows are carried from.
    let mut latest: Option<Snapshot> = None;
    let mut clock_offset = f64::INFINITY;
    let mut offered: u64 = 0;
    let wants_snapshot = options.mavlink.is_some();
    let mut last_stop_check = Instant::now();
    let ended_by = loop {
        if last_stop_check.elapsed() >= Duration::from_millis(100) {
            last_stop_check = Instant::now();
            if stop() {
                break "stopped".to_string();
            }
        }
        if let Some(limit) = options.max_runtime {
            if started.elapsed().as_secs_f64() >= limit {
                break "max-runtime".into();
            }
        }
        if let (Some(limit), Some(last)) = (options.idle_exit, last_input) {
            if last.elapsed().as_secs_f64() >= limit {
                break "idle".into();
            }
        }
        if options.max_events.is_some_and(|n| offered >= n) {
            break "max-events".into();
        }
        let message = match receiver.recv_timeout(Duration::from_millis(20)) {
            Ok(message) => message,
            Err(RecvTimeoutError::Timeout) => continue,
            Err(RecvTimeoutError::Disconnected) => break "input closed".into(),
        };
        let arrival = match message {
            Message::Event(arrival) => arrival,
            Message::End => break "end of input".into(),
        };
        last_input = Some(Instant::now());
        offered += 1;
        if arrival.event.t.is_finite() {
            clock_offset = clock_offset.min(arrival.unix - arrival.event.t);
        }
        let restarts = engine.restarts();
        let at = arrival.at;
        engine.push_observed(arrival.event, |t, ekf| {
            // Rows of grid times before `t` come from the state before it.
            grid.observe(t, ekf);
            for row in grid.take() {
                let snapshot = latest.as_ref().map(|s| s.at_row(&row));
                outputs.emit(&row, snapshot.as_ref(), clock_offset, restarts);
                outputs.latency.record(at.elapsed());
            }
            if wants_snapshot {
                latest = Some(Snapshot::of(t, ekf));
            }
        });
    };
    // What is still in the lag window is fused and written, as a batch run
    // does at the end of its log.
    let restarts = engine.restarts();
    let mut emit_pending = |grid: &mut Grid, latest: &Option<Snapshot>| {
        for row in grid.take() {
            let snapshot = latest.as_ref().map(|s| s.at_row(&row));
            outputs.emit(&row, snapshot.as_ref(), clock_offset, restarts);
        }
    };
    engine.flush_observed(|t, ekf| {
        grid.observe(t, ekf);
        emit_pending(&mut grid, &latest);
        if wants_snapshot {
            latest = Some(Snapshot::of(t, ekf));
        }
    });
    grid.finish();
    emit_pending(&mut grid, &latest);
    ended_by
}

#[cfg(test)]
mod tests {
    use super::*;

    fn baro(t: f64) -> Vec<u8> {
        let mut record = Vec::new();
        protocol::encode_binary(Sensor::Baro, &[t, 1.0], &mut record);
        record
    }

    #[test]
    fn a_full_queue_drops_and_counts() {
        let socket = Arc::new(UdpSocket::bind("127.0.0.1:0").unwrap());
        let address = socket.local_addr().unwrap();
        let shared = Arc::new(Shared::default());
        // Nobody reads the queue: it holds 2, the other 8 overflow.
        let (sender, receiver) = std::sync::mpsc::sync_channel(2);
        spawn_udp(socket, sender, shared.clone());
        let client = UdpSocket::bind("127.0.0.1:0").unwrap();
        for k in 0..10 {
            client.send_to(&baro(k as f64), address).unwrap();
        }
        client.send_to(b"\x00garbage", address).unwrap();
        let deadline = Instant::now() + Duration::from_secs(10);
        while shared.received.load(Ordering::Relaxed) < 11 && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(5));
        }
        shared.stop.store(true, Ordering::Relaxed);
        assert_eq!(shared.received.load(Ordering::Relaxed), 11);
        assert_eq!(shared.overflow.load(Ordering::Relaxed), 8);
        assert_eq!(shared.garbage.load(Ordering::Relaxed), 1);
        let queued: Vec<f64> = receiver
            .try_iter()
            .filter_map(|m| match m {
                Message::Event(a) => Some(a.event.t),
                Message::End => None,
            })
            .collect();
        assert_eq!(queued, vec![0.0, 1.0]);
    }

    #[test]
    fn a_binary_stream_resynchronises_after_garbage() {
        let mut stream = Vec::new();
        stream.extend(baro(1.0));
        stream.extend(b"noise RN\x07 more noise");
        stream.extend(baro(2.0));
        let mut cut = baro(3.0);
        cut.truncate(9);
        stream.extend(cut);
        let shared = Shared::default();
        let (sender, receiver) = std::sync::mpsc::sync_channel(16);
        read_binary_stream(&mut std::io::Cursor::new(stream), &sender, &shared);
        let times: Vec<f64> = receiver
            .try_iter()
            .filter_map(|m| match m {
                Message::Event(a) => Some(a.event.t),
                Message::End => None,
            })
            .collect();
        assert_eq!(times, vec![1.0, 2.0]);
        assert!(
            shared.garbage.load(Ordering::Relaxed) >= 2,
            "noise and the cut record"
        );
    }

    #[test]
    fn latency_quantiles() {
        let mut latency = Latency::default();
        assert_eq!(latency.quantile_us(0.5), None);
        for us in 0..100u64 {
            latency.record(Duration::from_micros(us));
        }
        assert_eq!(latency.quantile_us(0.5), Some(50));
        assert_eq!(latency.quantile_us(0.99), Some(99));
        latency.record(Duration::from_secs(1));
        assert_eq!(latency.max_us(), 1_000_000);
        assert_eq!(latency.quantile_us(1.0), Some(1_000_000));
    }
}
