"""``relnav demo``: simulate a flight, run, evaluate and plot it, in one go.

The flight is :func:`relnav.scenarios.demo_flight`; the rest is what
``relnav run`` and ``relnav eval`` do, and the command prints how to do it
again by hand.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from relnav.errors import RelnavError
from relnav.safeio import INTO

__all__ = ["DEFAULT_DEMO_DIR", "OUTPUTS", "register", "run"]


OUTPUTS = {"out": INTO}
"""The arguments that are outputs, and their kind (:func:`relnav.safeio.guard_command`)."""

DEFAULT_DEMO_DIR = "out/demo"


def register(commands: Any) -> argparse.ArgumentParser:
    """Add ``demo`` to the sub-command set ``commands``."""
    parser = commands.add_parser(
        "demo",
        help="simulate a flight, run, evaluate and plot it",
        description="Simulate a flight with the paper's rig and rates, write it as a log, "
        "run the estimator, print the accuracy table and draw the figures.",
    )
    parser.add_argument(
        "--out",
        metavar="DIR",
        type=Path,
        default=Path(DEFAULT_DEMO_DIR),
        help=f"folder for the log, estimate, results and figures (default: {DEFAULT_DEMO_DIR})",
    )
    return parser


def run(args: argparse.Namespace) -> int:
    from relnav.evaluate import evaluate, format_table
    from relnav.plots import plot_flight
    from relnav.progress import busy
    from relnav.replay import run_log
    from relnav.report import describe_log, format_counters, write_json
    from relnav.scenarios import DEMO_SCENARIO, DEMO_SEED, SETTLE_S, demo_flight

    out: Path = args.out
    log_dir, estimate_path, json_path = out / "log", out / "estimate.csv", out / "eval.json"

    print(
        f"[1/4] simulating {DEMO_SCENARIO} (the paper's Fig. 5 / Table I flight), "
        f"closed loop on relnav's own estimate (seed {DEMO_SEED})"
    )
    with busy("simulating"):
        flight = demo_flight()
        print(f"setpoints: {flight.setpoints}")
    from relnav.logio import read_log, write_estimate, write_log

    write_log(log_dir, flight.rig, flight.streams, flight.truth)
    log = read_log(log_dir)
    print(describe_log(log))

    print("[2/4] running the estimator")
    est, columns, counters = run_log(log, None)
    write_estimate(estimate_path, est, columns)
    print(format_counters(counters))

    print("[3/4] evaluating against the simulated truth")
    if log.truth is None:
        raise RelnavError("the simulated log has no truth.csv", log_dir)
    # Scored after the estimator's convergence, as `relnav reproduce` scores.
    window = [SETTLE_S, float(log.truth[-1, 0] - log.truth[0, 0])]
    result = evaluate(est, columns, log.truth, window)
    print(format_table(result))
    write_json(json_path, result)

    print("[4/4] drawing figures")
    figures = plot_flight(est, columns, log.truth, out / "figures")

    print(f"log:      {log_dir}")
    print(f"estimate: {estimate_path}")
    print(f"results:  {json_path}")
    print(f"figures:  {', '.join(str(path) for path in figures)}")
    print(
        f"again by hand: relnav run {log_dir} --out {estimate_path} && "
        f"relnav eval {estimate_path} --truth {log_dir} --window {window[0]:g} {window[1]:g}"
    )
    return 0
