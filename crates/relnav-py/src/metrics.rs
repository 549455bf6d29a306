//! The scoring of `relnav::metrics` for the front end's `relnav eval`:
//! error statistics, the position NEES, the independent samples a
//! correlated series is worth, and χ² quantiles and bands.

use numpy::{
    PyArray1, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use relnav::metrics;

fn vectors(array: &PyReadonlyArray2<'_, f64>, what: &str) -> PyResult<Vec<[f64; 3]>> {
    let shape = array.shape();
    if shape[1] != 3 {
        return Err(PyValueError::new_err(format!(
            "{what}: expected an (n, 3) array, got ({}, {})",
            shape[0], shape[1]
        )));
    }
    Ok(array
        .as_array()
        .rows()
        .into_iter()
        .map(|r| [r[0], r[1], r[2]])
        .collect())
}

/// `{"rmse", "sd", "mean"}` per axis ([x, y, z]), `"rmse_3d"` and `"n"` of
/// (n, 3) errors `truth − estimate`; None when there are none.
#[pyfunction]
fn error_stats<'py>(
    py: Python<'py>,
    errors: PyReadonlyArray2<'py, f64>,
) -> PyResult<Option<Bound<'py, PyDict>>> {
    let errors = vectors(&errors, "errors")?;
    let Some(s) = metrics::error_stats(&errors) else {
        return Ok(None);
    };
    let out = PyDict::new_bound(py);
    out.set_item("rmse", s.rmse.to_vec())?;
    out.set_item("sd", s.sd.to_vec())?;
    out.set_item("mean", s.mean.to_vec())?;
    out.set_item("rmse_3d", s.rmse_3d)?;
    out.set_item("n", s.n)?;
    Ok(Some(out))
}

/// The NEES per row, or the first row whose covariance is not positive
/// definite.
type NeesOrBadRow<'py> = (Option<Bound<'py, PyArray1<f64>>>, Option<usize>);

/// `eᵀ P⁻¹ e` of (n, 3) errors and (n, 3, 3) covariances: `(nees, None)`,
/// or `(None, k)` when covariance k is not positive definite.
#[pyfunction]
fn position_nees<'py>(
    py: Python<'py>,
    errors: PyReadonlyArray2<'py, f64>,
    covariances: PyReadonlyArray3<'py, f64>,
) -> PyResult<NeesOrBadRow<'py>> {
    let errors = vectors(&errors, "errors")?;
    let shape = covariances.shape();
    if shape[0] != errors.len() || shape[1] != 3 || shape[2] != 3 {
        return Err(PyValueError::new_err(format!(
            "covariances: expected an ({}, 3, 3) array, got {shape:?}",
            errors.len()
        )));
    }
    let p = covariances.as_array();
    let covariances: Vec<[[f64; 3]; 3]> = (0..errors.len())
        .map(|k| std::array::from_fn(|i| std::array::from_fn(|j| p[[k, i, j]])))
        .collect();
    Ok(match metrics::nees(&errors, &covariances) {
        Ok(values) => (Some(PyArray1::from_vec_bound(py, values)), None),
        Err(k) => (None, Some(k)),
    })
}

/// How many independent samples a time-correlated series is worth.
#[pyfunction]
fn effective_sample_size(series: PyReadonlyArray1<'_, f64>) -> PyResult<usize> {
    Ok(metrics::effective_sample_size(series.as_slice()?))
}

/// χ² quantile at `probability` in (0, 1) for `dof` > 0 degrees of freedom.
#[pyfunction]
fn chi2_quantile(probability: f64, dof: f64) -> PyResult<f64> {
    metrics::chi2_quantile(probability, dof).ok_or_else(|| {
        PyValueError::new_err(format!(
            "chi2_quantile: needs a probability in (0, 1) and dof > 0, got {probability} and {dof}"
        ))
    })
}

/// Band holding, with `probability`, the mean of `count` independent
/// χ²(`dof`) samples.
#[pyfunction]
fn mean_chi2_band(count: usize, dof: usize, probability: f64) -> PyResult<(f64, f64)> {
    metrics::mean_chi2_band(count, dof, probability).ok_or_else(|| {
        PyValueError::new_err(format!(
            "mean_chi2_band: needs count, dof >= 1 and a probability in (0, 1), got {count}, {dof}, {probability}"
        ))
    })
}

/// The consistency test of a position NEES series: `{"mean",
/// "n_independent", "band": [low, high], "in_band"}`; None when empty.
#[pyfunction]
fn nees_consistency<'py>(
    py: Python<'py>,
    nees: PyReadonlyArray1<'py, f64>,
    probability: f64,
) -> PyResult<Option<Bound<'py, PyDict>>> {
    let Some(c) = metrics::nees_consistency(nees.as_slice()?, probability) else {
        return Ok(None);
    };
    let out = PyDict::new_bound(py);
    out.set_item("mean", c.mean)?;
    out.set_item("n_independent", c.n_independent)?;
    out.set_item("band", vec![c.band.0, c.band.1])?;
    out.set_item("in_band", c.in_band)?;
    Ok(Some(out))
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(error_stats, m)?)?;
    m.add_function(wrap_pyfunction!(position_nees, m)?)?;
    m.add_function(wrap_pyfunction!(effective_sample_size, m)?)?;
    m.add_function(wrap_pyfunction!(chi2_quantile, m)?)?;
    m.add_function(wrap_pyfunction!(mean_chi2_band, m)?)?;
    m.add_function(wrap_pyfunction!(nees_consistency, m)?)?;
    Ok(())
}
