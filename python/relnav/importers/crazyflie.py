"""Import a Crazyflie uSD-card event log (format version 2) into relnav's log format.

The event log (written by the Crazyflie's ``usddeck`` in event mode, as in
the UTIL dataset, utiasDSL/util-uwb-dataset) is, little-endian throughout:
one byte ``0xBC``; ``uint16`` version (2) and ``uint16`` N; N event
definitions (``uint16`` id, NUL-terminated name, ``uint16`` field count,
NUL-terminated ``name(T)`` fields with ``T`` a :mod:`struct` code); records
(``uint16`` event id, ``uint64`` timestamp in µs, the fields packed) up to
4 bytes before the end; the CRC32 (zlib) of everything before it.

Decoding walks the record headers once to find each record's offset (the
record length follows from its id), then reads every event type's records
in one numpy structured view: a 4 MB log decodes in about 0.1 s.

What the importer writes (docs/log-format.md), ``t`` in seconds on the
log's own clock (µs × 1e-6), the clock of the manifest's windows:

- ``imu.csv``: at each ``estAcceleration`` sample, the specific force in
  g × 9.81 (m/s²) and ``estGyroscope`` interpolated to that time, deg/s →
  rad/s; both in the Crazyflie body frame (x forward, y left, z up), which
  is relnav's ``b``;
- ``tdoa.csv`` from ``estTDOA``: ``requester`` 0 (the tag),
  ``responder_a = idA``, ``responder_b = idB``, ``diff = distanceDiff``.
  The firmware logs ``distanceDiff = ‖p − a_idB‖ − ‖p − a_idA‖``, which is
  relnav's ``diff = ‖p_a − r_b‖ − ‖p_a − r_a‖`` as it stands;
- ``uwb.csv`` from ``estDistance`` (two-way ranging): requester 0,
  responder ``id``, the range in m;
- ``rangefinder.csv`` from ``estTOF``: mm → m, along body −z; zero and
  saturated readings (≥ 8 m, the VL53L1x's limit) are not ranges and are
  dropped;
- ``baro.csv`` from ``estBarometer``: where the value changes (some
  firmware logs it at the IMU rate, repeating each reading);
- ``flow.csv`` from ``estFlow`` through the Crazyflie firmware's flow
  model (``kalman_core/mm_flow.c`` and the flow deck driver): the deck
  turns the PMW3901's counts into ``dpixel_x = −deltaY``,
  ``dpixel_y = −deltaX``, and the firmware predicts
  ``0.1 · dpixel_x = (dt N_pix / θ_pix)(v_x cos(tilt) / h − ω_y)`` and
  ``0.1 · dpixel_y = (dt N_pix / θ_pix)(v_y cos(tilt) / h + ω_x)``, with
  ``N_pix = 35`` pixels, ``θ_pix = 0.71674`` (the 42° aperture), 0.1 the
  counts' resolution, ``dt`` the time since the previous sample and ``v``
  the body velocity. So relnav's de-rotated flow (body velocity over
  ground / height, 1/s) is ``flow_x = 0.1 · dpixel_x · θ_pix / (N_pix dt) + ω_y``
  and ``flow_y = 0.1 · dpixel_y · θ_pix / (N_pix dt) − ω_x``, with the gyro
  interpolated to the flow time (the ``cos(tilt)`` of a hover, ≥ 0.97 at
  15°, is left to the flow noise). Checked against motion capture on the
  UTIL logs (tests/test_crazyflie.py): sign and scale agree (the fitted
  scale of flow vs truth is 1 within 10%). ``quality`` is 255 (the deck
  logs none);
- ``truth.csv`` from ``estPose`` (the motion-capture pose sent to the
  vehicle): position; the quaternion, logged x, y, z, w, written w-first;
  the velocity from a smoothing derivative (a local quadratic fit over
  ±50 ms of samples, Savitzky–Golay);
- ``rig.yaml``: the anchors as ``responders_t`` (a static target whose
  frame is the world frame, ``w = t``, origin on the floor), the tag as
  the one requester (``tag_b``), over the platform's sensor settings
  (``relnav/data/crazyflie.yaml``: flow-deck noise, the accelerometer's
  in-flight offsets and its noise measured online, the barometer's walk,
  the TDoA links' errors; the same for every log). With a manifest the log is
  found by its file name and gets its anchor set; with an anchors file,
  ``anchors_w`` and an optional ``tag_b`` are read from it.

A malformed log (wrong magic byte, unknown version, bad CRC, truncated
record, unknown event id, a corrupt timestamp: beyond
``relnav.logio.MAX_TIME_S`` or out of file order by more than
``MAX_CLOCK_STEP_BACK_S``, a zero pose quaternion) is a
:class:`~relnav.errors.RelnavError` naming the file and the byte offset. So
is a value the log format refuses (beyond its physical bound, not finite):
the error names the record of the event log it came from, not the row of
the log being written. So is a log that ranges to an anchor id the anchors
(manifest or anchors file) do not place: its rows are not dropped. A UWB
record whose value is not a number (NaN) is left out with a warning that
counts them.
"""

