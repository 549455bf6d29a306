"""relnav: target-relative localization of a drone from UWB ranging fused
with IMU, optical flow and altimeters (Nguyen et al., ICRA 2018).

The estimator is the native engine ``relnav._core`` (Rust), re-exported here
by name: ``ESTIMATE_COLUMNS``, ``STREAMS``, ``run_batch``, ``Estimator``,
``simulate_flight`` (docs/engine-api.md). It is imported on first use, so
that the pure-Python front end — :mod:`relnav.logio` (log files),
:mod:`relnav.config` (rig and engine settings), :mod:`relnav.evaluate`
(accuracy, NEES), :mod:`relnav.plots`, :mod:`relnav.cli` — works, and its
errors are readable, before the engine is built.

Frames: ``w`` world z-up, ``b`` MAV body x-forward y-left z-up,
``t`` target body. Quaternions are Hamilton, stored w-first.
"""

from __future__ import annotations

import importlib as _importlib
from importlib import metadata as _metadata
from typing import Any as _Any

from relnav import config, errors
from relnav.errors import RelnavError

try:
    __version__ = _metadata.version("relnav")
except _metadata.PackageNotFoundError:  # running from a source tree
    __version__ = "0+unknown"

_CORE_NAMES = (
    "ESTIMATE_COLUMNS",
    "STREAMS",
    "simulate_flight",
    "simulate_scenario",
    "list_scenarios",
    "CorrelationFlow",
)
_CORE_REQUIRED = ("ESTIMATE_COLUMNS", "STREAMS", "run_batch", "Estimator", "simulate_flight")
# Wrapped below (a dict or JSON configuration, inputs checked as the CLI
# checks them), so not re-exported as they are.
_WRAPPED = ("run_batch", "run_batch_smoothed", "Estimator")
# matplotlib and pandas are slow and heavy to import: load on use
_LAZY_MODULES = ("cli", "evaluate", "logio", "plots")

__all__ = [
    "ESTIMATE_COLUMNS",
    "STREAMS",
    "CorrelationFlow",
    "Estimator",
    "RelnavError",
    "__version__",
    "cli",
    "config",
    "errors",
    "evaluate",
    "list_scenarios",
    "logio",
    "plots",
    "run_batch",
    "run_batch_smoothed",
    "simulate_flight",
    "simulate_scenario",
]


def _load_core() -> dict[str, _Any]:
    """Import the native engine's names, or explain how to build it."""
    try:
        core = _importlib.import_module("relnav._core")
        for name in _CORE_REQUIRED:
            getattr(core, name)
        names = {name: getattr(core, name) for name in _CORE_NAMES if hasattr(core, name)}
        # The first numpy array the engine makes caches numpy's C API; made
        # here, not later while a Ctrl-C may be pending (which would turn the
        # cache lookup into a panic).
        if hasattr(core, "parse_csv_block"):
            core.parse_csv_block(b"0\n", 1, 1)
    except (ImportError, AttributeError) as exc:
        raise ImportError(
            f"relnav's native engine (relnav._core) is not available ({exc}); "
            "build and install it with `pip install .` from the repository root"
        ) from exc
    globals().update(names)
    return names


def __getattr__(name: str) -> _Any:
    if name in _CORE_NAMES:
        core = _load_core()
        if name in core:
            return core[name]
    if name in _LAZY_MODULES:
        return _importlib.import_module(f"relnav.{name}")
    raise AttributeError(f"module 'relnav' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(name for name in set(globals()) | set(__all__) if not name.startswith("_"))


def run_batch(config: _Any, streams: _Any) -> tuple[_Any, dict[str, _Any]]:
    """Run a whole log: ``config`` a dict or JSON string of engine keys
    (docs/engine-api.md), ``streams`` stream name -> (n, k) array in the log
    format's columns. Returns (estimate rows (m, len(ESTIMATE_COLUMNS)),
    per-sensor counters).

    Raises:
        RelnavError: a bad configuration key or value, or rows the log
            reader would refuse (an unknown antenna index, time going
            backwards, a value beyond its physical bound), as the command
            line reports them.
    """
    from relnav import api

    return api.run_batch(config, streams)


def run_batch_smoothed(config: _Any, streams: _Any) -> tuple[_Any, _Any, dict[str, _Any]]:
    """As :func:`run_batch`, then the RTS smoother: (filtered, smoothed, counters)."""
    from relnav import api

    return api.run_batch_smoothed(config, streams)


def Estimator(config: _Any) -> _Any:
    """The streaming estimator of ``relnav._core`` for ``config`` (a dict or
    JSON string, checked as the command line checks it)."""
    from relnav import api

    return api.estimator(config)


del annotations
