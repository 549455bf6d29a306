//! `relnav live`: the `relnav-live` command line run inside the Python
//! process, so that the live path has one implementation (the crate
//! `relnav-live`) whether started from Python or as its own binary.

use pyo3::prelude::*;

/// Runs `relnav-live` with `args` (program name first) until its input
/// ends or a limit is reached; Ctrl-C (a Python signal) stops it cleanly,
/// writing what it has. Returns the exit status.
#[pyfunction]
fn live_main(py: Python<'_>, args: Vec<String>) -> i32 {
    py.allow_threads(|| {
        let stop = || Python::with_gil(|py| py.check_signals().is_err());
        relnav_live::cli::main(args, &stop)
    })
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(live_main, m)?)?;
    Ok(())
}
