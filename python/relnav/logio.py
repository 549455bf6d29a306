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

import csv
import math
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from relnav import config as _config
from relnav import native
from relnav.errors import RelnavError
from relnav.safeio import atomic_file, atomic_folder, check_input_file, input_exists

__all__ = [
    "ESTIMATE_COVARIANCE_COLUMNS",
    "ESTIMATE_PROTECTION_COLUMNS",
    "ESTIMATE_VARIANCE_COLUMNS",
    "MAX_MAG_FIELD",
    "MAX_POSITION_M",
    "MAX_RANGE_M",
    "MAX_TIME_S",
    "STREAM_COLUMNS",
    "STREAM_ORDER",
    "TRUTH_COLUMNS",
    "Log",
    "read_estimate",
    "read_log",
    "read_truth",
    "write_estimate",
    "write_log",
]

STREAM_ORDER: tuple[str, ...] = (
    "uwb",
    "imu",
    "flow",
    "rangefinder",
    "baro",
    "mag",
    "attitude",
    "target",
    "tdoa",
)
"""The order in which the front end lists a log's streams (the engine's own
order, ``_core.STREAMS``, is the order it processes them in)."""

STREAM_COLUMNS: dict[str, tuple[str, ...]] = {
    name: tuple(native.core().STREAMS[name]) for name in STREAM_ORDER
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

ESTIMATE_PROTECTION_COLUMNS: tuple[str, ...] = ("hpl", "vpl")
"""Horizontal and vertical protection levels of an estimate file, m (the
engine's integrity risk per row; docs/log-format.md)."""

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
MAX_TIME_S = 1.0e10
"""Largest time accepted, s: Unix time in seconds until the year 2286."""
MAX_POSITION_M = 1.0e5
"""Largest coordinate of a position accepted, m (either sign): a position
column of a CSV file, and every antenna position, ``target_height`` and
anchor of a rig or a dataset manifest; beyond it a value is corrupt, and the
arithmetic on it would overflow."""
MAX_MAG_FIELD = 1.0e9
"""Largest magnetometer component accepted (either sign, any unit): a
``mag.csv`` column, and rig.yaml's ``mag_field_w``."""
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
    check_log_folder(folder)
    rig = _config.load_rig(folder / "rig.yaml")

    streams: dict[str, np.ndarray] = {}
    for name, columns in STREAM_COLUMNS.items():
        path = folder / f"{name}.csv"
        if not input_exists(path):
            continue
        streams[name] = CsvReader(path, columns, name, rig).read_all()

    truth = read_truth(folder) if input_exists(folder / "truth.csv") else None
    return Log(folder, rig, streams, truth)


def check_log_folder(folder: Path) -> None:
    """A log folder with its ``uwb.csv`` or ``tdoa.csv``, or a one-line error."""
    if not folder.exists():
        raise RelnavError("log folder not found", folder)
    if not folder.is_dir():
        raise RelnavError("not a folder (a log is a folder with rig.yaml and uwb.csv)", folder)
    if not any(input_exists(folder / f"{name}.csv") for name in UWB_STREAMS):
        raise RelnavError(
            "file not found (every log needs uwb.csv or tdoa.csv)", folder / "uwb.csv"
        )


def read_truth(path: str | os.PathLike[str]) -> np.ndarray:
    """Read motion-capture truth: ``LOG/truth.csv``, or a CSV file given directly.

    Returns:
        (n, 11) float64 array, columns ``TRUTH_COLUMNS``: t (s), p_tb_w (m),
        v_tb_w (m/s), q_wb (Hamilton, w-first).
    """
    path = Path(path)
    if path.is_dir():
        path = path / "truth.csv"
    if not input_exists(path):
        raise RelnavError("file not found (needed for the truth)", path)
    return CsvReader(path, TRUTH_COLUMNS, "truth").read_all()


def read_estimate(path: str | os.PathLike[str]) -> tuple[np.ndarray, list[str]]:
    """Read an estimate file written by ``relnav run`` (or another tool).

    The header must start with ``TRUTH_COLUMNS``; every further column is
    read too (normally ``var_px .. var_vz``, ``cov_pxpy, cov_pxpz,
    cov_pypz`` and the protection levels ``hpl, vpl``, which files from
    other tools may lack). All values must be
    finite numbers, ``hpl`` and ``vpl`` not negative, and ``t`` must
    strictly increase.

    Returns:
        (values (n, k) float64, the k column names).
    """
    path = Path(path)
    reader = CsvReader(path, TRUTH_COLUMNS, "estimate", keep_extra=True)
    return reader.read_all(), reader.names


# Physical bounds of the documented columns: a value beyond them is a
# corrupt file (a power-loss pattern, a unit slip), not a measurement, and is
# reported at its line before any arithmetic overflows on it.
_TIME_BOUND = MAX_TIME_S
_COLUMN_BOUNDS: dict[str, tuple[float, str]] = {
    "px": (MAX_POSITION_M, "m"),
    "py": (MAX_POSITION_M, "m"),
    "pz": (MAX_POSITION_M, "m"),
    "vx": (1.0e4, "m/s"),
    "vy": (1.0e4, "m/s"),
    "vz": (1.0e4, "m/s"),
    "qw": (1.0e3, ""),
    "qx": (1.0e3, ""),
    "qy": (1.0e3, ""),
    "qz": (1.0e3, ""),
    "gyro_x": (1.0e3, "rad/s"),
    "gyro_y": (1.0e3, "rad/s"),
    "gyro_z": (1.0e3, "rad/s"),
    "acc_x": (1.0e4, "m/s^2"),
    "acc_y": (1.0e4, "m/s^2"),
    "acc_z": (1.0e4, "m/s^2"),
    "flow_x": (1.0e4, "1/s"),
    "flow_y": (1.0e4, "1/s"),
    "quality": (1.0e6, ""),
    "altitude": (1.0e5, "m"),
    "mag_x": (MAX_MAG_FIELD, ""),
    "mag_y": (MAX_MAG_FIELD, ""),
    "mag_z": (MAX_MAG_FIELD, ""),
    "requester": (1.0e6, ""),
    "responder": (1.0e6, ""),
    "responder_a": (1.0e6, ""),
    "responder_b": (1.0e6, ""),
    "hpl": (MAX_POSITION_M, "m"),
    "vpl": (MAX_POSITION_M, "m"),
}
_RANGEFINDER_BOUND = (1.0e4, "m")

CHUNK_BYTES = 1 << 18
"""Bytes of a CSV file parsed at a time (a block of whole lines)."""
MAX_LINE_BYTES = 1 << 20
"""A line longer than this is not a row of numbers: the file is refused."""
_SHOWN = 200
"""Characters of an offending field quoted in a message, at most."""


def _shown(text: str) -> str:
    """A field for a message: control characters escaped, at most _SHOWN long."""
    cut = text[:_SHOWN]
    shown = repr(cut)
    if len(text) > _SHOWN:
        shown += f" ... ({len(text)} characters)"
    return shown


class CsvReader:
    """One CSV file of the log format, read and checked a block at a time.

    The one reader of relnav's CSV files: :func:`read_log`, :func:`read_truth`,
    :func:`read_estimate` concatenate its blocks, and the engine runs
    (:func:`relnav.streaming.stream_run`) merge the blocks of all streams in
    time order without holding the log. Each block is whole lines: the
    engine's parser (``relnav._core.parse_csv_block``) reads a regular block
    in one call; a block it declines (a blank line, text, a short row) is
    read line by line here, which names the file, line and problem.

    Args:
        path: the file.
        columns: the documented leading columns, in order.
        kind: a stream name, ``"truth"`` or ``"estimate"`` (the row rules).
        rig: the checked rig (for the uwb antenna indices).
        keep_extra: read every header column (estimate files), not only
            ``columns``.
        chunk_bytes: bytes per block.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        columns: Sequence[str],
        kind: str,
        rig: Mapping[str, Any] | None = None,
        *,
        keep_extra: bool = False,
        chunk_bytes: int = CHUNK_BYTES,
    ) -> None:
        self.path = Path(path)
        check_input_file(self.path, "CSV file")
        self.kind = kind
        self.chunk_bytes = max(1, int(chunk_bytes))
        self.bytes_read = 0
        self._stream = open(self.path, "rb")  # noqa: SIM115 - closed by close()/chunks()
        try:
            header = self._read_header()
            try:
                _check_header(self.path, header, columns)
            except RelnavError:
                # A header that is not one is often a binary file: say that.
                self._raise_if_binary()
                raise
        except BaseException:
            self._stream.close()
            raise
        self.width = len(header)
        self.names = list(header if keep_extra else columns)
        self._checker = _RowChecker(kind, rig, self.path, self.names)
        self.on_block: Callable[[np.ndarray, np.ndarray], None] | None = None
        """Called with each checked block (values, lines) before it is yielded."""

    def close(self) -> None:
        self._stream.close()

    def _raise_if_binary(self) -> None:
        self._stream.seek(0)
        limit = 1 << 16
        head = self._stream.read(limit)
        pieces = head.split(b"\n")
        if len(head) == limit and len(pieces) > 1:
            pieces = pieces[:-1]  # the last may be cut inside a character
        for number, raw in enumerate(pieces, start=1):
            try:
                raw.decode("utf-8")
            except UnicodeDecodeError as bad:
                raise _bad_utf8(self.path, number, raw, bad) from None

    def _read_header(self) -> list[str]:
        raw = self._stream.readline(MAX_LINE_BYTES)
        self.bytes_read += len(raw)
        if not raw:
            raise RelnavError("empty file (expected a header row)", self.path, 1)
        if not raw.endswith(b"\n") and len(raw) >= MAX_LINE_BYTES:
            raise RelnavError(
                f"the header is longer than {MAX_LINE_BYTES} bytes: not a CSV header", self.path, 1
            )
        if raw.startswith(b"\xef\xbb\xbf"):
            raw = raw[3:]
        try:
            first = raw.decode("utf-8")
        except UnicodeDecodeError as bad:
            raise _bad_utf8(self.path, 1, raw, bad) from None
        return [name.strip().strip('"').strip() for name in first.rstrip("\r\n").split(",")]

    def chunks(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """(values (n, k) float64, their 1-based file lines (n,)) per block,
        each checked; the file is closed at the end."""
        try:
            yield from self._chunks()
        finally:
            self._stream.close()

    def _chunks(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        line = 2
        rows = 0
        pending = b""
        parse = _fast_parser()
        while True:
            data = self._stream.read(self.chunk_bytes)
            self.bytes_read += len(data)
            at_end = not data
            buffer = pending + data
            if at_end:
                block, pending = buffer, b""
            else:
                cut = buffer.rfind(b"\n")
                if cut < 0:
                    if len(buffer) > MAX_LINE_BYTES:
                        raise RelnavError(
                            f"line longer than {MAX_LINE_BYTES} bytes: not a row of numbers "
                            "(a damaged file?)",
                            self.path,
                            line,
                        )
                    pending = buffer
                    continue
                block, pending = buffer[: cut + 1], buffer[cut + 1 :]
            if block:
                n_lines = block.count(b"\n") + (0 if block.endswith(b"\n") else 1)
                values = None if parse is None else parse(block, self.width, len(self.names))
                if values is not None and values.size and not np.isfinite(values).all():
                    values = None  # located, with its text, line by line
                if values is not None:
                    lines = np.arange(line, line + len(values), dtype=np.int64)
                else:
                    values, lines = self._parse_lines(block, line)
                line += n_lines
                if len(values):
                    values = np.ascontiguousarray(values, dtype=np.float64)
                    self._checker.check(values, lines)
                    rows += len(values)
                    if self.on_block is not None:
                        self.on_block(values, lines)
                    yield values, lines
            if at_end:
                break
        if rows == 0:
            raise RelnavError("no data rows (the file has only its header)", self.path, 2)

    def _parse_lines(self, block: bytes, first_line: int) -> tuple[np.ndarray, np.ndarray]:
        """The slow, exact path: one line at a time, every problem located."""
        keep = len(self.names)
        values: list[list[float]] = []
        lines: list[int] = []
        for offset, raw in enumerate(block.split(b"\n")):
            number = first_line + offset
            try:
                text = raw.decode("utf-8")
            except UnicodeDecodeError as bad:
                raise _bad_utf8(self.path, number, raw, bad) from None
            text = text.rstrip("\r")
            if not text.strip():
                continue
            if "\x00" in text:
                raise RelnavError(
                    f"the line holds {text.count(chr(0))} NUL bytes, not numbers (a file padded "
                    "with zeros by a power loss?)",
                    self.path,
                    number,
                )
            try:
                fields = next(csv.reader([text]), [])
            except csv.Error as exc:
                raise RelnavError(
                    f"not valid CSV: {str(exc)[:_SHOWN]}", self.path, number
                ) from None
            if len(fields) > self.width:
                raise RelnavError(
                    f"the row has {len(fields)} fields, the header {self.width}",
                    self.path,
                    number,
                )
            row = []
            for column in range(keep):
                name = self.names[column]
                raw_value = fields[column].strip() if column < len(fields) else ""
                if not raw_value:
                    short = (
                        f" (the row has {len(fields)} of the {keep} columns: cut short?)"
                        if len(fields) < keep
                        else ""
                    )
                    raise RelnavError(f"column '{name}': missing value{short}", self.path, number)
                try:
                    value = float(raw_value) if "_" not in raw_value else float("x")
                except ValueError:
                    raise RelnavError(
                        f"column '{name}': not a number: {_shown(raw_value)}", self.path, number
                    ) from None
                if not math.isfinite(value):
                    spelled_out = raw_value.lower().lstrip("+-") in ("nan", "inf", "infinity")
                    reads_as = "" if spelled_out else f" (reads as {value})"
                    raise RelnavError(
                        f"column '{name}': {_shown(raw_value)} is not finite{reads_as}",
                        self.path,
                        number,
                    )
                row.append(value)
            values.append(row)
            lines.append(number)
        return np.array(values, dtype=np.float64).reshape(-1, keep), np.array(lines, np.int64)

    def read_all(self) -> np.ndarray:
        """Every row, checked, as one (n, k) float64 array."""
        blocks = [values for values, _ in self.chunks()]
        return blocks[0] if len(blocks) == 1 else np.ascontiguousarray(np.vstack(blocks))


def _fast_parser() -> Callable[[bytes, int, int], np.ndarray | None] | None:
    try:
        from relnav import _core
    except ImportError:  # the engine is not built: the line-by-line path only
        return None
    return getattr(_core, "parse_csv_block", None)


def _bad_utf8(path: Path, line: int, raw: bytes, bad: UnicodeDecodeError) -> RelnavError:
    return RelnavError(
        f"not UTF-8 text (byte {raw[bad.start]:#04x} at column {bad.start + 1}: {bad.reason})",
        path,
        line,
    )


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


class _RowChecker:
    """The log format's rules on rows, beyond "finite numbers", block by
    block: the state at the end of one block (its last time, the uwb rows
    of that instant) carries to the next."""

    def __init__(
        self,
        name: str,
        rig: Mapping[str, Any] | None,
        path: Path,
        columns: Sequence[str] | None = None,
    ) -> None:
        self.name = name
        self.rig = rig
        self.path = path
        # the file's columns, for the bounds (a stream the front end does not
        # list, added by the engine, is checked by its own column names)
        self.columns = list(columns) if columns is not None else None
        self.previous: tuple[float, int] | None = None  # (t, line) of the last row
        self.instant: tuple[np.ndarray, np.ndarray] | None = None  # uwb rows at that t

    def check(self, values: np.ndarray, lines: np.ndarray) -> None:
        name, path = self.name, self.path
        self._check_bounds(values, lines)
        t = values[:, 0]
        if self.previous is not None:
            t_all = np.concatenate([[self.previous[0]], t])
            lines_all = np.concatenate([[self.previous[1]], lines])
        else:
            t_all, lines_all = t, lines
        step = np.diff(t_all)
        if name in UWB_STREAMS:
            # Several antenna pairs may range in the same instant; never backwards.
            backwards = np.flatnonzero(step < 0)
            if backwards.size:
                row = int(backwards[0]) + 1
                raise RelnavError(
                    f"t = {float(t_all[row])!r} s is before the previous row's t = "
                    f"{float(t_all[row - 1])!r} s (time must not go backwards)",
                    path,
                    int(lines_all[row]),
                )
        else:
            stalled = np.flatnonzero(step <= 0)
            if stalled.size:
                row = int(stalled[0]) + 1
                raise RelnavError(
                    f"t = {float(t_all[row])!r} s is not after the previous row's t = "
                    f"{float(t_all[row - 1])!r} s (time must strictly increase)",
                    path,
                    int(lines_all[row]),
                )
        self.previous = (float(t[-1]), int(lines[-1]))

        if name in UWB_STREAMS:
            self._check_uwb(values, lines)

        if name in ("attitude", "target", "truth", "estimate"):
            start = 7 if name in ("truth", "estimate") else 1
            norm = np.linalg.norm(values[:, start : start + 4], axis=1)
            zero = np.flatnonzero(norm < 1e-12)
            if zero.size:
                raise RelnavError(
                    "quaternion (qw, qx, qy, qz) is zero", path, int(lines[int(zero[0])])
                )

        if name == "estimate":
            self._check_protection_levels(values, lines)

    def _check_protection_levels(self, values: np.ndarray, lines: np.ndarray) -> None:
        """An estimate's ``hpl`` and ``vpl`` are distances: never negative."""
        columns = self.columns or []
        first: tuple[int, int] | None = None
        for k, column in enumerate(columns[: values.shape[1]]):
            if column in ESTIMATE_PROTECTION_COLUMNS:
                negative = np.flatnonzero(values[:, k] < 0)
                if negative.size and (first is None or negative[0] < first[0]):
                    first = (int(negative[0]), k)
        if first is not None:
            row, k = first
            raise RelnavError(
                f"column '{columns[k]}': {values[row, k]:g} m is negative (a protection "
                "level is a distance)",
                self.path,
                int(lines[row]),
            )

    def _check_bounds(self, values: np.ndarray, lines: np.ndarray) -> None:
        columns = self.columns or list(STREAM_COLUMNS.get(self.name, TRUTH_COLUMNS))
        columns = columns[: values.shape[1]]
        bounds = [(0, _TIME_BOUND, "s")]
        for k, column in enumerate(columns[1:], start=1):
            if self.name == "rangefinder" and column == "range":
                bounds.append((k, *_RANGEFINDER_BOUND))
            elif column in _COLUMN_BOUNDS:
                bounds.append((k, *_COLUMN_BOUNDS[column]))
        first: tuple[int, int, float, str] | None = None
        for k, bound, unit in bounds:
            bad = np.flatnonzero(np.abs(values[:, k]) > bound)
            if bad.size and (first is None or bad[0] < first[0]):
                first = (int(bad[0]), k, bound, unit)
        if first is not None:
            row, k, bound, unit = first
            column = columns[k]
            unit = f" {unit}" if unit else ""
            raise RelnavError(
                f"column '{column}': {values[row, k]:g} is beyond the physical bound "
                f"of +-{bound:g}{unit} (a corrupt value)",
                self.path,
                int(lines[row]),
            )

    def _check_uwb(self, values: np.ndarray, lines: np.ndarray) -> None:
        """The UWB streams' rules: antenna indices inside the rig (uwb and
        tdoa), then each stream's own value checks."""
        rig, path, name = self.rig, self.path, self.name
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
            raise RelnavError(problem, path, int(lines[first]))
        if name == "tdoa":
            same = np.flatnonzero(values[:, 2] == values[:, 3])
            if same.size:
                row = int(same[0])
                raise RelnavError(
                    f"responder_a and responder_b are both {values[row, 2]:g}",
                    path,
                    int(lines[row]),
                )
            absurd = np.flatnonzero(np.abs(values[:, 4]) > MAX_RANGE_M)
            if absurd.size:
                row = int(absurd[0])
                raise RelnavError(
                    f"difference {values[row, 4]:g} m is beyond ±{MAX_RANGE_M:g} m",
                    path,
                    int(lines[row]),
                )
            return
        negative = np.flatnonzero(values[:, 3] < 0)
        if negative.size:
            row = int(negative[0])
            raise RelnavError(f"negative range {values[row, 3]:g} m", path, int(lines[row]))
        absurd = np.flatnonzero(values[:, 3] > MAX_RANGE_M)
        if absurd.size:
            row = int(absurd[0])
            raise RelnavError(
                f"range {values[row, 3]:g} m is beyond {MAX_RANGE_M:g} m (a corrupt value, "
                "not a UWB range)",
                path,
                int(lines[row]),
            )
        # The rows of the previous block's last instant join this block's, so
        # a repeat across the boundary is found too.
        if self.instant is not None and values[0, 0] == self.instant[0][0, 0]:
            both = np.vstack([self.instant[0], values])
            both_lines = np.concatenate([self.instant[1], lines])
        else:
            both, both_lines = values, lines
        _check_duplicate_pairs(both, path, both_lines)
        last = both[:, 0] == values[-1, 0]
        self.instant = (both[last], both_lines[last])


def _check_duplicate_pairs(values: np.ndarray, path: Path, lines: np.ndarray) -> None:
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
        f"{float(t[row])!r} s again (first on line {int(lines[first])}): a duplicated row",
        path,
        int(lines[row]),
    )


