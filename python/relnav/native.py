"""The native engine, ``relnav._core``, for the modules of the front end."""

from __future__ import annotations

import importlib
from types import ModuleType

from relnav.errors import RelnavError

__all__ = ["core"]


def core() -> ModuleType:
    """The native engine, or a RelnavError saying how to build it."""
    import relnav

    try:
        relnav._load_core()
    except ImportError as exc:
        raise RelnavError(str(exc)) from None
    return importlib.import_module("relnav._core")
