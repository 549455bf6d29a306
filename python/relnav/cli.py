"""The ``relnav`` command line (docs/cli.md; the contract is in DESIGN.md).

Commands here: ``run`` (a log through the engine into an estimate file),
``eval`` (an estimate against a log's motion capture, the paper's table)
and ``demo`` (simulate, run, evaluate and plot a flight in one go).

Bad input never shows a traceback: every :class:`~relnav.errors.RelnavError`
(and every ``ValueError`` the engine raises on a bad configuration or
array) is printed as one line ``relnav: <message>`` on stderr and the exit
status is 2. Results go to stdout.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any, NoReturn

import numpy as np

from relnav import config as _config
from relnav.errors import RelnavError
from relnav.evaluate import evaluate, format_table

if TYPE_CHECKING:
    from relnav.logio import Log

# relnav.logio (and pandas with it, tens of MB) is imported by the commands
# that read or write logs, not by the program itself: `relnav run --stream`
# runs in bounded memory without it.

__all__ = ["main"]

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130

DEFAULT_DEMO_DIR = "out/demo"

DEMO_SEED = 1


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line like every other error."""

    def error(self, message: str) -> NoReturn:
        command = self.prog.removeprefix("relnav").strip()
        where = f"{command}: " if command else ""
        self.exit(
            EXIT_BAD_INPUT,
            f"relnav: {where}{message} (see `{self.prog} --help`)\n",
        )


