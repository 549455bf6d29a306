"""The engine's configuration: a log's ``rig.yaml`` plus an optional override.

The native engine (``relnav._core``) takes one JSON string holding the keys
of docs/engine-api.md. This module builds it:

1. load ``LOG/rig.yaml`` (and the ``--config FILE`` override) with PyYAML's
   safe loader, keeping the line of every key so that errors point into the
   file the user has to fix;
2. deep-merge the override onto the rig (mappings merge key by key, anything
   else — numbers, lists, strings — is replaced whole);
3. check it with the engine's own check (``relnav._core.check_config``:
   the schema of crates/relnav/src/config.rs, exported as :func:`schema`),
   which names the first offending key path; the path is located in the
   file, and line, the value came from;
4. choose ``motion_model: kinematic`` when the key is absent and the log has
   no ``imu.csv`` (with no raw IMU the engine cannot run its strapdown
   prediction);
5. serialise to JSON.

Frames and units are those of the log format (docs/log-format.md): ``requesters_b`` in the MAV body
frame (x forward, y left, z up), ``responders_t`` in the target frame,
``mag_field_w`` in the world frame (z up); lengths in metres.
"""

from __future__ import annotations

import functools
import json
import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Optional, Union

import yaml

from relnav.errors import RelnavError

__all__ = [
    "YamlFile",
    "beyond_bound",
    "bound_problem",
    "engine_config",
    "load_rig",
    "load_yaml",
    "merge",
    "parse_yaml",
    "schema",
    "sections",
    "to_json",
    "validate",
]

# typing's spelling: these aliases are evaluated at run time (Python >= 3.9)
KeyPath = tuple[Union[str, int], ...]
"""Where a value sits in a YAML document: mapping keys and list indices."""

Location = tuple[str, Optional[int]]
"""A file and the 1-based line a value was written on (``None``: unknown)."""


# --------------------------------------------------------------------------
# The schema: defined once, in the engine (crates/relnav/src/config.rs)
# --------------------------------------------------------------------------


def _describe(value: Any) -> str:
    if value is None:
        return "nothing"
    if isinstance(value, bool):
        return f"{str(value).lower()} (a boolean)"
    if isinstance(value, str):
        return f"{value!r} (text)"
    if isinstance(value, Mapping):
        return "a mapping"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    return repr(value)


@functools.lru_cache(maxsize=1)
def schema() -> tuple[dict[str, Any], ...]:
    """The engine's configuration keys, in the order of the documentation.

    One dict per key (``relnav._core.config_schema()``): ``key`` (dotted
    path), ``section``, ``name``, ``type`` (``number``, ``count``, ``bool``,
    ``choice``, ``vector3``, ``antennas``, ``pair_matrix``), ``default``
    (None for a required key), ``required``, ``unit``, ``min``,
    ``min_exclusive``, ``max``, ``choices`` and a one-line ``description``.
    """
    from relnav.native import core

    return tuple(json.loads(core().config_schema()))


_PATH_STEP = re.compile(r"([^.\[\]]+)|\[(\d+)\]")


def _key_path(text: str) -> KeyPath:
    """``"responders_t[0][2]"`` -> ``("responders_t", 0, 2)``."""
    if text in ("", "(top level)"):
        return ()
    return tuple(name if name else int(index) for name, index in _PATH_STEP.findall(text))


def _non_finite(value: Any, at: KeyPath) -> tuple[KeyPath, str] | None:
    """The first number JSON cannot carry (NaN, infinity, an integer beyond
    the float range), which the engine therefore never gets to see."""
    if isinstance(value, Mapping):
        items: Any = value.items()
    elif isinstance(value, list):
        items = enumerate(value)
    elif isinstance(value, float) and not math.isfinite(value):
        return at, f"expected a finite number, got {value!r}"
    elif isinstance(value, int) and not isinstance(value, bool) and abs(value) > 2**1023:
        return at, "expected a finite number, got an integer beyond the float range"
    else:
        return None
    for key, item in items:
        found = _non_finite(item, (*at, key))
        if found:
            return found
    return None


@functools.lru_cache(maxsize=1)
def sections() -> frozenset[str]:
    """The schema's sections (``noise``, ``filter``, ``filter.gate``, ...):
    the key paths whose value is a mapping of keys, not a value."""
    names: set[str] = set()
    for key in schema():
        parts = key["section"].split(".") if key["section"] else []
        names.update(".".join(parts[: depth + 1]) for depth in range(len(parts)))
    return frozenset(names)