# --------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------


def write_log(
    folder: str | os.PathLike[str],
    rig: Mapping[str, Any],
    streams: Mapping[str, np.ndarray],
    truth: np.ndarray | None = None,
    *,
    inputs: Sequence[str | os.PathLike[str]] = (),
    extra: Callable[[Path], None] | None = None,
) -> Path:
    """Write a log folder that :func:`read_log` reads back, atomically: it is
    built under a temporary name beside ``folder`` and renamed into place.

    Args:
        folder: the log folder. An existing one is replaced whole if it holds
            only log files (``LOG_FOLDER_NAMES``), else it is an error.
        rig: the ``rig.yaml`` contents (engine keys, docs/engine-api.md);
            numpy arrays and scalars are fine.
        streams: stream name -> (n, k) array with exactly the columns of
            ``STREAM_COLUMNS[name]``; ``"uwb"`` is required.
        truth: (n, 11) array of ``TRUTH_COLUMNS``, or None.
        inputs: the command's input files, which ``folder`` must not be or hold.
        extra: called with the temporary folder to write further files into
            it before the rename (an importer's ``onboard.csv``).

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
        checker = _RowChecker(name, checked_rig, path, columns)
        checker.check(values, np.arange(2, len(values) + 2))
        arrays.append(values)

    with atomic_folder(folder, inputs=inputs, replaceable=LOG_FOLDER_NAMES) as tmp:
        with open(tmp / "rig.yaml", "w", encoding="utf-8") as stream:
            yaml.dump(
                plain_rig, stream, Dumper=_RigDumper, sort_keys=False, default_flow_style=False
            )
        for (name, path, columns, _), values in zip(tables, arrays):
            formats = [_column_format(name, column) for column in columns]
            with open(tmp / path.name, "w", encoding="utf-8", newline="\n") as stream:
                _write_rows(stream, columns, values, formats)
        if extra is not None:
            extra(tmp)
    return folder


LOG_FOLDER_NAMES = (
    "rig.yaml",
    *(f"{name}.csv" for name in STREAM_COLUMNS),
    "truth.csv",
    "onboard.csv",
    "scenario",
    "frames",
)
"""What a log folder written by relnav may hold: an existing folder holding
only these is replaced whole by a new log; anything else stops the write."""


def write_estimate(
    path: str | os.PathLike[str],
    est: np.ndarray,
    columns: Sequence[str],
    *,
    inputs: Sequence[str | os.PathLike[str]] = (),
) -> Path:
    """Write an estimate file, atomically: ``TRUTH_COLUMNS``, then variances
    and extras.

    Args:
        path: the CSV file; its folder is created if needed. It must not be
            one of ``inputs`` (the command's input files).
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
    formats = [_TIME_FORMAT] + [_VALUE_FORMAT] * (len(columns) - 1)
    with atomic_file(path, inputs=inputs) as stream:
        _write_rows(stream, columns, values, formats)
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


def _write_rows(
    stream: Any, columns: Sequence[str] | None, values: np.ndarray, formats: Sequence[str]
) -> None:
    """The header (unless ``columns`` is None) and rows of a CSV file."""
    # One %-format over a whole block of rows runs in C; np.savetxt formats
    # row by row in Python and takes about twice as long on large logs.
    row_format = ",".join(formats) + "\n"
    if columns is not None:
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
