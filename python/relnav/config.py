"""The engine's configuration: a log's ``rig.yaml`` plus an optional override.

The native engine (``relnav._core``) takes one JSON string holding the keys
of docs/engine-api.md. This module builds it:

1. load ``LOG/rig.yaml`` (and the ``--config FILE`` override) with PyYAML's
   safe loader, keeping the line of every key so that errors point into the
   file the user has to fix;
2. deep-merge the override onto the rig (mappings merge key by key, anything
   else — numbers, lists, strings — is replaced whole);
3. check that only the engine's keys appear and that each value has the
   documented type (numbers are finite numbers, antenna lists are lists of
   3-vectors in metres, choices are one of their options);
4. choose ``motion_model: kinematic`` when the key is absent and the log has
   no ``imu.csv`` (with no raw IMU the engine cannot run its strapdown
   prediction);
5. serialise to JSON with every number as a float.

Frames and units are those of the log format (docs/log-format.md): ``requesters_b`` in the MAV body
frame (x forward, y left, z up), ``responders_t`` in the target frame,
``mag_field_w`` in the world frame (z up); lengths in metres.
"""

from __future__ import annotations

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
    "ENGINE_KEYS",
    "YamlFile",
    "engine_config",
    "load_rig",
    "load_yaml",
    "merge",
    "parse_yaml",
    "to_json",
    "validate",
]

# typing's spelling: these aliases are evaluated at run time (Python >= 3.9)
KeyPath = tuple[Union[str, int], ...]
"""Where a value sits in a YAML document: mapping keys and list indices."""

Location = tuple[str, Optional[int]]
"""A file and the 1-based line a value was written on (``None``: unknown)."""


# --------------------------------------------------------------------------
# What a value may be. Each spec turns a YAML value into the engine's value
# or raises _Invalid with the problem (the caller adds file, line and key).
# --------------------------------------------------------------------------


class _Invalid(Exception):
    def __init__(self, problem: str, at: KeyPath = ()) -> None:
        super().__init__(problem)
        self.problem = problem
        self.at = at  # key path below the value being checked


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


def _as_number(value: Any) -> float:
    # bool is an int in Python; YAML's true/yes must not pass as 1.
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _Invalid(f"expected a number, got {_describe(value)}")
    try:
        number = float(value)
    except OverflowError:  # an integer beyond the float range
        raise _Invalid("expected a finite number, got an integer beyond the float range") from None
    if not math.isfinite(number):
        raise _Invalid(f"expected a finite number, got {value!r}")
    return number


@dataclass(frozen=True)
class _Number:
    low: float | None = None
    low_open: bool = False  # True: value must be > low, else >= low
    high: float | None = None
    unit: str = ""

    def check(self, value: Any) -> float:
        number = _as_number(value)
        if self.low is not None:
            too_low = number <= self.low if self.low_open else number < self.low
            if too_low:
                op = ">" if self.low_open else ">="
                raise _Invalid(f"must be {op} {self.low:g}, got {number:g}")
        if self.high is not None and number > self.high:
            raise _Invalid(f"must be <= {self.high:g}, got {number:g}")
        return number


@dataclass(frozen=True)
class _Count:
    """A whole number in [low, high]."""

    low: int
    high: int

    def check(self, value: Any) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _Invalid(f"expected a whole number, got {_describe(value)}")
        if not self.low <= value <= self.high:
            raise _Invalid(f"must be in [{self.low}, {self.high}], got {value}")
        return value


@dataclass(frozen=True)
class _Bool:
    def check(self, value: Any) -> bool:
        if not isinstance(value, bool):
            raise _Invalid(f"expected true or false, got {_describe(value)}")
        return value


@dataclass(frozen=True)
class _Choice:
    options: tuple[str, ...]

    def check(self, value: Any) -> str:
        if value not in self.options:
            wanted = " or ".join(self.options)
            raise _Invalid(f"expected {wanted}, got {_describe(value)}")
        return value


def _vector3(value: Any) -> list[float]:
    if not isinstance(value, list) or len(value) != 3:
        raise _Invalid(f"expected a 3-vector [x, y, z], got {_describe(value)}")
    out = []
    for index, item in enumerate(value):
        try:
            out.append(_as_number(item))
        except _Invalid as exc:
            raise _Invalid(exc.problem, (index,)) from None
    return out


