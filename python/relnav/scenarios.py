"""The paper's experiments as simulation scenarios (``relnav simulate``).

Each scenario (``relnav simulate --list``) flies the quadrotor of
``relnav_sim`` closed loop on relnav's own estimate, as in the paper's
feedback-controlled flights, or open loop on truth (``--open-loop``).
Scenarios of Tables I and II fly the paper's setpoint files, which ship in
the package (``relnav/data/setpoints``), so a scenario flies the same path
wherever relnav is installed; a scenario with no file flies a generated
path and says so. With a camera (``--camera``) the
flow stream is the correlation flow of frames rendered by a simulated
downward camera instead of the ideal flow sensor (docs/flow.md).
Deterministic per seed.
"""

from __future__ import annotations

import functools
import json
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from relnav.config import _describe, bound_problem
from relnav.errors import RelnavError
from relnav.logio import MAX_POSITION_M, write_log
from relnav.native import core as _core

__all__ = [
    "DEMO_SCENARIO",
    "DEMO_SEED",
    "SETTLE_S",
    "SimulatedFlight",
    "data_dir",
    "demo_flight",
    "list_scenarios",
    "load_setpoints",
    "simulate",
    "write_flight",
    "write_frames",
]

SETTLE_S: float = _core().SETTLE_S
"""Seconds at the start that scoring skips (the estimator's convergence),
``relnav_sim::scenarios::SETTLE``: defined once, in the engine."""

DEMO_SCENARIO = "static-square-0.9"
"""The demo's flight: the paper's Fig. 5 (Table I, 0.9 m), closed loop."""

DEMO_SEED = 1
"""The demo's noise seed."""

_DEFAULT_DATA = Path("..") / "shared" / "data"


def packaged_setpoints(name: str) -> Path | None:
    """The paper's setpoint file ``name``, shipped in ``relnav/data/setpoints``."""
    path = Path(__file__).resolve().parent / "data" / "setpoints" / name
    return path if path.is_file() else None


def data_dir() -> Path | None:
    """The shared data folder: ``$RELNAV_DATA``, else ``../shared/data`` from
    the working directory or from the source tree; None when none exists."""
    env = os.environ.get("RELNAV_DATA")
    if env:
        path = Path(env)
        return path if path.is_dir() else None
    here = Path(__file__).resolve()
    for candidate in (_DEFAULT_DATA, here.parents[3] / "shared" / "data"):
        if candidate.is_dir():
            return candidate
    return None


def list_scenarios() -> list[dict[str, Any]]:
    """The registry: ``name``, ``table``, ``row``, ``setpoint_file``, ``description``."""
    return [dict(entry) for entry in _core().list_scenarios()]


def _info(name: str) -> dict[str, Any]:
    scenarios = list_scenarios()
    for entry in scenarios:
        if entry["name"] == name:
            return entry
    known = ", ".join(entry["name"] for entry in scenarios)
    raise RelnavError(f"unknown scenario {name!r}; known: {known} (see `relnav simulate --list`)")


def load_setpoints(path: str | os.PathLike[str]) -> np.ndarray:
    """A setpoint file: one ``x, y, z`` (m, world frame) per line, no header."""
    from relnav.safeio import check_input_file

    path = Path(path)
    check_input_file(path, "setpoint file (x, y, z per line)")
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise RelnavError(f"cannot read: {exc.strerror}", path) from None
    except UnicodeDecodeError:
        raise RelnavError("not a setpoint file (x, y, z per line): not UTF-8 text", path) from None
    # numpy warns on a file with no rows: refuse it first, in one line
    if not any(line.split("#", 1)[0].strip() for line in text.splitlines()):
        raise RelnavError(
            "no setpoints (x, y, z per line): the file is empty or only comments", path
        )
    try:
        points = np.loadtxt(path, delimiter=",", dtype=np.float64, ndmin=2)
    except ValueError as exc:
        raise RelnavError(f"not a setpoint file (x, y, z per line): {exc}", path) from None
    if points.shape[1] != 3 or len(points) < 2 or not np.all(np.isfinite(points)):
        raise RelnavError(f"expected rows of x, y, z, got shape {points.shape}", path)
    beyond = np.argwhere(np.abs(points) > MAX_POSITION_M)
    if beyond.size:
        row, column = (int(k) for k in beyond[0])
        lines = [n for n, line in enumerate(text.splitlines(), 1) if line.split("#", 1)[0].strip()]
        raise RelnavError(
            f"{'xyz'[column]}: {bound_problem(points[row, column], MAX_POSITION_M)}",
            path,
            lines[row] if row < len(lines) else None,
        )
    return points


