"""Correlation flow from camera frames (``relnav flow FRAMES --out FLOW.csv``).

FRAMES is a folder of PNG or JPEG images (greyscale or colour, 8 or 16 bit)
with a ``frames.csv`` whose header starts ``t, file``: the time of each
frame (s, strictly increasing) and its file name relative to the folder.
Each frame is matched against the previous one by relnav's kernel
cross-correlator (``relnav._core.CorrelationFlow``, docs/flow.md); FLOW.csv
gets one row per frame after the first::

    t, shift_x, shift_y, psr, flow_x, flow_y, quality

``t`` is the middle of the frame interval; ``shift`` the displacement of the
image content from the previous frame (px, x right, y down); ``psr`` the
correlation's peak-to-sidelobe ratio (> 40: valid); ``flow_x, flow_y,
quality`` the log format's flow.csv columns (body velocity over ground /
height, 1/s; quality = psr), from the camera's focal length and mounting,
given by ``--focal`` or the ``camera:`` keys of a rig file::

    camera:
      focal_px: 277.0                  # focal length, px (required)
      q_bc: [0, 0.7071, -0.7071, 0]    # camera -> body rotation, w-first
                                       # (default: looking down, image top forward)

With ``--imu IMU.csv`` the gyroscope's rotation is removed from the flow;
``--log-out LOG/flow.csv`` also writes the log format's flow file (the rows
whose psr reaches 40).
With ``--rotation-scale`` the columns ``rotation, scale, rs_psr, yaw_rate,
vz_over_h`` follow.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from relnav.errors import RelnavError
from relnav.native import core as _core
from relnav.safeio import atomic_file

__all__ = [
    "CAMERA_KEYS",
    "LOG_FLOW_COLUMNS",
    "FrameIndex",
    "camera_from_rig",
    "correlation_flow",
    "load_frame",
    "log_flow_rows",
    "read_frames_index",
    "read_gyro",
    "write_flow",
]

CAMERA_KEYS = ("focal_px", "q_bc")
"""The keys of ``rig.yaml``'s ``camera:`` mapping (docs/flow.md)."""

FRAMES_INDEX = "frames.csv"
_INDEX_COLUMNS = ("t", "file")
_GYRO_COLUMNS = ("t", "gyro_x", "gyro_y", "gyro_z")
LOG_FLOW_COLUMNS = ("t", "flow_x", "flow_y", "quality")
"""The columns of the log format's flow.csv (:func:`log_flow_rows`)."""
_IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".pgm")


# --------------------------------------------------------------------------
# Inputs
# --------------------------------------------------------------------------


