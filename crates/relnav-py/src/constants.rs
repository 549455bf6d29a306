//! Constants defined once in Rust that the front end shares: the settling
//! time scoring skips, the paper's UWB ranging cycle and responder height,
//! the noise of the paper's logs the simulator's paper setup uses, the NEES
//! band probability, and the antenna-list limits of the configuration.

use pyo3::prelude::*;

use relnav_sim::{NoiseConfig, PAPER_UWB_CYCLE, PAPER_UWB_STEP_SPACING, RESPONDER_HEIGHT};

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("SETTLE_S", relnav_sim::scenarios::SETTLE)?;
    m.add("PAPER_UWB_CYCLE", PAPER_UWB_CYCLE)?;
    m.add("PAPER_UWB_STEP_SPACING", PAPER_UWB_STEP_SPACING)?;
    m.add("RESPONDER_HEIGHT", RESPONDER_HEIGHT)?;
    m.add(
        "PAPER_LOG_NOISE_JSON",
        serde_json::to_string(&NoiseConfig::paper_logs()).expect("plain numbers"),
    )?;
    m.add(
        "NEES_BAND_PROBABILITY",
        relnav::metrics::NEES_BAND_PROBABILITY,
    )?;
    m.add("MAX_ANTENNAS", relnav::config::MAX_ANTENNAS)?;
    m.add("DUPLICATE_ANTENNA_M", relnav::config::DUPLICATE_ANTENNA_M)?;
    Ok(())
}