@dataclass(frozen=True)
class _Vector3:
    nonzero: bool = False

    def check(self, value: Any) -> list[float]:
        vector = _vector3(value)
        if self.nonzero and not any(vector):
            raise _Invalid("must not be the zero vector")
        return vector


DUPLICATE_ANTENNA_M = 1e-3
"""Two antennas of one list closer than this, m, are the same antenna listed twice."""


@dataclass(frozen=True)
class _Vector3List:
    def check(self, value: Any) -> list[list[float]]:
        if not isinstance(value, list) or not value:
            raise _Invalid(
                f"expected a non-empty list of [x, y, z] in metres, got {_describe(value)}"
            )
        if len(value) > 256:
            raise _Invalid(f"expected at most 256 antennas, got {len(value)}")
        out = []
        for index, item in enumerate(value):
            try:
                out.append(_vector3(item))
            except _Invalid as exc:
                raise _Invalid(exc.problem, (index, *exc.at)) from None
            for other, earlier in enumerate(out[:-1]):
                if math.dist(earlier, out[-1]) < DUPLICATE_ANTENNA_M:
                    raise _Invalid(
                        f"the same antenna as [{other}] ([{', '.join(f'{c:g}' for c in earlier)}]): "
                        "an antenna "
                        "listed twice makes every range of one of them look wrong",
                        (index,),
                    )
        return out


@dataclass(frozen=True)
class _Matrix:
    """A list of rows of numbers; the shape is checked against the rig later."""

    def check(self, value: Any) -> list[list[float]]:
        if not isinstance(value, list):
            raise _Invalid(f"expected a list of rows of numbers, got {_describe(value)}")
        rows = []
        for i, row in enumerate(value):
            if not isinstance(row, list):
                raise _Invalid(f"expected a row of numbers, got {_describe(row)}", (i,))
            numbers = []
            for j, item in enumerate(row):
                try:
                    numbers.append(_as_number(item))
                except _Invalid as exc:
                    raise _Invalid(exc.problem, (i, j)) from None
            rows.append(numbers)
        return rows


# Ranges as the engine checks them (crates/relnav/src/config.rs), so that a
# bad value is reported here, at its file and line, before the engine sees it.
_NONNEG = _Number(low=0.0)
_POSITIVE = _Number(low=0.0, low_open=True)
_PROBABILITY = _Number(low=0.0, low_open=True, high=1.0)

# The engine's keys, exactly as docs/engine-api.md lists them. A nested dict
# is a mapping of sub-keys; every other value is a spec.
ENGINE_KEYS: dict[str, Any] = {
    "requesters_b": _Vector3List(),
    "responders_t": _Vector3List(),
    "target_height": _Number(),
    "mag_field_w": _Vector3(nonzero=True),
    "range_offsets": _Matrix(),
    "flow_scale": _POSITIVE,
    "motion_model": _Choice(("inertial", "kinematic")),
    "noise": {
        name: _POSITIVE
        for name in (
            "uwb_range",
            "flow",
            "rangefinder",
            "baro",
            "mag",
            "attitude_roll_pitch",
            "attitude_yaw",
            "gyro",
            "accel",
            "gyro_bias_rw",
            "accel_bias_rw",
            "target_accel",
            "kinematic_accel",
            "kinematic_attitude",
            "baro_offset_rw",
            "range_bias_rw",
            "yaw_offset_rw",
            "target_velocity_rw",
            "tdoa",
        )
    }
    | {
        "uwb_range_correlated": _NONNEG,
        "uwb_range_correlation_time": _POSITIVE,
    },
    "filter": {
        "lag": _NONNEG,
        "output_rate": _Number(low=0.0, low_open=True, high=1000.0, unit="Hz"),
        "gate": {
            name: _PROBABILITY
            for name in ("uwb", "flow", "rangefinder", "baro", "mag", "attitude", "tdoa")
        },
        "estimate_range_bias": _Bool(),
        "estimate_target_velocity": _Bool(),
        "estimate_noise": _Bool(),
        "flow_model": _Choice(("full", "augmented")),
        "flow_min_quality": _Number(),
        "flow_min_height": _Number(),
        "rangefinder_max_tilt": _POSITIVE,
        "rangefinder_max_range": _POSITIVE,
        "target_extrapolate": _Bool(),
        "robust": _Choice(("none", "huber", "geman_mcclure", "cauchy")),
        "robust_threshold": _POSITIVE,
        "restart_after": _Count(0, 64),
        "tdoa_robust": _Choice(("none", "huber", "geman_mcclure", "cauchy")),
        "tdoa_robust_threshold": _POSITIVE,
        "estimate_tdoa_offsets": _Bool(),
    },
    "initial": {
        # the last four are the engine's (config.rs), not yet in engine-api.md
        name: _POSITIVE
        for name in (
            "position_sigma",
            "velocity_sigma",
            "attitude_sigma",
            "yaw_sigma",
            "gyro_bias_sigma",
            "accel_bias_sigma",
            "range_bias_sigma",
            "target_velocity_sigma",
        )
    },
}
"""Schema of the engine configuration (docs/engine-api.md)."""

