"""``relnav eval EST.csv --truth LOG``: an estimate against a log's motion
capture, the paper's accuracy table and the NEES consistency test
(:func:`relnav.evaluate.evaluate`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from relnav.safeio import FILE, INTO

__all__ = ["OUTPUTS", "register", "run"]


OUTPUTS = {"json": FILE, "stanford": FILE, "plot": INTO}
"""The arguments that are outputs, and their kind (:func:`relnav.safeio.guard_command`)."""


def register(commands: Any) -> argparse.ArgumentParser:
    """Add ``eval`` to the sub-command set ``commands``."""
    parser = commands.add_parser(
        "eval",
        help="compare an estimate with a log's motion capture",
        description="Print the paper's accuracy table (RMSE and SD per axis of "
        "truth - estimate, 3D RMSE) and the NEES consistency test of an "
        "estimate file against a log's truth.csv.",
    )
    parser.add_argument("estimate", metavar="EST.csv", type=Path, help="estimate file")
    parser.add_argument(
        "--truth",
        metavar="LOG",
        type=Path,
        required=True,
        help="log folder holding truth.csv (or a truth CSV file)",
    )
    parser.add_argument(
        "--stanford",
        metavar="FILE.png",
        type=Path,
        help="draw the Stanford plot (position error against protection level, "
        "horizontal and vertical) of the evaluated rows",
    )
    parser.add_argument(
        "--window",
        metavar=("A", "B"),
        type=float,
        nargs=2,
        help="evaluate truth rows from A to B seconds after the first truth row "
        "(default: the whole overlap with the estimate)",
    )
    parser.add_argument("--json", metavar="FILE", type=Path, help="also write the result as JSON")
    parser.add_argument(
        "--plot", metavar="DIR", type=Path, help="also draw the estimate against the truth into DIR"
    )
    return parser


def run(args: argparse.Namespace) -> int:
    from relnav.evaluate import evaluate, format_table
    from relnav.logio import read_estimate, read_truth
    from relnav.report import warn, write_json

    truth_path = args.truth / "truth.csv" if args.truth.is_dir() else args.truth
    if args.json is not None:
        from relnav.safeio import refuse_inputs

        refuse_inputs(args.json, [args.estimate, truth_path], "--json")
    est, columns = read_estimate(args.estimate)
    truth = read_truth(args.truth)
    result = evaluate(est, columns, truth, args.window)
    print(format_table(result))
    for message in result.get("warnings", []):
        warn(message)
    if args.stanford is not None:
        from relnav.integrity import stanford_plot

        stanford_plot(est, columns, truth, args.window, args.stanford, args.estimate.name)
        print(f"wrote {args.stanford}")
    if args.json is not None:
        write_json(args.json, result, inputs=[args.estimate, truth_path])
        print(f"wrote {args.json}")
    if args.plot is not None:
        from relnav.plots import plot_flight

        figures = plot_flight(est, columns, truth, args.plot)
        print(f"figures:  {', '.join(str(path) for path in figures)}")
    return 0
