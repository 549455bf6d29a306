"""Read and write relnav logs and estimate files (docs/log-format.md).

A log is a folder: ``rig.yaml`` (antenna geometry and engine settings),
``uwb.csv`` (required) and any of the other sensor CSVs, plus ``truth.csv``
when motion capture is available. Each CSV has a header row that starts with
the documented column names, in order; further columns are ignored. Time
``t`` is in seconds on one clock shared by all files; units are SI;
quaternions are Hamilton, stored w-first.

Reading is vectorised (pandas' C parser into float64 arrays) and strict:
every problem is a :class:`~relnav.errors.RelnavError` whose message is
``path:LINE: problem`` with the 1-based line of the file (the header is
line 1), so a user can open the file at the line. Line numbers are only
worked out when something is wrong, which keeps the good path fast.

Writing builds the CSV text with one ``%``-formatting call per block of rows
(C speed, no Python loop per row). Times are written with ``%.6f`` (a
microsecond, also for Unix times ~1.5e9 s), other values with ``%.9g``.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from relnav import config as _config
from relnav.errors import RelnavError

__all__ = [
    "ESTIMATE_COVARIANCE_COLUMNS",
    "ESTIMATE_VARIANCE_COLUMNS",
    "MAX_RANGE_M",
    "STREAM_COLUMNS",
    "TRUTH_COLUMNS",
    "Log",
    "read_estimate",
    "read_log",
    "read_truth",
    "write_estimate",
    "write_log",
]

STREAM_COLUMNS: dict[str, tuple[str, ...]] = {
    # indices into rig.yaml's requesters_b / responders_t; range in m
    "uwb": ("t", "requester", "responder", "range"),
    # gyro rad/s, specific force m/s^2, both in the body frame b
    "imu": ("t", "gyro_x", "gyro_y", "gyro_z", "acc_x", "acc_y", "acc_z"),
    # de-rotated flow = body velocity over ground / height, 1/s; quality unitless
    "flow": ("t", "flow_x", "flow_y", "quality"),
    # m, along body -z
    "rangefinder": ("t", "range"),
    # m, unknown offset
    "baro": ("t", "altitude"),
    # body frame, any unit
    "mag": ("t", "mag_x", "mag_y", "mag_z"),
    # q_wb from an external AHRS, Hamilton, w-first
    "attitude": ("t", "qw", "qx", "qy", "qz"),
    # q_wt as received over UWB, Hamilton, w-first
    "target": ("t", "qw", "qx", "qy", "qz"),
    # indices into requesters_b / responders_t; diff = |p_a - r_b| - |p_a - r_a|, m
    "tdoa": ("t", "requester", "responder_a", "responder_b", "diff"),
}
"""Stream name -> its leading CSV columns (``LOG/<name>.csv``), in order."""

TRUTH_COLUMNS: tuple[str, ...] = (
    "t",
    "px",
    "py",
    "pz",
    "vx",
    "vy",
    "vz",
    "qw",
    "qx",
    "qy",
    "qz",
)
"""``truth.csv``: p_tb_w (m), v_tb_w (m/s), q_wb (Hamilton, w-first)."""

ESTIMATE_VARIANCE_COLUMNS: tuple[str, ...] = (
    "var_px",
    "var_py",
    "var_pz",
    "var_vx",
    "var_vy",
    "var_vz",
)
"""Covariance diagonal of an estimate file, m^2 and (m/s)^2, world frame."""

ESTIMATE_COVARIANCE_COLUMNS: tuple[str, ...] = ("cov_pxpy", "cov_pxpz", "cov_pypz")
"""Position covariance off-diagonal of an estimate file, m^2, world frame."""

_UWB_INDEX_COLUMNS = {"requester": "requesters_b", "responder": "responders_t"}
_INDEX_COLUMNS = {
    "uwb": _UWB_INDEX_COLUMNS,
    "tdoa": {
        "requester": "requesters_b",
        "responder_a": "responders_t",
        "responder_b": "responders_t",
    },
}
UWB_STREAMS = ("uwb", "tdoa")
"""The UWB streams: every log needs at least one of them."""
MAX_RANGE_M = 1000.0
"""Largest UWB range accepted, m: the engine counts longer ones as invalid
(docs/models.md); in a file they are a corrupt value, not a measurement."""
_QUATERNION_COLUMNS = ("qw", "qx", "qy", "qz")
_TIME_FORMAT = "%.6f"
_VALUE_FORMAT = "%.9g"
_INDEX_FORMAT = "%d"
_ROWS_PER_BLOCK = 20_000


@dataclass
class Log:
    """One recorded or simulated run, as read from its folder.

    Attributes:
        path: the log folder.
        rig: ``rig.yaml``, checked, numbers as floats (docs/engine-api.md).
        streams: stream name -> float64 array (n, k), C-contiguous, columns
            exactly ``STREAM_COLUMNS[name]``; only the streams present.
        truth: ``truth.csv`` as (n, 11) float64 (``TRUTH_COLUMNS``), or None.
    """

    path: Path
    rig: dict[str, Any]
    streams: dict[str, np.ndarray]
    truth: np.ndarray | None = None


# --------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------


def read_log(folder: str | os.PathLike[str]) -> Log:
    """Read a log folder: ``rig.yaml``, ``uwb.csv``, and the optional files.

    Raises:
        RelnavError: ``path:LINE: problem`` for a missing folder, rig file or
            ``uwb.csv``; a header that does not start with the documented
            columns in order; text, a missing value, NaN or Inf where a
            number belongs; no data rows; time going backwards (``uwb.csv``
            may repeat a time, the other files must strictly increase); an
            antenna index that is not an integer or not in ``rig.yaml``; a
            negative range or one beyond ``MAX_RANGE_M``; the same antenna
            pair twice at the same time in ``uwb.csv``; a zero quaternion.
    """
    folder = Path(folder)
    if not folder.exists():
        raise RelnavError("log folder not found", folder)
    if not folder.is_dir():
        raise RelnavError("not a folder (a log is a folder with rig.yaml and uwb.csv)", folder)
    rig = _config.load_rig(folder / "rig.yaml")

    streams: dict[str, np.ndarray] = {}
    if not any((folder / f"{name}.csv").exists() for name in UWB_STREAMS):
        raise RelnavError(
            "file not found (every log needs uwb.csv or tdoa.csv)", folder / "uwb.csv"
        )
    for name, columns in STREAM_COLUMNS.items():
        path = folder / f"{name}.csv"
        if not path.exists():
            continue
        values, _ = _read_table(path, columns)
        _check_rows(name, values, rig, path, _FileLines(path))
        streams[name] = values

    truth = read_truth(folder) if (folder / "truth.csv").exists() else None
    return Log(folder, rig, streams, truth)


def read_truth(path: str | os.PathLike[str]) -> np.ndarray:
    """Read motion-capture truth: ``LOG/truth.csv``, or a CSV file given directly.

    Returns:
        (n, 11) float64 array, columns ``TRUTH_COLUMNS``: t (s), p_tb_w (m),
        v_tb_w (m/s), q_wb (Hamilton, w-first).
    """
    path = Path(path)
    if path.is_dir():
        path = path / "truth.csv"
    if not path.exists():
        raise RelnavError("file not found (needed for the truth)", path)
    values, _ = _read_table(path, TRUTH_COLUMNS)
    _check_rows("truth", values, None, path, _FileLines(path))
    return values


def read_estimate(path: str | os.PathLike[str]) -> tuple[np.ndarray, list[str]]:
    """Read an estimate file written by ``relnav run`` (or another tool).

    The header must start with ``TRUTH_COLUMNS``; every further column is
    read too (normally ``var_px .. var_vz`` and ``cov_pxpy, cov_pxpz,
    cov_pypz``, which files from other tools may lack). All values must be
    finite numbers and ``t`` must strictly increase.

    Returns:
        (values (n, k) float64, the k column names).
    """
    path = Path(path)
    if not path.exists():
        raise RelnavError("file not found", path)
    values, header = _read_table(path, TRUTH_COLUMNS, keep_extra=True)
    _check_rows("estimate", values, None, path, _FileLines(path))
    return values, header


class _FileLines:
    """Maps a data row index to its 1-based file line, skipping blank lines
    as pandas does. Scans the file only when asked, i.e. on an error."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def __call__(self, row: int) -> int | None:
        seen = -1
        with open(self.path, encoding="utf-8-sig", errors="replace") as stream:
            stream.readline()  # header, line 1
            for line_number, line in enumerate(stream, start=2):
                if line.strip():
                    seen += 1
                    if seen == row:
                        return line_number
        return None