_REQUIRED = ("requesters_b", "responders_t")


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
    require_antennas: bool = True,
) -> dict[str, Any]:
    """Check an engine configuration and return it with numbers as floats.

    Args:
        config: the (merged) configuration.
        sources: key path -> (file, line) for error messages; keys missing
            from it are reported at their nearest located parent, else at
            ``default_path``.
        default_path: the file named when nothing better is known.
        require_antennas: whether ``requesters_b`` and ``responders_t`` must
            be present (they must, in the configuration the engine gets).

    Raises:
        RelnavError: ``FILE:LINE: key: problem`` for an unknown key, a value
            of the wrong type or out of its range, a missing antenna list,
            or a ``range_offsets`` whose shape is not requesters x responders.
    """
    sources = sources or {}
    # Keys of the rig file that belong to the front end, not the engine:
    # checked where they are used (camera: relnav flow, docs/flow.md).
    config = {key: value for key, value in config.items() if key not in FRONT_END_KEYS}

    def fail(at: KeyPath, problem: str) -> RelnavError:
        for depth in range(len(at), 0, -1):
            if at[:depth] in sources:
                path, line = sources[at[:depth]]
                break
        else:
            path, line = default_path, None
        return RelnavError(f"{_key_name(at)}: {problem}", path, line)

    def check(schema: dict[str, Any], value: Any, at: KeyPath) -> dict[str, Any]:
        if not isinstance(value, Mapping):
            raise fail(at, f"expected a mapping of keys, got {_describe(value)}")
        out: dict[str, Any] = {}
        for key, item in value.items():
            here = (*at, key)
            if key not in schema:
                known = ", ".join(schema)
                raise fail(here, f"unknown key (known here: {known})")
            spec = schema[key]
            if isinstance(spec, dict):
                out[key] = check(spec, item, here)
            else:
                try:
                    out[key] = spec.check(item)
                except _Invalid as exc:
                    raise fail((*here, *exc.at), exc.problem) from None
        return out

    checked = check(ENGINE_KEYS, config, ())
    if require_antennas:
        for key in _REQUIRED:
            if key not in checked:
                raise fail((key,), "missing (a list of [x, y, z] antenna positions, m)")
    # An empty list means "all zero", as when the key is absent (the engine's rule).
    if checked.get("range_offsets") and all(key in checked for key in _REQUIRED):
        rows = checked["range_offsets"]
        n_req, n_resp = len(checked["requesters_b"]), len(checked["responders_t"])
        if len(rows) != n_req or any(len(row) != n_resp for row in rows):
            shape = f"{len(rows)} rows of " + "/".join(
                sorted({str(len(row)) for row in rows}) or ["0"]
            )
            raise fail(
                ("range_offsets",),
                f"expected {n_req} rows (requesters_b) of {n_resp} numbers "
                f"(responders_t), got {shape}",
            )
    return checked


# --------------------------------------------------------------------------
# The front end's entry points
# --------------------------------------------------------------------------


_EMPTY_RIG = "requesters_b: missing (the file has no keys: it is empty, or only comments)"
_EMPTY_OVERRIDE = (
    "no keys in the file (empty, or only comments): an override changes nothing; leave it out"
)


def load_rig(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read and check a log's ``rig.yaml``; numbers come back as floats.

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
