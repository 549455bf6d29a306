"""relnav: target-relative localization of a drone from UWB ranging fused
with IMU, optical flow and altimeters (Nguyen et al., ICRA 2018).

The estimator is the native engine ``relnav._core`` (Rust), re-exported here
by name: ``ESTIMATE_COLUMNS``, ``STREAMS``, ``run_batch``, ``Estimator``,
``simulate_flight`` (docs/engine-api.md). It is imported on first use, so
that the pure-Python front end — :mod:`relnav.logio` (log files),
:mod:`relnav.config` (rig and engine settings), :mod:`relnav.evaluate`
(accuracy, NEES), :mod:`relnav.plots`, :mod:`relnav.cli` — works, and its
errors are readable, before the engine is built.

Frames (DESIGN.md): ``w`` world z-up, ``b`` MAV body x-forward y-left z-up,
``t`` target body. Quaternions are Hamilton, stored w-first.
"""

from __future__ import annotations

import importlib
from importlib import metadata as _metadata
from typing import Any

from relnav import config, errors
from relnav.errors import RelnavError

try:
    __version__ = _metadata.version("relnav")
except _metadata.PackageNotFoundError:  # running from a source tree
    __version__ = "0+unknown"

_CORE_NAMES = (
    "ESTIMATE_COLUMNS",
    "STREAMS",
    "run_batch",
    "run_batch_smoothed",
    "Estimator",
    "simulate_flight",
    "simulate_scenario",
    "list_scenarios",
    "CorrelationFlow",
)
_CORE_REQUIRED = ("ESTIMATE_COLUMNS", "STREAMS", "run_batch", "Estimator", "simulate_flight")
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


def _load_core() -> dict[str, Any]:
    """Import the native engine's names, or explain how to build it."""
    try:
        core = importlib.import_module("relnav._core")
        names = {name: getattr(core, name) for name in _CORE_REQUIRED}
        names.update({name: getattr(core, name) for name in _CORE_NAMES if hasattr(core, name)})
    except (ImportError, AttributeError) as exc:
        raise ImportError(
            f"relnav's native engine (relnav._core) is not available ({exc}); "
            "build and install it with `pip install .` from the repository root"
        ) from exc
    globals().update(names)
    return names


def __getattr__(name: str) -> Any:
    if name in _CORE_NAMES:
        core = _load_core()
        if name in core:
            return core[name]
    if name in _LAZY_MODULES:
        return importlib.import_module(f"relnav.{name}")
    raise AttributeError(f"module 'relnav' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