def _read_header(path: Path) -> list[str]:
    try:
        with open(path, encoding="utf-8-sig") as stream:
            first = stream.readline()
    except IsADirectoryError:
        raise RelnavError("is a folder, expected a CSV file", path) from None
    except UnicodeDecodeError as exc:
        raise _not_utf8(path, exc) from None
    except OSError as exc:
        raise RelnavError(f"cannot read: {exc.strerror}", path) from None
    if not first:
        raise RelnavError("empty file (expected a header row)", path, 1)
    return [name.strip().strip('"').strip() for name in first.rstrip("\r\n").split(",")]


def _not_utf8(path: Path, exc: UnicodeDecodeError) -> RelnavError:
    """The error for a file that is not UTF-8, at the line of the first bad byte.

    ``exc`` may come from a decoder fed one buffer of the file, so the line
    is found by decoding the file's lines in turn.
    """
    with open(path, "rb") as stream:
        for line_number, raw in enumerate(stream, start=1):
            try:
                raw.decode("utf-8")
            except UnicodeDecodeError as bad:
                column = bad.start + 1
                return RelnavError(
                    f"not UTF-8 text (byte {raw[bad.start]:#04x} at column {column}: {bad.reason})",
                    path,
                    line_number,
                )
    return RelnavError(f"not UTF-8 text ({exc.reason})", path)


