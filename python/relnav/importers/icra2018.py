"""Import the ICRA 2018 dataset's flight logs into relnav's log format.

The dataset (brytsknguyen/icra2018_uwb_sensor_fusion, ``bagcsv/``) stores
one flight per CSV file, one row per UWB range (≈ 69 Hz); every other
column holds the latest value of its stream (zero-order hold), so a
stream's new samples are the rows where its value changes. Two layouts
exist (``shared/data/icra2018/README.md``), 1-based columns:

- 28 columns, header row: 1 t · 2–4 vicon position · 5–7 vicon velocity ·
  8–10 vicon roll/pitch/yaw · 11–13 onboard position · 14–16 onboard
  velocity · 17–19 onboard roll/pitch/yaw · 20 lidar · 21–23 flow x/y/z ·
  24 flow PSR · 25 uwbD · 26 uwbAntId · 27 uwbRspdrId · 28 uwbRqstrId;
- 38 columns, no header: 1–24 as above, 25–27 target position, 28–30
  target velocity, 31–34 target quaternion (x, y, z, w), 35–38 as 25–28.

What the importer writes (docs/log-format.md), with ``t`` in seconds from
the file's first data row (the convention of the manifest's windows and of
``relnav eval --window``):

- ``uwb.csv``: one range per row where (uwbD, ids) changed — every row of
  these files; requester ``2·(uwbRqstrId − 2) + (uwbAntId mod 16)``,
  responder ``uwbRspdrId``;
- ``flow.csv``: rows with ``flowPsr > 40`` where the flow changed, mapped to
  our convention (body x forward, y left): ``flow_x = −flowY``,
  ``flow_y = −flowX`` (the README: ``flowX ≈ −k v_b,y / h``,
  ``flowY ≈ −k v_b,x / h``); the scale ``k`` stays in the data
  (``flow_scale`` in the rig); quality = PSR;
- ``rangefinder.csv``: the lidar where it changed;
- ``attitude.csv``: the onboard roll/pitch/yaw where they changed, turned
  into ``q_wb`` (w-first) with the manifest's convention (A or B, below);
  the onboard frame's 90° yaw is applied; the few hundredths of a radian
  that remain (and drift) are the filter's yaw-offset state;
- ``target.csv`` (38 columns): the target's quaternion where it changed;
- ``truth.csv``: motion capture at every row with a new time stamp:
  ``p_tb_w`` (MAV minus target position for the moving target), ``v_tb_w``,
  ``q_wb = Rx(roll) Ry(pitch) Rz(yaw)`` of the vicon angles (the dataset
  scripts' construction);
- ``onboard.csv``: the estimate of the estimator that flew, in the
  estimate-file format: ``p_tb_w = (−px4Y, px4X, px4Z)`` (relative to the
  target in the 38-column log), velocity likewise, attitude as
  ``attitude.csv``;
- ``rig.yaml``: the manifest's requesters and the log's responder set,
  merged with relnav's packaged configuration for these logs
  (``relnav/data/icra2018.yaml``).

Onboard attitude conventions (README, measured against motion capture):
A: ``roll_w = −px4Pi``, ``pitch_w = px4Ro``, ``yaw_w = px4Ya + π/2`` (+ offsets);
B: ``roll_w = +px4Pi``, ``pitch_w = px4Ro``, ``yaw_w = −px4Ya + π/2`` (+ offsets).
The π/2 is the onboard frame's yaw in w (the position decoding's rotation).
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from relnav.config import beyond_bound, bound_problem, load_yaml, merge, parse_yaml
from relnav.errors import RelnavError
from relnav.importers.manifest import ICRA2018_KEYS, check_keys
from relnav.logio import MAX_POSITION_M, MAX_RANGE_M, TRUTH_COLUMNS, write_estimate, write_log

__all__ = [
    "CONFIG_RESOURCE",
    "FLOW_MIN_PSR",
    "DatasetTable",
    "Icra2018Log",
    "LogEntry",
    "Manifest",
    "convert",
    "detect_convention",
    "import_log",
    "load_config",
    "load_manifest",
    "quat_from_euler_xyz",
    "read_table",
]

FLOW_MIN_PSR = 40.0
"""Flow rows with a peak-to-sidelobe ratio at or below this are invalid (the dataset scripts')."""

CONFIG_RESOURCE = "icra2018.yaml"
"""The packaged engine configuration for these logs, in ``relnav/data/``."""

ONBOARD_FILE = "onboard.csv"
"""The onboard estimator's estimate, written into the log folder."""

_HEADER_28 = [
    "t",
    "viconX",
    "viconY",
    "viconZ",
    "viconXd",
    "viconYd",
    "viconZd",
    "viconRo",
    "viconPi",
    "viconYa",
    "px4X",
    "px4Y",
    "px4Z",
    "px4Xd",
    "px4Yd",
    "px4Zd",
    "px4Ro",
    "px4Pi",
    "px4Ya",
    "px4Lidar",
    "flowX",
    "flowY",
    "flowZ",
    "flowPsr",
    "uwbD",
    "uwbAntId",
    "uwbRspdrId",
    "uwbRqstrId",
]
_LAYOUTS = (28, 38)
_RADIO_IDS = (2, 3)  # uwbRqstrId of the two MAV radios
_ANTENNAS_PER_RADIO = 2


# 0-based column indices shared by both layouts
class _Col:
    T = 0
    VICON_P = slice(1, 4)
    VICON_V = slice(4, 7)
    VICON_RPY = slice(7, 10)
    PX4_P = slice(10, 13)
    PX4_V = slice(13, 16)
    PX4_RPY = slice(16, 19)
    LIDAR = 19
    FLOW_X = 20
    FLOW_Y = 21
    FLOW_PSR = 23
    # 38-column layout only
    TARGET_P = slice(24, 27)
    TARGET_V = slice(27, 30)
    TARGET_Q_XYZW = slice(30, 34)

    @staticmethod
    def uwb(width: int) -> int:
        """First UWB column (uwbD) of a layout."""
        return 24 if width == 28 else 34


# --------------------------------------------------------------------------
# Manifest
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class LogEntry:
    """One log of a manifest (``MANIFEST.yaml``'s ``logs:`` entry).

    Attributes:
        name: the log's name (its key).
        file: CSV file name, relative to the manifest.
        responder_set: key of ``rig.responder_sets``.
        attitude_convention: ``"A"`` or ``"B"``.
        window: ``[a, b]``, s from the log's first data row.
        onboard_rmse, onboard_sd: the onboard estimator's accuracy, m, or None.
        flow: whether the log has usable flow (informative only).
    """

    name: str
    file: str
    responder_set: str
    attitude_convention: str
    window: tuple[float, float] | None
    columns: int | None = None
    onboard_rmse: tuple[float, float, float] | None = None
    onboard_sd: tuple[float, float, float] | None = None
    flow: bool | None = None


@dataclass(frozen=True)
class Manifest:
    """A dataset folder's ``MANIFEST.yaml``: the rig and the logs."""

    path: Path
    requesters_b: list[list[float]]
    responder_sets: dict[str, list[list[float]]]
    logs: dict[str, LogEntry] = field(default_factory=dict)

    def entry_for(self, csv: Path) -> LogEntry | None:
        """The entry whose ``file`` is ``csv``'s name, or None."""
        for entry in self.logs.values():
            if Path(entry.file).name == csv.name:
                return entry
        return None


def _vectors(value: Any, where: str, path: Path) -> list[list[float]]:
    if not isinstance(value, list) or not value or not all(_numbers(row, 3) for row in value):
        raise RelnavError(f"{where}: expected a non-empty list of [x, y, z] in metres", path)
    vectors = [[float(c) for c in row] for row in value]
    found = beyond_bound(vectors, MAX_POSITION_M)
    if found:
        index = "".join(f"[{step}]" for step in found[0])
        raise RelnavError(f"{where}{index}: {bound_problem(found[1], MAX_POSITION_M)}", path)
    return vectors


def load_manifest(path: str | os.PathLike[str]) -> Manifest:
    """Read a dataset manifest in the format of ``shared/data/icra2018/MANIFEST.yaml``.

    Raises:
        RelnavError: a missing file, invalid YAML, a misspelt key, or a
            missing or malformed key (named, with the file).
    """
    path = Path(path)
    if not path.is_file():
        raise RelnavError("manifest not found", path)
    # one-line errors with the line for bad text or YAML, as for rig files
    manifest = load_yaml(path)
    data = manifest.data
    if not isinstance(data.get("rig"), Mapping):
        raise RelnavError("expected a mapping with 'rig' and 'logs'", path)
    check_keys(manifest, ICRA2018_KEYS)
    if not isinstance(data.get("logs") or {}, Mapping):
        raise RelnavError("logs: expected a mapping of log names to entries", path)
    rig = data["rig"]
    requesters_b = _vectors(rig.get("requesters_b"), "rig.requesters_b", path)
    sets = rig.get("responder_sets")
    if not isinstance(sets, Mapping) or not sets:
        raise RelnavError("rig.responder_sets: expected a mapping of named lists", path)
    responder_sets = {
        str(key): _vectors(value, f"rig.responder_sets.{key}", path) for key, value in sets.items()
    }
    logs: dict[str, LogEntry] = {}
    for name, entry in (data.get("logs") or {}).items():
        if not isinstance(entry, Mapping) or "file" not in entry:
            raise RelnavError(f"logs.{name}: expected a mapping with 'file'", path)
        responder_set = _responder_set_of(entry, responder_sets, f"logs.{name}", path)
        convention = str(entry.get("attitude_convention", "")).upper() or None
        if convention not in ("A", "B", None):
            raise RelnavError(f"logs.{name}.attitude_convention: expected A or B", path)
        window = entry.get("window")
        if window is not None:
            if not (_numbers(window, 2) and math.isfinite(window[0]) and window[0] < window[1]):
                raise RelnavError(f"logs.{name}.window: expected [start, end] in seconds", path)
            window = (float(window[0]), float(window[1]))

        def triple(
            key: str, entry: Mapping[str, Any] = entry, where: str = f"logs.{name}"
        ) -> tuple[float, float, float] | None:
            value = entry.get(key)
            if value is None:
                return None
            if not _numbers(value, 3):
                raise RelnavError(f"{where}.{key}: expected [x, y, z] in metres", path)
            return (float(value[0]), float(value[1]), float(value[2]))

        logs[str(name)] = LogEntry(
            name=str(name),
            file=str(entry["file"]),
            responder_set=responder_set,
            attitude_convention=convention or "",
            window=window,
            columns=entry.get("columns"),
            onboard_rmse=triple("onboard_rmse"),
            onboard_sd=triple("onboard_sd"),
            flow=entry.get("flow"),
        )
    return Manifest(path, requesters_b, responder_sets, logs)


def _numbers(value: Any, count: int) -> bool:
    """Whether ``value`` is a list of ``count`` numbers that are floats (booleans
    are not numbers; an integer too large for a float is not one either)."""
    return isinstance(value, list) and len(value) == count and all(map(_is_float, value))


def _is_float(value: Any) -> bool:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        float(value)
    except OverflowError:
        return False
    return True


def _responder_set_of(
    entry: Mapping[str, Any], sets: Mapping[str, Any], where: str, path: Path
) -> str:
    """The responder set of a log: its ``responders`` key, else named in ``kind``."""
    explicit = entry.get("responders")
    if explicit is not None:
        if not isinstance(explicit, str) or explicit not in sets:
            raise RelnavError(f"{where}.responders: unknown set {explicit!r}", path)
        return str(explicit)
    kind = str(entry.get("kind", ""))
    named = [key for key in sets if key in kind]
    if len(named) == 1:
        return named[0]
    # the manifest's convention: a 38-column log flies over the moving target
    moving = [key for key in sets if key.endswith("_t")]
    static = [key for key in sets if key.endswith("_w")]
    guess = moving if entry.get("columns") == 38 else static
    if len(guess) == 1:
        return guess[0]
    raise RelnavError(f"{where}: cannot tell its responder set (give 'responders: NAME')", path)


# --------------------------------------------------------------------------
# Reading the dataset CSV
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class DatasetTable:
    """A dataset CSV as read: values and where each row came from.

    Attributes:
        path: the file.
        values: (n, 28) or (n, 38) float64, the file's rows.
        lines: (n,) 1-based file line of each row, for messages.
    """

    path: Path
    values: np.ndarray
    lines: np.ndarray

    def line_of(self, row: int) -> int:
        """The file line of data row ``row``."""
        return int(self.lines[row])


def read_table(path: str | os.PathLike[str]) -> DatasetTable:
    """Read a dataset CSV (28 columns with header, or 38 without).

    Raises:
        RelnavError: ``path:LINE: problem`` for a header that is not the
            28-column one, a row with the wrong number of fields, a field
            that is not a finite number, time going backwards, or no rows.
    """
    path = Path(path)
    if not path.is_file():
        raise RelnavError("file not found", path)
    raw = path.read_bytes()
    try:
        text_of_file = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise RelnavError(
            f"not UTF-8 text (byte {raw[exc.start]:#04x}: {exc.reason})", path, line
        ) from None
    rows: list[list[float]] = []
    lines: list[int] = []
    width: int | None = None
    with io.StringIO(text_of_file, newline=None) as stream:
        for line_number, line in enumerate(stream, start=1):
            text = line.strip()
            if not text:
                continue
            fields = [item.strip() for item in text.split(",")]
            if line_number == 1 and not _is_number(fields[0]):
                if fields != _HEADER_28:
                    raise RelnavError(
                        "header is not the dataset's 28-column one "
                        f"({', '.join(_HEADER_28[:3])}, ..., {_HEADER_28[-1]})",
                        path,
                        1,
                    )
                width = 28
                continue
            if width is None:
                if len(fields) not in _LAYOUTS:
                    raise RelnavError(
                        f"{len(fields)} fields; expected 28 (with a header) or 38",
                        path,
                        line_number,
                    )
                width = len(fields)
            if len(fields) != width:
                raise RelnavError(f"{len(fields)} fields, expected {width}", path, line_number)
            try:
                values = [float(item) for item in fields]
            except ValueError:
                bad = next(i for i, item in enumerate(fields) if not _is_number(item))
                raise RelnavError(
                    f"column {bad + 1}: not a number: {fields[bad]!r}", path, line_number
                ) from None
            not_finite = [i for i, v in enumerate(values) if not math.isfinite(v)]
            if not_finite:
                raise RelnavError(
                    f"column {not_finite[0] + 1}: {fields[not_finite[0]]!r} is not finite",
                    path,
                    line_number,
                )
            if rows and values[0] < rows[-1][0]:
                raise RelnavError(
                    f"t = {fields[0]} s is before the previous row's t = {rows[-1][0]!r} s",
                    path,
                    line_number,
                )
            rows.append(values)
            lines.append(line_number)
    if not rows:
        raise RelnavError("no data rows", path)
    return DatasetTable(path, np.asarray(rows, dtype=np.float64), np.asarray(lines))


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


# --------------------------------------------------------------------------
# Rotations (Hamilton, w-first)
# --------------------------------------------------------------------------


def _quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (n, 4) w-first quaternions."""
    aw, ax, ay, az = a.T
    bw, bx, by, bz = b.T
    return np.column_stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def _axis_quat(angle: np.ndarray, axis: int) -> np.ndarray:
    q = np.zeros((len(angle), 4))
    q[:, 0] = np.cos(0.5 * angle)
    q[:, 1 + axis] = np.sin(0.5 * angle)
    return q


def quat_from_euler_xyz(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """``q`` of ``R = Rx(roll) Ry(pitch) Rz(yaw)`` (rad), (n, 4) w-first, qw >= 0.

    This is how the dataset's scripts build the motion-capture attitude
    ``R_wb`` from its roll, pitch and yaw columns.
    """
    q = _quat_multiply(
        _quat_multiply(
            _axis_quat(np.asarray(roll, float), 0), _axis_quat(np.asarray(pitch, float), 1)
        ),
        _axis_quat(np.asarray(yaw, float), 2),
    )
    return np.where(q[:, :1] < 0, -q, q)


ONBOARD_FRAME_YAW_W = np.pi / 2
"""Yaw of the onboard estimator's frame in w, rad: the position decoding
``world = (−px4Y, px4X, px4Z)`` is a rotation by +90° about z. The README's
measured yaw offsets (1.60 rad for A, 1.58 rad for B) are this plus a few
hundredths that drift; the filter estimates the remainder."""


def _onboard_euler_w(rpy_px4: np.ndarray, convention: str) -> tuple[np.ndarray, ...]:
    """Onboard roll/pitch/yaw (columns 17–19) → the motion capture's angles (rad),
    the onboard frame's 90° yaw applied, up to the small offsets the README
    lists (the remaining yaw offset is left to the filter)."""
    roll_px4, pitch_px4, yaw_px4 = rpy_px4.T
    if convention == "A":
        return -pitch_px4, roll_px4, _wrap(yaw_px4 + ONBOARD_FRAME_YAW_W)
    if convention == "B":
        return pitch_px4, roll_px4, _wrap(-yaw_px4 + ONBOARD_FRAME_YAW_W)
    raise ValueError(f"attitude convention must be 'A' or 'B', got {convention!r}")


def detect_convention(table: np.ndarray) -> str:
    """The onboard attitude convention (A or B) that best matches motion capture.

    For logs missing from a manifest: compares the scatter of
    ``vicon − onboard`` roll and yaw under both conventions.
    """
    vicon = table[:, _Col.VICON_RPY]
    scores = {}
    for convention in ("A", "B"):
        roll_w, _, yaw_w = _onboard_euler_w(table[:, _Col.PX4_RPY], convention)
        d_roll = _wrap(vicon[:, 0] - roll_w)
        d_yaw = _wrap(vicon[:, 2] - yaw_w)
        d_yaw = _wrap(d_yaw - np.angle(np.mean(np.exp(1j * d_yaw))))
        scores[convention] = float(np.var(d_roll) + np.var(d_yaw))
    return min(scores, key=scores.__getitem__)


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


# --------------------------------------------------------------------------
# Conversion
# --------------------------------------------------------------------------


@dataclass
class Icra2018Log:
    """A converted log, ready for :func:`relnav.logio.write_log`.

    Attributes:
        rig: ``rig.yaml`` contents (geometry and engine settings).
        streams: stream name -> array in the log format's columns.
        truth: (n, 11) ``TRUTH_COLUMNS``.
        onboard: (n, 11) the onboard estimate, ``TRUTH_COLUMNS``.
        t0: the dataset's time of the first data row, s (subtracted).
        convention: the attitude convention used.
    """

    rig: dict[str, Any]
    streams: dict[str, np.ndarray]
    truth: np.ndarray
    onboard: np.ndarray
    t0: float
    convention: str


def _changed(values: np.ndarray) -> np.ndarray:
    """Rows whose value differs from the previous row's (the first row counts)."""
    values = values.reshape(len(values), -1)
    out = np.ones(len(values), dtype=bool)
    out[1:] = np.any(values[1:] != values[:-1], axis=1)
    return out


def _strictly_later(t: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """``keep`` without the rows whose time equals the previous kept row's."""
    idx = np.flatnonzero(keep)
    if idx.size == 0:
        return keep
    first = np.ones(idx.size, dtype=bool)
    first[1:] = np.diff(t[idx]) > 0
    out = np.zeros_like(keep)
    out[idx[first]] = True
    return out


def convert(
    source: DatasetTable,
    requesters_b: Sequence[Sequence[float]],
    responders_t: Sequence[Sequence[float]],
    convention: str,
    *,
    moving_target: bool | None = None,
    settings: Mapping[str, Any] | None = None,
) -> Icra2018Log:
    """Convert a dataset table (:func:`read_table`) into relnav's streams.

    Args:
        source: the dataset file as read (:func:`read_table`).
        requesters_b: MAV antennas, body frame, m (4 for these logs).
        responders_t: responders, target frame, m (the world frame for a
            static target).
        convention: onboard attitude convention, ``"A"`` or ``"B"``.
        moving_target: whether the responders ride on the tracked target;
            default: the 38-column layout.
        settings: engine keys merged into ``rig.yaml`` (noise, filter, ...).

    Raises:
        RelnavError: a UWB radio, antenna or responder id outside the rig,
            or a range not in (0, ``MAX_RANGE_M``] (naming the file line).
    """
    table, path = source.values, source.path
    width = table.shape[1]
    if width not in _LAYOUTS:
        raise ValueError(f"expected 28 or 38 columns, got {width}")
    if moving_target is None:
        moving_target = width == 38
    if moving_target and width != 38:
        raise RelnavError("a moving target needs the 38-column layout (target pose)", path)
    t0 = float(table[0, _Col.T])
    t = table[:, _Col.T] - t0

    # UWB: one event per new range row
    u = _Col.uwb(width)
    range_m, antenna_id, responder_id, radio_id = (table[:, u + k] for k in range(4))
    new_range = _changed(table[:, u : u + 4])
    antenna = np.mod(antenna_id, 16)
    requester = _ANTENNAS_PER_RADIO * (radio_id - _RADIO_IDS[0]) + antenna
    checks = [
        (~np.isin(radio_id, _RADIO_IDS), "uwbRqstrId", radio_id, "expected 2 or 3"),
        (~np.isin(antenna, (0, 1)), "uwbAntId", antenna_id, "expected 0, 1, 16 or 17"),
        (
            (requester < 0) | (requester >= len(requesters_b)),
            "requester",
            requester,
            f"the rig has {len(requesters_b)} requesters",
        ),
        (
            ~np.isin(responder_id, np.arange(len(responders_t))),
            "uwbRspdrId",
            responder_id,
            f"the rig has {len(responders_t)} responders",
        ),
        (range_m <= 0, "uwbD", range_m, "a range must be > 0 m"),
        (range_m > MAX_RANGE_M, "uwbD", range_m, f"a range must be <= {MAX_RANGE_M:g} m"),
    ]
    for bad, name, values, why in checks:
        rows = np.flatnonzero(bad & new_range)
        if rows.size:
            row = int(rows[0])
            raise RelnavError(f"{name} = {values[row]:g}: {why}", path, source.line_of(row))
    uwb = np.column_stack([t, requester, responder_id, range_m])[new_range]

    streams: dict[str, np.ndarray] = {"uwb": uwb}

    # Flow: valid and new; mapped to body x forward, y left
    flow_raw = table[:, [_Col.FLOW_X, _Col.FLOW_Y]]
    psr = table[:, _Col.FLOW_PSR]
    new_flow = _strictly_later(t, _changed(flow_raw) & (psr > FLOW_MIN_PSR))
    if new_flow.any():
        streams["flow"] = np.column_stack([t, 0.0 - flow_raw[:, 1], 0.0 - flow_raw[:, 0], psr])[
            new_flow
        ]

    # Rangefinder where it changed
    lidar = table[:, _Col.LIDAR]
    new_lidar = _strictly_later(t, _changed(lidar) & (lidar > 0))
    if new_lidar.any():
        streams["rangefinder"] = np.column_stack([t, lidar])[new_lidar]

    # Onboard attitude as the external attitude stream
    rpy_px4 = table[:, _Col.PX4_RPY]
    q_wb_onboard = quat_from_euler_xyz(*_onboard_euler_w(rpy_px4, convention))
    new_attitude = _strictly_later(t, _changed(rpy_px4))
    streams["attitude"] = np.column_stack([t, q_wb_onboard])[new_attitude]

    # Target attitude (moving target)
    p_wt_w = np.zeros((len(t), 3))
    v_wt_w = np.zeros((len(t), 3))
    if moving_target:
        q_xyzw = table[:, _Col.TARGET_Q_XYZW]
        q_wt = np.column_stack([q_xyzw[:, 3], q_xyzw[:, :3]])
        new_target = _strictly_later(t, _changed(q_wt) & (np.linalg.norm(q_wt, axis=1) > 0.5))
        streams["target"] = np.column_stack([t, q_wt])[new_target]
        p_wt_w = table[:, _Col.TARGET_P]
        v_wt_w = table[:, _Col.TARGET_V]

    # Motion capture and the onboard estimate at every row with a new time
    rows = _strictly_later(t, np.ones(len(t), dtype=bool))
    q_wb_truth = quat_from_euler_xyz(*table[:, _Col.VICON_RPY].T)
    p_tb_w = table[:, _Col.VICON_P] - p_wt_w
    v_tb_w = table[:, _Col.VICON_V] - v_wt_w
    truth = np.column_stack([t, p_tb_w, v_tb_w, q_wb_truth])[rows]

    # the onboard frame: world = (−y, x, z) of the onboard one
    p_px4, v_px4 = table[:, _Col.PX4_P], table[:, _Col.PX4_V]
    p_onboard_w = np.column_stack([-p_px4[:, 1], p_px4[:, 0], p_px4[:, 2]])
    v_onboard_w = np.column_stack([-v_px4[:, 1], v_px4[:, 0], v_px4[:, 2]])
    onboard = np.column_stack([t, p_onboard_w, v_onboard_w, q_wb_onboard])[rows]

    rig: dict[str, Any] = {
        "requesters_b": [list(map(float, a)) for a in requesters_b],
        "responders_t": [list(map(float, a)) for a in responders_t],
    }
    if settings:
        rig = merge(rig, settings)
    return Icra2018Log(rig, streams, truth, onboard, t0, convention)


def load_config(path: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """The engine settings for these logs: ``path``, or the packaged ``icra2018.yaml``."""
    if path is None:
        text = resources.files("relnav.data").joinpath(CONFIG_RESOURCE).read_text(encoding="utf-8")
        where = f"relnav/data/{CONFIG_RESOURCE}"
        data = parse_yaml(text, where).data
    else:
        data = load_yaml(path).data
    return dict(data)


def import_log(
    csv: str | os.PathLike[str],
    out: str | os.PathLike[str],
    manifest: str | os.PathLike[str] | None = None,
    *,
    settings: Mapping[str, Any] | None = None,
) -> tuple[Path, Icra2018Log, LogEntry | None]:
    """Convert one dataset CSV into a relnav log folder.

    Args:
        csv: the dataset file.
        out: the log folder to write (``rig.yaml``, streams, ``truth.csv``,
            ``onboard.csv``).
        manifest: the dataset's ``MANIFEST.yaml``; default: the one beside
            ``csv``. A log it does not list gets the responder set by its
            layout and the attitude convention that best fits its motion
            capture.
        settings: engine settings for ``rig.yaml``; default: the packaged
            configuration for these logs.

    Returns:
        (the folder, the converted log, the manifest entry or None).
    """
    csv = Path(csv)
    manifest_path = Path(manifest) if manifest is not None else csv.parent / "MANIFEST.yaml"
    if manifest is None and not manifest_path.is_file():
        raise RelnavError(
            "no MANIFEST.yaml beside the log (give --manifest FILE: the rig geometry is there)",
            csv,
        )
    spec = load_manifest(manifest_path)
    source = read_table(csv)
    table = source.values
    entry = spec.entry_for(csv)
    if entry is not None:
        responder_set = entry.responder_set
        convention = entry.attitude_convention or detect_convention(table)
    else:
        wanted = "_t" if table.shape[1] == 38 else "_w"
        candidates = [key for key in spec.responder_sets if key.endswith(wanted)]
        if len(candidates) != 1:
            raise RelnavError(
                f"{csv.name} is not in the manifest and its responder set is ambiguous",
                manifest_path,
            )
        responder_set = candidates[0]
        convention = detect_convention(table)
    if settings is None:
        settings = load_config()
    log = convert(
        source,
        spec.requesters_b,
        spec.responder_sets[responder_set],
        convention,
        moving_target=responder_set.endswith("_t") if table.shape[1] == 38 else False,
        settings=settings,
    )
    folder = Path(out)

    def onboard(tmp: Path) -> None:
        write_estimate(tmp / ONBOARD_FILE, log.onboard, list(TRUTH_COLUMNS))

    write_log(folder, log.rig, log.streams, log.truth, inputs=[csv, manifest_path], extra=onboard)
    return folder, log, entry
