"""The engine in real time (``relnav live``, docs/live.md).

The live path is the Rust crate ``relnav-live`` (also a binary of its own,
for a companion computer without Python); ``relnav live`` runs that same
code inside this process through the bindings (``relnav._core.live_main``),
after turning the rig into the engine's JSON configuration the way
``relnav run`` does. Every option after the rig is the binary's own
(``relnav live RIG --help`` lists them).

This module also encodes events in the live protocol (:func:`encode_json`,
:func:`encode_binary`), with the sensor names and fields taken from the
engine (``relnav._core.STREAMS``), and orders a log's rows as a batch run
fuses them (:func:`log_events`), so that a recorded log can be replayed
into a live instance.
"""

from __future__ import annotations

import json
import os
import struct
import sys
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from relnav import config as _config
from relnav.errors import RelnavError
from relnav.native import core as _core

__all__ = [
    "encode_binary",
    "encode_json",
    "engine_config_json",
    "live_help",
    "log_events",
    "run_live",
    "streams",
    "write_config",
]

_MAGIC = b"RN"
_VERSION = 1


def streams() -> dict[str, list[str]]:
    """The engine's streams: name → columns (``t`` first), in fusion order."""
    return {name: list(columns) for name, columns in _core().STREAMS.items()}


def encode_json(sensor: str, row: Any) -> bytes:
    """One event as a JSON record: ``{"sensor": NAME, COLUMN: value, ...}``."""
    columns = streams()[sensor]
    values = [float(v) for v in row]
    if len(values) != len(columns):
        raise ValueError(f"{sensor}: {len(values)} values for columns {columns}")
    record: dict[str, Any] = {"sensor": sensor}
    record.update(zip(columns, values))
    return json.dumps(record, allow_nan=False, separators=(",", ":")).encode()


def encode_binary(sensor: str, row: Any) -> bytes:
    """One event as a binary record: ``b"RN"``, version 1, name length, name,
    value count, the values as little-endian float64."""
    columns = streams()[sensor]
    values = [float(v) for v in row]
    if len(values) != len(columns):
        raise ValueError(f"{sensor}: {len(values)} values for columns {columns}")
    name = sensor.encode("ascii")
    header = _MAGIC + bytes([_VERSION, len(name)]) + name + bytes([len(values)])
    return header + struct.pack(f"<{len(values)}d", *values)


def log_events(log_streams: Mapping[str, np.ndarray]) -> Iterator[tuple[str, np.ndarray]]:
    """A log's rows as ``(stream, row)`` in the order a batch run fuses them:
    time, then the engine's stream order, then the UWB antenna pair."""
    order = {name: k for k, name in enumerate(streams())}
    keys: list[np.ndarray] = []
    for name, values in log_streams.items():
        n = len(values)
        pair = (values[:, 1], values[:, 2]) if name == "uwb" else (np.zeros(n), np.zeros(n))
        keys.append(
            np.column_stack([values[:, 0], np.full(n, order[name]), pair[0], pair[1], np.arange(n)])
        )
    table = np.concatenate(keys) if keys else np.empty((0, 5))
    names = [name for name in order if name in log_streams]
    by_index = {order[name]: log_streams[name] for name in names}
    index_name = {order[name]: name for name in names}
    sort = np.lexsort((table[:, 3], table[:, 2], table[:, 1], table[:, 0]))
    for t_key in table[sort]:
        k = int(t_key[1])
        yield index_name[k], by_index[k][int(t_key[4])]


def engine_config_json(rig: Path, override: Path | None = None) -> str:
    """The engine configuration of a rig, as ``relnav run`` builds it, in
    the JSON that ``relnav-live --config`` reads.

    Args:
        rig: a rig.yaml, or a log folder (its rig.yaml; the motion model then
            follows its imu.csv, as in ``relnav run``; a bare rig file is
            taken to have an IMU unless it says kinematic).
        override: YAML of engine settings merged over the rig.

    Raises:
        RelnavError: no rig file, or a bad configuration (``FILE:LINE``).
    """
    rig = Path(rig)
    path = rig / "rig.yaml" if rig.is_dir() else rig
    if not path.is_file():
        raise RelnavError("file not found (the rig: rig.yaml or a log folder)", path)
    has_imu = (rig / "imu.csv").exists() if rig.is_dir() else True
    engine_config = _config.engine_config(path, override, has_imu=has_imu)
    return _config.to_json(engine_config)


def write_config(path: Path, text: str) -> None:
    """Write the configuration JSON ``text`` to ``path`` atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    descriptor, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(descriptor, "w", encoding="utf-8") as stream:
            stream.write(text)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def live_help() -> int:
    """Print the ``relnav-live`` binary's own options; its exit status."""
    sys.stdout.flush()
    return int(_core().live_main(["relnav live", "--help"]))


def run_live(config_json: str, options: list[str]) -> int:
    """Run ``relnav-live`` in this process on the engine configuration
    ``config_json`` with the binary's ``options``, until its input ends or
    it is interrupted; its exit status."""
    descriptor, path = tempfile.mkstemp(prefix="relnav-live-", suffix=".json")
    try:
        with os.fdopen(descriptor, "w", encoding="utf-8") as stream:
            stream.write(config_json)
        sys.stdout.flush()
        return int(_core().live_main(["relnav live", "--config", path, *options]))
    finally:
        Path(path).unlink(missing_ok=True)
