//! The live input protocol: one sensor event per UDP datagram or stdin
//! record, as a JSON object or a compact binary record (docs/live.md).
//!
//! Sensor names and their fields are the engine's own
//! ([`Sensor::ALL`], [`Sensor::name`], [`Sensor::columns`]): a stream the
//! engine gains is spoken here with no change to this file.
//!
//! JSON: `{"sensor": "uwb", "t": 12.5, "requester": 0, "responder": 1,
//! "range": 3.02}` — the key `sensor` and exactly the stream's columns, every
//! value a number.
//!
//! Binary, little-endian, `5 + n + 8 k` bytes:
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 2 | magic `b"RN"` |
//! | 2 | 1 | version, 1 |
//! | 3 | 1 | `n`, length of the sensor name |
//! | 4 | n | the sensor name, ASCII |
//! | 4 + n | 1 | `k`, the number of values (the stream's column count) |
//! | 5 + n | 8 k | the values as f64, in the stream's column order, `t` first |

use relnav::event::{Event, Sensor};

/// First two bytes of a binary record.
pub const MAGIC: [u8; 2] = *b"RN";
/// Version byte of the binary records this crate reads and writes.
pub const VERSION: u8 = 1;
/// Longest record read, bytes (the largest UDP payload).
pub const MAX_RECORD: usize = 65_507;

/// Why a record was dropped.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Garbage {
    /// Not a JSON object nor a binary record.
    Unrecognised,
    /// Shorter than its own header says.
    Truncated,
    /// A sensor name the engine does not have.
    UnknownSensor(String),
    /// Wrong fields or values for the sensor.
    BadFields(String),
}

impl std::fmt::Display for Garbage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Garbage::Unrecognised => write!(f, "neither a JSON object nor a binary record"),
            Garbage::Truncated => write!(f, "truncated record"),
            Garbage::UnknownSensor(name) => write!(f, "unknown sensor '{name}'"),
            Garbage::BadFields(what) => write!(f, "{what}"),
        }
    }
}

/// The event of one record (either form), or why it is garbage.
pub fn parse_record(bytes: &[u8]) -> Result<Event, Garbage> {
    if bytes.starts_with(&MAGIC) {
        let (event, used) = parse_binary(bytes)?;
        if used != bytes.len() {
            return Err(Garbage::BadFields(format!(
                "{} bytes after the record",
                bytes.len() - used
            )));
        }
        return Ok(event);
    }
    let text = trim_ascii(bytes);
    if text.first() == Some(&b'{') {
        return parse_json(text);
    }
    Err(Garbage::Unrecognised)
}

fn trim_ascii(bytes: &[u8]) -> &[u8] {
    let start = bytes
        .iter()
        .position(|b| !b.is_ascii_whitespace())
        .unwrap_or(bytes.len());
    let end = bytes
        .iter()
        .rposition(|b| !b.is_ascii_whitespace())
        .map_or(start, |i| i + 1);
    &bytes[start..end]
}

fn sensor_named(name: &str) -> Result<Sensor, Garbage> {
    Sensor::from_name(name).ok_or_else(|| Garbage::UnknownSensor(truncate(name)))
}

fn truncate(text: &str) -> String {
    text.chars().take(40).collect()
}

/// A JSON record: `{"sensor": NAME, COLUMN: number, ...}`.
pub fn parse_json(bytes: &[u8]) -> Result<Event, Garbage> {
    let value: serde_json::Map<String, serde_json::Value> =
        serde_json::from_slice(bytes).map_err(|_| Garbage::Unrecognised)?;
    let name = value
        .get("sensor")
        .and_then(|v| v.as_str())
        .ok_or_else(|| Garbage::BadFields("no string 'sensor'".into()))?;
    let sensor = sensor_named(name)?;
    let columns = sensor.columns();
    if value.len() != columns.len() + 1 {
        let extra: Vec<&str> = value
            .keys()
            .map(String::as_str)
            .filter(|k| *k != "sensor" && !columns.contains(k))
            .collect();
        return Err(Garbage::BadFields(format!(
            "{}: expected the keys sensor, {}{}",
            sensor.name(),
            columns.join(", "),
            if extra.is_empty() {
                String::new()
            } else {
                format!(" (unknown: {})", truncate(&extra.join(", ")))
            }
        )));
    }
    let mut row = vec![0.0; columns.len()];
    for (slot, column) in row.iter_mut().zip(columns) {
        *slot = value.get(*column).and_then(|v| v.as_f64()).ok_or_else(|| {
            Garbage::BadFields(format!(
                "{}: '{column}' missing or not a number",
                sensor.name()
            ))
        })?;
    }
    Event::from_row(sensor, &row).ok_or_else(|| Garbage::BadFields("wrong column count".into()))
}