@dataclass
class SimulatedFlight:
    """One simulated flight, ready to write as a log."""

    name: str
    seed: int
    closed_loop: bool
    setpoints: str
    """Where the setpoints came from: a file path, or ``"generated"``."""
    rig: dict[str, Any]
    """The estimator configuration matched to the simulation (``rig.yaml``)."""
    streams: dict[str, np.ndarray]
    truth: np.ndarray
    reference: np.ndarray
    """(n, 4) ``t, px, py, pz``: the setpoint ``p_ref_tb_w`` at each truth row."""
    target_path: np.ndarray
    """(n, 5) ``t, px, py, pz, yaw``: the target in the world at each truth row."""
    camera: dict[str, Any] | None = None
    """The simulated camera's settings when the flow came from its rendered
    frames (None: the ideal flow sensor)."""
    camera_mount: dict[str, Any] | None = None
    """Its ``focal_px`` and ``q_bc``: ``rig.yaml``'s ``camera:`` keys."""

    @property
    def window(self) -> list[float]:
        """The scored window, s from the first truth row: after the settling."""
        return [SETTLE_S, float(self.truth[-1, 0] - self.truth[0, 0])]


def simulate(
    name: str,
    seed: int = 1,
    *,
    closed_loop: bool = True,
    setpoints: str | os.PathLike[str] | None = None,
    duration: float | None = None,
    camera: Mapping[str, Any] | None = None,
) -> SimulatedFlight:
    """Fly scenario ``name``.

    Args:
        name: a name of :func:`list_scenarios`.
        seed: noise seed; the same seed gives the same flight.
        closed_loop: feed the controller relnav's estimate (else truth).
        setpoints: a setpoint file for a Table I/II scenario; None takes the
            scenario's packaged file (:func:`packaged_setpoints`);
            ``"generated"`` flies the generated equivalent.
        duration: cut the flight short, s.
        camera: settings of a simulated downward camera (the keys of
            ``relnav_sim::camera::CameraConfig``, docs/flow.md; ``{}`` for
            the defaults): the flow stream is then the correlation flow of
            its rendered frames, not the ideal flow sensor.

    Raises:
        RelnavError: an unknown scenario, a bad setpoint file, a setpoint
            file for a scenario that has none, or a bad camera setting.
    """
    info = _info(name)
    points = None
    source = "generated"
    if setpoints is not None and str(setpoints) != "generated":
        if info["setpoint_file"] is None:
            raise RelnavError(f"scenario {name} flies generated setpoints and takes no file")
        points, source = load_setpoints(setpoints), str(setpoints)
    elif setpoints is None and info["setpoint_file"] is not None:
        path = packaged_setpoints(info["setpoint_file"])
        if path is not None:
            points, source = (
                load_setpoints(path),
                f"{info['setpoint_file']} (the paper's, packaged)",
            )
    from relnav.progress import interruptible

    if camera is None:
        flight, config_json = interruptible(
            _core().simulate_scenario, name, seed, points, closed_loop, duration
        )
    else:
        _check_camera_sections(camera)
        try:
            flight, config_json = interruptible(
                _core().simulate_scenario,
                name,
                seed,
                points,
                closed_loop,
                duration,
                camera_json=json.dumps(dict(camera), default=str),
            )
        except ValueError as exc:
            raise RelnavError(str(exc)) from None
    rig = json.loads(config_json)
    camera_mount = rig.pop("camera", None)
    streams = {key: np.asarray(value) for key, value in dict(flight).items()}
    truth = streams.pop("truth")
    reference = streams.pop("reference")
    target_path = streams.pop("target_path")
    return SimulatedFlight(
        name=name,
        seed=seed,
        closed_loop=closed_loop,
        setpoints=source,
        rig=rig,
        streams=streams,
        truth=truth,
        reference=reference,
        target_path=target_path,
        camera=None if camera is None else dict(camera),
        camera_mount=camera_mount,
    )


@functools.cache
def _camera_section(key: str) -> bool:
    """Whether the camera setting ``key`` (a dotted path: ``texture``,
    ``texture.seed``) is a section of settings, a struct of
    ``relnav_sim::camera::CameraConfig``, rather than one value. That struct
    is the schema, and the engine's parser names it: given a boolean where a
    struct belongs, it expects "struct TextureConfig". (A boolean setting
    takes it; the parse then succeeds and the call fails on its empty
    flight, having done nothing.)"""
    document: Any = True
    for part in reversed(key.split(".")):
        document = {part: document}
    try:
        _core().write_flight_frames(
            np.zeros((0, 11)), np.zeros((0, 5)), json.dumps(document), 0.0, 0, "."
        )
    except ValueError as exc:
        return "expected struct" in str(exc)
    return False


