"""``relnav run LOG --out EST.csv``: a log through the engine into an estimate file.

The default run streams the log in bounded memory
(:func:`relnav.streaming.stream_run`); ``--smooth`` reads it whole and
writes the RTS-smoothed estimate (:mod:`relnav.replay`).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from relnav.errors import RelnavError
from relnav.safeio import FILE, INTO

__all__ = ["OUTPUTS", "register", "run"]


OUTPUTS = {"out": FILE, "json": FILE, "plot": INTO}
"""The arguments that are outputs, and their kind (:func:`relnav.safeio.guard_command`)."""


def register(commands: Any) -> argparse.ArgumentParser:
    """Add ``run`` to the sub-command set ``commands``."""
    parser = commands.add_parser(
        "run",
        help="run the estimator on a log, write the estimate",
        description="Read a log folder, run the estimator over it and write the "
        "estimate (truth.csv's columns, then the covariance) to a CSV file. "
        "Prints how many measurements of each sensor were fused, gated "
        "(rejected as outliers), late or invalid.",
    )
    parser.add_argument("log", metavar="LOG", type=Path, help="log folder (rig.yaml, uwb.csv, ...)")
    parser.add_argument(
        "--out", metavar="EST.csv", type=Path, required=True, help="estimate file to write"
    )
    parser.add_argument(
        "--config",
        metavar="FILE",
        type=Path,
        help="YAML of engine settings merged over the log's rig.yaml",
    )
    parser.add_argument(
        "--json",
        metavar="FILE",
        type=Path,
        help="also write the counters, row counts and warnings as JSON",
    )
    parser.add_argument(
        "--plot",
        metavar="DIR",
        type=Path,
        help="also draw the estimate (against the log's truth.csv when it has one) into DIR",
    )
    parser.add_argument(
        "--smooth",
        action="store_true",
        help="write the RTS-smoothed estimate (offline)",
    )
    parser.add_argument(
        "--stream",
        action="store_true",
        help="kept for scripts that pass it: every run reads the log in blocks in bounded memory",
    )
    return parser


def run(args: argparse.Namespace) -> int:
    if args.smooth and args.stream:
        raise RelnavError("run: --stream and --smooth cannot be combined")
    if args.smooth:
        return _run_smoothed(args)
    from relnav.report import print_run_summary, write_json
    from relnav.streaming import stream_run

    if args.json is not None:
        from relnav.safeio import refuse_inputs

        refuse_inputs(
            args.json,
            [args.log / "rig.yaml", args.log / "uwb.csv", args.log / "tdoa.csv"],
            "--json",
        )
    result = stream_run(args.log, args.out, args.config)
    print_run_summary(args.log, args.out, result)
    if args.json is not None:
        write_json(args.json, dict(result), inputs=result["inputs"])
        print(f"wrote {args.json}")
    if args.plot is not None:
        from relnav.logio import read_estimate, read_truth
        from relnav.plots import plot_flight

        est, columns = read_estimate(args.out)
        truth_path = Path(args.log) / "truth.csv"
        truth = read_truth(truth_path) if truth_path.exists() else None
        figures = plot_flight(est, columns, truth, args.plot)
        print(f"figures:  {', '.join(str(path) for path in figures)}")
    return 0


def _run_smoothed(args: argparse.Namespace) -> int:
    from relnav.replay import load_run, run_smoothed
    from relnav.report import describe_log, format_counters, format_learned

    loaded = load_run(args.log, args.out, args.config)
    print(describe_log(loaded.log))
    result = run_smoothed(loaded, args.out)
    print(format_counters(result["counters"]))
    print(format_learned(result["counters"]["learned"]))
    print(f"wrote {args.out} ({result['rows']} rows, RTS-smoothed)")
    return 0
