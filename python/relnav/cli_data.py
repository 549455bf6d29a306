"""Command-line commands for recorded data: ``import``, ``calibrate``,
``reproduce``, and the ``--smooth`` option of ``run`` (docs/cli.md).

:func:`register` adds them to the ``relnav`` parser built in
:mod:`relnav.cli`; errors are :class:`~relnav.errors.RelnavError` and are
reported there as one line with exit status 2.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, Callable

import numpy as np

from relnav import config as _config
from relnav.errors import RelnavError
from relnav.safeio import write_text

__all__ = ["register"]


def register(commands: Any) -> None:
    """Add ``import``, ``calibrate`` and ``reproduce`` to the sub-command
    set ``commands``, and ``--smooth`` to its ``run`` command."""
    from relnav.importers import IMPORTERS

    importer = commands.add_parser(
        "import",
        help="convert another tool's recording into a relnav log",
        description="Convert a recording into a relnav log folder. "
        "icra2018: a flight of the ICRA 2018 dataset (28- or 38-column CSV); the rig "
        "comes from the dataset's MANIFEST.yaml, the engine settings from relnav's "
        "packaged configuration for these logs; the onboard estimate is written as "
        "LOG/onboard.csv. rosbag: a ROS 1 bag or a ROS 2 bag (sqlite3 or MCAP) with a "
        "topic map (--topics, docs/rosbag.md). crazyflie: a Crazyflie uSD-card event log "
        "(version 2); the anchors come from --manifest (the log found by its file name) "
        "or --anchors.",
    )
    importer.add_argument("format", choices=sorted(IMPORTERS), help="recording format")
    importer.add_argument(
        "source",
        metavar="SOURCE",
        type=Path,
        help="the recording (icra2018: a CSV file; rosbag: a .bag file or a ROS 2 bag folder; "
        "crazyflie: a uSD-card log file)",
    )
    importer.add_argument(
        "--out", metavar="LOG", type=Path, required=True, help="log folder to write"
    )
    importer.add_argument(
        "--manifest",
        metavar="FILE",
        type=Path,
        help="the dataset's MANIFEST.yaml (icra2018 default: the one beside CSV)",
    )
    importer.add_argument(
        "--anchors",
        metavar="FILE",
        type=Path,
        help="crazyflie: a YAML file with anchors_w (and optionally tag_b), instead of --manifest",
    )
    importer.add_argument(
        "--topics",
        metavar="MAP.yaml",
        type=Path,
        help="rosbag: the topic map, which topic feeds which stream (docs/rosbag.md)",
    )
    importer.set_defaults(handler=_cmd_import)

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
    calibrate.set_defaults(handler=_cmd_calibrate)

    reproduce = commands.add_parser(
        "reproduce",
        help="every table of the paper: the simulated scenarios, and recorded logs with --data",
        description="Without --data: fly every simulated scenario of the paper closed-loop "
        "over several seeds, run, score, and write the paper's three tables next to ours "
        "(scenarios.md). With --data DIR: also, for every log in DIR/MANIFEST.yaml, import, "
        "calibrate on the other logs, run the filter and the smoother, evaluate them and "
        "the onboard estimate over the manifest's window (report.md). results.json holds "
        "both; figures go under DIR/figures.",
    )
    reproduce.add_argument(
        "--data",
        metavar="DIR",
        type=Path,
        help="folder with MANIFEST.yaml and recorded logs (e.g. ../shared/data/icra2018)",
    )
    reproduce.add_argument(
        "--seeds", metavar="N", type=int, default=5, help="seeds per simulated scenario (default 5)"
    )
    reproduce.add_argument(
        "--no-scenarios", action="store_true", help="skip the simulated scenarios"
    )
    reproduce.add_argument("--out", metavar="DIR", type=Path, required=True, help="output folder")
    reproduce.add_argument(
        "--config",
        metavar="FILE",
        type=Path,
        help="engine settings instead of relnav's packaged icra2018.yaml",
    )
    reproduce.add_argument(
        "--no-calibration", action="store_true", help="run without the leave-one-out calibration"
    )
    reproduce.add_argument("--no-figures", action="store_true", help="skip the figures")
    reproduce.add_argument(
        "--starts",
        metavar="S",
        type=float,
        nargs="+",
        help="also run every log (and every scenario's first seed) cut to begin S seconds "
        "in, for each S, and report the rows that are confidently wrong (more than 0.3 m "
        "off and outside the estimate's own 99.9%% ellipsoid) from 20 s after the first "
        "estimate, and those whose error exceeds the protection level (e.g. --starts 0 10 "
        "20 30 40 60)",
    )
    reproduce.set_defaults(handler=_cmd_reproduce)

    run = commands.choices.get("run")
    if run is not None:
        run.add_argument(
            "--smooth",
            action="store_true",
            help="write the RTS-smoothed estimate (offline)",
        )
        run.set_defaults(handler=_smoothable(run.get_default("handler")))


def _cmd_import(args: argparse.Namespace) -> int:
    from relnav.importers import IMPORTERS

    if args.format == "crazyflie":
        return _cmd_import_crazyflie(args)
    if args.anchors is not None:
        raise RelnavError(f"--anchors is for crazyflie logs, not {args.format}")
    if args.format == "rosbag":
        return _import_rosbag(args)
    folder, log, entry = IMPORTERS[args.format].import_log(args.source, args.out, args.manifest)
    rows = ", ".join(f"{name} {len(values)}" for name, values in log.streams.items())
    where = f"manifest entry {entry.name}" if entry is not None else "not in the manifest"
    print(f"{args.source}: {where}; attitude convention {log.convention}")
    print(f"wrote {folder}: {rows}, truth {len(log.truth)}, onboard {len(log.onboard)}")
    return 0


def _import_rosbag(args: argparse.Namespace) -> int:
    from relnav.importers import rosbag

    if args.topics is None:
        raise RelnavError("import rosbag needs --topics MAP.yaml (docs/rosbag.md)")
    folder, log = rosbag.import_log(args.source, args.out, args.topics)
    rows = ", ".join(f"{name} {len(values)}" for name, values in log.streams.items())
    truth = f", truth {len(log.truth)}" if log.truth is not None else ""
    print(f"wrote {folder}: {rows}{truth}")
    return 0


def _cmd_import_crazyflie(args: argparse.Namespace) -> int:
    from relnav.importers import crazyflie

    folder, streams, truth, entry = crazyflie.import_log(
        args.source, args.out, manifest=args.manifest, anchors=args.anchors
    )
    rows = ", ".join(f"{name} {len(values)}" for name, values in streams.items())
    where = f"manifest entry {entry['name']}" if entry is not None else "anchors file"
    print(f"{args.source}: {where}")
    print(f"wrote {folder}: {rows}, truth {0 if truth is None else len(truth)}")
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from relnav.calibrate import (
        calibrate_log,
        calibrated_rig,
        check_one_rig,
        fit_responders,
        format_calibration,
        merge_calibrations,
        write_rig,
    )
    from relnav.logio import STREAM_COLUMNS, read_log
    from relnav.safeio import log_inputs, refuse_inputs

    for log in args.log:
        refuse_inputs(args.out, log_inputs(log, STREAM_COLUMNS))
    logs = [read_log(path) for path in args.log]
    check_one_rig(logs)
    window = None if args.window is None else tuple(args.window)
    per_log = [
        calibrate_log(
            log,
            window=window,
            fit_target_height=args.target_height,
            fit_flow_scale=args.flow_scale,
        )
        for log in logs
    ]
    calibration = per_log[0] if len(per_log) == 1 else merge_calibrations(per_log)
    if args.responders:
        joint = fit_responders(logs, [window] * len(logs))
        joint.target_height, joint.flow_scale = calibration.target_height, calibration.flow_scale
        joint.notes += calibration.notes[1:] if len(per_log) == 1 else calibration.notes
        calibration = joint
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


def _cmd_reproduce(args: argparse.Namespace) -> int:
    import json

    from relnav.reproduce import ESTIMATORS, reproduce

    if args.data is None and args.no_scenarios:
        raise RelnavError("nothing to reproduce: give --data DIR, or drop --no-scenarios")
    if args.data is not None and not (args.data / "MANIFEST.yaml").is_file():
        raise RelnavError("no MANIFEST.yaml in the data folder", args.data)
    if args.seeds < 1:
        raise RelnavError(f"--seeds must be at least 1, got {args.seeds}")
    document: dict = {"logs": {}, "scenarios": {}}
    if not args.no_scenarios:
        from relnav.reproduce_sim import reproduce_scenarios

        document["scenarios"] = reproduce_scenarios(
            args.out,
            seeds=tuple(range(1, args.seeds + 1)),
            figures=not args.no_figures,
            starts=args.starts,
        )
        print(f"{'scenario':<20}  {'rmse_3d':>8}  {'nees':>6}  {'error > PL':>10}")
        for name, result in document["scenarios"].items():
            print(
                f"{name:<20}  {result['rmse_3d']:8.3f}  {result.get('nees_mean', float('nan')):6.2f}"
                f"  {_pl_share(result):>10}"
            )
    util = False
    if args.data is not None:
        from relnav.reproduce_util import is_util_manifest

        util = is_util_manifest(args.data / "MANIFEST.yaml")
    if util:
        from relnav.reproduce_util import reproduce_util

        util_document = reproduce_util(
            args.data, args.out, settings_path=args.config, figures=not args.no_figures
        )
        document["logs"] = util_document["logs"]
        document["baseline"] = util_document["baseline"]
        print(
            f"{'log':<18}  {'ESKF':>6}  {'filter':>7}  {'smoother':>8}   ratios (filter, smoother)"
        )
        for name, evals in document["logs"].items():
            base = document["baseline"].get(name, {}).get("rmse_3d")
            f, s = evals["filter"]["rmse_3d"], evals["smoother"]["rmse_3d"]
            ratios = f"{f / base:.2f}, {s / base:.2f}" if base else "-"
            shown = f"{base:6.3f}" if base else f"{'-':>6}"
            print(f"{name:<18}  {shown}  {f:7.3f}  {s:8.3f}   {ratios}")
    elif args.data is not None:
        logs = reproduce(
            args.data,
            args.out,
            settings_path=args.config,
            calibrate=not args.no_calibration,
            figures=not args.no_figures,
            starts=args.starts,
        )
        document["logs"] = logs["logs"]
        if "start_anywhere" in logs:
            document["start_anywhere"] = logs["start_anywhere"]
        print(
            f"{'log':<18}"
            + "".join(f"  {key:>9}" for key in ESTIMATORS)
            + "   ratios (filter, smoother)   NEES (filter, smoother)"
        )
        for name, evals in document["logs"].items():
            values = [evals[key]["rmse_3d"] for key in ESTIMATORS]
            nees = [evals[key].get("nees_mean") for key in ("filter", "smoother")]
            print(
                f"{name:<18}"
                + "".join(f"  {v:9.3f}" for v in values)
                + f"   {values[1] / values[0]:.2f}, {values[2] / values[0]:.2f}"
                + "".ljust(17)
                + ", ".join("-" if v is None else f"{v:.2f}" for v in nees)
            )
    if args.starts:
        from relnav.integrity import format_start_anywhere

        anywhere = dict(document.get("start_anywhere", {}))
        anywhere.update(
            {
                name: result["start_anywhere"]
                for name, result in document["scenarios"].items()
                if "start_anywhere" in result
            }
        )
        print("started anywhere (confidently wrong: > 0.3 m off and outside the 99.9% ellipsoid)")
        print(format_start_anywhere(anywhere))
    write_text(args.out / "results.json", json.dumps(document, indent=2, allow_nan=False) + "\n")
    reports = [name for name in ("scenarios.md", "report.md") if (args.out / name).is_file()]
    print(
        f"wrote {args.out / 'results.json'}; reports: {', '.join(str(args.out / r) for r in reports)}"
    )
    return 0


def _pl_share(result: dict) -> str:
    """The share of a scenario's rows (all seeds) whose error exceeds the PL."""
    counts = [
        (run["integrity"]["pl_exceeded"], run["integrity"]["n"])
        for run in result.get("runs", [])
        if (run.get("integrity") or {}).get("pl_exceeded") is not None
    ]
    if not counts:
        return "–"
    exceeded, n = (sum(values) for values in zip(*counts))
    return f"{100.0 * exceeded / max(n, 1):.2f}%"


