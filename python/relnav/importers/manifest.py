"""The keys a dataset manifest (``MANIFEST.yaml``) may hold, per layout.

A manifest's keys are read by name, so a misspelt one (``windw:``,
``anchor_sets`` under the wrong parent) would be ignored and the log run
without it: an unknown key is refused, naming it and the file. Keys that
only describe a log (``kind``, ``notes``, the published figures) are known
too, so the shipped manifests load as they are.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Union

from relnav.config import YamlFile
from relnav.errors import RelnavError

__all__ = ["ICRA2018_KEYS", "UTIL_KEYS", "check_keys"]

Layout = Mapping[str, Union["Layout", None]]
"""Key -> the layout of its value (a mapping), or None for a value read
whole; the key ``"*"`` stands for any name (a log's, an anchor set's)."""

ICRA2018_KEYS: Layout = {
    "rig": {"requesters_b": None, "responder_sets": None},
    "logs": {
        "*": {
            key: None
            for key in (
                "file",
                "kind",
                "responders",
                "columns",
                "window",
                "flow",
                "attitude_convention",
                "onboard_rmse",
                "onboard_sd",
                "paper_table",
            )
        }
    },
}
"""The ICRA 2018 layout (``relnav.importers.icra2018.load_manifest``)."""

UTIL_KEYS: Layout = {
    "rig": {
        "tag_b": None,
        "tag_b_note": None,
        "anchor_sets": {"*": {"anchors_w": None, "how": None, "source": None}},
    },
    "logs": {
        "*": {
            key: None
            for key in (
                "file",
                "anchor_set",
                "airborne_window",
                "anchor_ids_seen",
                "duration_s",
                "events",
                "mode",
                "notes",
                "source",
                "specific_force_offset_b",
                "util_eskf_rmse",
                "util_eskf_rmse_3d",
                "uwb_residual_spread",
            )
        }
    },
}
"""The UTIL layout (Crazyflie logs: ``relnav.importers.crazyflie``)."""


def _unknown(data: Any, layout: Layout, at: tuple[str, ...]) -> tuple[tuple[str, ...], str] | None:
    if not isinstance(data, Mapping):
        return None  # the reader's own checks say what a value should be
    for key, value in data.items():
        here = (*at, key)
        if key in layout:
            inner = layout[key]
        elif "*" in layout:
            inner = layout["*"]
        else:
            known = ", ".join(sorted(k for k in layout if k != "*"))
            return here, f"{'.'.join(map(str, here))}: unknown key (known: {known})"
        if inner is not None:
            found = _unknown(value, inner, here)
            if found:
                return found
    return None


def check_keys(manifest: YamlFile, layout: Layout) -> None:
    """Refuse the first key of ``manifest`` that ``layout`` does not know.

    Raises:
        RelnavError: ``PATH:LINE: logs.NAME.KEY: unknown key (known: ...)``.
    """
    found = _unknown(manifest.data, layout, ())
    if found:
        at, problem = found
        raise RelnavError(problem, manifest.path, manifest.lines.get(at))
