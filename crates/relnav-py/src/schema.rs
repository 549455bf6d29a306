//! The configuration schema (`relnav::config::SCHEMA`) for Python, and the
//! one check of a configuration: serde's parse and `Config::validate`, with
//! serde's errors told in the schema's words and located by key path, so
//! that the front end only has to map the path to its YAML file and line.

use pyo3::prelude::*;
use serde_json::{json, Map, Value as Json};

use relnav::config::{self, Kind, Value, SCHEMA};
use relnav::Config;

/// A key's value as JSON.
fn value_json(value: &Value) -> Json {
    match value {
        Value::Number(v) => json!(v),
        Value::Count(v) => json!(v),
        Value::Bool(v) => json!(v),
        Value::Auto(v) => json!(v),
        Value::Choice(v) => json!(v),
        Value::Vector3(v) => json!(v),
        Value::Antennas(v) => json!(v),
        Value::PairMatrix(v) => json!(v),
    }
}

/// The schema as a JSON list: one object per key with `key`, `section`,
/// `name`, `type`, `default` (null when required), `required`, `unit`,
/// `min`, `min_exclusive`, `max`, `choices` and `description`.
pub(crate) fn schema_json() -> String {
    let keys: Vec<Json> = SCHEMA
        .iter()
        .map(|k| {
            let mut entry = Map::new();
            entry.insert("key".into(), json!(k.path));
            entry.insert("section".into(), json!(k.section()));
            entry.insert("name".into(), json!(k.name()));
            entry.insert("type".into(), json!(k.kind.name()));
            let default = if k.required {
                Json::Null
            } else {
                value_json(&k.default_value())
            };
            entry.insert("default".into(), default);
            entry.insert("required".into(), json!(k.required));
            entry.insert("unit".into(), json!(k.unit));
            let (min, exclusive, max) = match k.kind {
                Kind::Number(b) => (b.min, b.min_exclusive, b.max),
                Kind::Count { max } => (Some(0.0), false, Some(f64::from(max))),
                _ => (None, false, None),
            };
            entry.insert("min".into(), json!(min));
            entry.insert("min_exclusive".into(), json!(exclusive));
            entry.insert("max".into(), json!(max));
            let choices = match k.kind {
                Kind::Choice(options) => json!(options),
                _ => Json::Null,
            };
            entry.insert("choices".into(), choices);
            entry.insert("description".into(), json!(k.description));
            Json::Object(entry)
        })
        .collect();
    Json::Array(keys).to_string()
}

/// One step of a key path.
enum Step {
    Key(String),
    Index(usize),
}

fn path_text(steps: &[Step]) -> String {
    let mut text = String::new();
    for step in steps {
        match step {
            Step::Key(k) if text.is_empty() => text.push_str(k),
            Step::Key(k) => {
                text.push('.');
                text.push_str(k);
            }
            Step::Index(i) => text.push_str(&format!("[{i}]")),
        }
    }
    text
}

/// A value as the messages show it: `'abc' (text)`, `true (a boolean)`, ...
fn describe(value: Option<&Json>) -> String {
    match value {
        None | Some(Json::Null) => "nothing".to_string(),
        Some(Json::Bool(b)) => format!("{b} (a boolean)"),
        Some(Json::String(s)) => format!("'{s}' (text)"),
        Some(Json::Object(_)) => "a mapping".to_string(),
        Some(Json::Array(a)) => format!("a list of {}", a.len()),
        Some(Json::Number(n)) => n.to_string(),
    }
}

/// `(key path, problem)` for a serde error at `steps` in `document`.
fn explain(document: &Json, mut steps: Vec<Step>, serde_problem: &str) -> (String, String) {
    // unknown and missing keys: serde names them in its message
    let quoted = serde_problem.split('`').nth(1).unwrap_or("").to_string();
    let section = |steps: &[Step]| path_text(steps);
    if serde_problem.starts_with("unknown field") {
        if !matches!(steps.last(), Some(Step::Key(k)) if *k == quoted) {
            steps.push(Step::Key(quoted));
        }
        let known = config::names_in(&section(&steps[..steps.len() - 1])).join(", ");
        return (
            path_text(&steps),
            format!("unknown key (known here: {known})"),
        );
    }
    if serde_problem.starts_with("missing field") {
        steps.push(Step::Key(quoted));
        let path = path_text(&steps);
        let problem = match config::key(&path) {
            Some(k) if k.kind == Kind::Antennas => {
                "missing (a list of [x, y, z] antenna positions, m)".to_string()
            }
            _ => "missing".to_string(),
        };
        return (path, problem);
    }

    let mut value = Some(document);
    for step in &steps {
        value = value.and_then(|v| match step {
            Step::Key(k) => v.get(k),
            Step::Index(i) => v.get(*i),
        });
    }
    let path = path_text(&steps);
    let got = describe(value);
    if steps.is_empty() || !document.is_object() {
        let got = describe(Some(document));
        return (
            "(top level)".to_string(),
            format!("expected a mapping of keys, got {got}"),
        );
    }
    if config::sections().contains(&path.as_str()) {
        return (path, format!("expected a mapping of keys, got {got}"));
    }
    // the key is the longest named prefix; the rest are list indices
    let named = steps
        .iter()
        .take_while(|s| matches!(s, Step::Key(_)))
        .count();
    let depth = steps.len() - named;
    let Some(key) = config::key(&path_text(&steps[..named])) else {
        return (path, serde_problem.to_string());
    };
    let expected = match (key.kind, depth) {
        (Kind::Count { max }, 0) if value.is_some_and(|v| v.is_i64() || v.is_u64()) => {
            return (path, format!("must be in [0, {max}], got {got}"));
        }
        (kind, 0) => kind.expected(),
        (Kind::Antennas, 1) => Kind::Vector3.expected(),
        (Kind::PairMatrix, 1) => "a row of numbers".to_string(),
        _ => "a number".to_string(),
    };
    (path, format!("expected {expected}, got {got}"))
}

/// The configuration in `json`, parsed and validated, or `(key path,
/// problem)` for the first thing wrong with it.
pub(crate) fn check(json: &str) -> Result<Config, (String, String)> {
    let deserializer = &mut serde_json::Deserializer::from_str(json);
    let config: Config = serde_path_to_error::deserialize(deserializer).map_err(|e| {
        let steps = e
            .path()
            .iter()
            .filter_map(|segment| match segment {
                serde_path_to_error::Segment::Map { key } => Some(Step::Key(key.clone())),
                serde_path_to_error::Segment::Seq { index } => Some(Step::Index(*index)),
                _ => None,
            })
            .collect();
        let inner = e.into_inner().to_string();
        // serde_json's " at line L column C" points into JSON the user
        // never wrote (the front end made it from YAML): cut it.
        let problem = inner.split(" at line ").next().unwrap_or(&inner);
        match serde_json::from_str::<Json>(json) {
            Ok(document) => explain(&document, steps, problem),
            Err(_) => (String::new(), format!("not JSON: {problem}")),
        }
    })?;
    config.validate().map_err(|e| (e.key, e.problem))?;
    Ok(config)
}

/// The configuration schema as a JSON list (see `schema_json`).
#[pyfunction]
fn config_schema() -> String {
    schema_json()
}

/// Checks a configuration: None when the engine accepts it, else
/// `(key path, problem)`, e.g. `("noise.uwb_range", "must be > 0, got -1")`.
#[pyfunction]
fn check_config(config_json: &str) -> Option<(String, String)> {
    check(config_json).err()
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(config_schema, m)?)?;
    m.add_function(wrap_pyfunction!(check_config, m)?)?;
    Ok(())
}