def _smoothable(
    run_handler: Callable[[argparse.Namespace], int],
) -> Callable[[argparse.Namespace], int]:
    """``relnav run``'s handler, or the smoothed run when ``--smooth`` is given."""

    def handler(args: argparse.Namespace) -> int:
        if not getattr(args, "smooth", False):
            return run_handler(args)
        return _cmd_run_smoothed(args)

    return handler


def _cmd_run_smoothed(args: argparse.Namespace) -> int:
    from relnav import cli
    from relnav.logio import STREAM_COLUMNS, check_log_folder, read_log, write_estimate
    from relnav.safeio import input_exists, log_inputs, refuse_inputs

    check_log_folder(args.log)
    inputs = log_inputs(args.log, STREAM_COLUMNS) + ([args.config] if args.config else [])
    refuse_inputs(args.out, inputs)
    # The configuration is checked before the log is read.
    engine_config = _config.engine_config(
        args.log / "rig.yaml", args.config, has_imu=input_exists(args.log / "imu.csv")
    )
    log = read_log(args.log)
    print(cli._describe_log(log))
    core = cli._core()
    _, smoothed, counters = core.run_batch_smoothed(_config.to_json(engine_config), log.streams)
    write_estimate(args.out, np.asarray(smoothed), list(core.ESTIMATE_COLUMNS), inputs=inputs)
    print(cli._format_counters(counters))
    print(cli._format_learned(counters["learned"]))
    print(f"wrote {args.out} ({len(smoothed)} rows, RTS-smoothed)")
    return 0