def _not_a_section(value: Mapping[str, Any], at: KeyPath) -> tuple[KeyPath, str] | None:
    """The first section given something other than a mapping of keys.

    The engine reads its configuration with serde, which takes a list for a
    section field by field, in order (``filter: [1, 2]`` would set
    ``filter.lag`` and ``filter.output_rate``), so a list is refused here,
    before the engine sees it, with the message the engine gives a number."""
    for name, item in value.items():
        here = (*at, name)
        if _key_name(here) not in sections():
            continue
        if not isinstance(item, Mapping):
            return here, f"expected a mapping of keys, got {_describe(item)}"
        found = _not_a_section(item, here)
        if found:
            return found
    return None


@functools.lru_cache(maxsize=1)
def _bounds() -> dict[str, tuple[float, str, str]]:
    """Key -> (bound, unit, what) for the keys of the rig's geometry, by the
    schema's types: the bounds of the same quantities in the log's CSV files
    (:mod:`relnav.logio`), so that no arithmetic overflows on a corrupt value."""
    from relnav.logio import MAX_MAG_FIELD, MAX_POSITION_M, MAX_RANGE_M

    bounds: dict[str, tuple[float, str, str]] = {}
    for key in schema():
        if key["type"] == "antennas" or (
            key["section"] == "" and key["type"] == "number" and key["unit"] == "m"
        ):
            bounds[key["key"]] = (MAX_POSITION_M, "m", "a position")
        elif key["type"] == "pair_matrix" and key["unit"] == "m":
            bounds[key["key"]] = (MAX_RANGE_M, "m", "a range offset")
        elif key["type"] == "vector3":
            bounds[key["key"]] = (MAX_MAG_FIELD, "", "a magnetic field component")
    return bounds


def beyond_bound(value: Any, bound: float, at: KeyPath = ()) -> tuple[KeyPath, float] | None:
    """The first number in ``value`` (a number, or nested lists of them)
    whose magnitude is beyond ``bound``, with where it is; other values
    (text, booleans) are left to the type checks."""
    if isinstance(value, list):
        for index, item in enumerate(value):
            found = beyond_bound(item, bound, (*at, index))
            if found:
                return found
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        try:
            number = float(value)
        except OverflowError:  # an integer beyond the float range
            number = math.inf if value > 0 else -math.inf
        if not abs(number) <= bound:  # NaN too
            return at, number
    return None


def bound_problem(number: float, bound: float, unit: str = "m", what: str = "a position") -> str:
    """The message for a value beyond its physical bound (or not a number)."""
    if math.isnan(number):
        return "expected a finite number, got nan"
    unit = f" {unit}" if unit else ""
    return f"{number:g}{unit} is beyond the physical bound of +-{bound:g}{unit} for {what}"


def _beyond_bounds(config: Mapping[str, Any]) -> tuple[KeyPath, str] | None:
    """The first value of the rig's geometry beyond its physical bound
    (:func:`_bounds`), e.g. an antenna 1e308 m away."""
    for key, (bound, unit, what) in _bounds().items():
        at = _key_path(key)
        value: Any = config
        for step in at:
            value = value.get(step) if isinstance(value, Mapping) else None
        found = beyond_bound(value, bound, at)
        if found:
            where, number = found
            return where, bound_problem(number, bound, unit, what)
    return None


# --------------------------------------------------------------------------
# YAML with line numbers
# --------------------------------------------------------------------------


@dataclass
class YamlFile:
    """A YAML mapping read from a file, with where each key was written.

    Attributes:
        path: the file.
        data: its contents (``safe_load`` semantics; an empty file is ``{}``).
        lines: key path -> 1-based line; for a mapping entry the key's line,
            for a list item the item's line.
    """

    path: str
    data: dict[str, Any]
    lines: dict[KeyPath, int] = field(default_factory=dict)

    def sources(self) -> dict[KeyPath, Location]:
        """Key path -> (file, line), the form :func:`validate` takes."""
        return {key: (self.path, line) for key, line in self.lines.items()}


MAX_YAML_BYTES = 1 << 20
"""Largest YAML file read, bytes: a rig or a spec is a few kB."""
MAX_YAML_DEPTH = 32
"""Deepest nesting of mappings and lists in a YAML file."""
MAX_YAML_ALIASES = 64
"""Most aliases (``*name``) in a YAML file."""
MAX_YAML_VALUES = 200_000
"""Most values a YAML file may expand to, aliases followed."""