def _check_header(path: Path, header: Sequence[str], columns: Sequence[str]) -> None:
    wanted = ", ".join(columns)
    for position, name in enumerate(columns):
        if position < len(header) and header[position] == name:
            continue
        if name in header:
            raise RelnavError(
                f"column '{name}' is column {header.index(name) + 1}, expected column "
                f"{position + 1} (the header must start with: {wanted})",
                path,
                1,
            )
        raise RelnavError(
            f"missing column '{name}' (the header must start with: {wanted})", path, 1
        )


def _read_table(
    path: Path, columns: Sequence[str], *, keep_extra: bool = False
) -> tuple[np.ndarray, list[str]]:
    """Parse a CSV whose header starts with ``columns`` into finite float64."""
    header = _read_header(path)
    _check_header(path, header, columns)
    names = list(header if keep_extra else columns)
    try:
        frame = pd.read_csv(
            path,
            engine="c",
            header=0,
            usecols=range(len(names)),
            dtype=np.float64,
            skip_blank_lines=True,
            encoding="utf-8",
        )
        values = frame.to_numpy(dtype=np.float64)
        clean = bool(np.isfinite(values).all())
    except pd.errors.ParserError as exc:
        raise RelnavError(f"not valid CSV: {_first_line(exc)}", path) from None
    except UnicodeDecodeError as exc:
        raise _not_utf8(path, exc) from None
    except ValueError:  # text where a number belongs; located below
        values, clean = None, False
    if not clean:
        _raise_first_bad_value(path, names)
    if len(values) == 0:
        raise RelnavError("no data rows (the file has only its header)", path, 2)
    return np.ascontiguousarray(values), names


