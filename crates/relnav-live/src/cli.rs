//! The command line of `relnav-live` (and of `relnav live`, which calls
//! [`main`] through the Python bindings): arguments in, exit status out.
//! A bad argument or configuration is one line on stderr and status 2.

use std::net::{SocketAddr, ToSocketAddrs};
use std::path::PathBuf;

use clap::Parser;
use relnav::Config;

use crate::mavout::{Autopilot, MavlinkSettings, TimeBase};
use crate::{Input, Options};

/// Exit status of a bad argument or configuration.
pub const EXIT_BAD_INPUT: i32 = 2;

/// relnav in real time: sensor events in (UDP or stdin), estimates out
/// (CSV, UDP, MAVLink) at a set rate. Protocol and frames: docs/live.md.
#[derive(Parser, Debug)]
#[command(name = "relnav-live", version)]
struct Args {
    /// Engine configuration: the rig's keys as JSON (JSON is YAML, so a
    /// JSON rig.yaml works; `relnav live --write-config` converts a YAML rig).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Listen for events on this UDP address (one record per datagram).
    #[arg(long, value_name = "HOST:PORT", conflicts_with = "stdin")]
    listen: Option<String>,
    /// Read events from standard input: JSON lines, or binary records with --binary.
    #[arg(long)]
    stdin: bool,
    /// Standard input carries binary records back to back.
    #[arg(long, requires = "stdin")]
    binary: bool,
    /// Estimate rows per second (default: the configuration's filter.output_rate).
    #[arg(long, value_name = "HZ")]
    rate: Option<f64>,
    /// Events the queue between input and engine holds; a full queue drops
    /// (UDP, counted) or waits (stdin).
    #[arg(long, value_name = "N", default_value_t = 4096)]
    queue: usize,
    /// Write estimate rows to this CSV file (FILE.part until the run ends).
    #[arg(long, value_name = "FILE")]
    csv: Option<PathBuf>,
    /// Send estimate rows as JSON datagrams to this address.
    #[arg(long, value_name = "HOST:PORT")]
    udp_out: Option<String>,
    /// MAVLink link: udpout:HOST:PORT, udpin:HOST:PORT or serial:DEVICE:BAUD.
    #[arg(long, value_name = "ADDRESS")]
    mavlink: Option<String>,
    /// Which autopilot reads LANDING_TARGET: px4 or ardupilot.
    #[arg(long, value_name = "NAME", default_value = "px4")]
    autopilot: String,
    /// MAVLink messages to send, comma separated: landing_target, odometry.
    #[arg(long, value_name = "LIST", default_value = "landing_target,odometry")]
    messages: String,
    /// MAVLink system id (the vehicle's).
    #[arg(long, default_value_t = 1)]
    system_id: u8,
    /// MAVLink component id (191: onboard computer).
    #[arg(long, default_value_t = 191)]
    component_id: u8,
    /// LANDING_TARGET is withheld while the horizontal 1-sigma exceeds this, m.
    #[arg(long, value_name = "M", default_value_t = 0.5)]
    max_sigma: f64,
    /// MAVLink time_usec: sensor (the events' clock) or unix.
    #[arg(long, value_name = "BASE", default_value = "sensor")]
    time_base: String,
    /// Stop after this many seconds without input (once input has arrived).
    #[arg(long, value_name = "S")]
    idle_exit: Option<f64>,
    /// Stop after this many seconds in all.
    #[arg(long, value_name = "S")]
    max_runtime: Option<f64>,
    /// Stop after this many events.
    #[arg(long, value_name = "N")]
    max_events: Option<u64>,
    /// Write the run's statistics (counters, latency) as JSON to this file.
    #[arg(long, value_name = "FILE")]
    stats: Option<PathBuf>,
    /// Print the input protocol's sensors and fields, then exit.
    #[arg(long)]
    protocol: bool,
}

fn address(text: &str, what: &str) -> Result<SocketAddr, String> {
    text.to_socket_addrs()
        .map_err(|e| format!("{what} {text}: {e}"))?
        .next()
        .ok_or_else(|| format!("{what} {text}: no address"))
}

fn load_config(path: &PathBuf) -> Result<Config, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let deserializer = &mut serde_json::Deserializer::from_str(&text);
    let config: Config = serde_path_to_error::deserialize(deserializer).map_err(|e| {
        let at = e.path().to_string();
        let inner = e.into_inner().to_string();
        if at == "." {
            format!("{}: {inner}", path.display())
        } else {
            format!("{}: {at}: {inner}", path.display())
        }
    })?;
    config
        .validate()
        .map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(config)
}

