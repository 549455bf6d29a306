"""``relnav reproduce --out DIR [--data DIR]``: every table of the paper,
from the simulated scenarios (:mod:`relnav.reproduce_sim`) and from
recorded logs (:mod:`relnav.reproduce`, :mod:`relnav.reproduce_util`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from relnav.errors import RelnavError
from relnav.safeio import FOLDER

__all__ = ["OUTPUTS", "register", "run"]


OUTPUTS = {"out": FOLDER}
"""The arguments that are outputs, and their kind (:func:`relnav.safeio.guard_command`)."""

MAX_SEEDS = 1000
"""Most --seeds: every seed flies every scenario of the paper (twelve closed-loop
flights of about two minutes, each with its bound)."""
MAX_STARTS = 100
"""Most --starts offsets: each one runs every log and scenario again."""
MAX_START_S = 1e6
"""Latest --starts offset, s (eleven days: later than any log's end)."""


def register(commands: Any) -> argparse.ArgumentParser:
    """Add ``reproduce`` to the sub-command set ``commands``."""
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
        "--seeds",
        metavar="N",
        type=int,
        default=5,
        help=f"seeds per simulated scenario, at most {MAX_SEEDS} (default 5)",
    )
    reproduce.add_argument(
        "--no-scenarios", action="store_true", help="skip the simulated scenarios"
    )
    reproduce.add_argument("--out", metavar="DIR", type=Path, required=True, help="output folder")
    reproduce.add_argument(
        "--config",
        metavar="FILE",
        type=Path,
        help=(
            "engine settings: for the ICRA 2018 logs instead of relnav's packaged "
            "icra2018.yaml; for the UTIL logs merged over each imported rig.yaml "
            "(the Crazyflie platform's settings)"
        ),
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
    return reproduce


def run(args: argparse.Namespace) -> int:
    import json

    from relnav.reproduce import ESTIMATORS, reproduce
    from relnav.safeio import write_text

    if args.data is None and args.no_scenarios:
        raise RelnavError("nothing to reproduce: give --data DIR, or drop --no-scenarios")
    if args.data is not None and not (args.data / "MANIFEST.yaml").is_file():
        raise RelnavError("no MANIFEST.yaml in the data folder", args.data)
    if not 1 <= args.seeds <= MAX_SEEDS:
        raise RelnavError(f"reproduce: --seeds must be in [1, {MAX_SEEDS}], got {args.seeds}")
    if args.starts is not None:
        if len(args.starts) > MAX_STARTS:
            raise RelnavError(
                f"reproduce: --starts: at most {MAX_STARTS} offsets, got {len(args.starts)}"
            )
        for start in args.starts:
            if not 0 <= start < MAX_START_S:  # NaN fails too
                raise RelnavError(
                    f"reproduce: --starts: each offset must be in [0, {MAX_START_S:g}) s, "
                    f"got {start:g}"
                )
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
            args.data,
            args.out,
            settings_path=args.config,
            figures=not args.no_figures,
            starts=args.starts,
        )
        document["logs"] = util_document["logs"]
        document["baseline"] = util_document["baseline"]
        if "start_anywhere" in util_document:
            document["start_anywhere"] = util_document["start_anywhere"]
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
        from relnav.report import warn

        for name, result in anywhere.items():
            empty = [f"{s['start']:g}" for s in result["starts"] if s["n"] == 0]
            if empty:
                warn(
                    f"{name}: started at {', '.join(empty)} s the filter leaves no row to "
                    "score (the log ends first, or the filter never starts)"
                )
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
