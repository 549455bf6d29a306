//! The fast path of the front end's CSV reader: a block of whole lines of
//! numbers parsed into a float64 array in one call. Anything irregular (a
//! blank line, a field that is not a number, a row of another width) makes
//! it return `None`, and the Python reader parses the block line by line to
//! name the file, line and problem.

use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;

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

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(parse_csv_block, m)?)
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
}
