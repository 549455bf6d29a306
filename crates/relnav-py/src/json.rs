//! The JSON documents the front end hands the engine, parsed and checked,
//! with errors as one line naming the key: `what: key.path: problem`.

use pyo3::exceptions::PyValueError;
use pyo3::PyResult;
use serde::de::DeserializeOwned;

use relnav::Config;
use relnav_sim::SimConfig;

/// `what: key: problem` for a JSON document that does not fit `T`.
pub(crate) fn parse<T: DeserializeOwned>(what: &str, json: &str) -> PyResult<T> {
    let deserializer = &mut serde_json::Deserializer::from_str(json);
    serde_path_to_error::deserialize(deserializer).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner().to_string();
        // serde_json's " at line L column C" points into JSON the user
        // never wrote (the front end made it from YAML or flags): cut it.
        let problem = inner
            .split(" at line ")
            .next()
            .unwrap_or(&inner)
            .to_string();
        if path == "." {
            PyValueError::new_err(format!("{what}: {problem}"))
        } else {
            PyValueError::new_err(format!("{what}: {path}: {problem}"))
        }
    })
}

/// The estimator's configuration, parsed and validated (`config: ...`).
pub(crate) fn parse_config(config_json: &str) -> PyResult<Config> {
    crate::schema::check(config_json)
        .map_err(|(key, problem)| PyValueError::new_err(format!("config: {key}: {problem}")))
}

/// A simulation configuration, parsed and validated (`simulation: ...`).
pub(crate) fn parse_sim(sim_json: &str) -> PyResult<SimConfig> {
    let sim: SimConfig = parse("simulation", sim_json)?;
    sim.validate()
        .map_err(|e| PyValueError::new_err(format!("simulation: {e}")))?;
    Ok(sim)
}
