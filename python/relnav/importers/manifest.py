"""The keys a dataset manifest (``MANIFEST.yaml``) may hold, per layout.

A manifest's keys are read by name, so a misspelt one (``windw:`` for
``window:``) would be ignored and the log run without it. An unknown key
that reads like a known one (a close spelling, by :mod:`difflib`) is
refused, naming it, the key it resembles and the file. Any other unknown key
is taken for a description of the log (a dataset's own notes, figures it
publishes) and named in one warning: refusing it would refuse datasets whose
manifests say more than these layouts know.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Mapping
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


SPELLING_CUTOFF = 0.75
"""Similarity (:class:`difflib.SequenceMatcher` ratio) from which an unknown
key is a misspelling of a known one: ``windw``/``window`` 0.91,
``anchorset``/``anchor_set`` 0.95, ``tag``/``tag_b`` 0.75."""


def _unknown(data: Any, layout: Layout, at: tuple[str, ...]) -> list[tuple[tuple[str, ...], str]]:
    """Every key of ``data`` that ``layout`` does not know, each with the
    known key it reads like ("" for none)."""
    if not isinstance(data, Mapping):
        return []  # the reader's own checks say what a value should be
    found = []
    for key, value in data.items():
        here = (*at, key)
        if key in layout:
            inner = layout[key]
        elif "*" in layout:
            inner = layout["*"]
        else:
            known = [k for k in layout if k != "*"]
            near = difflib.get_close_matches(str(key), known, n=1, cutoff=SPELLING_CUTOFF)
            found.append((here, near[0] if near else ""))
            continue
        if inner is not None:
            found += _unknown(value, inner, here)
    return found


def check_keys(
    manifest: YamlFile, layout: Layout, warn: Callable[[str], None] | None = None
) -> None:
    """Refuse the first key of ``manifest`` that ``layout`` does not know but
    that reads like one it does; tell ``warn`` (default
    :func:`relnav.report.warn`), in one line, of the other unknown keys.

    Raises:
        RelnavError: ``PATH:LINE: logs.NAME.KEY: unknown key (did you mean
            'KEY'?)``.
    """
    found = _unknown(manifest.data, layout, ())
    for at, near in found:
        if near:
            raise RelnavError(
                f"{'.'.join(map(str, at))}: unknown key (did you mean '{near}'?)",
                manifest.path,
                manifest.lines.get(at),
            )
    if found:
        if warn is None:
            from relnav.report import warn
        names = ", ".join(".".join(map(str, at)) for at, _ in found)
        warn(f"{manifest.path}: keys this layout does not read, taken as description: {names}")
