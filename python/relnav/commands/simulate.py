"""``relnav simulate``: the paper's experiments as simulated logs
(:mod:`relnav.scenarios`).

``relnav simulate --list`` prints the scenarios; ``relnav simulate SCENARIO
--out LOG [--seed N] [--open-loop] [--setpoints FILE|generated]
[--duration S] [--camera [CAMERA.yaml]]`` flies one and writes it as a log
folder that ``relnav run`` and ``relnav eval`` take. With ``--camera`` the
flow stream is the correlation flow of frames rendered by a simulated
downward camera (the keys of CAMERA.yaml, docs/flow.md; none: the defaults)
instead of the ideal flow sensor, and ``rig.yaml`` gets the camera's
``camera:`` keys.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path
from typing import Any

from relnav.errors import RelnavError
from relnav.safeio import FOLDER

__all__ = ["OUTPUTS", "register", "run"]


OUTPUTS = {"out": FOLDER, "frames": FOLDER}
"""The arguments that are outputs, and their kind (:func:`relnav.safeio.guard_command`)."""


def register(commands: Any) -> argparse.ArgumentParser:
    """Add ``simulate`` to the sub-command set ``commands``."""
    simulate = commands.add_parser(
        "simulate",
        help="simulate one of the paper's experiments, write it as a log",
        description="Fly a scenario of the paper's Tables I-III with a simulated "
        "quadrotor, closed loop on relnav's own estimate (the paper's feedback "
        "flight) unless --open-loop, and write every stream, the rig and the "
        "truth as a log folder. Table I/II scenarios fly the paper's setpoint "
        "files (shipped with relnav). "
        "Deterministic per seed.",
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
    simulate.add_argument(
        "--camera",
        metavar="CAMERA.yaml",
        nargs="?",
        const="",
        help="take the flow from a simulated downward camera's rendered frames "
        "through the correlation flow instead of the ideal flow sensor; CAMERA.yaml "
        "holds camera settings (width, height, focal_px, q_bc, rate, exposure, "
        "noise, texture, correlator, ...), none for the defaults "
        "(320x240, 30 Hz). Give SCENARIO before a bare --camera",
    )
    simulate.add_argument(
        "--frames",
        metavar="DIR",
        type=Path,
        help="with --camera: also write the rendered frames (16-bit PGM) and their "
        "frames.csv into DIR, the input of `relnav flow DIR --rig LOG/rig.yaml`",
    )
    return simulate


MAX_SEED = 2**64 - 1
"""The largest seed (the engine's seeds are 64-bit)."""
MAX_DURATION_S = 86_400.0
"""The longest flight simulated, s (a day)."""


def run(args: argparse.Namespace) -> int:
    from relnav.scenarios import list_scenarios, simulate, write_flight, write_frames

    if args.list:
        entries = list_scenarios()
        width = max(len(entry["name"]) for entry in entries)
        for entry in entries:
            where = f"Table {entry['table']} row {entry['row']}"
            print(f"{entry['name']:<{width}}  {where:<18} {entry['description']}")
        return 0
    if args.scenario is None:
        hint = (
            "; put it before a bare --camera, which takes the next word as CAMERA.yaml"
            if args.camera
            else ""
        )
        raise RelnavError(f"simulate: give a SCENARIO (see `relnav simulate --list`){hint}")
    if args.out is None:
        raise RelnavError("simulate: --out LOG is required")
    if not 0 <= args.seed <= MAX_SEED:
        raise RelnavError(f"simulate: --seed must be in [0, {MAX_SEED}], got {args.seed}"[:300])
    if args.duration is not None and args.duration > MAX_DURATION_S:
        raise RelnavError(
            f"simulate: --duration must be <= {MAX_DURATION_S:g} s, got {args.duration:g}"
        )
    if args.duration is not None and not args.duration > 0:
        raise RelnavError(f"simulate: --duration must be > 0, got {args.duration}")
    if args.frames is not None and args.camera is None:
        raise RelnavError("simulate: --frames DIR needs --camera (the frames are its images)")
    camera, camera_file = _camera(args.camera)
    loop = "open loop (truth feedback)" if args.open_loop else "closed loop on relnav's estimate"
    print(f"simulating {args.scenario}, seed {args.seed}, {loop}")
    from relnav.progress import busy

    try:
        with busy(f"simulating {args.scenario}"):
            flight = simulate(
                args.scenario,
                args.seed,
                closed_loop=not args.open_loop,
                setpoints=args.setpoints,
                duration=args.duration,
                camera=None if camera_file is None else camera.data,
            )
    except RelnavError as exc:
        if camera_file is None or exc.path is not None:
            raise
        raise _located(exc.problem, camera) from None
    print(f"setpoints: {flight.setpoints}")
    if camera_file is not None:
        settings = camera_file or "the default camera"
        valid = len(flight.streams.get("flow", ()))
        print(
            f"flow: correlation flow of rendered camera frames ({settings}), not the ideal "
            f"flow sensor; {valid} rows with PSR >= 40"
        )
    folder = write_flight(flight, args.out)
    if args.frames is not None:
        count = write_frames(flight, args.frames, args.seed, inputs=[folder / "rig.yaml"])
        print(
            f"wrote {args.frames}: {count} frames and frames.csv "
            f"(next: relnav flow {args.frames} --rig {folder / 'rig.yaml'} --out flow.csv)"
        )
    rows = ", ".join(f"{name} {len(values)}" for name, values in flight.streams.items())
    duration = flight.truth[-1, 0] - flight.truth[0, 0]
    print(f"wrote {folder}: {duration:.1f} s; rows: {rows}, truth {len(flight.truth)}")
    lo, hi = flight.window
    print(
        f"next: relnav run {folder} --out est.csv && "
        f"relnav eval est.csv --truth {folder} --window {lo:g} {hi:g}"
    )
    return 0


def _camera(option: str | None) -> tuple[Any, str | None]:
    """``--camera``'s settings: (the YAML file read, its path); ``""`` for
    the defaults; (None, None) without ``--camera``."""
    from relnav.config import YamlFile, load_yaml

    if option is None:
        return None, None
    if option == "":
        return YamlFile("<camera defaults>", {}), ""
    return load_yaml(option), option


def _located(problem: str, camera: Any) -> RelnavError:
    """A camera error of the engine (``camera: KEY: problem``) as
    ``CAMERA.yaml:LINE: camera.KEY: problem``, at the key's line (or its
    nearest parent's)."""
    match = re.match(r"camera: ([A-Za-z_][\w.]*): (.*)", problem)
    if match is None:
        return RelnavError(problem, camera.path)
    key, text = match.group(1), match.group(2)
    at = tuple(key.split("."))
    line = None
    for depth in range(len(at), 0, -1):
        line = camera.lines.get(at[:depth])
        if line is not None:
            break
    return RelnavError(f"camera.{key}: {text}", camera.path, line)
