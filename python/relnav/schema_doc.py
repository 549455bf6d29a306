"""The docs' configuration key tables, generated from the engine's schema.

``python scripts/config_docs.py`` (:func:`refresh`) rewrites the text between the marker
comments ``<!-- config-keys:table:begin -->`` / ``...:end -->`` (a Markdown
table, docs/log-format.md) and ``<!-- config-keys:block:begin -->`` /
``...:end -->`` (a YAML-like listing, docs/engine-api.md) in every file
under ``docs/``; ``--check`` only reports the files that differ (exit 1).
The schema is the engine's (crates/relnav/src/config.rs, exported as
:func:`relnav.config.schema`), so a key, default, range or unit changes in
one place and the docs follow.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from relnav.config import schema

__all__ = ["refresh", "render", "render_block", "render_table", "update"]

_MARKERS = re.compile(
    r"(<!-- config-keys:(?P<style>table|block):begin -->\n)(?P<body>.*?)"
    r"(<!-- config-keys:(?P=style):end -->)",
    re.DOTALL,
)


def _number(value: float) -> str:
    return repr(float(value))


def _default(key: dict[str, Any]) -> str:
    value = key["default"]
    if key["required"]:
        return "required"
    if key["type"] == "bool":
        return "true" if value else "false"
    if key["type"] == "auto_bool":
        return "automatic" if value is None else ("true" if value else "false")
    if key["type"] == "number":
        return _number(value)
    if key["type"] == "count":
        return str(value)
    if key["type"] == "vector3":
        return "[" + ", ".join(_number(c) for c in value) + "]"
    if key["type"] == "pair_matrix":
        return "all zero" if not value else str(value)
    return str(value)


def _type(key: dict[str, Any]) -> str:
    kind = key["type"]
    if kind == "number":
        low, high = key["min"], key["max"]
        if low is not None and high is not None:
            return f"number in {'(' if key['min_exclusive'] else '['}{low:g}, {high:g}]"
        if low is not None:
            return f"number {'>' if key['min_exclusive'] else '>='} {low:g}"
        if high is not None:
            return f"number <= {high:g}"
        return "number"
    if kind == "count":
        return f"whole number {key['min']:g}–{key['max']:g}"
    if kind == "bool":
        return "`true` or `false`"
    if kind == "auto_bool":
        return "`true`, `false` or left out"
    if kind == "choice":
        words = [f"`{c}`" for c in key["choices"]]
        return ", ".join(words[:-1]) + " or " + words[-1]
    if kind == "vector3":
        return "`[x, y, z]`, not zero"
    if kind == "antennas":
        return "non-empty list of distinct `[x, y, z]`"
    if kind == "pair_matrix":
        return "n_requesters × n_responders numbers"
    return kind


def render_table(keys: Sequence[dict[str, Any]] | None = None) -> str:
    """The Markdown table of every key: key, type, unit, meaning [default]."""
    keys = schema() if keys is None else keys
    lines = ["| key | type | unit | meaning [default] |", "|---|---|---|---|"]
    for key in keys:
        unit = key["unit"] or "–"
        lines.append(
            f"| `{key['key']}` | {_type(key)} | {unit} | {key['description']} [{_default(key)}] |"
        )
    return "\n".join(lines) + "\n"


def render_block(keys: Sequence[dict[str, Any]] | None = None) -> str:
    """The keys as a fenced YAML-like listing with their defaults."""
    keys = schema() if keys is None else keys
    lines = ["```"]
    opened: list[str] = []
    for key in keys:
        section = key["section"].split(".") if key["section"] else []
        common = 0
        while common < min(len(section), len(opened)) and section[common] == opened[common]:
            common += 1
        for depth in range(common, len(section)):
            lines.append("  " * depth + f"{section[depth]}:")
        opened = section
        head = "  " * len(section) + f"{key['name']}: {_default(key)}"
        unit = f"{key['unit']}, " if key["unit"] else ""
        lines.append(f"{head:<40}{unit}{key['description']}")
    lines.append("```")
    return "\n".join(lines) + "\n"


def render(style: str) -> str:
    """The generated text for a marker pair of ``style`` (table or block)."""
    return render_table() if style == "table" else render_block()


def update(text: str) -> str:
    """``text`` with every marked key table regenerated."""
    return _MARKERS.sub(
        lambda m: m.group(1) + render(m.group("style")) + m.group(4),
        text,
    )


def refresh(docs: Path, check: bool = False) -> list[Path]:
    """Regenerate the marked key tables of every ``docs/*.md`` file.

    Returns the files that differed from the schema; with ``check`` they are
    only reported, not rewritten (each rewrite is atomic).
    """
    stale = []
    for path in sorted(Path(docs).glob("*.md")):
        text = path.read_text(encoding="utf-8")
        if not _MARKERS.search(text):
            continue
        fresh = update(text)
        if fresh != text:
            stale.append(path)
            if not check:
                tmp = path.with_suffix(".md.tmp")
                tmp.write_text(fresh, encoding="utf-8")
                tmp.replace(path)
    return stale