fn options(args: &Args, config: &Config) -> Result<Options, String> {
    let input = match (&args.listen, args.stdin) {
        (Some(listen), false) => Input::Udp(address(listen, "listen")?),
        (None, true) => Input::Stdin {
            binary: args.binary,
        },
        _ => return Err("give the input: --listen HOST:PORT or --stdin".into()),
    };
    let autopilot = args.autopilot.parse::<Autopilot>()?;
    let time_base = args.time_base.parse::<TimeBase>()?;
    let mavlink = match &args.mavlink {
        Some(link) => {
            let mut landing_target = false;
            let mut odometry = false;
            for name in args.messages.split(',').map(str::trim) {
                match name {
                    "landing_target" => landing_target = true,
                    "odometry" => odometry = true,
                    other => {
                        return Err(format!(
                            "messages: unknown '{other}' (landing_target, odometry)"
                        ))
                    }
                }
            }
            if args.max_sigma.is_nan() || args.max_sigma <= 0.0 {
                return Err("max-sigma: must be a positive number of metres".into());
            }
            Some(MavlinkSettings {
                address: link.clone(),
                autopilot,
                landing_target,
                odometry,
                system_id: args.system_id,
                component_id: args.component_id,
                max_sigma: args.max_sigma,
            })
        }
        None => None,
    };
    if args.csv.is_none() && args.udp_out.is_none() && mavlink.is_none() {
        return Err("give at least one output: --csv, --udp-out or --mavlink".into());
    }
    for (value, what) in [
        (args.idle_exit, "idle-exit"),
        (args.max_runtime, "max-runtime"),
    ] {
        if value.is_some_and(|v| v.is_nan() || v <= 0.0) {
            return Err(format!("{what}: must be a positive number of seconds"));
        }
    }
    Ok(Options {
        input,
        rate: args.rate.unwrap_or(config.filter.output_rate),
        queue: args.queue,
        csv: args.csv.clone(),
        udp_out: args
            .udp_out
            .as_deref()
            .map(|a| address(a, "udp-out"))
            .transpose()?,
        mavlink,
        time_base,
        idle_exit: args.idle_exit,
        max_runtime: args.max_runtime,
        max_events: args.max_events,
    })
}

/// Runs the command line `args` (the program name first); `stop` is asked
/// about ten times a second whether to end the run. Returns the exit status.
pub fn main(args: Vec<String>, stop: &dyn Fn() -> bool) -> i32 {
    let args = match Args::try_parse_from(args) {
        Ok(args) => args,
        Err(e) => {
            let status = if e.use_stderr() { EXIT_BAD_INPUT } else { 0 };
            if status == 0 {
                print!("{e}");
            } else {
                let first = e.to_string();
                let first = first.lines().next().unwrap_or("bad arguments");
                eprintln!(
                    "relnav-live: {} (see --help)",
                    first.trim_start_matches("error: ")
                );
            }
            return status;
        }
    };
    if args.protocol {
        print!("{}", crate::protocol::describe());
        return 0;
    }
    match run(&args, stop) {
        Ok(()) => 0,
        Err(message) => {
            eprintln!("relnav-live: {message}");
            EXIT_BAD_INPUT
        }
    }
}

fn run(args: &Args, stop: &dyn Fn() -> bool) -> Result<(), String> {
    let path = args
        .config
        .as_ref()
        .ok_or("give the engine configuration: --config FILE")?;
    let config = load_config(path)?;
    let options = options(args, &config)?;
    let stats = crate::run(config, options, stop)?;
    let json = stats.to_json();
    eprintln!(
        "relnav-live: {}: {} records, {} events, {} garbage, {} overflow, {} rows, latency p50 {} us p99 {} us",
        stats.ended_by,
        stats.received,
        stats.events,
        stats.garbage,
        stats.overflow,
        stats.rows,
        stats.latency.quantile_us(0.5).map_or("-".into(), |v| v.to_string()),
        stats.latency.quantile_us(0.99).map_or("-".into(), |v| v.to_string()),
    );
    if let Some(path) = &args.stats {
        let mut part = path.clone().into_os_string();
        part.push(".part");
        let text = serde_json::to_string_pretty(&json).expect("plain JSON") + "\n";
        std::fs::write(&part, text).map_err(|e| format!("{}: {e}", path.display()))?;
        std::fs::rename(&part, path).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    Ok(())
}
