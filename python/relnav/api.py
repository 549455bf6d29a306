"""The Python API's checks: the same configuration and row checks as the
command line, for configurations given as a dict or a JSON string and
streams given as arrays (``relnav.run_batch``, ``relnav.Estimator``)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import numpy as np

from relnav import config as _config
from relnav.errors import RelnavError
from relnav.native import core as _core

__all__ = ["checked_config", "checked_streams", "estimator", "run_batch", "run_batch_smoothed"]


def checked_config(config: Any, *, has_imu: bool | None = None) -> dict[str, Any]:
    """A configuration (dict, or JSON text of one) checked as ``rig.yaml`` is.

    ``motion_model`` left out becomes ``inertial`` with an IMU stream and
    ``kinematic`` without, as for a log (``has_imu`` None: left to the engine).
    """
    if isinstance(config, (str, bytes)):
        try:
            config = json.loads(config)
        except ValueError as exc:
            raise RelnavError(f"config: not JSON: {exc}") from None
    if not isinstance(config, Mapping):
        raise RelnavError(f"config: expected a dict or JSON text, got {type(config).__name__}")
    checked = _config.validate(config, default_path="<config>")
    if has_imu is not None:
        if "motion_model" not in checked:
            checked["motion_model"] = "inertial" if has_imu else "kinematic"
        elif checked["motion_model"] == "inertial" and not has_imu:
            raise RelnavError(
                "<config>: motion_model: inertial needs raw IMU data but there is no imu stream"
            )
    return checked


def checked_streams(config: Mapping[str, Any], streams: Any) -> dict[str, np.ndarray]:
    """Stream arrays checked with the log reader's row rules; errors name
    the stream and the row index (``streams['uwb']:ROW: problem``)."""
    from relnav.logio import _RowChecker

    core = _core()
    if not isinstance(streams, Mapping):
        raise RelnavError(f"streams: expected a dict of arrays, got {type(streams).__name__}")
    out: dict[str, np.ndarray] = {}
    for name, values in streams.items():
        if name not in core.STREAMS:
            raise RelnavError(
                f"streams: unknown stream {name!r} (known: {', '.join(core.STREAMS)})"
            )
        width = len(core.STREAMS[name])
        array = np.ascontiguousarray(values, dtype=np.float64)
        if array.ndim != 2 or array.shape[1] != width:
            raise RelnavError(
                f"streams[{name!r}]: expected an (n, {width}) array "
                f"({', '.join(core.STREAMS[name])}), got shape {array.shape}"
            )
        if len(array):
            finite = np.isfinite(array)
            if not finite.all():
                row, column = (int(i) for i in np.argwhere(~finite)[0])
                raise RelnavError(
                    f"column '{core.STREAMS[name][column]}': {array[row, column]} is not finite",
                    f"streams[{name!r}]",
                    row,
                )
            where = f"streams[{name!r}]"
            checker = _RowChecker(name, config, where, core.STREAMS[name])  # type: ignore[arg-type]
            checker.check(array, np.arange(len(array)))
        out[name] = array
    return out


def run_batch(config: Any, streams: Any) -> tuple[Any, dict[str, Any]]:
    checked = checked_config(
        config, has_imu="imu" in streams if isinstance(streams, Mapping) else None
    )
    arrays = checked_streams(checked, streams)
    rows, counters = _core().run_batch(_config.to_json(checked), arrays)
    return rows, dict(counters)


def run_batch_smoothed(config: Any, streams: Any) -> tuple[Any, Any, dict[str, Any]]:
    checked = checked_config(
        config, has_imu="imu" in streams if isinstance(streams, Mapping) else None
    )
    arrays = checked_streams(checked, streams)
    filtered, smoothed, counters = _core().run_batch_smoothed(_config.to_json(checked), arrays)
    return filtered, smoothed, dict(counters)


def estimator(config: Any) -> Any:
    checked = checked_config(config)
    return _core().Estimator(_config.to_json(checked))
