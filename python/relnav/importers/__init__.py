"""Importers: other people's recordings → relnav's log format (docs/log-format.md).

Each importer is a module with ``import_log(source, out, ...)``; ``IMPORTERS``
maps the name used on the command line (``relnav import NAME SOURCE --out
LOG``) to it.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator, Mapping
from types import ModuleType

__all__ = ["IMPORTERS", "crazyflie", "icra2018", "rosbag"]

_MODULES = {
    "icra2018": "relnav.importers.icra2018",
    "rosbag": "relnav.importers.rosbag",
    "crazyflie": "relnav.importers.crazyflie",
}


class _Importers(Mapping[str, ModuleType]):
    """Command-line name → importer module, imported when first looked up
    (the importers need pandas; listing their names must not load it)."""

    def __getitem__(self, name: str) -> ModuleType:
        return importlib.import_module(_MODULES[name])

    def __iter__(self) -> Iterator[str]:
        return iter(_MODULES)

    def __len__(self) -> int:
        return len(_MODULES)


IMPORTERS: Mapping[str, ModuleType] = _Importers()
"""Command-line name → importer module."""


def __getattr__(name: str) -> ModuleType:
    if name in _MODULES:
        return IMPORTERS[name]
    raise AttributeError(f"module 'relnav.importers' has no attribute {name!r}")
