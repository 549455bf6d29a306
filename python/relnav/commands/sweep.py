"""``relnav sweep SPEC --out DIR``: a Monte Carlo rig study on Dask
(:mod:`relnav.sweep`, which documents the spec)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

from relnav.errors import RelnavError
from relnav.safeio import FOLDER

__all__ = ["OUTPUTS", "register", "run"]


OUTPUTS = {"out": FOLDER}
"""The arguments that are outputs, and their kind (:func:`relnav.safeio.guard_command`)."""

MAX_WORKERS = 1024
"""Most local worker processes."""


def register(commands: Any) -> argparse.ArgumentParser:
    """Add ``sweep`` to the sub-command set ``commands``."""
    parser = commands.add_parser(
        "sweep",
        help="Monte Carlo rig study on Dask: accuracy against rig parameters",
        description="Run the simulate + estimate + score runs of a YAML spec (parameters to "
        "vary, seeds) on Dask: a local cluster by default, an existing scheduler with "
        "--scheduler. Writes results.csv, summary.csv and a figure per parameter.",
    )
    parser.add_argument("spec", metavar="SPEC", type=Path, help="YAML spec")
    parser.add_argument("--out", metavar="DIR", type=Path, required=True, help="output folder")
    parser.add_argument(
        "--scheduler", metavar="ADDRESS", help="address of a running Dask scheduler"
    )
    parser.add_argument(
        "--workers", type=int, help="local cluster worker processes (default: one per core)"
    )
    parser.add_argument(
        "--format", dest="fmt", choices=("csv", "parquet"), default="csv", help="results table"
    )
    parser.add_argument("--no-figures", action="store_true", help="skip the figures")
    return parser


def run(args: argparse.Namespace) -> int:
    from relnav.sweep import load_spec, points_of, run_sweep

    if args.workers is not None and not 1 <= args.workers <= MAX_WORKERS:
        raise RelnavError(f"sweep: --workers must be in [1, {MAX_WORKERS}], got {args.workers}")
    spec = load_spec(args.spec)
    n_runs = len(points_of(spec)) * len(spec.seeds)
    where = args.scheduler or f"a local cluster of {args.workers or os.cpu_count()} workers"
    print(f"sweep {args.spec}: {n_runs} runs of {spec.duration:g} s on {where}")
    frame = run_sweep(
        spec,
        args.out,
        scheduler=args.scheduler,
        workers=args.workers,
        fmt=args.fmt,
        figures=not args.no_figures,
    )
    errors = frame["error"].fillna("").astype(str)
    failed = int((errors != "").sum())
    wall = frame.attrs["wall_seconds"]
    print(
        f"{n_runs} runs in {wall:.1f} s ({n_runs / wall:.1f} runs/s); "
        f"{failed} failed; mean 3D RMSE {frame['rmse_3d'].mean():.4f} m"
    )
    print(f"wrote {Path(args.out) / ('results.' + args.fmt)}, summary.csv, figures/")
    if failed:
        first = int(errors.ne("").to_numpy().argmax())
        row = frame.iloc[first]
        what = f"run {row['run']} (seed {row['seed']}): {errors.iloc[first]}"
        if failed == n_runs:
            raise RelnavError(f"sweep {args.spec}: every run failed; {what}")
        from relnav.report import warn

        warn(f"{failed} of {n_runs} runs failed (their row's error column); {what}")
    return 0