def camera_from_rig(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The ``camera:`` keys of a rig file, checked (numbers as floats).

    Raises:
        RelnavError: no ``camera:`` mapping, an unknown key, ``focal_px`` not
            a positive number, ``q_bc`` not four finite numbers, not all zero.
    """
    from relnav.config import load_yaml

    rig = load_yaml(path)
    lines = rig.lines
    camera = rig.data.get("camera")
    if camera is None:
        raise RelnavError("no camera: keys (camera: focal_px, q_bc)", rig.path)
    if not isinstance(camera, dict):
        raise RelnavError(
            "camera: expected a mapping of focal_px, q_bc", rig.path, lines.get(("camera",))
        )
    out: dict[str, Any] = {}
    for key, value in camera.items():
        line = lines.get(("camera", key))
        if key not in CAMERA_KEYS:
            raise RelnavError(
                f"camera.{key}: unknown key (known here: {', '.join(CAMERA_KEYS)})",
                rig.path,
                line,
            )
        if key == "focal_px":
            if not _is_number(value) or not value > 0:
                raise RelnavError(
                    f"camera.focal_px: expected a focal length > 0 in pixels, got {value!r}",
                    rig.path,
                    line,
                )
            out[key] = float(value)
        else:
            if (
                not isinstance(value, list)
                or len(value) != 4
                or not all(_is_number(v) for v in value)
                or not any(value)
            ):
                raise RelnavError(
                    f"camera.q_bc: expected a quaternion [qw, qx, qy, qz] (w-first), "
                    f"not all zero, got {value!r}",
                    rig.path,
                    line,
                )
            out[key] = [float(v) for v in value]
    if "focal_px" not in out:
        raise RelnavError(
            "camera.focal_px: missing (focal length, px)", rig.path, lines.get(("camera",))
        )
    return out


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


class FrameIndex:
    """The frames of a FRAMES folder: times (s) and image paths, in order."""

    def __init__(self, folder: Path, times: np.ndarray, files: list[Path], lines: list[int]):
        self.folder = folder
        self.times = times
        self.files = files
        self.lines = lines  # line of frames.csv each frame was listed on

    @property
    def span(self) -> float:
        """Seconds from the first frame to the last."""
        return float(self.times[-1] - self.times[0]) if len(self.times) else 0.0


def read_frames_index(folder: str | os.PathLike[str]) -> FrameIndex:
    """Read ``FOLDER/frames.csv`` (header ``t, file, ...``).

    Raises:
        RelnavError: the folder or index is missing, the header is wrong, a
            time is not a finite number or does not increase, a file is
            missing or not PNG/JPEG, or fewer than two frames are listed.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise RelnavError("not a folder of frames (expected frames.csv and images)", folder)
    path = folder / FRAMES_INDEX
    if not path.is_file():
        raise RelnavError(f"no {FRAMES_INDEX} (columns t, file) in the frames folder", folder)
    times: list[float] = []
    files: list[Path] = []
    lines: list[int] = []
    with open(path, encoding="utf-8-sig", newline="") as stream:
        reader = csv.reader(stream)
        header = next(reader, None)
        names = [name.strip() for name in header or []]
        if tuple(names[:2]) != _INDEX_COLUMNS:
            raise RelnavError(
                f"header must start with t, file; got {', '.join(names) or 'nothing'}", path, 1
            )
        for record in reader:
            line = reader.line_num
            if not record or all(not field.strip() for field in record):
                continue
            if len(record) < 2:
                raise RelnavError("expected t, file", path, line)
            try:
                t = float(record[0])
            except ValueError:
                raise RelnavError(f"t: not a number: {record[0]!r}", path, line) from None
            if not math.isfinite(t):
                raise RelnavError(f"t: not a finite number: {record[0]!r}", path, line)
            if times and t <= times[-1]:
                raise RelnavError(
                    f"t must strictly increase: {t:g} after {times[-1]:g}", path, line
                )
            name = record[1].strip()
            file = folder / name
            if file.suffix.lower() not in _IMAGE_SUFFIXES:
                raise RelnavError(f"file: {name!r} is not a .png, .jpg, .jpeg or .pgm", path, line)
            if not file.is_file():
                raise RelnavError(f"file: {name!r} not found in {folder}", path, line)
            times.append(t)
            files.append(file)
            lines.append(line)
    if len(times) < 2:
        raise RelnavError(f"lists {len(times)} frame(s); flow needs at least two", path)
    return FrameIndex(folder, np.asarray(times), files, lines)


def load_frame(path: str | os.PathLike[str]) -> np.ndarray:
    """A greyscale frame as a C-contiguous float32 array in [0, 1].

    Colour images are converted to luma (ITU-R 601, Pillow's "L"); 16-bit
    greyscale keeps its 16 bits.

    Raises:
        RelnavError: the file cannot be decoded as an image.
    """
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as image:
            # The size is in the header: refuse a huge image (a decompression
            # bomb, or not a camera frame) before decoding a pixel of it.
            width, height = image.size
            if width * height > MAX_FRAME_PIXELS:
                raise RelnavError(
                    f"image of {width} x {height} pixels is larger than a camera frame "
                    f"(at most {MAX_FRAME_PIXELS} pixels)",
                    path,
                )
            image.load()
            if image.mode in ("I;16", "I;16B", "I;16L", "I"):
                pixels = np.asarray(image, dtype=np.float32) / 65535.0
            elif image.mode == "F":
                pixels = np.asarray(image, dtype=np.float32)
            else:
                pixels = np.asarray(image.convert("L"), dtype=np.float32) / 255.0
    except Image.DecompressionBombError as exc:
        raise RelnavError(
            f"image larger than a camera frame (at most {MAX_FRAME_PIXELS} pixels): "
            f"{str(exc)[:200]}",
            path,
        ) from None
    except (UnidentifiedImageError, OSError) as exc:
        raise RelnavError(f"cannot read the image: {str(exc)[:200]}", path) from None
    return np.ascontiguousarray(pixels, dtype=np.float32)


MAX_FRAME_PIXELS = 4096 * 4096
"""Largest camera frame read, pixels (16.8 Mpx)."""


def read_gyro(path: str | os.PathLike[str]) -> np.ndarray:
    """The gyroscope columns ``t, gyro_x, gyro_y, gyro_z`` of an imu.csv.

    Raises:
        RelnavError: wrong header, a value that is not a finite number, times
            not strictly increasing, fewer than two rows.
    """
    path = Path(path)
    if not path.is_file():
        raise RelnavError("file not found", path)
    rows: list[list[float]] = []
    with open(path, encoding="utf-8-sig", newline="") as stream:
        reader = csv.reader(stream)
        names = [name.strip() for name in next(reader, None) or []]
        if tuple(names[:4]) != _GYRO_COLUMNS:
            raise RelnavError(
                "header must start with t, gyro_x, gyro_y, gyro_z (imu.csv of the log format); "
                f"got {', '.join(names) or 'nothing'}",
                path,
                1,
            )
        for record in reader:
            if not record or all(not field.strip() for field in record):
                continue
            line = reader.line_num
            try:
                values = [float(field) for field in record[:4]]
            except ValueError:
                raise RelnavError(
                    "expected numbers in t, gyro_x, gyro_y, gyro_z", path, line
                ) from None
            if len(values) < 4 or not all(math.isfinite(v) for v in values):
                raise RelnavError(
                    "expected four finite numbers t, gyro_x, gyro_y, gyro_z", path, line
                )
            if rows and values[0] <= rows[-1][0]:
                raise RelnavError(f"t must strictly increase: {values[0]:g}", path, line)
            rows.append(values)
    if len(rows) < 2:
        raise RelnavError("needs at least two rows to de-rotate", path)
    return np.asarray(rows, dtype=np.float64)


# --------------------------------------------------------------------------
# The computation and the output
# --------------------------------------------------------------------------


def _frames(index: FrameIndex) -> Iterator[tuple[float, np.ndarray, Path]]:
    for t, file in zip(index.times, index.files):
        yield float(t), load_frame(file), file


def correlation_flow(
    index: FrameIndex,
    options: dict[str, Any],
    camera: dict[str, Any],
    gyro: np.ndarray | None = None,
    *,
    progress: bool | None = None,
) -> tuple[np.ndarray, list[str], str]:
    """Run the correlation flow over the frames of ``index``.

    Args:
        index: the frames (:func:`read_frames_index`).
        options: correlator settings (docs/flow.md: crop, sigma, lambda,
            label_sigma, window, subpixel, rotation_scale), any subset.
        camera: ``focal_px`` and optionally ``q_bc`` (:func:`camera_from_rig`).
        gyro: (n, 4) rows ``t, gyro_x, gyro_y, gyro_z`` to de-rotate with.
        progress: show a progress bar on stderr (None: when it is a terminal).

    Returns:
        (rows (m, k), column names, a one-line summary).

    Raises:
        RelnavError: an unreadable frame, a frame of another size than the
            first, or settings the engine refuses.
    """
    from tqdm import tqdm

    core = _core()
    options_json = json.dumps({"flow": options, "camera": camera}, allow_nan=False)
    flow = None
    size: tuple[int, int] | None = None
    rows: list[np.ndarray] = []
    not_derotated = 0
    frames = tqdm(
        _frames(index),
        total=len(index.times),
        desc="flow",
        unit="frame",
        disable=None if progress is None or progress else True,
    )
    for t, pixels, file in frames:
        if pixels.ndim != 2:
            raise RelnavError(
                f"expected a greyscale or colour image, got shape {pixels.shape}", file
            )
        height, width = pixels.shape
        if flow is None:
            size = (width, height)
            try:
                flow = core.CorrelationFlow(options_json, width, height, gyro)
            except ValueError as exc:
                raise RelnavError(str(exc)) from None
        elif (width, height) != size:
            raise RelnavError(
                f"frame is {width} x {height} pixels, the first frame is {size[0]} x {size[1]}",
                file,
            )
        result = flow.push(t, pixels)
        if result is not None:
            row, derotated = result
            rows.append(np.asarray(row))
            not_derotated += not derotated
    assert flow is not None  # read_frames_index guarantees two frames
    columns = list(flow.columns)
    table = np.vstack(rows) if rows else np.empty((0, len(columns)))
    psr = table[:, columns.index("psr")]
    valid = int(np.count_nonzero(psr >= core.PSR_VALID))
    x, y, w, h = flow.crop
    summary = (
        f"crop {w} x {h} at ({x}, {y}); {valid} of {len(table)} rows valid "
        f"(psr >= {core.PSR_VALID:g}); median psr {np.median(psr):.0f}"
    )
    if gyro is None:
        summary += "; not de-rotated (no --imu)"
    elif not_derotated:
        summary += f"; {not_derotated} rows outside the gyro's time span not de-rotated"
    return table, columns, summary


def log_flow_rows(rows: np.ndarray, columns: list[str]) -> np.ndarray:
    """The log format's ``t, flow_x, flow_y, quality`` of the valid rows
    (psr >= 40, the paper's threshold; the others are left out, as a flow
    sensor reports nothing for them)."""
    picked = rows[:, [columns.index(name) for name in LOG_FLOW_COLUMNS]]
    return picked[rows[:, columns.index("psr")] >= _core().PSR_VALID]


def write_flow(
    path: str | os.PathLike[str],
    rows: np.ndarray,
    columns: list[str],
    inputs: Sequence[str | os.PathLike[str]] = (),
) -> Path:
    """Write the flow rows as CSV with a header, atomically; the folder is
    created; ``path`` must not be one of ``inputs``."""
    path = Path(path)
    with atomic_file(path, inputs=inputs) as stream:
        stream.write(",".join(columns) + "\n")
        stream.writelines(",".join(f"{value:.10g}" for value in row) + "\n" for row in rows)
    return path