def _raise_first_bad_value(path: Path, names: Sequence[str]) -> None:
    """Find the first value that is not a finite number and raise for it."""
    text = pd.read_csv(
        path,
        engine="c",
        header=0,
        usecols=range(len(names)),
        dtype=str,
        keep_default_na=False,
        na_filter=False,
        skip_blank_lines=True,
        encoding="utf-8",
    )
    first_row, first_column = None, None
    for column in range(len(names)):
        raw = text.iloc[:, column]
        numbers = pd.to_numeric(raw, errors="coerce").to_numpy(dtype=np.float64)
        bad = np.flatnonzero(~np.isfinite(numbers))
        if bad.size and (first_row is None or bad[0] < first_row):
            first_row, first_column = int(bad[0]), column
    if first_row is None:
        raise RelnavError("cannot parse the numbers in this file", path)

    raw_value = text.iat[first_row, first_column]
    name = names[first_column]
    line = _FileLines(path)(first_row)
    if not isinstance(raw_value, str) or not raw_value.strip():
        fields = _field_count(path, line)
        short = (
            f" (the row has {fields} of the {len(names)} columns: cut short?)"
            if fields < len(names)
            else ""
        )
        problem = f"column '{name}': missing value{short}"
    else:
        shown = raw_value.strip()
        try:
            number = float(shown)
        except ValueError:
            problem = f"column '{name}': not a number: {shown!r}"
        else:
            spelled_out = shown.lower().lstrip("+-") in ("nan", "inf", "infinity")
            reads_as = "" if spelled_out else f" (reads as {number})"
            problem = f"column '{name}': {shown!r} is not finite{reads_as}"
    raise RelnavError(problem, path, line)


def _field_count(path: Path, line: int | None) -> int:
    """How many comma-separated fields line ``line`` of ``path`` has (0: unknown)."""
    if line is not None:
        with open(path, encoding="utf-8-sig", errors="replace") as stream:
            for line_number, text in enumerate(stream, start=1):
                if line_number == line:
                    return len(text.rstrip("\r\n").split(","))
    return 0


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _check_rows(
    name: str,
    values: np.ndarray,
    rig: Mapping[str, Any] | None,
    path: Path,
    line_of: Callable[[int], int | None],
) -> None:
    """The log format's rules on rows, beyond "finite numbers".

    ``name`` is a stream name, ``"truth"`` or ``"estimate"``; ``line_of``
    maps a row index to its file line for the message.
    """
    t = values[:, 0]
    step = np.diff(t)
    if name in UWB_STREAMS:
        # Several antenna pairs may range in the same instant; never backwards.
        backwards = np.flatnonzero(step < 0)
        if backwards.size:
            row = int(backwards[0]) + 1
            raise RelnavError(
                f"t = {float(t[row])!r} s is before the previous row's t = {float(t[row - 1])!r} s "
                "(time must not go backwards)",
                path,
                line_of(row),
            )
    else:
        stalled = np.flatnonzero(step <= 0)
        if stalled.size:
            row = int(stalled[0]) + 1
            raise RelnavError(
                f"t = {float(t[row])!r} s is not after the previous row's t = {float(t[row - 1])!r} s "
                "(time must strictly increase)",
                path,
                line_of(row),
            )

    if name in UWB_STREAMS:
        assert rig is not None
        for column, (index_name, rig_key) in enumerate(_INDEX_COLUMNS[name].items(), 1):
            index = values[:, column]
            count = len(rig[rig_key])
            not_integer = np.flatnonzero(index != np.round(index))
            unknown = np.flatnonzero((index < 0) | (index >= count))
            first = min((int(bad[0]) for bad in (not_integer, unknown) if bad.size), default=None)
            if first is None:
                continue
            if index[first] != round(index[first]):
                problem = f"{index_name} {index[first]:g} is not an antenna index (an integer)"
            else:
                problem = (
                    f"unknown {index_name} {index[first]:g}: rig.yaml has {count} "
                    f"{rig_key} (indices 0..{count - 1})"
                )
            raise RelnavError(problem, path, line_of(first))
    if name == "tdoa":
        same = np.flatnonzero(values[:, 2] == values[:, 3])
        if same.size:
            row = int(same[0])
            raise RelnavError(
                f"responder_a and responder_b are both {values[row, 2]:g}", path, line_of(row)
            )
        absurd = np.flatnonzero(np.abs(values[:, 4]) > MAX_RANGE_M)
        if absurd.size:
            row = int(absurd[0])
            raise RelnavError(
                f"difference {values[row, 4]:g} m is beyond ±{MAX_RANGE_M:g} m", path, line_of(row)
            )
    if name == "uwb":
        negative = np.flatnonzero(values[:, 3] < 0)
        if negative.size:
            row = int(negative[0])
            raise RelnavError(f"negative range {values[row, 3]:g} m", path, line_of(row))
        absurd = np.flatnonzero(values[:, 3] > MAX_RANGE_M)
        if absurd.size:
            row = int(absurd[0])
            raise RelnavError(
                f"range {values[row, 3]:g} m is beyond {MAX_RANGE_M:g} m (a corrupt value, "
                "not a UWB range)",
                path,
                line_of(row),
            )
        _check_duplicate_pairs(values, path, line_of)

    if name in ("attitude", "target", "truth", "estimate"):
        start = 7 if name in ("truth", "estimate") else 1
        norm = np.linalg.norm(values[:, start : start + 4], axis=1)
        zero = np.flatnonzero(norm < 1e-12)
        if zero.size:
            raise RelnavError("quaternion (qw, qx, qy, qz) is zero", path, line_of(int(zero[0])))


