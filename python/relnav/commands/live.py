"""``relnav live RIG [OPTIONS]``: the estimator in real time (:mod:`relnav.live`,
docs/live.md).

RIG and ``--config``, ``--write-config`` are this command's own; every
other option is the ``relnav-live`` binary's, passed on to it as given
(``relnav live RIG --help`` lists both).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from relnav.errors import RelnavError

__all__ = ["OUTPUTS", "register", "run"]


OUTPUTS: dict[str, str] = {}
"""None of the arguments parsed here is an output: ``--write-config`` and the
binary's ``--csv`` and ``--stats`` are parsed in :func:`run` and checked
there."""

_HELP = """
relnav live's own options (before or after the binary's):
  RIG                   rig.yaml, or a log folder (its rig.yaml)
  --config FILE         YAML of engine settings merged over the rig
  --write-config FILE   write the engine configuration JSON for relnav-live --config

The relnav-live options, which relnav live passes on:
"""


def register(commands: Any) -> argparse.ArgumentParser:
    """Add ``live`` to the sub-command set ``commands``."""
    parser = commands.add_parser(
        "live",
        help="run the estimator in real time: UDP/stdin in, CSV/UDP/MAVLink out",
        description="Run the estimator on events as they arrive (UDP datagrams or stdin; "
        "JSON or binary records, docs/live.md) and write the estimate at a set rate to CSV, "
        "UDP and MAVLink (LANDING_TARGET for PX4 or ArduPilot, ODOMETRY). RIG is a rig.yaml "
        "or a log folder; --config FILE merges engine settings over it. Every other option "
        "is the relnav-live binary's own: `relnav live RIG --help` lists them.",
        add_help=False,
    )
    parser.add_argument("-h", "--help", action="store_true", help="show the options")
    parser.add_argument(
        "rig", metavar="RIG", type=Path, nargs="?", help="rig.yaml, or a log folder"
    )
    parser.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    parser.set_defaults(live_parser=parser)
    return parser


def _split(rest: list[str]) -> tuple[argparse.Namespace, list[str]]:
    """This command's own options among ``rest``, and the binary's."""
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--config", type=Path)
    parser.add_argument("--write-config", type=Path)
    return parser.parse_known_args(rest)


def _guard(rig: Path, own: argparse.Namespace, rest: list[str]) -> None:
    """Refuse outputs (``--write-config``, the binary's ``--csv`` and
    ``--stats`` files) that would replace the rig, the config or a file of
    the rig's log folder, or each other."""
    from relnav.safeio import FILE, guard_command

    files = argparse.ArgumentParser(add_help=False)
    files.add_argument("--csv", type=Path)
    files.add_argument("--stats", type=Path)
    written, _ = files.parse_known_args(rest)
    values = {
        "rig": rig,
        # A rig.yaml stands for its log folder, whose streams a user keeps.
        "log": rig.parent if rig.name == "rig.yaml" else None,
        "config": own.config,
        "write_config": own.write_config,
        "csv": written.csv,
        "stats": written.stats,
    }
    guard_command(values, {"write_config": FILE, "csv": FILE, "stats": FILE})


def run(args: argparse.Namespace) -> int:
    from relnav.live import engine_config_json, live_help, run_live, write_config

    own, rest = _split(list(args.rest))
    if args.help or args.rig is None or any(flag in ("-h", "--help") for flag in rest):
        if args.rig is None and not args.help:
            raise RelnavError("live: give the rig (rig.yaml or a log folder); see --help")
        print(args.live_parser.format_usage().strip())
        print(_HELP)
        sys.stdout.flush()
        return live_help()
    _guard(args.rig, own, rest)
    text = engine_config_json(args.rig, own.config)
    if own.write_config is not None:
        write_config(own.write_config, text + "\n")
        print(f"wrote {own.write_config} (the engine configuration for relnav-live --config)")
        if not rest:
            return 0
    return run_live(text, rest)
