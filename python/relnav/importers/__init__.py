"""Importers: other people's recordings → relnav's log format (docs/log-format.md).

Each importer is a module with ``import_log(source, out, ...)``; ``IMPORTERS``
maps the name used on the command line (``relnav import NAME SOURCE --out
LOG``) to it.
"""

from __future__ import annotations

from relnav.importers import icra2018

__all__ = ["IMPORTERS", "icra2018"]

IMPORTERS = {"icra2018": icra2018}
"""Command-line name → importer module."""