def _check_duplicate_pairs(
    values: np.ndarray, path: Path, line_of: Callable[[int], int | None]
) -> None:
    """One antenna pair ranges once per instant: a repeat is a duplicated row."""
    if not (np.diff(values[:, 0]) == 0).any():  # the usual case: no shared instant
        return
    t, pair = values[:, 0], values[:, 1] * (values[:, 2].max() + 1) + values[:, 2]
    # rows sorted by (t, pair), stable, so each repeat follows its first row
    order = np.lexsort((pair, t))
    same = (np.diff(t[order]) == 0) & (np.diff(pair[order]) == 0)
    if not same.any():
        return
    repeats = order[1:][same]
    firsts = order[:-1][same]
    at = int(np.argmin(repeats))
    row, first = int(repeats[at]), int(firsts[at])
    raise RelnavError(
        f"requester {values[row, 1]:g} -> responder {values[row, 2]:g} at t = "
        f"{float(t[row])!r} s again (first on line {line_of(first)}): a duplicated row",
        path,
        line_of(row),
    )


# --------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------


def write_log(
    folder: str | os.PathLike[str],
    rig: Mapping[str, Any],
    streams: Mapping[str, np.ndarray],
    truth: np.ndarray | None = None,
) -> Path:
    """Write a log folder that :func:`read_log` reads back.

    Args:
        folder: created if needed. The files written replace any of the same
            name; another log's stream file left there is an error.
        rig: the ``rig.yaml`` contents (engine keys, docs/engine-api.md);
            numpy arrays and scalars are fine.
        streams: stream name -> (n, k) array with exactly the columns of
            ``STREAM_COLUMNS[name]``; ``"uwb"`` is required.
        truth: (n, 11) array of ``TRUTH_COLUMNS``, or None.

    Returns:
        The folder.

    Raises:
        ValueError: an unknown stream, no ``uwb``, or a wrongly shaped array.
        RelnavError: a bad rig, rows ``read_log`` would reject (named by
            the file and line they would have), or a stream file in the
            folder that is not part of this log.
    """
    folder = Path(folder)
    unknown = sorted(set(streams) - set(STREAM_COLUMNS))
    if unknown:
        raise ValueError(f"unknown streams {unknown}; known: {list(STREAM_COLUMNS)}")
    if not any(name in streams for name in UWB_STREAMS):
        raise ValueError("a log needs a 'uwb' or a 'tdoa' stream")

    plain_rig = _plain(rig)
    checked_rig = _config.validate(plain_rig, default_path=str(folder / "rig.yaml"))

    tables: list[tuple[str, Path, tuple[str, ...], np.ndarray]] = []
    for name, columns in STREAM_COLUMNS.items():
        if name in streams:
            tables.append((name, folder / f"{name}.csv", columns, streams[name]))
    if truth is not None:
        tables.append(("truth", folder / "truth.csv", TRUTH_COLUMNS, truth))

    arrays = []
    for name, path, columns, data in tables:
        values = _as_table(name, data, len(columns))
        _check_finite(values, columns, path)
        _check_rows(name, values, checked_rig, path, lambda row: row + 2)
        arrays.append(values)

    # A file left from another log would silently become part of this one.
    written = {path.name for _, path, _, _ in tables}
    for other in [*STREAM_COLUMNS, "truth"]:
        stale = folder / f"{other}.csv"
        if stale.name not in written and stale.exists():
            raise RelnavError(
                f"the folder already holds {stale.name}, which this log does not have "
                "(remove it or write the log elsewhere)",
                stale,
            )

    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / "rig.yaml", "w", encoding="utf-8") as stream:
        yaml.dump(plain_rig, stream, Dumper=_RigDumper, sort_keys=False, default_flow_style=False)
    for (name, path, columns, _), values in zip(tables, arrays):
        formats = [_column_format(name, column) for column in columns]
        _write_table(path, columns, values, formats)
    return folder


