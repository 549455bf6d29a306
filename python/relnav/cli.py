"""The ``relnav`` command line (docs/cli.md).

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
import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

import numpy as np

from relnav import config as _config
from relnav.errors import RelnavError
from relnav.evaluate import evaluate, format_table
from relnav.native import core as _core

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
        epilog=_docs_epilog(),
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
    run.add_argument(
        "--json",
        metavar="FILE",
        type=Path,
        help="also write the counters, row counts and warnings as JSON",
    )
    run.add_argument(
        "--plot",
        metavar="DIR",
        type=Path,
        help="also draw the estimate (against the log's truth.csv when it has one) into DIR",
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
    evaluate_parser.add_argument(
        "--plot", metavar="DIR", type=Path, help="also draw the estimate against the truth into DIR"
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

    from relnav import cli_sim  # simulate

    cli_sim.register(commands)

    from relnav import cli_flow  # flow

    cli_flow.register(commands)

    from relnav import faults  # faults: the robustness study

    faults.register(commands)

    from relnav import sweep  # sweep: Monte Carlo on Dask

    sweep.register(commands)

    from relnav import streaming  # run --stream: bounded memory

    streaming.register(commands)

    from relnav import export  # export --format tum: trajectories for evo

    export.register(commands)

    from relnav import live  # live: the engine in real time (the relnav-live crate)

    live.register(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (0 ok, 2 bad input,
    130 interrupted)."""
    try:
        args = _build_parser().parse_args(argv)
        return args.handler(args)
    except (RelnavError, ValueError, OverflowError, MemoryError, RecursionError) as exc:
        return _report(_problem(exc))
    except BrokenPipeError:
        return _broken_pipe()
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        return _report(f"{where}{exc.strerror or exc}")
    except KeyboardInterrupt:
        return _interrupted()
    except BaseException as exc:
        # A Rust panic reaches Python as pyo3's PanicException; one caused by
        # Ctrl-C (the interrupt arriving while the engine called back into
        # Python) is an interrupt, anything else a bug to report.
        if type(exc).__name__ == "PanicException":
            if "KeyboardInterrupt" in str(exc):
                return _interrupted()
            return _report(f"internal error in the engine: {_problem(exc)}")
        raise


MAX_MESSAGE = 400
"""Characters of an error message printed, at most (a hostile file can make
a parser echo megabytes back)."""


def _problem(exc: BaseException) -> str:
    if isinstance(exc, MemoryError):
        return "out of memory reading the input (is it a log?)"
    if isinstance(exc, RecursionError):
        return "input nested too deeply"
    return str(exc)


def _report(message: str) -> int:
    text = " ".join(message.split()) or "failed"
    text = "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in text)
    if len(text) > MAX_MESSAGE:
        text = f"{text[:MAX_MESSAGE]} ... ({len(text)} characters)"
    print(f"relnav: {text}", file=sys.stderr)
    return EXIT_BAD_INPUT


def warn(message: str) -> None:
    """A warning: one line ``relnav: warning: ...`` on stderr."""
    print(f"relnav: warning: {message}", file=sys.stderr, flush=True)


def _interrupted() -> int:
    print("relnav: interrupted", file=sys.stderr)
    return EXIT_INTERRUPTED


def _broken_pipe() -> int:
    # The reader of stdout went away (`relnav ... | head`): stop quietly.
    # Python would report the failed flush of stdout at exit; point stdout at
    # /dev/null so it has nothing left to complain about.
    import os

    if sys.stdout is sys.__stdout__:
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError, AttributeError):
            pass
    return EXIT_BROKEN_PIPE


EXIT_BROKEN_PIPE = 141
"""Exit status when stdout is closed under us, as a shell reports SIGPIPE."""


def _docs_epilog() -> str:
    return "Every command has --help. Bad input: one line FILE:LINE: problem, exit status 2."


# --------------------------------------------------------------------------
# Commands
# --------------------------------------------------------------------------


def _cmd_run(args: argparse.Namespace) -> int:
    from relnav.streaming import stream_run

    if args.json is not None:
        from relnav.safeio import refuse_inputs

        refuse_inputs(
            args.json,
            [args.log / "rig.yaml", args.log / "uwb.csv", args.log / "tdoa.csv"],
            "--json",
        )
    result = stream_run(args.log, args.out, args.config)
    parts = [f"{name} {count}" for name, count in result["streams"].items()]
    print(f"log {args.log}: {result['duration']:.1f} s; rows: {', '.join(parts)}")
    print(_format_counters(result["counters"]))
    print(_format_learned(result["learned"]))
    for message in result["warnings"]:
        warn(message)
    print(f"wrote {args.out} ({result['rows']} rows)")
    if args.json is not None:
        _write_json(args.json, dict(result), inputs=result["inputs"])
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


def _cmd_eval(args: argparse.Namespace) -> int:
    from relnav.logio import read_estimate, read_truth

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
        _stanford(est, columns, truth, args.window, args.stanford, args.estimate.name)
    if args.json is not None:
        _write_json(args.json, result, inputs=[args.estimate, truth_path])
        print(f"wrote {args.json}")
    if args.plot is not None:
        from relnav.plots import plot_flight

        figures = plot_flight(est, columns, truth, args.plot)
        print(f"figures:  {', '.join(str(path) for path in figures)}")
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
    from relnav.progress import busy

    with busy("simulating"):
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
    counters = {name: row for name, row in counters.items() if name not in ("integrity", "learned")}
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


def _format_learned(learned: Mapping[str, Any]) -> str:
    """What the engine learned and used: the per-pair range biases (± σ)
    and how they were handled, the noise σ of each sensor as a factor of the
    configured one, and whether the target's velocity was estimated."""
    mode = learned.get("range_bias", "off")
    how = {
        "calibrated": "not estimated: the rig's range_offsets are used",
        "learned": "estimated online (used)",
        "held": "estimated online, but held at their prior (the MAV never moved "
        "1 m from its start): their uncertainty is in the estimate",
        "off": "not estimated, and no range_offsets given",
    }.get(mode, mode)
    lines = [f"range biases: {how}"]
    pairs = learned.get("range_biases") or []
    if pairs:
        lines.append(
            "  "
            + ", ".join(
                f"{p['requester']}-{p['responder']} {p['bias']:+.3f}±{p['sigma']:.3f}"
                for p in pairs
            )
            + " m"
        )
    noise = learned.get("noise") or {}
    if learned.get("noise_estimated") and noise:
        lines.append(
            "noise (σ learned online, × configured; used): "
            + ", ".join(
                f"{name} ×{row['sigma_factor']:.2f} ({row['measurements']})"
                for name, row in noise.items()
            )
        )
    elif learned.get("noise_estimated"):
        lines.append("noise: estimated online, nothing learned yet (configured σ used)")
    else:
        lines.append("noise: as configured (filter.estimate_noise off)")
    lines.append(
        "target velocity: "
        + ("estimated" if learned.get("target_velocity") else "not estimated (static target)")
    )
    return "\n".join(lines)


def _write_json(path: Path, result: Mapping[str, Any], inputs: Sequence[Path] = ()) -> None:
    from relnav.safeio import atomic_file

    with atomic_file(path, inputs=inputs, option="--json") as stream:
        stream.write(json.dumps(result, indent=2, allow_nan=False) + "\n")