def _build_parser() -> _Parser:
    from relnav import __version__

    parser = _Parser(
        prog="relnav",
        description="Target-relative localization of a drone from UWB ranging, "
        "IMU, optical flow and altimeters (Nguyen et al., ICRA 2018).",
        epilog="Formats: docs/log-format.md. Commands: docs/cli.md.",
    )
    parser.add_argument("--version", action="version", version=f"relnav {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    run = commands.add_parser(
        "run",
        help="run the estimator on a log, write the estimate",
        description="Read a log folder, run the estimator over it and write the "
        "estimate (truth.csv's columns, then the covariance) to a CSV file. "
        "Prints how many measurements of each sensor were fused, gated "
        "(rejected as outliers), late or invalid.",
    )
    run.add_argument("log", metavar="LOG", type=Path, help="log folder (rig.yaml, uwb.csv, ...)")
    run.add_argument(
        "--out", metavar="EST.csv", type=Path, required=True, help="estimate file to write"
    )
    run.add_argument(
        "--config",
        metavar="FILE",
        type=Path,
        help="YAML of engine settings merged over the log's rig.yaml",
    )
    run.set_defaults(handler=_cmd_run)

    evaluate_parser = commands.add_parser(
        "eval",
        help="compare an estimate with a log's motion capture",
        description="Print the paper's accuracy table (RMSE and SD per axis of "
        "truth - estimate, 3D RMSE) and the NEES consistency test of an "
        "estimate file against a log's truth.csv.",
    )
    evaluate_parser.add_argument("estimate", metavar="EST.csv", type=Path, help="estimate file")
    evaluate_parser.add_argument(
        "--truth",
        metavar="LOG",
        type=Path,
        required=True,
        help="log folder holding truth.csv (or a truth CSV file)",
    )
    evaluate_parser.add_argument(
        "--stanford",
        metavar="FILE.png",
        type=Path,
        help="draw the Stanford plot (position error against protection level, "
        "horizontal and vertical) of the evaluated rows",
    )
    evaluate_parser.add_argument(
        "--window",
        metavar=("A", "B"),
        type=float,
        nargs=2,
        help="evaluate truth rows from A to B seconds after the first truth row "
        "(default: the whole overlap with the estimate)",
    )
    evaluate_parser.add_argument(
        "--json", metavar="FILE", type=Path, help="also write the result as JSON"
    )
    evaluate_parser.set_defaults(handler=_cmd_eval)

    demo = commands.add_parser(
        "demo",
        help="simulate a flight, run, evaluate and plot it",
        description="Simulate a flight with the paper's rig and rates, write it as a log, "
        "run the estimator, print the accuracy table and draw the figures.",
    )
    demo.add_argument(
        "--out",
        metavar="DIR",
        type=Path,
        default=Path(DEFAULT_DEMO_DIR),
        help=f"folder for the log, estimate, results and figures (default: {DEFAULT_DEMO_DIR})",
    )
    demo.set_defaults(handler=_cmd_demo)

    from relnav import cli_data  # import, calibrate, reproduce; run --smooth

    cli_data.register(commands)

    from relnav import cli_sim  # simulate (issue 3)

    cli_sim.register(commands)

    from relnav import cli_flow  # flow (issue 5)

    cli_flow.register(commands)

    from relnav import faults  # faults: the robustness study (issue 6)

    faults.register(commands)

    from relnav import sweep  # sweep: Monte Carlo on Dask (issue 7)

    sweep.register(commands)

    from relnav import streaming  # run --stream: bounded memory (issue 7)

    streaming.register(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (0 ok, 2 bad input)."""
    args = _build_parser().parse_args(argv)
    try:
        return args.handler(args)
    except (RelnavError, ValueError) as exc:
        return _report(str(exc))
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        return _report(f"{where}{exc.strerror or exc}")
    except KeyboardInterrupt:
        print("relnav: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def _report(message: str) -> int:
    print(f"relnav: {' '.join(message.split()) or 'failed'}", file=sys.stderr)
    return EXIT_BAD_INPUT


# --------------------------------------------------------------------------
# Commands
# --------------------------------------------------------------------------


def _cmd_run(args: argparse.Namespace) -> int:
    from relnav.logio import read_log, write_estimate

    log = read_log(args.log)
    print(_describe_log(log))
    est, columns, counters = _run_engine(log, args.config)
    if len(est) == 0:
        print(_format_counters(counters))
        uwb = counters.get("uwb", {})
        raise RelnavError(
            "the filter never started: no burst of ranges gave a multilateration start "
            f"({uwb.get('skipped', 0)} ranges waited for it, {uwb.get('invalid', 0)} invalid); "
            "check rig.yaml's antennas and range_offsets against the ranges",
            args.log,
        )
    write_estimate(args.out, est, columns)
    print(_format_counters(counters))
    print(f"wrote {args.out} ({len(est)} rows)")
    return 0


def _cmd_eval(args: argparse.Namespace) -> int:
    from relnav.logio import read_estimate, read_truth

    est, columns = read_estimate(args.estimate)
    truth = read_truth(args.truth)
    result = evaluate(est, columns, truth, args.window)
    print(format_table(result))
    if args.stanford is not None:
        _stanford(est, columns, truth, args.window, args.stanford, args.estimate.name)
    if args.json is not None:
        _write_json(args.json, result)
        print(f"wrote {args.json}")
    return 0


def _stanford(
    est: np.ndarray,
    columns: Sequence[str],
    truth: np.ndarray,
    window: Sequence[float] | None,
    path: Path,
    title: str,
) -> None:
    from relnav.integrity import integrity_rows
    from relnav.plots import plot_stanford

    if "hpl" not in columns or "vpl" not in columns:
        raise RelnavError("the estimate has no hpl, vpl columns: no Stanford plot")
    if window is not None:
        since = truth[:, 0] - truth[0, 0]
        truth = truth[(since >= window[0]) & (since <= window[1])]
    plot_stanford(integrity_rows(est, columns, truth), path, title)
    print(f"wrote {path}")


def _cmd_demo(args: argparse.Namespace) -> int:
    from relnav.cli_sim import DEMO_SCENARIO
    from relnav.plots import plot_flight
    from relnav.scenarios import SETTLE_S

    out: Path = args.out
    log_dir, estimate_path, json_path = out / "log", out / "estimate.csv", out / "eval.json"

    print(
        f"[1/4] simulating {DEMO_SCENARIO} (the paper's Fig. 5 / Table I flight), "
        f"closed loop on relnav's own estimate (seed {DEMO_SEED})"
    )
    rig, streams, truth = _demo_flight()
    from relnav.logio import read_log, write_estimate, write_log

    write_log(log_dir, rig, streams, truth)
    log = read_log(log_dir)
    print(_describe_log(log))

    print("[2/4] running the estimator")
    est, columns, counters = _run_engine(log, None)
    write_estimate(estimate_path, est, columns)
    print(_format_counters(counters))

    print("[3/4] evaluating against the simulated truth")
    if log.truth is None:
        raise RelnavError("the simulated log has no truth.csv", log_dir)
    # Scored after the estimator's convergence, as `relnav reproduce` scores.
    window = [SETTLE_S, float(log.truth[-1, 0] - log.truth[0, 0])]
    result = evaluate(est, columns, log.truth, window)
    print(format_table(result))
    _write_json(json_path, result)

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


# --------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------


def _demo_flight() -> tuple[dict[str, Any], dict[str, np.ndarray], np.ndarray]:
    """DEMO HOOK — the one place the demo meets the simulator.

    Flies ``relnav.cli_sim.DEMO_SCENARIO`` closed loop (the controller fed by
    relnav's own estimate, docs/engine-api.md ``simulate_scenario``) with
    seed ``DEMO_SEED`` through :func:`relnav.scenarios.simulate`, on the
    dataset's setpoint file when found. Change the scenario there, and only
    there.

    Returns:
        (rig for ``rig.yaml``, streams by name, truth rows (n, 11)).
    """
    from relnav.cli_sim import DEMO_SCENARIO
    from relnav.scenarios import simulate

    flight = simulate(DEMO_SCENARIO, DEMO_SEED, closed_loop=True)
    print(f"setpoints: {flight.setpoints}")
    return flight.rig, flight.streams, flight.truth


def _core() -> ModuleType:
    """The native engine, or a RelnavError saying how to build it."""
    import relnav

    try:
        relnav._load_core()
    except ImportError as exc:
        raise RelnavError(str(exc)) from None
    return importlib.import_module("relnav._core")


def _run_engine(log: Log, override: Path | None) -> tuple[np.ndarray, list[str], dict[str, Any]]:
    """Build the log's engine configuration and run the whole log."""
    engine_config = _config.engine_config(
        log.path / "rig.yaml", override, has_imu="imu" in log.streams
    )
    core = _core()
    est, counters = core.run_batch(_config.to_json(engine_config), log.streams)
    return np.asarray(est), list(core.ESTIMATE_COLUMNS), counters


def _describe_log(log: Log) -> str:
    t_first = min(values[0, 0] for values in log.streams.values())
    t_last = max(values[-1, 0] for values in log.streams.values())
    parts = [f"{name} {len(values)}" for name, values in log.streams.items()]
    if log.truth is not None:
        parts.append(f"truth {len(log.truth)}")
    return f"log {log.path}: {t_last - t_first:.1f} s; rows: {', '.join(parts)}"


def _format_counters(counters: Mapping[str, Mapping[str, int]]) -> str:
    """The engine's per-sensor counters as a small table, one sensor a row,
    then a line on what the hypothesis bank and the fault monitor did."""
    integrity = counters.get("integrity")
    counters = {name: row for name, row in counters.items() if name != "integrity"}
    known = ["fused", "gated", "late", "invalid"]
    extra = sorted({key for row in counters.values() for key in row} - set(known))
    keys = known + extra
    width = max([len("sensor"), *(len(name) for name in counters)])
    lines = [f"{'sensor':<{width}}" + "".join(f"  {key:>8}" for key in keys)]
    for name, row in counters.items():
        lines.append(f"{name:<{width}}" + "".join(f"  {row.get(key, 0):>8}" for key in keys))
    if integrity:
        lines.append(
            "integrity: "
            + ", ".join(f"{key.replace('_', ' ')} {value}" for key, value in integrity.items())
        )
    return "\n".join(lines)


def _write_json(path: Path, result: Mapping[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2, allow_nan=False) + "\n", encoding="utf-8")
