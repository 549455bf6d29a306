"""``relnav import FORMAT SOURCE --out LOG``: another tool's recording as a
relnav log (the readers are :mod:`relnav.importers`)."""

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
    """Add ``import`` to the sub-command set ``commands``."""
    from relnav.importers import IMPORTERS

    importer = commands.add_parser(
        "import",
        help="convert another tool's recording into a relnav log",
        description="Convert a recording into a relnav log folder. "
        "icra2018: a flight of the ICRA 2018 dataset (28- or 38-column CSV); the rig "
        "comes from the dataset's MANIFEST.yaml, the engine settings from relnav's "
        "packaged configuration for these logs; the onboard estimate is written as "
        "LOG/onboard.csv. rosbag: a ROS 1 bag or a ROS 2 bag (sqlite3 or MCAP) with a "
        "topic map (--topics, docs/rosbag.md). crazyflie: a Crazyflie uSD-card event log "
        "(version 2); the anchors come from --manifest (the log found by its file name) "
        "or --anchors.",
    )
    importer.add_argument("format", choices=sorted(IMPORTERS), help="recording format")
    importer.add_argument(
        "source",
        metavar="SOURCE",
        type=Path,
        help="the recording (icra2018: a CSV file; rosbag: a .bag file or a ROS 2 bag folder; "
        "crazyflie: a uSD-card log file)",
    )
    importer.add_argument(
        "--out", metavar="LOG", type=Path, required=True, help="log folder to write"
    )
    importer.add_argument(
        "--manifest",
        metavar="FILE",
        type=Path,
        help="the dataset's MANIFEST.yaml (icra2018 default: the one beside CSV)",
    )
    importer.add_argument(
        "--anchors",
        metavar="FILE",
        type=Path,
        help="crazyflie: a YAML file with anchors_w (and optionally tag_b), instead of --manifest",
    )
    importer.add_argument(
        "--topics",
        metavar="MAP.yaml",
        type=Path,
        help="rosbag: the topic map, which topic feeds which stream (docs/rosbag.md)",
    )
    return importer


def run(args: argparse.Namespace) -> int:
    from relnav.importers import IMPORTERS

    if args.format == "crazyflie":
        return _import_crazyflie(args)
    if args.anchors is not None:
        raise RelnavError(f"--anchors is for crazyflie logs, not {args.format}")
    if args.format == "rosbag":
        return _import_rosbag(args)
    folder, log, entry = IMPORTERS[args.format].import_log(args.source, args.out, args.manifest)
    rows = ", ".join(f"{name} {len(values)}" for name, values in log.streams.items())
    where = f"manifest entry {entry.name}" if entry is not None else "not in the manifest"
    print(f"{args.source}: {where}; attitude convention {log.convention}")
    print(f"wrote {folder}: {rows}, truth {len(log.truth)}, onboard {len(log.onboard)}")
    return 0


def _import_rosbag(args: argparse.Namespace) -> int:
    from relnav.importers import rosbag

    if args.topics is None:
        raise RelnavError("import rosbag needs --topics MAP.yaml (docs/rosbag.md)")
    folder, log = rosbag.import_log(args.source, args.out, args.topics)
    rows = ", ".join(f"{name} {len(values)}" for name, values in log.streams.items())
    truth = f", truth {len(log.truth)}" if log.truth is not None else ""
    print(f"wrote {folder}: {rows}{truth}")
    return 0


def _import_crazyflie(args: argparse.Namespace) -> int:
    from relnav.importers import crazyflie
    from relnav.report import warn

    folder, streams, truth, entry = crazyflie.import_log(
        args.source, args.out, manifest=args.manifest, anchors=args.anchors, warn=warn
    )
    rows = ", ".join(f"{name} {len(values)}" for name, values in streams.items())
    where = f"manifest entry {entry['name']}" if entry is not None else "anchors file"
    print(f"{args.source}: {where}")
    print(f"wrote {folder}: {rows}, truth {0 if truth is None else len(truth)}")
    return 0