from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from relnav.errors import RelnavError

__all__ = [
    "CONFIG_RESOURCE",
    "FLOW_N_PIXELS",
    "FLOW_RESOLUTION",
    "FLOW_THETA_PIXELS",
    "GRAVITY",
    "MAGIC",
    "MAX_CLOCK_STEP_BACK_S",
    "VERSION",
    "CrazyflieLog",
    "convert",
    "decode",
    "encode",
    "import_log",
    "platform_config",
]

MAGIC = 0xBC
"""First byte of an event log."""
VERSION = 2
"""The event-log format version read here."""
GRAVITY = 9.81
"""m/s² per g of the logged specific force."""
FLOW_N_PIXELS = 35.0
"""The flow model's pixel count across the aperture (mm_flow.c)."""
FLOW_THETA_PIXELS = 0.71674
"""The flow model's aperture, 2 sin(42°/2) (mm_flow.c)."""
FLOW_RESOLUTION = 0.1
"""The PMW3901 counts per model pixel (the flow deck's resolution register)."""
TOF_MAX_RANGE_M = 8.0
"""The VL53L1x's longest range; readings at or beyond it are saturated."""
TRUTH_VELOCITY_HALF_WINDOW_S = 0.05
"""Half-width of the smoothing derivative that gives truth velocity, s."""
MAX_CLOCK_STEP_BACK_S = 1.0
"""Most a record's timestamp may be before an earlier record's, s: the
firmware writes the events of different types a little out of order (up to
1.3 ms in the UTIL logs), and each type's own times never go back; a larger
step is a corrupt timestamp."""

TIME_FIELD = "time"
"""The decoded records' time field, s (µs × 1e-6); no event field has this name."""

_HEADER = struct.Struct("<HH")
_RECORD_HEAD = 10  # uint16 id + uint64 timestamp
_FIELD_CODES = {"B": "u1", "b": "i1", "H": "<u2", "h": "<i2", "I": "<u4", "i": "<i4", "f": "<f4"}


@dataclass
class CrazyflieLog:
    """A decoded event log: event name -> structured array with ``time`` (s)
    and the event's fields (names as logged, e.g. ``acc.x``)."""

    path: Path
    events: dict[str, np.ndarray]
    definitions: list[tuple[int, str, list[tuple[str, str]]]] = field(default_factory=list)
    """``(id, name, [(field, struct code), ...])`` per event type, in file order."""
    offsets: dict[str, np.ndarray] = field(default_factory=dict)
    """Event name -> byte offset of each of its records (the record order)."""

    def has(self, name: str) -> bool:
        """True when the log holds at least one ``name`` record."""
        return name in self.events and len(self.events[name]) > 0