_FLOAT_ANY_FORM = re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$")


class _BoundedLoader(yaml.SafeLoader):
    """PyYAML's safe loader with limits on nesting and aliases, and floats in
    every form a person writes (``3e-2`` as well as YAML 1.1's ``3.0e-2``)."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0
        self._aliases = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_YAML_ALIASES:
                raise _YamlLimit(
                    f"more than {MAX_YAML_ALIASES} aliases (*name): refused", self.peek_event()
                )
        self._depth += 1
        try:
            if self._depth > MAX_YAML_DEPTH:
                raise _YamlLimit(
                    f"nested more than {MAX_YAML_DEPTH} levels deep: refused", self.peek_event()
                )
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


_BoundedLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float", _FLOAT_ANY_FORM, list("-+0123456789")
)


class _YamlLimit(Exception):
    def __init__(self, problem: str, event: Any) -> None:
        super().__init__(problem)
        self.problem = problem
        mark = getattr(event, "start_mark", None)
        self.line = None if mark is None else mark.line + 1


def load_yaml(path: str | os.PathLike[str]) -> YamlFile:
    """Read a YAML file whose top level is a mapping (or which is empty).

    The one YAML loader of relnav (rig files, ``--config``, sweep specs,
    camera settings): safe (plain data only), and bounded — at most
    ``MAX_YAML_BYTES``, nested at most ``MAX_YAML_DEPTH`` deep, at most
    ``MAX_YAML_ALIASES`` aliases and ``MAX_YAML_VALUES`` values with the
    aliases expanded — so a hostile file fails fast with one line.

    Raises:
        RelnavError: the file is missing, not a regular file or unreadable,
            too large, is not valid YAML (with the parser's line), breaks a
            limit, repeats a key, or is not a mapping.
    """
    from relnav.safeio import check_input_file

    path = os.fspath(path)
    check_input_file(path, "YAML file")
    try:
        with open(path, "rb") as stream:
            raw = stream.read(MAX_YAML_BYTES + 1)
    except OSError as exc:
        raise RelnavError(f"cannot read: {exc.strerror}", path) from None
    if len(raw) > MAX_YAML_BYTES:
        raise RelnavError(
            f"larger than {MAX_YAML_BYTES // 1024} kB: not a configuration file", path
        )
    return parse_yaml(raw, path)


def parse_yaml(raw: bytes | str, path: str) -> YamlFile:
    """:func:`load_yaml` on the contents of a file named ``path``."""
    if isinstance(raw, str):
        text = raw
    else:
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            line = raw.count(b"\n", 0, exc.start) + 1
            raise RelnavError(
                f"not UTF-8 text (byte {raw[exc.start]:#04x}: {exc.reason})", path, line
            ) from None

    try:
        # A str is checked for control characters here, before any parsing.
        loader = _BoundedLoader(text)
    except yaml.reader.ReaderError as exc:
        raise RelnavError(
            f"invalid YAML: character {exc.character:#04x} is not allowed in YAML",
            path,
            text.count("\n", 0, exc.position) + 1,
        ) from None
    try:
        node = loader.get_single_node()
        if node is not None:
            _count_values(node, path)
        data = None if node is None else loader.construct_document(node)
    except _YamlLimit as exc:
        raise RelnavError(f"invalid YAML: {exc.problem}", path, exc.line) from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        problem = exc.problem or exc.context or "invalid YAML"
        raise RelnavError(
            f"invalid YAML: {problem}", path, None if mark is None else mark.line + 1
        ) from None
    except yaml.YAMLError as exc:
        raise RelnavError(f"invalid YAML: {exc}", path) from None
    except RecursionError:
        raise RelnavError("invalid YAML: nested too deeply", path) from None
    except ValueError as exc:  # a scalar Python will not convert (an int of > 4300 digits)
        problem = "an integer too long to read" if "digits" in str(exc) else str(exc)
        raise RelnavError(f"invalid YAML: {problem[:200]}", path) from None
    finally:
        loader.dispose()

    if data is None:
        return YamlFile(path, {}, {})
    if not isinstance(data, dict):
        raise RelnavError(
            f"expected a mapping of keys at the top level, got {_describe(data)}",
            path,
            node.start_mark.line + 1,
        )
    lines: dict[KeyPath, int] = {}
    _collect_lines(node, (), lines, path)
    return YamlFile(path, data, lines)


def _count_values(root: yaml.Node, path: str) -> None:
    """Refuse a document that expands to more than MAX_YAML_VALUES values
    with its aliases followed (a "billion laughs" file is small until then)."""
    count = 0
    stack = [root]
    while stack:
        node = stack.pop()
        count += 1
        if count > MAX_YAML_VALUES:
            raise RelnavError(
                f"invalid YAML: expands to more than {MAX_YAML_VALUES} values through its "
                "aliases: refused",
                path,
            )
        if isinstance(node, yaml.MappingNode):
            for key, value in node.value:
                stack.append(key)
                stack.append(value)
        elif isinstance(node, yaml.SequenceNode):
            stack.extend(node.value)


def _collect_lines(node: yaml.Node, at: KeyPath, lines: dict[KeyPath, int], path: str) -> None:
    if isinstance(node, yaml.MappingNode):
        seen: dict[Any, int] = {}
        for key_node, value_node in node.value:
            key = key_node.value if isinstance(key_node, yaml.ScalarNode) else None
            line = key_node.start_mark.line + 1
            if key in seen and key is not None:
                raise RelnavError(
                    f"{_key_name((*at, key))}: key repeated (first on line {seen[key]})",
                    path,
                    line,
                )
            seen[key] = line
            if key is not None:
                lines[(*at, key)] = line
                _collect_lines(value_node, (*at, key), lines, path)
    elif isinstance(node, yaml.SequenceNode):
        for index, item in enumerate(node.value):
            lines[(*at, index)] = item.start_mark.line + 1
            _collect_lines(item, (*at, index), lines, path)


def _key_name(at: KeyPath) -> str:
    text = ""
    for part in at:
        if isinstance(part, int):
            text += f"[{part}]"
        else:
            text += f".{part}" if text else str(part)
    return text or "(top level)"


# --------------------------------------------------------------------------
# Merge and validate
# --------------------------------------------------------------------------


def merge(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    """Deep-merge ``override`` onto ``base`` (neither is modified).

    Mappings merge key by key; any other value in ``override`` (a number, a
    string, a list) replaces the one in ``base`` whole.
    """
    merged: dict[str, Any] = dict(base)
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(merged.get(key), Mapping):
            merged[key] = merge(merged[key], value)
        else:
            merged[key] = value
    return merged


def _merge_sources(
    base: dict[KeyPath, Location],
    override: dict[KeyPath, Location],
    base_data: Mapping[str, Any],
    override_data: Mapping[str, Any],
) -> dict[KeyPath, Location]:
    """Where each value of ``merge(base_data, override_data)`` came from."""
    sources = dict(base)

    def visit(b: Any, o: Mapping[str, Any], at: KeyPath) -> None:
        for key, value in o.items():
            here = (*at, key)
            inner = b.get(key) if isinstance(b, Mapping) else None
            if isinstance(value, Mapping) and isinstance(inner, Mapping):
                if here in override:
                    sources[here] = override[here]
                visit(inner, value, here)
            else:  # replaced whole: forget the base's locations below it
                for old in [k for k in sources if k[: len(here)] == here]:
                    del sources[old]
                sources.update({k: v for k, v in override.items() if k[: len(here)] == here})

    visit(base_data, override_data, ())
    return sources


FRONT_END_KEYS = ("camera",)
"""Rig-file keys the front end reads itself; the engine never sees them."""


def validate(
    config: Mapping[str, Any],
    sources: Mapping[KeyPath, Location] | None = None,
    *,
    default_path: str = "<config>",
) -> dict[str, Any]:
    """Check an engine configuration with the engine's own check.

    The engine (serde and ``Config::validate``, from the schema in
    crates/relnav/src/config.rs) names the first offending key path; this
    function only locates that path in the files it came from.

    Args:
        config: the (merged) configuration.
        sources: key path -> (file, line) for error messages; keys missing
            from it are reported at their nearest located parent, else at
            ``default_path``.
        default_path: the file named when nothing better is known.

    Returns:
        The configuration without the front end's own keys (``camera``),
        numbers as floats.

    Raises:
        RelnavError: ``FILE:LINE: key: problem`` for an unknown key, a value
            of the wrong type or out of its range, a missing antenna list,
            or a ``range_offsets`` whose shape is not requesters x responders.
    """
    sources = sources or {}

    def fail(at: KeyPath, problem: str) -> RelnavError:
        for depth in range(len(at), 0, -1):
            if at[:depth] in sources:
                path, line = sources[at[:depth]]
                break
        else:
            path, line = default_path, None
        return RelnavError(f"{_key_name(at)}: {problem}", path, line)

    if not isinstance(config, Mapping):
        raise fail((), f"expected a mapping of keys, got {_describe(config)}")
    # Keys of the rig file that belong to the front end, not the engine:
    # checked where they are used (camera: relnav flow, docs/flow.md).
    checked = {key: value for key, value in config.items() if key not in FRONT_END_KEYS}
    found = _not_a_section(checked, ()) or _non_finite(checked, ()) or _beyond_bounds(checked)
    if found:
        raise fail(*found)
    from relnav.native import core

    problem = core().check_config(to_json(checked))
    if problem is not None:
        key, text = problem
        raise fail(_key_path(key), text)
    return _as_floats(checked)


def _as_floats(config: Mapping[str, Any], section: str = "") -> dict[str, Any]:
    """``config`` with every value of a number-valued key (by the schema's
    types) as a float, so the JSON written carries ``1.0`` for YAML's ``1``."""
    kinds = {key["key"]: key["type"] for key in schema()}
    out: dict[str, Any] = {}
    for name, value in config.items():
        path = f"{section}.{name}" if section else name
        kind = kinds.get(path)
        if isinstance(value, Mapping):
            out[name] = _as_floats(value, path)
        elif kind == "number":
            out[name] = float(value)
        elif kind == "vector3":
            out[name] = [float(c) for c in value]
        elif kind in ("antennas", "pair_matrix"):
            out[name] = [[float(c) for c in row] for row in value]
        else:
            out[name] = value
    return out


# --------------------------------------------------------------------------
# The front end's entry points
# --------------------------------------------------------------------------


_EMPTY_RIG = "requesters_b: missing (the file has no keys: it is empty, or only comments)"
_EMPTY_OVERRIDE = (
    "no keys in the file (empty, or only comments): an override changes nothing; leave it out"
)


def load_rig(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read and check a log's ``rig.yaml``.

    Raises:
        RelnavError: see :func:`load_yaml` and :func:`validate`.
    """
    rig = _load_nonempty(path, _EMPTY_RIG)
    return validate(rig.data, rig.sources(), default_path=rig.path)


def _load_nonempty(path: str | os.PathLike[str], problem: str) -> YamlFile:
    """:func:`load_yaml`, but a file with no keys (empty, or only comments)
    is an error: it is a truncated or wrongly chosen file, not a setting."""
    loaded = load_yaml(path)
    if not loaded.data:
        raise RelnavError(problem, loaded.path)
    return loaded


def engine_config(
    rig_path: str | os.PathLike[str],
    override_path: str | os.PathLike[str] | None = None,
    *,
    has_imu: bool,
) -> dict[str, Any]:
    """The engine configuration for a log: its rig file merged with an override.

    Args:
        rig_path: the log's ``rig.yaml``.
        override_path: a YAML file of engine keys (``--config FILE``) merged
            on top, or ``None``.
        has_imu: whether the log has an ``imu.csv``. When ``motion_model``
            is absent it becomes ``"inertial"`` with an IMU and
            ``"kinematic"`` without one.

    Raises:
        RelnavError: a bad key or value (naming the file it came from), a
            rig or override with no keys at all, or ``motion_model:
            inertial`` for a log without ``imu.csv``.
    """
    rig = _load_nonempty(rig_path, _EMPTY_RIG)
    data, sources = rig.data, rig.sources()
    if override_path is not None:
        override = _load_nonempty(override_path, _EMPTY_OVERRIDE)
        sources = _merge_sources(sources, override.sources(), data, override.data)
        data = merge(data, override.data)
    config = validate(data, sources, default_path=rig.path)

    if "motion_model" not in config:
        config["motion_model"] = "inertial" if has_imu else "kinematic"
    elif config["motion_model"] == "inertial" and not has_imu:
        path, line = sources.get(("motion_model",), (rig.path, None))
        raise RelnavError(
            "motion_model: inertial needs raw IMU data but the log has no imu.csv "
            "(use kinematic, or leave the key out)",
            path,
            line,
        )
    return config


def to_json(config: Mapping[str, Any]) -> str:
    """The JSON string the engine's calls take (``run_batch``, ``Estimator``)."""
    return json.dumps(config, allow_nan=False, separators=(",", ":"))
