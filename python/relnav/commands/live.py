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

__all__ = ["register", "run"]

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
    text = engine_config_json(args.rig, own.config)
    if own.write_config is not None:
        write_config(own.write_config, text + "\n")
        print(f"wrote {own.write_config} (the engine configuration for relnav-live --config)")
        if not rest:
            return 0
    return run_live(text, rest)