/// A binary record at the start of `bytes`: the event and the bytes used.
pub fn parse_binary(bytes: &[u8]) -> Result<(Event, usize), Garbage> {
    if bytes.len() < 5 {
        return Err(Garbage::Truncated);
    }
    if bytes[..2] != MAGIC {
        return Err(Garbage::Unrecognised);
    }
    if bytes[2] != VERSION {
        return Err(Garbage::BadFields(format!(
            "binary version {} (this build reads {VERSION})",
            bytes[2]
        )));
    }
    let n = bytes[3] as usize;
    if bytes.len() < 5 + n {
        return Err(Garbage::Truncated);
    }
    let name = std::str::from_utf8(&bytes[4..4 + n])
        .map_err(|_| Garbage::BadFields("sensor name is not text".into()))?;
    let sensor = sensor_named(name)?;
    let k = bytes[4 + n] as usize;
    let width = sensor.columns().len();
    if k != width {
        return Err(Garbage::BadFields(format!(
            "{}: {k} values, the stream has {width} ({})",
            sensor.name(),
            sensor.columns().join(", ")
        )));
    }
    let start = 5 + n;
    let end = start + 8 * k;
    if bytes.len() < end {
        return Err(Garbage::Truncated);
    }
    let mut row = vec![0.0; k];
    for (slot, chunk) in row.iter_mut().zip(bytes[start..end].chunks_exact(8)) {
        *slot = f64::from_le_bytes(chunk.try_into().expect("8 bytes"));
    }
    let event = Event::from_row(sensor, &row)
        .ok_or_else(|| Garbage::BadFields("wrong column count".into()))?;
    Ok((event, end))
}

/// The binary record of one stream row (columns as [`Sensor::columns`]).
pub fn encode_binary(sensor: Sensor, row: &[f64], out: &mut Vec<u8>) {
    let name = sensor.name().as_bytes();
    out.extend_from_slice(&MAGIC);
    out.push(VERSION);
    out.push(name.len() as u8);
    out.extend_from_slice(name);
    out.push(row.len() as u8);
    for value in row {
        out.extend_from_slice(&value.to_le_bytes());
    }
}

/// The JSON record of one stream row (columns as [`Sensor::columns`]).
pub fn encode_json(sensor: Sensor, row: &[f64]) -> String {
    let mut map = serde_json::Map::new();
    map.insert("sensor".into(), sensor.name().into());
    for (column, value) in sensor.columns().iter().zip(row) {
        map.insert((*column).into(), (*value).into());
    }
    serde_json::Value::Object(map).to_string()
}

/// A description of every stream the engine takes, for `--protocol`.
pub fn describe() -> String {
    let mut out = String::from("sensor        fields (JSON keys; binary values in this order)\n");
    for sensor in Sensor::ALL {
        out.push_str(&format!(
            "{:<13} {}\n",
            sensor.name(),
            sensor.columns().join(", ")
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_stream_round_trips_in_both_forms() {
        for sensor in Sensor::ALL {
            let row: Vec<f64> = (0..sensor.columns().len())
                .map(|k| k as f64 + 0.25)
                .collect();
            let expected = Event::from_row(sensor, &row).unwrap();
            let mut binary = Vec::new();
            encode_binary(sensor, &row, &mut binary);
            assert_eq!(binary.len(), 5 + sensor.name().len() + 8 * row.len());
            assert_eq!(parse_record(&binary), Ok(expected));
            let json = encode_json(sensor, &row);
            assert_eq!(parse_record(json.as_bytes()), Ok(expected), "{json}");
        }
    }

    #[test]
    fn garbage_is_named() {
        let mut binary = Vec::new();
        encode_binary(Sensor::Baro, &[1.0, 2.0], &mut binary);
        for cut in 0..binary.len() {
            assert!(parse_record(&binary[..cut]).is_err(), "cut at {cut}");
        }
        assert_eq!(
            parse_record(br#"{"sensor":"sonar","t":1}"#),
            Err(Garbage::UnknownSensor("sonar".into()))
        );
        assert!(matches!(
            parse_record(br#"{"sensor":"baro","t":1,"altitude":"high"}"#),
            Err(Garbage::BadFields(_))
        ));
        assert!(matches!(
            parse_record(br#"{"sensor":"baro","t":1,"altitude":2,"x":3}"#),
            Err(Garbage::BadFields(_))
        ));
        assert_eq!(parse_record(b"\xff\xfe"), Err(Garbage::Unrecognised));
        assert_eq!(parse_record(b"{\"sensor\":"), Err(Garbage::Unrecognised));
    }
}