def decode(path: str | os.PathLike[str]) -> CrazyflieLog:
    """Decode an event log.

    Raises:
        RelnavError: the file is missing or malformed (one line: what and
            at which byte).
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise RelnavError(f"cannot read the event log: {exc.strerror}", path) from None
    if len(data) < 1 + _HEADER.size + 4:
        raise RelnavError(f"{len(data)} bytes: too short for an event log", path)
    if data[0] != MAGIC:
        raise RelnavError(
            f"byte 0 is 0x{data[0]:02X}, not the event log's magic 0x{MAGIC:02X}", path
        )
    version, count = _HEADER.unpack_from(data, 1)
    if version != VERSION:
        raise RelnavError(f"event log version {version}; relnav reads version {VERSION}", path)
    stored_crc = struct.unpack_from("<I", data, len(data) - 4)[0]
    crc = zlib.crc32(memoryview(data)[:-4])
    if crc != stored_crc:
        raise RelnavError(
            f"CRC32 0x{crc:08X} of the content does not match the stored 0x{stored_crc:08X} "
            "(a damaged or truncated file)",
            path,
        )
    end = len(data) - 4
    offset = 1 + _HEADER.size
    definitions: dict[int, tuple[str, list[tuple[str, str]]]] = {}
    codes: dict[int, list[str]] = {}
    try:
        for _ in range(count):
            (event_id,) = struct.unpack_from("<H", data, offset)
            name, offset = _cstring(data, offset + 2, end)
            (n_fields,) = struct.unpack_from("<H", data, offset)
            offset += 2
            fields = []
            for _ in range(n_fields):
                field, offset = _cstring(data, offset, end)
                if len(field) < 4 or field[-3] != "(" or field[-1] != ")":
                    raise RelnavError(f"event {name}: field {field!r} is not NAME(T)", path)
                code = field[-2]
                if code not in _FIELD_CODES:
                    raise RelnavError(
                        f"event {name}: field {field!r} has unknown type {code!r}", path
                    )
                if field[:-3] in ("_id", "_t", TIME_FIELD) or any(
                    field[:-3] == known for known, _ in fields
                ):
                    raise RelnavError(
                        f"event {name}: field name {field[:-3]!r} twice or reserved", path
                    )
                fields.append((field[:-3], _FIELD_CODES[code]))
                codes.setdefault(event_id, []).append(code)
            definitions[event_id] = (name, fields)
    except struct.error:
        raise RelnavError(f"truncated event definitions at byte {offset}", path) from None
    except ValueError as exc:  # _cstring
        raise RelnavError(f"{exc} at byte {offset}", path) from None

    dtypes = {
        event_id: np.dtype([("_id", "<u2"), ("_t", "<u8"), *fields])
        for event_id, (_, fields) in definitions.items()
    }
    sizes = {event_id: dtype.itemsize for event_id, dtype in dtypes.items()}
    offsets: dict[int, list[int]] = {event_id: [] for event_id in definitions}
    while offset < end:
        if offset + 2 > end:
            raise RelnavError(f"truncated record at byte {offset}", path)
        event_id = data[offset] | (data[offset + 1] << 8)
        size = sizes.get(event_id)
        if size is None:
            raise RelnavError(f"record at byte {offset} has unknown event id {event_id}", path)
        if offset + size > end:
            raise RelnavError(
                f"truncated record at byte {offset}: event {definitions[event_id][0]} needs "
                f"{size} bytes, {end - offset} remain",
                path,
            )
        offsets[event_id].append(offset)
        offset += size

    raw = np.frombuffer(data, np.uint8)
    events: dict[str, np.ndarray] = {}
    record_offsets: dict[str, np.ndarray] = {}
    for event_id, (name, fields) in definitions.items():
        starts = np.asarray(offsets[event_id], dtype=np.int64)
        dtype = dtypes[event_id]
        if starts.size:
            block = raw[starts[:, None] + np.arange(dtype.itemsize)]
            records = np.ascontiguousarray(block).view(dtype).ravel()
        else:
            records = np.zeros(0, dtype)
        out_dtype = np.dtype([(TIME_FIELD, "f8")] + [(f, "f8") for f, _ in fields])
        table = np.empty(len(records), out_dtype)
        table[TIME_FIELD] = records["_t"] * 1e-6
        for name_, _ in fields:
            table[name_] = records[name_]
        events[name] = table
        record_offsets[name] = starts
    _check_clock(path, events, record_offsets)
    order = [
        (event_id, name, [(f, c) for (f, _), c in zip(fields, codes.get(event_id, []))])
        for event_id, (name, fields) in definitions.items()
    ]
    return CrazyflieLog(path, events, order, record_offsets)


def _check_clock(path: Path, events: dict[str, np.ndarray], offsets: dict[str, np.ndarray]) -> None:
    """Refuse a record whose timestamp is corrupt: beyond the log format's
    times, or out of order with the records beside it by more than
    ``MAX_CLOCK_STEP_BACK_S`` (the conversion keeps each stream's increasing
    times, so one timestamp far ahead would silently cut everything after it)."""
    from relnav.logio import MAX_TIME_S

    names = [name for name in events if len(events[name])]
    if not names:
        return
    starts = np.concatenate([offsets[name] for name in names])
    kind = np.concatenate([np.full(len(events[name]), k) for k, name in enumerate(names)])
    order = np.argsort(starts, kind="stable")
    starts, kind = starts[order], kind[order]
    t = np.concatenate([events[name][TIME_FIELD] for name in names])[order]

    def record(i: int) -> str:
        return f"record at byte {int(starts[i])} ({names[int(kind[i])]})"

    beyond = np.flatnonzero(t > MAX_TIME_S)
    if beyond.size:
        i = int(beyond[0])
        raise RelnavError(
            f"{record(i)}: timestamp {t[i]:.6g} s is beyond the physical bound of "
            f"{MAX_TIME_S:g} s (a corrupt timestamp)",
            path,
        )
    running = np.maximum.accumulate(t)
    back = np.flatnonzero(running[:-1] - t[1:] > MAX_CLOCK_STEP_BACK_S)
    if back.size:
        later = int(back[0]) + 1
        earlier = int(np.argmax(t[:later]))
        # the corrupt one of the two is the one away from the records around them
        around = float(np.median(t[max(0, later - 8) : later + 8]))
        if abs(t[earlier] - around) >= abs(t[later] - around):
            bad, other, side = earlier, later, "after"
        else:
            bad, other, side = later, earlier, "before"
        raise RelnavError(
            f"{record(bad)}: timestamp {t[bad]:.6f} s is {abs(t[earlier] - t[later]):.6g} s "
            f"{side} that of the {record(other)}, out of file order by more than "
            f"{MAX_CLOCK_STEP_BACK_S:g} s (a corrupt timestamp)",
            path,
        )


def encode(log: CrazyflieLog) -> bytes:
    """The event-log bytes of ``log`` (the inverse of :func:`decode`): the
    definitions in order, each record at its offset, the CRC32 at the end.
    Times are written back as whole microseconds."""
    head = bytearray([MAGIC])
    head += _HEADER.pack(VERSION, len(log.definitions))
    for event_id, name, fields in log.definitions:
        head += struct.pack("<H", event_id) + name.encode("ascii") + b"\0"
        head += struct.pack("<H", len(fields))
        for field_name, code in fields:
            head += f"{field_name}({code})".encode("ascii") + b"\0"
    sizes = {
        name: _RECORD_HEAD + struct.calcsize("<" + "".join(c for _, c in fields))
        for _, name, fields in log.definitions
    }
    end = len(head) + sum(len(log.events[name]) * sizes[name] for _, name, _ in log.definitions)
    body = np.zeros(end, np.uint8)
    body[: len(head)] = np.frombuffer(bytes(head), np.uint8)
    for event_id, name, fields in log.definitions:
        table = log.events[name]
        if len(table) == 0:
            continue
        dtype = np.dtype(
            [("_id", "<u2"), ("_t", "<u8"), *[(f, _FIELD_CODES[c]) for f, c in fields]]
        )
        records = np.zeros(len(table), dtype)
        records["_id"] = event_id
        records["_t"] = np.round(table[TIME_FIELD] * 1e6).astype(np.uint64)
        for field_name, _ in fields:
            records[field_name] = table[field_name]
        starts = log.offsets[name]
        body[starts[:, None] + np.arange(dtype.itemsize)] = records.view(np.uint8).reshape(
            len(table), dtype.itemsize
        )
    content = body.tobytes()
    return content + struct.pack("<I", zlib.crc32(content))


def _cstring(data: bytes, offset: int, end: int) -> tuple[str, int]:
    stop = data.find(b"\0", offset, end)
    if stop < 0:
        raise ValueError("unterminated name")
    try:
        return data[offset:stop].decode("ascii"), stop + 1
    except UnicodeDecodeError:
        raise ValueError("a name that is not ASCII") from None


# --------------------------------------------------------------------------
# Conversion
# --------------------------------------------------------------------------


def _increasing(t: np.ndarray) -> np.ndarray:
    """Mask of rows whose time is after every earlier row's (the log format
    needs strictly increasing times; the firmware's clock never goes back,
    but two events may share a microsecond)."""
    if t.size == 0:
        return np.zeros(0, bool)
    running = np.maximum.accumulate(t)
    keep = np.ones(t.size, bool)
    keep[1:] = t[1:] > running[:-1]
    return keep


def _savgol_derivative(t: np.ndarray, x: np.ndarray, half_window: float) -> np.ndarray:
    """d x / d t by a local quadratic least-squares fit over the samples
    within about ``t ± half_window`` (Savitzky–Golay on an irregular grid),
    each column of ``x``; vectorised over the samples, one pass per
    neighbour offset."""
    n = t.size
    if n < 3:
        return np.zeros_like(x)
    m = int(np.clip(round(half_window / max(float(np.median(np.diff(t))), 1e-6)), 1, 200))
    index = np.arange(n)
    sums = np.zeros((n, 5))
    rhs = np.zeros((n, 3, x.shape[1]))
    for j in range(-m, m + 1):
        k = index + j
        inside = (k >= 0) & (k < n)
        kk = np.clip(k, 0, n - 1)
        dt = np.where(inside, t[kk] - t, 0.0)
        w = inside.astype(float)
        for p in range(5):
            sums[:, p] += w * dt**p
        for p in range(3):
            rhs[:, p, :] += (w * dt**p)[:, None] * x[kk]
    normal = np.empty((n, 3, 3))
    for r in range(3):
        for c in range(3):
            normal[:, r, c] = sums[:, r + c]
    coef = np.linalg.solve(normal, rhs)
    return coef[:, 1, :]


def convert(
    log: CrazyflieLog,
    anchors_w: np.ndarray,
    tag_b: np.ndarray,
    *,
    anchors_key: str = "anchors_w",
    anchors_path: str | os.PathLike[str] | None = None,
) -> tuple[dict[str, Any], dict[str, np.ndarray], np.ndarray | None]:
    """The relnav log of a decoded event log: ``(rig, streams, truth)``.

    Raises:
        RelnavError: the log ranges to an anchor id that ``anchors_w`` does
            not place (named as ``anchors_key`` of ``anchors_path``, default
            the log), or a pose quaternion is zero (naming its record).
    """
    rig, streams, truth, _ = _convert(log, anchors_w, tag_b, anchors_key, anchors_path)
    return rig, streams, truth


@dataclass
class _Converted:
    """What :func:`_convert` knows besides the log it makes."""

    sources: dict[str, list[tuple[str, str, np.ndarray]]] = field(default_factory=dict)
    """Stream (or ``truth``) -> ``(column prefix, event, record offset per
    row)``: the records each row was made from, the first whose prefix
    starts the column's name."""
    dropped: list[str] = field(default_factory=list)
    """One line per kind of record left out that a user should hear of."""


