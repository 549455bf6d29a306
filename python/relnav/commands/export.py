"""``relnav export FILE OUT --format tum``: an estimate or a truth as a
trajectory file for other tools, evo among them (:mod:`relnav.export`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from relnav.safeio import FILE

__all__ = ["OUTPUTS", "register", "run"]


OUTPUTS = {"out": (FILE, "OUT")}
"""The arguments that are outputs, and their kind (:func:`relnav.safeio.guard_command`)."""


def register(commands: Any) -> argparse.ArgumentParser:
    """Add ``export`` to the sub-command set ``commands``."""
    from relnav.export import FORMATS

    parser = commands.add_parser(
        "export",
        help="write an estimate or a truth as a TUM trajectory (for evo)",
        description="Write an estimate file or a log's truth (a log folder, or a truth CSV) "
        "as a TUM trajectory: 'timestamp tx ty tz qx qy qz qw' per line, p_tb_w and q_wb, "
        "for evo_ape / evo_traj tum. With --at, the estimate is interpolated to the truth's "
        "timestamps, as relnav eval compares them.",
    )
    parser.add_argument(
        "source", metavar="FILE", type=Path, help="estimate CSV, truth CSV or log folder"
    )
    parser.add_argument("out", metavar="OUT", type=Path, help="trajectory file to write")
    parser.add_argument("--format", choices=FORMATS, required=True, help="trajectory format (tum)")
    parser.add_argument(
        "--at",
        metavar="TRUTH",
        type=Path,
        help="write the estimate at this truth's timestamps (log folder or truth CSV)",
    )
    return parser


def run(args: argparse.Namespace) -> int:
    from relnav.export import export

    poses = export(args.source, args.out, args.format, args.at)
    print(f"wrote {args.out} ({poses} poses, TUM: t px py pz qx qy qz qw)")
    return 0
