"""``relnav faults --out DIR``: the robustness study, every fault scenario of
the engine over several seeds against the clean flight (:mod:`relnav.faults`,
docs/robustness.md)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from relnav.errors import RelnavError
from relnav.safeio import FOLDER

__all__ = ["OUTPUTS", "register", "run"]


OUTPUTS = {"out": FOLDER}
"""The arguments that are outputs, and their kind (:func:`relnav.safeio.guard_command`)."""


def register(commands: Any) -> argparse.ArgumentParser:
    """Add ``faults`` to the sub-command set ``commands``."""
    from relnav.faults import DEFAULT_SEEDS, MAX_SEEDS

    faults = commands.add_parser(
        "faults",
        help="run the fault scenarios (NLOS, biases, outages, late data) and tabulate them",
        description="Simulate every fault scenario of the robustness study (NLOS ranges, "
        "a blocked responder, per-pair range biases, outages of UWB, flow and the "
        "rangefinder, late events) over N seeds, run the estimator on each, and compare "
        "with the clean flight of the same seed. Prints the table and writes "
        "DIR/faults.md, DIR/faults.json and DIR/figures/<scenario>.png.",
    )
    faults.add_argument("--out", metavar="DIR", type=Path, required=True, help="output folder")
    faults.add_argument(
        "--seeds",
        metavar="N",
        type=int,
        default=DEFAULT_SEEDS,
        help=f"fly seeds 0..N-1, N at most {MAX_SEEDS} (default {DEFAULT_SEEDS})",
    )
    return faults


def run(args: argparse.Namespace) -> int:
    from relnav.faults import MAX_SEEDS, format_table, run_study

    if not 1 <= args.seeds <= MAX_SEEDS:
        raise RelnavError(f"faults: --seeds must be in [1, {MAX_SEEDS}], got {args.seeds}")
    seeds = list(range(args.seeds))
    results, figures = run_study(seeds, args.out)
    print(format_table(results, seeds))
    print()
    print(f"wrote {args.out / 'faults.md'}, {args.out / 'faults.json'}")
    print(f"figures: {', '.join(str(path) for path in figures)}")
    return 0