def _convert(
    log: CrazyflieLog,
    anchors_w: np.ndarray,
    tag_b: np.ndarray,
    anchors_key: str = "anchors_w",
    anchors_path: str | os.PathLike[str] | None = None,
) -> tuple[dict[str, Any], dict[str, np.ndarray], np.ndarray | None, _Converted]:
    ev = log.events
    known = _Converted()

    def offsets(name: str) -> np.ndarray:
        starts = log.offsets.get(name)
        return np.full(len(ev[name]), -1, np.int64) if starts is None else starts

    _check_anchor_ids(log, len(anchors_w), anchors_key, anchors_path)
    streams: dict[str, np.ndarray] = {}
    gyro_t = gyro = None
    if log.has("estAcceleration") and log.has("estGyroscope"):
        acc = ev["estAcceleration"]
        g = ev["estGyroscope"]
        gkeep = _increasing(g["time"])
        gyro_t = g["time"][gkeep]
        gyro = np.radians(np.stack([g["gyro.x"], g["gyro.y"], g["gyro.z"]], axis=1)[gkeep])
        keep = _increasing(acc["time"]) & (acc["time"] >= gyro_t[0]) & (acc["time"] <= gyro_t[-1])
        t = acc["time"][keep]
        imu = np.empty((t.size, 7))
        imu[:, 0] = t
        for k in range(3):
            imu[:, 1 + k] = np.interp(t, gyro_t, gyro[:, k])
        imu[:, 4] = acc["acc.x"][keep] * GRAVITY
        imu[:, 5] = acc["acc.y"][keep] * GRAVITY
        imu[:, 6] = acc["acc.z"][keep] * GRAVITY
        streams["imu"] = imu
        # a gyro column is interpolated between two gyro records: the later one
        nearest = np.clip(np.searchsorted(gyro_t, t), 0, gyro_t.size - 1)
        known.sources["imu"] = [
            ("gyro", "estGyroscope", offsets("estGyroscope")[gkeep][nearest]),
            ("", "estAcceleration", offsets("estAcceleration")[keep]),
        ]
    n_anchors = len(anchors_w)
    # A UWB record whose value is NaN is dropped with a warning, not
    # refused: the CRC says the file is as the firmware wrote it, so the NaN
    # is a measurement the firmware could not make, one of thousands; the
    # filter loses nothing else by its absence, while a refusal would leave
    # the whole flight unimportable.
    if log.has("estTDOA"):
        d = ev["estTDOA"]
        ok = (d["idA"] < n_anchors) & (d["idB"] < n_anchors) & (d["idA"] != d["idB"])
        ok &= _finite(d, "estTDOA", "distanceDiff", offsets("estTDOA"), known)
        tdoa = np.stack(
            [
                d["time"],
                np.zeros(len(d)),
                d["idA"],
                d["idB"],
                d["distanceDiff"],
                offsets("estTDOA"),
            ],
            axis=1,
        )[ok]
        tdoa = _unique_pairs_in_time(tdoa, (2, 3))
        streams["tdoa"] = tdoa[:, :-1]
        known.sources["tdoa"] = [("", "estTDOA", tdoa[:, -1].astype(np.int64))]
    if log.has("estDistance"):
        d = ev["estDistance"]
        finite = _finite(d, "estDistance", "distance", offsets("estDistance"), known)
        ok = (d["id"] < n_anchors) & finite & (d["distance"] > 0)
        uwb = np.stack(
            [d["time"], np.zeros(len(d)), d["id"], d["distance"], offsets("estDistance")], axis=1
        )[ok]
        uwb = _unique_pairs_in_time(uwb, (2,))
        streams["uwb"] = uwb[:, :-1]
        known.sources["uwb"] = [("", "estDistance", uwb[:, -1].astype(np.int64))]
    if log.has("estTOF"):
        d = ev["estTOF"]
        r = d["range.zrange"] * 1e-3
        keep = _increasing(d["time"]) & (r > 0) & (r < TOF_MAX_RANGE_M)
        streams["rangefinder"] = np.stack([d["time"], r], axis=1)[keep]
        known.sources["rangefinder"] = [("", "estTOF", offsets("estTOF")[keep])]
    if log.has("estBarometer"):
        d = ev["estBarometer"]
        alt = d["baro.asl"]
        changed = np.ones(len(d), bool)
        changed[1:] = alt[1:] != alt[:-1]
        keep = changed & _increasing(d["time"]) & np.isfinite(alt)
        streams["baro"] = np.stack([d["time"], alt], axis=1)[keep]
        known.sources["baro"] = [("", "estBarometer", offsets("estBarometer")[keep])]
    if log.has("estFlow") and gyro_t is not None and len(ev["estFlow"]) > 1:
        d = ev["estFlow"]
        t = d["time"]
        dt = np.diff(t)
        t1 = t[1:]
        ok = (dt > 1e-3) & (dt < 0.1) & _increasing(t)[1:]
        scale = FLOW_RESOLUTION * FLOW_THETA_PIXELS / FLOW_N_PIXELS
        dpixel_x = -d["motion.deltaY"][1:]
        dpixel_y = -d["motion.deltaX"][1:]
        wx = np.interp(t1, gyro_t, gyro[:, 0])
        wy = np.interp(t1, gyro_t, gyro[:, 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            fx = scale * dpixel_x / dt + wy
            fy = scale * dpixel_y / dt - wx
        flow = np.stack([t1, fx, fy, np.full(t1.size, 255.0)], axis=1)[ok]
        finite = np.isfinite(flow).all(axis=1)
        streams["flow"] = flow[finite]
        known.sources["flow"] = [("", "estFlow", offsets("estFlow")[1:][ok][finite])]
    truth = None
    if log.has("estPose"):
        d = ev["estPose"]
        # The pose is logged faster than the motion capture sends it: keep
        # the samples where it changed (a repeat would flatten the velocity).
        fields = ["locSrv.x", "locSrv.y", "locSrv.z", "locSrv.qx", "locSrv.qy", "locSrv.qz"]
        values = np.stack([d[f] for f in fields], axis=1)
        changed = np.ones(len(d), bool)
        changed[1:] = (values[1:] != values[:-1]).any(axis=1)
        kept = changed & _increasing(d["time"])
        d = d[kept]
        p = np.stack([d["locSrv.x"], d["locSrv.y"], d["locSrv.z"]], axis=1)
        q = np.stack([d["locSrv.qw"], d["locSrv.qx"], d["locSrv.qy"], d["locSrv.qz"]], axis=1)
        norm = np.linalg.norm(q, axis=1, keepdims=True)
        bad = np.flatnonzero(~(np.isfinite(norm[:, 0]) & (norm[:, 0] > 0)))
        if bad.size:
            starts = log.offsets.get("estPose")
            where = "" if starts is None else f"record at byte {int(starts[kept][bad[0]])} "
            problem = "zero" if norm[bad[0], 0] == 0 else "not finite"
            raise RelnavError(
                f"{where}(estPose): quaternion (qw, qx, qy, qz) is {problem}", log.path
            )
        q /= norm
        # checked before the velocity is derived from it: the derivative
        # spreads one corrupt position over its neighbours' rows
        from relnav.logio import MAX_POSITION_M

        beyond = np.flatnonzero(~(np.abs(p) <= MAX_POSITION_M).all(axis=1))
        if beyond.size:
            row = int(beyond[0])
            at = int(offsets("estPose")[kept][row])
            raise RelnavError(
                f"record at byte {at} (estPose): position "
                f"({', '.join(f'{c:g}' for c in p[row])}) m is beyond the physical bound "
                f"of +-{MAX_POSITION_M:g} m (a corrupt value)",
                log.path,
            )
        v = _savgol_derivative(d["time"], p, TRUTH_VELOCITY_HALF_WINDOW_S)
        truth = np.concatenate([d["time"][:, None], p, v, q], axis=1)
        known.sources["truth"] = [("", "estPose", offsets("estPose")[kept])]
    rig = {
        "requesters_b": [[float(c) for c in tag_b]],
        "responders_t": [[float(c) for c in a] for a in anchors_w],
        "target_height": 0.0,
        **platform_config(),
    }
    return rig, streams, truth, known


def _finite(
    records: np.ndarray, event: str, name: str, starts: np.ndarray, known: _Converted
) -> np.ndarray:
    """Mask of the records whose ``name`` is finite; the rest are counted
    into ``known.dropped``."""
    finite = np.isfinite(records[name])
    if not finite.all():
        first = int(starts[np.flatnonzero(~finite)[0]])
        known.dropped.append(
            f"{int((~finite).sum())} of {len(records)} {event} records have a {name} that is "
            f"not a number (first at byte {first}): left out"
        )
    return finite


def _check_anchor_ids(
    log: CrazyflieLog, n_anchors: int, key: str, path: str | os.PathLike[str] | None
) -> None:
    """Refuse a log that ranges to an anchor the rig does not place: its
    rows would have no responder, and dropping them would lose a share of
    the ranges without a word."""
    for event, fields in (("estTDOA", ("idA", "idB")), ("estDistance", ("id",))):
        if not log.has(event):
            continue
        records = log.events[event]
        ids = np.stack([records[name] for name in fields], axis=1)
        beyond = (ids >= n_anchors).any(axis=1)
        if beyond.any():
            missing = [str(int(i)) for i in np.unique(ids[ids >= n_anchors])]
            named = f"id{'s' if len(missing) > 1 else ''} {', '.join(missing)}"
            raise RelnavError(
                f"{key} places {n_anchors} anchors (ids 0-{n_anchors - 1}), but the event log "
                f"{log.path.name} ranges to anchor {named} too ({int(beyond.sum())} of "
                f"its {len(records)} {event} records): place every anchor it uses",
                path if path is not None else log.path,
            )


CONFIG_RESOURCE = "crazyflie.yaml"
"""The packaged platform settings (``relnav/data``)."""


def platform_config() -> dict[str, Any]:
    """The Crazyflie platform's engine settings (``relnav/data/crazyflie.yaml``)."""
    from importlib import resources

    import yaml

    text = resources.files("relnav.data").joinpath(CONFIG_RESOURCE).read_text(encoding="utf-8")
    return dict(yaml.safe_load(text) or {})


def _unique_pairs_in_time(values: np.ndarray, id_columns: tuple[int, ...]) -> np.ndarray:
    """Rows in time order, without a second row of the same pair at the
    same time (the log format allows equal times for different pairs)."""
    order = np.argsort(values[:, 0], kind="stable")
    values = values[order]
    key = values[:, id_columns[0]].copy()
    for c in id_columns[1:]:
        key = key * 64 + values[:, c]
    keep = np.ones(len(values), bool)
    same_t = np.flatnonzero(np.diff(values[:, 0]) == 0)
    if same_t.size:
        for i in same_t:
            if key[i + 1] == key[i]:
                keep[i + 1] = False
    return values[keep]


# --------------------------------------------------------------------------
# Rig sources
# --------------------------------------------------------------------------


def _vector_list(value: Any, what: str, path: Path, width: int = 3) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise RelnavError(f"{what} is not a list of numbers", path) from None
    one = array.ndim == 1 and width and array.shape == (width,)
    if not (one or (array.ndim == 2 and array.shape[1] == width)) or not np.isfinite(array).all():
        raise RelnavError(f"{what} must be a list of [x, y, z] in metres", path)
    from relnav.config import beyond_bound, bound_problem
    from relnav.logio import MAX_POSITION_M

    found = beyond_bound(array.tolist(), MAX_POSITION_M)
    if found:
        where = "".join(f"[{index}]" for index in found[0])
        raise RelnavError(f"{what}{where}: {bound_problem(found[1], MAX_POSITION_M)}", path)
    return array


def load_manifest(manifest_path: Path) -> dict[str, Any]:
    """A UTIL-style manifest (``rig.anchor_sets``, ``rig.tag_b``, ``logs``),
    its keys checked (:data:`relnav.importers.manifest.UTIL_KEYS`)."""
    from relnav.config import load_yaml
    from relnav.importers.manifest import UTIL_KEYS, check_keys

    manifest = load_yaml(manifest_path)
    rig, logs = manifest.data.get("rig"), manifest.data.get("logs")
    if not isinstance(rig, Mapping) or not isinstance(logs, Mapping):
        raise RelnavError("not a Crazyflie dataset manifest (needs rig: and logs:)", manifest_path)
    check_keys(manifest, UTIL_KEYS)
    return manifest.data


def rig_from_manifest(
    manifest_path: Path, log_path: Path
) -> tuple[np.ndarray, np.ndarray, Mapping[str, Any] | None]:
    """``(anchors_w, tag_b, entry)`` of the log named like ``log_path`` in a
    UTIL-style manifest (``rig.anchor_sets``, ``rig.tag_b``, ``logs``)."""
    manifest = load_manifest(manifest_path)
    rig, logs = manifest["rig"], manifest["logs"]
    entry = None
    for name, candidate in logs.items():
        if isinstance(candidate, Mapping) and str(candidate.get("file", name)) == log_path.name:
            entry = dict(candidate, name=name)
            break
    if entry is None:
        raise RelnavError(f"no entry for {log_path.name} in the manifest's logs", manifest_path)
    sets = rig.get("anchor_sets", {})
    chosen = sets.get(entry.get("anchor_set")) if isinstance(sets, Mapping) else None
    if not isinstance(chosen, Mapping) or "anchors_w" not in chosen:
        raise RelnavError(
            f"log {entry['name']}: anchor set {entry.get('anchor_set')!r} is not in rig.anchor_sets",
            manifest_path,
        )
    anchors = _vector_list(
        chosen["anchors_w"], f"rig.anchor_sets.{entry.get('anchor_set')}.anchors_w", manifest_path
    )
    tag = _vector_list(rig.get("tag_b", [0.0, 0.0, 0.0]), "rig.tag_b", manifest_path)
    return anchors, tag.reshape(3), entry


def rig_from_anchors(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """``(anchors_w, tag_b)`` of an anchors file (``anchors_w``, optional ``tag_b``)."""
    from relnav.config import load_yaml

    data = load_yaml(path).data
    if not isinstance(data, Mapping) or "anchors_w" not in data:
        raise RelnavError("an anchors file needs anchors_w: [[x, y, z], ...]", path)
    anchors = _vector_list(data["anchors_w"], "anchors_w", path)
    if anchors.ndim != 2 or len(anchors) < 2:
        raise RelnavError("anchors_w must list at least two anchors", path)
    tag = _vector_list(data.get("tag_b", [0.0, 0.0, 0.0]), "tag_b", path)
    return anchors, tag.reshape(3)


def import_log(
    source: str | os.PathLike[str],
    out: str | os.PathLike[str],
    manifest: str | os.PathLike[str] | None = None,
    anchors: str | os.PathLike[str] | None = None,
    warn: Callable[[str], None] | None = None,
) -> tuple[Path, dict[str, np.ndarray], np.ndarray | None, Mapping[str, Any] | None]:
    """Decode ``source`` and write the relnav log ``out``; ``warn`` is told,
    one line each, of the records left out that a user should hear of.

    Returns:
        ``(folder, streams, truth, manifest entry or None)``.

    Raises:
        RelnavError: a malformed log, or a value the log format refuses,
            named by the record of ``source`` it came from.
    """
    from relnav.logio import write_log

    source = Path(source)
    if (manifest is None) == (anchors is None):
        raise RelnavError("give exactly one of --manifest MANIFEST.yaml and --anchors FILE")
    if manifest is not None:
        anchors_w, tag_b, entry = rig_from_manifest(Path(manifest), source)
        key, rig_file = f"rig.anchor_sets.{(entry or {}).get('anchor_set')}.anchors_w", manifest
    else:
        assert anchors is not None
        (anchors_w, tag_b), entry = rig_from_anchors(Path(anchors)), None
        key, rig_file = "anchors_w", anchors
    log = decode(source)
    rig, streams, truth, known = _convert(log, anchors_w, tag_b, key, rig_file)
    if "tdoa" not in streams and "uwb" not in streams:
        raise RelnavError("the event log holds no UWB data (estTDOA or estDistance)", source)
    try:
        folder = write_log(out, rig, streams, truth)
    except RelnavError as exc:
        moved = _at_record(exc, Path(out), known, source)
        if moved is None:
            raise
        raise moved from None
    for line in known.dropped:
        if warn is not None:
            warn(f"{source}: {line}")
    return folder, streams, truth, entry


def _at_record(exc: RelnavError, out: Path, known: _Converted, source: Path) -> RelnavError | None:
    """``exc``, about a row of a stream file in ``out``, moved to the record
    of ``source`` that the row was made from: the user's file is the event
    log, not the log being written. None for an error about anything else
    (the output folder itself)."""
    if exc.path is None or exc.line is None or Path(exc.path).parent != out:
        return None
    stream = Path(exc.path).stem
    sources = known.sources.get(stream)
    if not sources:
        return RelnavError(f"as {stream}.csv: {exc.problem}", source)
    row = exc.line - 2
    column = exc.problem.split("'")[1] if exc.problem.startswith("column '") else ""
    _, event, starts = next(
        ((prefix, event, starts) for prefix, event, starts in sources if column.startswith(prefix)),
        sources[-1],
    )
    if not 0 <= row < len(starts) or starts[row] < 0:
        return RelnavError(f"{event} record: {exc.problem}", source)
    return RelnavError(
        f"record at byte {int(starts[row])} ({event}), as {stream}.csv: {exc.problem}", source
    )
