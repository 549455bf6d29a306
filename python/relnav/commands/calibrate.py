"""``relnav calibrate LOG... --out RIG.yaml``: a rig's range offsets (and
more) fitted against motion capture (:mod:`relnav.calibrate`,
:mod:`relnav.errormodel`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from relnav.safeio import FILE

__all__ = ["OUTPUTS", "register", "run"]


OUTPUTS = {"out": FILE}
"""The arguments that are outputs, and their kind (:func:`relnav.safeio.guard_command`)."""


def register(commands: Any) -> argparse.ArgumentParser:
    """Add ``calibrate`` to the sub-command set ``commands``."""
    calibrate = commands.add_parser(
        "calibrate",
        help="fit range offsets (and more) of a rig against motion capture",
        description="Fit per-pair UWB range offsets to a log's motion capture (Huber "
        "IRLS), and with --responders the responder positions jointly with them "
        "(Gauss-Newton, Huber weights, a 1 cm prior on each coordinate), and write the "
        "log's rig with them. Several logs of one rig are pooled. Use the result on "
        "other logs (relnav run OTHER --config RIG.yaml with --keys-only), not on the "
        "logs it was fitted to.",
    )
    calibrate.add_argument(
        "log",
        metavar="LOG",
        type=Path,
        nargs="+",
        help="log folder with truth.csv; several logs of one rig are pooled",
    )
    calibrate.add_argument(
        "--out", metavar="RIG.yaml", type=Path, required=True, help="file to write"
    )
    calibrate.add_argument(
        "--window",
        metavar=("A", "B"),
        type=float,
        nargs=2,
        help="use measurements A..B s after the first truth row",
    )
    calibrate.add_argument(
        "--target-height",
        action="store_true",
        help="also fit target_height (the rangefinder's offset) from the rangefinder",
    )
    calibrate.add_argument(
        "--flow-scale", action="store_true", help="also fit flow_scale (static target only)"
    )
    calibrate.add_argument(
        "--responders",
        action="store_true",
        help="also fit the responder positions (responders_t), jointly with the offsets",
    )
    calibrate.add_argument(
        "--error-model",
        action="store_true",
        help="also fit the range error model (white and time-correlated noise, correlation "
        "time) and the kinematic model's acceleration noise, against the truth with the "
        "rig's own calibration (relnav.errormodel)",
    )
    calibrate.add_argument(
        "--keys-only",
        action="store_true",
        help="write only the fitted keys (an override for --config), not the whole rig",
    )
    return calibrate


def run(args: argparse.Namespace) -> int:
    from relnav.calibrate import (
        calibrate_logs,
        calibrated_rig,
        check_window,
        format_calibration,
        write_rig,
    )
    from relnav.logio import STREAM_COLUMNS, read_log
    from relnav.safeio import log_inputs, refuse_inputs

    window = check_window(args.window)
    _refuse_repeats(args.log)
    for log in args.log:
        refuse_inputs(args.out, log_inputs(log, STREAM_COLUMNS))
    logs = [read_log(path) for path in args.log]
    calibration = calibrate_logs(
        logs,
        window=window,
        fit_target_height=args.target_height,
        fit_flow_scale=args.flow_scale,
        fit_responder_positions=args.responders,
    )
    print(format_calibration(calibration))
    rig = calibration.rig_keys() if args.keys_only else calibrated_rig(logs[0], calibration)
    if args.error_model:
        from relnav.errormodel import fit_error_model, format_error_model

        model = fit_error_model(logs, [window] * len(logs))
        print(format_error_model(model))
        rig["noise"] = {**rig.get("noise", {}), **model.noise_keys()}
    inputs = [path for log in args.log for path in log_inputs(log, STREAM_COLUMNS)]
    write_rig(args.out, rig, inputs)
    print(f"wrote {args.out}")
    return 0


def _refuse_repeats(logs: list[Path]) -> None:
    """Refuse a log given twice (under any spelling, through any link):
    pooled with itself it counts every measurement twice, and the fit claims
    an uncertainty smaller than its data support."""
    from relnav.errors import RelnavError

    seen: dict[Path, Path] = {}
    for log in logs:
        key = log.resolve()
        if key in seen:
            same = "" if str(seen[key]) == str(log) else f" (as {seen[key]})"
            raise RelnavError(
                f"given twice{same}: a log pooled with itself counts every measurement "
                "twice; give each log once",
                log,
            )
        seen[key] = log
