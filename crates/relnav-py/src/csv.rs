//! The fast path of the front end's CSV reader: a block of whole lines of
//! numbers parsed into a float64 array in one call. Anything irregular (a
//! blank line, a field that is not a number, a row of another width) makes
//! it return `None`, and the Python reader parses the block line by line to
//! name the file, line and problem.

use std::fmt::Write as _;

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyBytes;

fn trim(field: &[u8]) -> &[u8] {
    let start = field
        .iter()
        .position(|b| !b.is_ascii_whitespace())
        .unwrap_or(field.len());
    let end = field
        .iter()
        .rposition(|b| !b.is_ascii_whitespace())
        .map_or(start, |k| k + 1);
    &field[start..end.max(start)]
}

/// Parses `data` (whole lines, `\n` or `\r\n` ended) of exactly `width`
/// comma-separated fields into `(rows, keep)` values of the first `keep`
/// fields; `None` when any line is not that.
fn parse_block(data: &[u8], width: usize, keep: usize) -> Option<(Vec<f64>, usize)> {
    let mut values = Vec::with_capacity(data.len() / 8);
    let mut rows = 0;
    for line in data.split(|&b| b == b'\n') {
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        if line.is_empty() {
            continue; // the end of the block (a blank line inside is caught below)
        }
        let mut fields = 0;
        for field in line.split(|&b| b == b',') {
            if fields < keep {
                let text = std::str::from_utf8(trim(field)).ok()?;
                if text.is_empty() {
                    return None;
                }
                values.push(text.parse::<f64>().ok()?);
            }
            fields += 1;
        }
        if fields != width {
            return None;
        }
        rows += 1;
    }
    // A blank line in the middle would have been skipped: count the lines.
    let lines = data.iter().filter(|&&b| b == b'\n').count()
        + usize::from(!data.is_empty() && !data.ends_with(b"\n"));
    (lines == rows).then_some((values, rows))
}

/// `parse_csv_block(data, width, keep)`: the (n, keep) float64 array of a
/// block of CSV lines with `width` fields each, or None (see the module).
#[pyfunction]
fn parse_csv_block<'py>(
    py: Python<'py>,
    data: &[u8],
    width: usize,
    keep: usize,
) -> PyResult<Option<Bound<'py, PyAny>>> {
    if keep == 0 || keep > width {
        return Ok(None);
    }
    let parsed = py.allow_threads(|| parse_block(data, width, keep));
    match parsed {
        None => Ok(None),
        Some((values, rows)) => Ok(Some(
            PyArray1::from_vec_bound(py, values)
                .reshape([rows, keep])?
                .into_any(),
        )),
    }
}

/// Appends `value` as C's `%.{digits}g` writes it (trailing zeros dropped,
/// an exponent of at least two digits), the format of relnav's CSV values.
fn push_general(out: &mut String, value: f64, digits: usize) {
    if !value.is_finite() {
        let _ = write!(out, "{value}");
        return;
    }
    if value == 0.0 {
        out.push_str(if value.is_sign_negative() { "-0" } else { "0" });
        return;
    }
    let precision = digits.max(1) - 1;
    let scientific = format!("{value:.precision$e}");
    let (mantissa, exponent) = scientific.split_once('e').expect("{:e} has an exponent");
    let exponent: i32 = exponent.parse().expect("an integer exponent");
    if exponent < -4 || exponent >= digits as i32 {
        out.push_str(trim_zeros(mantissa));
        let sign = if exponent < 0 { '-' } else { '+' };
        let _ = write!(out, "e{sign}{:02}", exponent.abs());
    } else {
        let decimals = (precision as i32 - exponent).max(0) as usize;
        let fixed = format!("{value:.decimals$}");
        out.push_str(trim_zeros(&fixed));
    }
}

fn trim_zeros(text: &str) -> &str {
    if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.')
    } else {
        text
    }
}

/// `format_csv_rows(rows, time_decimals, digits)`: CSV lines of `rows`, the
/// first column as `%.{time_decimals}f`, the others as `%.{digits}g`
/// (relnav's estimate file format), as bytes.
#[pyfunction]
fn format_csv_rows<'py>(
    py: Python<'py>,
    rows: PyReadonlyArray2<'py, f64>,
    time_decimals: usize,
    digits: usize,
) -> Bound<'py, PyBytes> {
    let view = rows.as_array();
    let text = py.allow_threads(|| {
        let mut out = String::with_capacity(view.len() * 12);
        for row in view.rows() {
            for (k, &value) in row.iter().enumerate() {
                if k == 0 {
                    if value.is_finite() {
                        let _ = write!(out, "{value:.time_decimals$}");
                    } else {
                        let _ = write!(out, "{value}");
                    }
                } else {
                    out.push(',');
                    push_general(&mut out, value, digits);
                }
            }
            out.push('\n');
        }
        out
    });
    PyBytes::new_bound(py, text.as_bytes())
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(parse_csv_block, m)?)?;
    m.add_function(wrap_pyfunction!(format_csv_rows, m)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn regular_lines_parse_and_irregular_ones_do_not() {
        let (v, n) = parse_block(b"1,2,x\n3, 4 ,y\r\n", 3, 2).unwrap();
        assert_eq!((v, n), (vec![1.0, 2.0, 3.0, 4.0], 2));
        assert!(parse_block(b"1,2\n\n3,4\n", 2, 2).is_none());
        assert!(parse_block(b"1,2\n3\n", 2, 2).is_none());
        assert!(parse_block(b"1,a\n", 2, 2).is_none());
        assert!(parse_block(b"1,2,3\n", 2, 2).is_none());
        assert!(parse_block(b"1,\n", 2, 2).is_none());
        assert_eq!(parse_block(b"", 2, 2).unwrap().1, 0);
    }

    #[test]
    fn values_are_written_as_c_writes_percent_9g() {
        let cases: [(f64, &str); 12] = [
            (0.1, "0.1"),
            (1.0, "1"),
            (-0.0, "-0"),
            (1e-5, "1e-05"),
            (0.000123, "0.000123"),
            (123456789012.0, "1.23456789e+11"),
            (123456789.0, "123456789"),
            (1234567890.0, "1.23456789e+09"),
            (9.9999999999, "10"),
            (-2.5e-7, "-2.5e-07"),
            (0.30000000000000004, "0.3"),
            (1.234567891234, "1.23456789"),
        ];
        for (value, expected) in cases {
            let mut out = String::new();
            push_general(&mut out, value, 9);
            assert_eq!(out, expected, "{value}");
        }
    }
}