def _check_camera_sections(camera: Mapping[str, Any], at: str = "") -> None:
    """Refuse a list (or any value but a mapping) for a section of the camera
    settings: the engine's parser would take ``texture: [1, 2]`` field by
    field, in order (seed 1, feature_size 2)."""
    for name, value in camera.items():
        if not isinstance(name, str):
            continue  # the engine names it
        key = f"{at}.{name}" if at else name
        if not _camera_section(key):
            continue
        if not isinstance(value, Mapping):
            raise RelnavError(f"camera: {key}: expected a mapping of keys, got {_describe(value)}")
        _check_camera_sections(value, key)


def write_flight(
    flight: SimulatedFlight,
    folder: str | os.PathLike[str],
    extra_files: Callable[[Path], None] | None = None,
) -> Path:
    """Write ``flight`` as a log folder, plus ``scenario/`` with what is not
    part of the log format: ``reference.csv`` (the setpoints flown),
    ``target_path.csv`` and ``scenario.json`` (name, seed, loop, setpoints,
    flow source and camera). With a camera, ``rig.yaml`` also holds its
    ``camera:`` keys (focal_px, q_bc), as ``relnav flow`` reads them."""
    rig = dict(flight.rig)
    if flight.camera_mount is not None:
        rig["camera"] = flight.camera_mount
    meta: Mapping[str, Any] = {
        "scenario": flight.name,
        "seed": flight.seed,
        "closed_loop": flight.closed_loop,
        "setpoints": flight.setpoints,
        "flow": "ideal" if flight.camera is None else "camera",
        **({} if flight.camera is None else {"camera": flight.camera}),
        "scored_window": flight.window,
    }

    def scenario_files(tmp: Path) -> None:
        extra = tmp / "scenario"
        extra.mkdir(exist_ok=True)
        for name, values, header in (
            ("reference.csv", flight.reference, "t,px,py,pz"),
            ("target_path.csv", flight.target_path, "t,px,py,pz,yaw"),
        ):
            np.savetxt(extra / name, values, delimiter=",", header=header, comments="", fmt="%.6f")
        (extra / "scenario.json").write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
        if extra_files is not None:
            extra_files(tmp)

    return write_log(folder, rig, flight.streams, flight.truth, extra=scenario_files)


def demo_flight() -> SimulatedFlight:
    """DEMO HOOK — the one place ``relnav demo`` meets the simulator.

    Flies :data:`DEMO_SCENARIO` closed loop (the controller fed by relnav's
    own estimate, docs/engine-api.md ``simulate_scenario``) with seed
    :data:`DEMO_SEED` through :func:`simulate`, on the scenario's packaged
    setpoint file. Change the demo's flight here, and only here.
    """
    return simulate(DEMO_SCENARIO, DEMO_SEED, closed_loop=True)


def write_frames(
    flight: SimulatedFlight,
    folder: str | os.PathLike[str],
    seed: int,
    inputs: list[Path],
) -> int:
    """Render the camera frames of ``flight`` (simulated with a camera) into
    ``folder`` as 16-bit PGM files with their ``frames.csv``, atomically: the
    folder is replaced whole, and only if it holds nothing but earlier frames.

    Returns:
        The number of frames written.
    """
    from relnav.progress import busy, interruptible
    from relnav.safeio import atomic_folder

    folder = Path(folder)
    core = _core()
    names = {"frames.csv"}
    replaceable = [
        child.name
        for child in (folder.iterdir() if folder.is_dir() else [])
        if child.name in names or (child.name.startswith("frame_") and child.suffix == ".pgm")
    ]
    # nested: one `with` of two would need Python 3.10
    with atomic_folder(folder, inputs=inputs, option="--frames", replaceable=replaceable) as tmp:  # noqa: SIM117
        with busy("rendering frames"):
            return int(
                interruptible(
                    core.write_flight_frames,
                    np.ascontiguousarray(flight.truth),
                    np.ascontiguousarray(flight.target_path),
                    json.dumps(flight.camera or {}, default=str),
                    float(flight.rig.get("target_height", 0.0)),
                    seed,
                    str(tmp),
                )
            )
