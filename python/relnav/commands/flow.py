"""``relnav flow FRAMES --out FLOW.csv``: correlation flow from a folder of
camera frames (:mod:`relnav.flow`, docs/flow.md)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from relnav.errors import RelnavError
from relnav.safeio import FILE

__all__ = ["OUTPUTS", "register", "run"]


OUTPUTS = {"out": FILE, "log_out": FILE}
"""The arguments that are outputs, and their kind (:func:`relnav.safeio.guard_command`)."""

MAX_OPTION = 1e6
"""Largest --sigma, --lambda and --label-sigma (the correlator computes in
single precision; far beyond any useful kernel, regularisation or peak)."""


def register(commands: Any) -> argparse.ArgumentParser:
    """Add ``flow`` to the sub-command set ``commands``."""
    flow = commands.add_parser(
        "flow",
        help="correlation flow from a folder of camera frames",
        description="Match each frame of FRAMES (PNG/JPEG images listed with their "
        "times in FRAMES/frames.csv, columns t, file) against the previous one "
        "with a kernel cross-correlator, and write the image shift, its "
        "peak-to-sidelobe ratio and the log format's flow (body velocity over "
        "ground / height) to FLOW.csv, one row per frame after the first. "
        "The focal length and camera mounting come from --focal or the "
        "camera: keys of --rig.",
    )
    flow.add_argument("frames", metavar="FRAMES", type=Path, help="folder with frames.csv")
    flow.add_argument("--out", metavar="FLOW.csv", type=Path, required=True, help="file to write")
    flow.add_argument(
        "--log-out",
        metavar="FLOW.csv",
        type=Path,
        help="also write the log format's flow.csv (t, flow_x, flow_y, quality) "
        "with the rows whose psr reaches 40",
    )
    flow.add_argument(
        "--rig", metavar="RIG.yaml", type=Path, help="rig file whose camera: keys give the camera"
    )
    flow.add_argument(
        "--focal", metavar="PX", type=float, help="focal length in pixels (overrides the rig's)"
    )
    flow.add_argument(
        "--imu",
        metavar="IMU.csv",
        type=Path,
        help="gyroscope (imu.csv of a log, same clock as frames.csv) to de-rotate the flow",
    )
    flow.add_argument(
        "--crop",
        metavar=("W", "H"),
        type=int,
        nargs=2,
        help="size of the central crop matched, px (default 320 240, at most the image)",
    )
    flow.add_argument("--sigma", type=float, help="Gaussian kernel width (default 0.2)")
    flow.add_argument(
        "--lambda",
        dest="lambda_",
        metavar="LAMBDA",
        type=float,
        help="regularisation of the correlator (default 0.1)",
    )
    flow.add_argument(
        "--label-sigma",
        metavar="PX",
        type=float,
        help="width of the correlator's target peak, px (default 1; 0 = one pixel)",
    )
    flow.add_argument(
        "--rotation-scale",
        action="store_true",
        help="also estimate rotation and scale (log-polar correlator)",
    )
    flow.add_argument(
        "--no-window", action="store_true", help="no cosine window (the reference's behaviour)"
    )
    flow.add_argument(
        "--no-subpixel",
        action="store_true",
        help="whole-pixel shifts only (the reference's behaviour)",
    )
    return flow


def run(args: argparse.Namespace) -> int:
    from relnav.flow import (
        LOG_FLOW_COLUMNS,
        correlation_flow,
        log_flow_rows,
        read_frames_index,
        read_gyro,
        write_flow,
    )
    from relnav.safeio import refuse_inputs

    camera = _camera(args)
    options: dict[str, Any] = {}
    if args.crop is not None:
        options["crop"] = list(args.crop)
    for key, option, value, least in (
        ("sigma", "--sigma", args.sigma, None),
        ("lambda", "--lambda", args.lambda_, None),
        ("label_sigma", "--label-sigma", args.label_sigma, 0.0),
    ):
        if value is not None:
            options[key] = _checked(option, value, least)
    if args.rotation_scale:
        options["rotation_scale"] = True
    if args.no_window:
        options["window"] = False
    if args.no_subpixel:
        options["subpixel"] = False

    index = read_frames_index(args.frames)
    inputs = [Path(args.frames) / "frames.csv", *index.files]
    inputs += [path for path in (args.imu, args.rig) if path is not None]
    refuse_inputs(args.out, inputs)
    if args.log_out is not None:
        refuse_inputs(args.log_out, inputs, "--log-out")
    gyro = None if args.imu is None else read_gyro(args.imu)
    print(f"frames {args.frames}: {len(index.times)} frames over {index.span:.1f} s")
    rows, columns, summary = correlation_flow(index, options, camera, gyro)
    write_flow(args.out, rows, columns, inputs)
    print(summary)
    print(f"wrote {args.out} ({len(rows)} rows)")
    if args.log_out is not None:
        log_rows = log_flow_rows(rows, columns)
        write_flow(args.log_out, log_rows, list(LOG_FLOW_COLUMNS), inputs)
        print(f"wrote {args.log_out} ({len(log_rows)} valid rows, the log format's flow.csv)")
    return 0


def _checked(option: str, value: float, least: float | None) -> float:
    """``value`` of ``option`` if finite and in (0, MAX_OPTION] (``least``
    None) or [least, MAX_OPTION], else a one-line error naming the option."""
    low = value > 0 if least is None else value >= least
    if not (math.isfinite(value) and low and value <= MAX_OPTION):
        interval = "(0" if least is None else f"[{least:g}"
        raise RelnavError(
            f"flow: {option} must be finite and in {interval}, {MAX_OPTION:g}], got {value:g}"
        )
    return value


def _camera(args: argparse.Namespace) -> dict[str, Any]:
    """The camera of ``--rig``'s ``camera:`` keys, its focal length replaced by ``--focal``."""
    from relnav.flow import camera_from_rig

    camera: dict[str, Any] = {} if args.rig is None else camera_from_rig(args.rig)
    if args.focal is not None:
        if not (math.isfinite(args.focal) and args.focal > 0):
            raise RelnavError(f"flow: --focal must be > 0, got {args.focal:g}")
        camera["focal_px"] = float(args.focal)
    if "focal_px" not in camera:
        raise RelnavError(
            "flow: no focal length: give --focal PX, or --rig RIG.yaml with camera: focal_px"
        )
    return camera