def write_estimate(path: str | os.PathLike[str], est: np.ndarray, columns: Sequence[str]) -> Path:
    """Write an estimate file: ``TRUTH_COLUMNS``, then variances and extras.

    Args:
        path: the CSV file; its folder is created if needed.
        est: (m, k) float array, one row per output time.
        columns: the k column names, starting with ``TRUTH_COLUMNS`` (the
            engine's ``ESTIMATE_COLUMNS``).

    Raises:
        ValueError: a shape or column list that does not fit.
        RelnavError: a non-finite value (an engine fault, named by row time).
    """
    path = Path(path)
    columns = [str(name) for name in columns]
    if tuple(columns[: len(TRUTH_COLUMNS)]) != TRUTH_COLUMNS:
        raise ValueError(f"estimate columns must start with {list(TRUTH_COLUMNS)}, got {columns}")
    values = _as_table("estimate", est, len(columns))
    finite = np.isfinite(values)
    if not finite.all():
        row, column = (int(i) for i in np.argwhere(~finite)[0])
        raise RelnavError(
            f"estimate row {row} (t = {float(values[row, 0])!r} s) has {columns[column]} = "
            f"{values[row, column]} (the engine produced a non-finite value)",
            path,
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    formats = [_TIME_FORMAT] + [_VALUE_FORMAT] * (len(columns) - 1)
    _write_table(path, columns, values, formats)
    return path


def _as_table(name: str, data: Any, width: int) -> np.ndarray:
    values = np.asarray(data, dtype=np.float64)
    if values.ndim != 2 or values.shape[1] != width:
        raise ValueError(f"{name}: expected an (n, {width}) array, got shape {values.shape}")
    if values.shape[0] == 0:
        raise ValueError(f"{name}: no rows")
    return np.ascontiguousarray(values)


def _check_finite(values: np.ndarray, columns: Sequence[str], path: Path) -> None:
    finite = np.isfinite(values)
    if not finite.all():
        row, column = (int(i) for i in np.argwhere(~finite)[0])
        raise RelnavError(
            f"column '{columns[column]}': {values[row, column]} is not finite",
            path,
            row + 2,
        )


def _column_format(stream: str, column: str) -> str:
    if column == "t":
        return _TIME_FORMAT
    if column in _INDEX_COLUMNS.get(stream, {}):
        return _INDEX_FORMAT
    return _VALUE_FORMAT


def _write_table(
    path: Path, columns: Sequence[str], values: np.ndarray, formats: Sequence[str]
) -> None:
    # One %-format over a whole block of rows runs in C; np.savetxt formats
    # row by row in Python and takes about twice as long on large logs.
    row_format = ",".join(formats) + "\n"
    with open(path, "w", encoding="utf-8", newline="\n") as stream:
        stream.write(",".join(columns) + "\n")
        for start in range(0, len(values), _ROWS_PER_BLOCK):
            block = values[start : start + _ROWS_PER_BLOCK]
            stream.write((row_format * len(block)) % tuple(block.ravel().tolist()))


class _RigDumper(yaml.SafeDumper):
    """Mappings in block style, a list of numbers on one line: ``[x, y, z]``."""


def _represent_list(dumper: yaml.SafeDumper, items: list[Any]) -> yaml.Node:
    flat = all(not isinstance(item, (list, dict)) for item in items)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", items, flow_style=flat)


_RigDumper.add_representer(list, _represent_list)


def _plain(value: Any) -> Any:
    """Numpy arrays and scalars -> lists and Python numbers, for YAML."""
    if isinstance(value, Mapping):
        return {str(key): _plain(item) for key, item in value.items()}
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    if isinstance(value, np.generic):
        return value.item()
    return value
