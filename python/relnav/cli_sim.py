"""``relnav simulate``: the paper's experiments as simulated logs (issue 3).

``relnav simulate --list`` prints the scenarios; ``relnav simulate SCENARIO
--out LOG [--seed N] [--open-loop] [--setpoints FILE|generated]`` flies one
and writes it as a log folder that ``relnav run`` and ``relnav eval`` take.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from relnav.errors import RelnavError

__all__ = ["DEMO_SCENARIO", "register"]

DEMO_SCENARIO = "static-square-0.9"
"""The demo's flight: the paper's Fig. 5 (Table I, 0.9 m), closed loop."""


def register(commands: Any) -> None:
    """Add ``simulate`` to the CLI's subparsers."""
    simulate = commands.add_parser(
        "simulate",
        help="simulate one of the paper's experiments, write it as a log",
        description="Fly a scenario of the paper's Tables I-III with a simulated "
        "quadrotor, closed loop on relnav's own estimate (the paper's feedback "
        "flight) unless --open-loop, and write every stream, the rig and the "
        "truth as a log folder. Table I/II scenarios fly the dataset's setpoint "
        "files from $RELNAV_DATA/setpoints (default ../shared/data) when found, "
        "else a generated equivalent. Deterministic per seed.",
    )
    simulate.add_argument("scenario", metavar="SCENARIO", nargs="?", help="scenario name")
    simulate.add_argument("--list", action="store_true", help="list the scenarios and exit")
    simulate.add_argument("--out", metavar="LOG", type=Path, help="log folder to write")
    simulate.add_argument("--seed", metavar="N", type=int, default=1, help="noise seed (default 1)")
    simulate.add_argument(
        "--open-loop",
        action="store_true",
        help="feed the controller the true position instead of relnav's estimate",
    )
    simulate.add_argument(
        "--setpoints",
        metavar="FILE",
        help="setpoint file (x, y, z per line) for a Table I/II scenario, "
        "or 'generated' to fly the built-in equivalent",
    )
    simulate.add_argument(
        "--duration", metavar="S", type=float, help="cut the flight short, seconds"
    )
    simulate.set_defaults(handler=_cmd_simulate)


def _cmd_simulate(args: argparse.Namespace) -> int:
    from relnav.scenarios import list_scenarios, simulate, write_flight

    if args.list:
        entries = list_scenarios()
        width = max(len(entry["name"]) for entry in entries)
        for entry in entries:
            where = f"Table {entry['table']} row {entry['row']}"
            print(f"{entry['name']:<{width}}  {where:<18} {entry['description']}")
        return 0
    if args.scenario is None:
        raise RelnavError("simulate: give a SCENARIO (see `relnav simulate --list`)")
    if args.out is None:
        raise RelnavError("simulate: --out LOG is required")
    if args.seed < 0:
        raise RelnavError(f"simulate: --seed must be >= 0, got {args.seed}")
    if args.duration is not None and not args.duration > 0:
        raise RelnavError(f"simulate: --duration must be > 0, got {args.duration}")
    loop = "open loop (truth feedback)" if args.open_loop else "closed loop on relnav's estimate"
    print(f"simulating {args.scenario}, seed {args.seed}, {loop}")
    flight = simulate(
        args.scenario,
        args.seed,
        closed_loop=not args.open_loop,
        setpoints=args.setpoints,
        duration=args.duration,
    )
    print(f"setpoints: {flight.setpoints}")
    folder = write_flight(flight, args.out)
    rows = ", ".join(f"{name} {len(values)}" for name, values in flight.streams.items())
    duration = flight.truth[-1, 0] - flight.truth[0, 0]
    print(f"wrote {folder}: {duration:.1f} s; rows: {rows}, truth {len(flight.truth)}")
    lo, hi = flight.window
    print(
        f"next: relnav run {folder} --out est.csv && "
        f"relnav eval est.csv --truth {folder} --window {lo:g} {hi:g}"
    )
    return 0
