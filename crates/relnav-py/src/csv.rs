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

/// Powers of ten that are exact in f64.
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// `|value|`'s nine significant digits as an integer in [1e8, 1e9) and its
/// decimal exponent, rounding half to even as C's printf does; `None` when
/// the scaling is not a single exact power of ten (the caller formats
/// exactly instead). One multiplication (or division) by an exact power of
/// ten: the digits are C's except when the value lies within an ulp of a
/// rounding boundary.
fn nine_digits(magnitude: f64) -> Option<(u64, i32)> {
    let mut exponent = magnitude.log10().floor() as i32;
    for _ in 0..3 {
        let shift = 8 - exponent;
        let scaled = if shift >= 0 {
            magnitude * *POW10.get(shift as usize)?
        } else {
            magnitude / *POW10.get((-shift) as usize)?
        };
        if scaled >= 999_999_999.5 {
            if scaled.round_ties_even() >= 1e9 && scaled < 1e9 {
                return Some((100_000_000, exponent + 1));
            }
            exponent += 1;
            continue;
        }
        if scaled < 1e8 - 0.5 {
            exponent -= 1;
            continue;
        }
        let rounded = scaled.round_ties_even() as u64;
        return Some((rounded.max(100_000_000), exponent));
    }
    None
}

/// Appends `value` as C's `%.9g` writes it (see [`push_general`]), from
/// [`nine_digits`] when it applies.
fn push_general9(out: &mut String, scratch: &mut String, value: f64) {
    let Some((mut digits, exponent)) = (value.is_finite() && value != 0.0)
        .then(|| nine_digits(value.abs()))
        .flatten()
    else {
        return push_general(out, scratch, value, 9);
    };
    if value < 0.0 {
        out.push('-');
    }
    let mut text = [0u8; 9];
    for k in (0..9).rev() {
        text[k] = b'0' + (digits % 10) as u8;
        digits /= 10;
    }
    let mut n = 9;
    while n > 1 && text[n - 1] == b'0' {
        n -= 1;
    }
    let significant = &text[..n];
    if !(-4..9).contains(&exponent) {
        out.push(significant[0] as char);
        if n > 1 {
            out.push('.');
            significant[1..].iter().for_each(|&d| out.push(d as char));
        }
        let sign = if exponent < 0 { '-' } else { '+' };
        let _ = write!(out, "e{sign}{:02}", exponent.abs());
    } else {
        push_fixed(out, significant, exponent);
    }
}

/// Appends the significant `digits` (no trailing zeros) of a number with
/// decimal `exponent` (its first digit's place) in fixed-point notation.
fn push_fixed(out: &mut String, digits: &[u8], exponent: i32) {
    if exponent >= 0 {
        let whole = exponent as usize + 1;
        let (integer, fraction) = digits.split_at(whole.min(digits.len()));
        integer.iter().for_each(|&d| out.push(d as char));
        (integer.len()..whole).for_each(|_| out.push('0'));
        if !fraction.is_empty() {
            out.push('.');
            fraction.iter().for_each(|&d| out.push(d as char));
        }
    } else {
        out.push_str("0.");
        (0..(-exponent - 1)).for_each(|_| out.push('0'));
        digits.iter().for_each(|&d| out.push(d as char));
    }
}

/// Appends `value` as C's `%.{digits}g` writes it (trailing zeros dropped,
/// an exponent of at least two digits), the format of relnav's CSV values.
/// The value is formatted once, in scientific notation (correctly rounded
/// to `digits` significant digits); the fixed-point form, when `%g` picks
/// it, is those same digits with the point moved.
fn push_general(out: &mut String, scratch: &mut String, value: f64, digits: usize) {
    if !value.is_finite() {
        let _ = write!(out, "{value}");
        return;
    }
    if value == 0.0 {
        out.push_str(if value.is_sign_negative() { "-0" } else { "0" });
        return;
    }
    let precision = digits.max(1) - 1;
    scratch.clear();
    let _ = write!(scratch, "{value:.precision$e}");
    let (mantissa, exponent) = scratch.split_once('e').expect("{:e} has an exponent");
    let exponent: i32 = exponent.parse().expect("an integer exponent");
    if exponent < -4 || exponent >= digits as i32 {
        out.push_str(trim_zeros(mantissa));
        let sign = if exponent < 0 { '-' } else { '+' };
        let _ = write!(out, "e{sign}{:02}", exponent.abs());
        return;
    }
    let (negative, mantissa) = match mantissa.strip_prefix('-') {
        Some(rest) => (true, rest),
        None => (false, mantissa),
    };
    // The significant digits, without the point: "d" + "ddddddd".
    let mut significant = [0u8; 32];
    let mut n = 0;
    for &b in mantissa.as_bytes() {
        if b != b'.' && n < significant.len() {
            significant[n] = b;
            n += 1;
        }
    }
    // Trailing zeros of the digits are dropped (the point never needs them).
    while n > 1 && significant[n - 1] == b'0' {
        n -= 1;
    }
    if negative {
        out.push('-');
    }
    push_fixed(out, &significant[..n], exponent);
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
        let mut scratch = String::with_capacity(32);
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
                    if digits == 9 {
                        push_general9(&mut out, &mut scratch, value);
                    } else {
                        push_general(&mut out, &mut scratch, value, digits);
                    }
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
        let cases: [(f64, &str); 16] = [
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
            (100.0, "100"),
            (-12.5, "-12.5"),
            (0.0001, "0.0001"),
            (120000000.0, "120000000"),
        ];
        let mut scratch = String::new();
        for (value, expected) in cases {
            let mut out = String::new();
            push_general(&mut out, &mut scratch, value, 9);
            assert_eq!(out, expected, "{value}");
            let mut fast = String::new();
            push_general9(&mut fast, &mut scratch, value);
            assert_eq!(fast, expected, "{value} (nine digits)");
        }
    }
}
