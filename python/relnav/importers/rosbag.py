"""Import a ROS bag (ROS 1 ``.bag``, ROS 2 with sqlite3 or MCAP storage) into
relnav's log format, through ``rosbags`` (pure Python; no ROS needed).

A topic map (YAML, docs/rosbag.md) names a topic for each stream::

    rig: rig.yaml               # optional, relative to the map
    time: header                # header stamps (default) or receive (bag time)
    definitions:                # optional: custom message definitions (.msg text)
      uwb_driver/msg/UwbRange: |
        ...
    topics:
      imu:   {topic: /imu, type: sensor_msgs/msg/Imu}
      uwb:   {topic: /uwb, type: uwb_driver/msg/UwbRange, fields: {...}}
      truth: {topic: /vicon, type: geometry_msgs/msg/PoseStamped}

Standard types and what they become (ROS bodies are x forward, y left, z up,
REP 103, as relnav's ``b``; no axis is changed):

- ``sensor_msgs/msg/Imu`` → ``imu`` (angular_velocity, linear_acceleration);
  for ``attitude`` its orientation;
- ``sensor_msgs/msg/Range`` → ``rangefinder``;
- ``sensor_msgs/msg/FluidPressure`` → ``baro``: the ISA pressure altitude
  ``44330.77 (1 − (p / 101325)^0.190263)`` m (its offset is a filter state);
- ``sensor_msgs/msg/MagneticField`` → ``mag``;
- ``geometry_msgs/msg/PoseStamped`` or ``nav_msgs/msg/Odometry`` → ``truth``
  (velocity: the odometry's twist rotated into the world, or central
  differences of the poses), or ``attitude``/``target`` (orientation);
- any other type with ``fields:``: a field path (``a.b.c``, ``-`` in front to
  negate) for every column of the stream but ``t`` — e.g. optical flow;
- ``uwb``: the UWB range message, whose ``fields:`` name the requester id,
  antenna, responder id, range, and optionally the range's error estimate and
  the antenna offsets on both bodies (the layout of ntu-aris ``uwb_driver``'s
  ``UwbRange`` is the packaged example, ``relnav/data/rosbag/uwb_driver.yaml``).
  relnav's requester index is the position of ``(requester id, antenna)`` in
  ``requesters:`` (default: the pairs seen, sorted), its responder index the
  position of the responder id in ``responders:`` (default: sorted). Without
  a ``rig:`` the antenna offsets give ``requesters_b`` and ``responders_t``.

Times are seconds from the earliest imported stamp. Every problem (a topic
not in the bag, a type that differs, a missing field, a stream without
messages) is one :class:`~relnav.errors.RelnavError` line naming the map.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from relnav.errors import RelnavError

__all__ = ["RosbagLog", "import_log", "normalise_type"]

ISA_P0_PA = 101325.0
"""Sea-level standard pressure of the ISA altitude formula, Pa."""

_UWB_FIELDS_REQUIRED = ("requester_id", "responder_id", "range")
_UWB_FIELDS_OPTIONAL = ("antenna", "range_err", "requester_offset", "responder_offset")
_POSE_TYPES = ("geometry_msgs/msg/PoseStamped", "nav_msgs/msg/Odometry")
_STANDARD: dict[str, tuple[str, ...]] = {
    "imu": ("sensor_msgs/msg/Imu",),
    "rangefinder": ("sensor_msgs/msg/Range",),
    "baro": ("sensor_msgs/msg/FluidPressure",),
    "mag": ("sensor_msgs/msg/MagneticField",),
    "truth": _POSE_TYPES,
    "attitude": ("sensor_msgs/msg/Imu", *_POSE_TYPES),
    "target": _POSE_TYPES,
}


@dataclass
class RosbagLog:
    """What was imported: streams (log-format arrays), truth, the rig written,
    and per-stream message counts."""

    streams: dict[str, np.ndarray]
    truth: np.ndarray | None
    rig: dict[str, Any]
    messages: dict[str, int]


def normalise_type(name: str) -> str:
    """``pkg/Type`` (ROS 1 style) → ``pkg/msg/Type``; others unchanged."""
    parts = str(name).strip().split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return "/".join(parts)


class _Map:
    """The topic map, with the line of each key for error messages."""

    def __init__(self, path: Path) -> None:
        from relnav.config import load_yaml

        loaded = load_yaml(path)
        self.path = Path(loaded.path)
        self.data = loaded.data if isinstance(loaded.data, dict) else None
        self.sources = loaded.sources()
        if not self.data:
            raise RelnavError("a topic map must be a mapping with a 'topics:' key", path)

    def fail(self, problem: str, *at: str) -> RelnavError:
        keys = tuple(at)
        while keys and keys not in self.sources:
            keys = keys[:-1]
        line = self.sources.get(keys, (None, None))[1] if keys else None
        return RelnavError(problem, self.path, line)


def _streams() -> dict[str, tuple[str, ...]]:
    from relnav.logio import STREAM_COLUMNS

    return {
        **STREAM_COLUMNS,
        "truth": ("t", "px", "py", "pz", "vx", "vy", "vz", "qw", "qx", "qy", "qz"),
    }


def _field(message: Any, path: str) -> Any:
    value = message
    for part in path.split("."):
        value = getattr(value, part)
    return value


def _number(message: Any, path: str) -> float:
    negate = path.startswith("-")
    value = float(_field(message, path.lstrip("-")))
    return -value if negate else value


def _vector(value: Any) -> list[float]:
    return [float(value.x), float(value.y), float(value.z)]


def _stamp(message: Any) -> float | None:
    header = getattr(message, "header", None)
    if header is None:
        return None
    stamp = header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _check_fields(msg_map: _Map, stream: str, sample: Any, paths: Mapping[str, str]) -> None:
    for column, path in paths.items():
        if not isinstance(path, str):
            raise msg_map.fail(f"{stream}: fields.{column} must be a field name", "topics", stream)
        try:
            _field(sample, path.lstrip("-"))
        except AttributeError:
            parent_path = path.lstrip("-").rsplit(".", 1)
            parent = sample if len(parent_path) == 1 else _field(sample, parent_path[0])
            known = ", ".join(getattr(parent, "__dataclass_fields__", {}) or dir(parent))
            raise msg_map.fail(
                f"{stream}: the message has no field '{path.lstrip('-')}' (fields: {known})",
                "topics",
                stream,
                "fields",
                column,
            ) from None


def import_log(
    bag: str | os.PathLike[str],
    out: str | os.PathLike[str],
    topics: str | os.PathLike[str],
) -> tuple[Path, RosbagLog]:
    """Convert the bag ``bag`` into the log folder ``out`` as the topic map
    ``topics`` says. Returns (the folder, what was imported).

    Raises:
        RelnavError: one line for a bad map, a topic the bag does not have or
            has with another type, a missing field, or a stream with no data.
    """
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore

    bag = Path(bag)
    if not bag.exists():
        raise RelnavError("no such bag (a ROS 1 .bag file or a ROS 2 bag folder)", bag)
    topic_map = _Map(Path(topics))
    data = topic_map.data
    known_keys = {"rig", "time", "definitions", "topics"}
    for key in data:
        if key not in known_keys:
            raise topic_map.fail(
                f"unknown key '{key}' (known: {', '.join(sorted(known_keys))})", key
            )
    entries = data.get("topics")
    if not isinstance(entries, dict) or not entries:
        raise topic_map.fail("'topics:' must map stream names to {topic, type}", "topics")
    streams = _streams()
    for stream in entries:
        if stream not in streams:
            raise topic_map.fail(
                f"unknown stream '{stream}' (known: {', '.join(streams)})", "topics", stream
            )
    if "uwb" not in entries:
        raise topic_map.fail("the map has no 'uwb' topic: relnav needs the UWB ranges", "topics")
    time_source = data.get("time", "header")
    if time_source not in ("header", "receive"):
        raise topic_map.fail("time: must be 'header' or 'receive'", "time")

    typestore = get_typestore(Stores.ROS2_HUMBLE)
    definitions = data.get("definitions") or {}
    if not isinstance(definitions, dict):
        raise topic_map.fail("definitions: must map message types to .msg text", "definitions")
    for name, text in definitions.items():
        try:
            typestore.register(get_types_from_msg(str(text), normalise_type(name)))
        except TypesysError as exc:
            raise topic_map.fail(f"definitions.{name}: {exc}", "definitions", name) from None

    _check_ros1_magic(bag)
    try:
        reader = AnyReader([bag], default_typestore=typestore)
        reader.open()
    except (AnyReaderError, OSError) as exc:
        raise RelnavError(f"cannot read the bag: {exc}", bag) from None
    except (UnicodeDecodeError, ValueError) as exc:  # a damaged bag's header or metadata
        raise RelnavError(f"not a ROS bag, or a damaged one ({exc})", bag) from None
    try:
        return _convert(bag, Path(out), topic_map, entries, streams, reader, time_source)
    finally:
        reader.close()


ROS1_MAGIC = b"#ROSBAG V2.0\n"
"""The first line of a ROS 1 bag file (format 2.0, the one rosbags reads)."""


def _check_ros1_magic(bag: Path) -> None:
    """A ``.bag`` file must start with ``ROS1_MAGIC``: anything else is
    refused here, by name, before the bag reader decodes its first line
    (which it reads whole, however long)."""
    if bag.suffix != ".bag" or not bag.is_file():
        return
    try:
        with open(bag, "rb") as stream:
            head = stream.read(len(ROS1_MAGIC))
    except OSError as exc:
        raise RelnavError(f"cannot read the bag: {exc.strerror or exc}", bag) from None
    if not head:
        raise RelnavError("empty file: not a ROS bag", bag)
    if head.startswith(b"#ROSBAG V") and head != ROS1_MAGIC:
        version = head[len(b"#ROSBAG V") :].split(b"\n")[0].decode("ascii", "replace")
        raise RelnavError(
            f"a ROS bag of format {version}: relnav reads format 2.0 ('#ROSBAG V2.0')", bag
        )
    if head != ROS1_MAGIC:
        raise RelnavError(
            "not a ROS bag: a ROS 1 bag file starts with '#ROSBAG V2.0' (a ROS 2 bag is a "
            "folder with metadata.yaml)",
            bag,
        )


def _convert(
    bag: Path,
    out: Path,
    topic_map: _Map,
    entries: Mapping[str, Any],
    streams: Mapping[str, Sequence[str]],
    reader: Any,
    time_source: str,
) -> tuple[Path, RosbagLog]:
    from relnav.logio import write_log

    in_bag = {}
    for connection in reader.connections:
        in_bag.setdefault(connection.topic, []).append(connection)
    chosen: dict[str, Any] = {}
    for stream, entry in entries.items():
        if not isinstance(entry, dict) or "topic" not in entry or "type" not in entry:
            raise topic_map.fail(f"{stream}: give 'topic:' and 'type:'", "topics", stream)
        topic, msgtype = str(entry["topic"]), normalise_type(entry["type"])
        if topic not in in_bag:
            listed = ", ".join(sorted(in_bag)) or "none"
            raise topic_map.fail(
                f"{stream}: topic {topic} is not in {bag} (its topics: {listed})",
                "topics",
                stream,
                "topic",
            )
        types = sorted({c.msgtype for c in in_bag[topic]})
        if msgtype not in types:
            raise topic_map.fail(
                f"{stream}: topic {topic} carries {', '.join(types)}, the map says {msgtype}",
                "topics",
                stream,
                "type",
            )
        standard = _STANDARD.get(stream, ())
        if stream != "uwb" and msgtype not in standard and "fields" not in entry:
            expected = " or ".join(standard) if standard else "none"
            raise topic_map.fail(
                f"{stream}: relnav reads {expected} for this stream; for {msgtype} give "
                f"'fields:' naming a field for each of {', '.join(streams[stream][1:])}",
                "topics",
                stream,
                "type",
            )
        chosen[stream] = (topic, msgtype, entry)

    # Messages of every chosen topic, deserialised, with their stamps (ns).
    by_topic: dict[str, list[tuple[int, Any]]] = {}
    wanted = [c for s in chosen.values() for c in in_bag[s[0]] if c.msgtype == s[1]]
    for connection, receive_ns, raw in reader.messages(connections=wanted):
        message = reader.deserialize(raw, connection.msgtype)
        stamp = _stamp(message) if time_source == "header" else None
        by_topic.setdefault(connection.topic, []).append(
            (int(receive_ns) if stamp is None else stamp, message)
        )
    counts = {stream: len(by_topic.get(topic, [])) for stream, (topic, _, _) in chosen.items()}
    for stream, count in counts.items():
        if count == 0:
            raise topic_map.fail(
                f"{stream}: topic {chosen[stream][0]} has no messages in {bag}", "topics", stream
            )
    t0 = min(min(ns for ns, _ in by_topic[topic]) for topic, _, _ in chosen.values())

    def seconds(ns: int) -> float:
        return (ns - t0) / 1e9

    rig = _rig(topic_map)
    converted: dict[str, np.ndarray] = {}
    truth = None
    for stream, (topic, msgtype, entry) in chosen.items():
        messages = sorted(by_topic[topic], key=lambda item: item[0])
        if stream == "uwb":
            converted["uwb"], rig = _uwb(topic_map, entry, messages, seconds, rig)
            continue
        rows = _rows(topic_map, stream, msgtype, entry, messages, seconds, streams[stream])
        if stream == "truth":
            truth = rows
        else:
            converted[stream] = rows
    folder = write_log(out, rig, converted, truth)
    return folder, RosbagLog(converted, truth, rig, counts)


def _rig(topic_map: _Map) -> dict[str, Any]:
    if "rig" not in topic_map.data:
        return {}
    path = Path(str(topic_map.data["rig"]))
    if not path.is_absolute():
        path = topic_map.path.parent / path
    from relnav.config import load_rig

    return load_rig(path)


def _quaternion(q: Any) -> list[float]:
    return [float(q.w), float(q.x), float(q.y), float(q.z)]


def _rows(
    topic_map: _Map,
    stream: str,
    msgtype: str,
    entry: Mapping[str, Any],
    messages: list[tuple[int, Any]],
    seconds: Any,
    columns: Sequence[str],
) -> np.ndarray:
    fields = entry.get("fields")
    if fields is not None:
        if not isinstance(fields, dict) or set(fields) != set(columns[1:]):
            raise topic_map.fail(
                f"{stream}: fields: must name exactly {', '.join(columns[1:])}",
                "topics",
                stream,
                "fields",
            )
        _check_fields(topic_map, stream, messages[0][1], fields)
        return np.array(
            [[seconds(ns), *(_number(m, fields[c]) for c in columns[1:])] for ns, m in messages]
        )
    if stream == "imu":
        return np.array(
            [
                [seconds(ns), *_vector(m.angular_velocity), *_vector(m.linear_acceleration)]
                for ns, m in messages
            ]
        )
    if stream == "rangefinder":
        return np.array([[seconds(ns), float(m.range)] for ns, m in messages])
    if stream == "baro":
        return np.array(
            [
                [seconds(ns), 44330.77 * (1.0 - (float(m.fluid_pressure) / ISA_P0_PA) ** 0.190263)]
                for ns, m in messages
            ]
        )
    if stream == "mag":
        return np.array([[seconds(ns), *_vector(m.magnetic_field)] for ns, m in messages])
    if stream in ("attitude", "target"):
        return np.array([[seconds(ns), *_quaternion(_orientation(m))] for ns, m in messages])
    if stream == "truth":
        return _truth(msgtype, messages, seconds)
    raise topic_map.fail(f"{stream}: give 'fields:' for {msgtype}", "topics", stream)


def _orientation(message: Any) -> Any:
    if hasattr(message, "orientation"):
        return message.orientation
    pose = message.pose
    return pose.pose.orientation if hasattr(pose, "pose") else pose.orientation


def _truth(msgtype: str, messages: list[tuple[int, Any]], seconds: Any) -> np.ndarray:
    t = np.array([seconds(ns) for ns, _ in messages])
    if msgtype == "nav_msgs/msg/Odometry":
        poses = [m.pose.pose for _, m in messages]
    else:
        poses = [m.pose for _, m in messages]
    p = np.array([_vector(pose.position) for pose in poses])
    q = np.array([_quaternion(pose.orientation) for pose in poses])
    if msgtype == "nav_msgs/msg/Odometry":
        # twist is in the child (body) frame: rotate it into the world.
        v_b = np.array([_vector(m.twist.twist.linear) for _, m in messages])
        v = np.array([_rotate(qk, vk) for qk, vk in zip(q, v_b)])
    elif len(t) > 1:
        v = np.gradient(p, t, axis=0)
    else:
        v = np.zeros_like(p)
    return np.column_stack([t, p, v, q])


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    w, x, y, z = q / np.linalg.norm(q)
    r = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    return r @ v


def _uwb(
    topic_map: _Map,
    entry: Mapping[str, Any],
    messages: list[tuple[int, Any]],
    seconds: Any,
    rig: dict[str, Any],
) -> tuple[np.ndarray, dict[str, Any]]:
    fields = entry.get("fields")
    if not isinstance(fields, dict):
        raise topic_map.fail(
            "uwb: give 'fields:' naming the message's "
            + ", ".join(_UWB_FIELDS_REQUIRED + _UWB_FIELDS_OPTIONAL),
            "topics",
            "uwb",
        )
    for name in fields:
        if name not in _UWB_FIELDS_REQUIRED + _UWB_FIELDS_OPTIONAL:
            raise topic_map.fail(
                f"uwb: unknown field role '{name}' (known: "
                f"{', '.join(_UWB_FIELDS_REQUIRED + _UWB_FIELDS_OPTIONAL)})",
                "topics",
                "uwb",
                "fields",
                name,
            )
    for name in _UWB_FIELDS_REQUIRED:
        if name not in fields:
            raise topic_map.fail(f"uwb: fields: needs '{name}'", "topics", "uwb", "fields")
    _check_fields(topic_map, "uwb", messages[0][1], fields)
    antenna = fields.get("antenna")
    records = []
    for ns, m in messages:
        requester = (
            int(_field(m, fields["requester_id"])),
            int(_field(m, antenna)) if antenna else 0,
        )
        responder = int(_field(m, fields["responder_id"]))
        records.append((seconds(ns), requester, responder, _number(m, fields["range"]), m))
    max_err = entry.get("max_range_err")
    if max_err is not None and "range_err" in fields:
        records = [r for r in records if _number(r[4], fields["range_err"]) <= float(max_err)]
    requesters = _keys(topic_map, entry, "requesters", sorted({r[1] for r in records}), pair=True)
    responders = _keys(topic_map, entry, "responders", sorted({r[2] for r in records}), pair=False)
    req_index = {key: k for k, key in enumerate(requesters)}
    rsp_index = {key: k for k, key in enumerate(responders)}
    rows = []
    offsets_b: dict[int, list[float]] = {}
    offsets_t: dict[int, list[float]] = {}
    for t, requester, responder, distance, m in records:
        if requester not in req_index or responder not in rsp_index:
            continue  # an antenna the map leaves out
        i, j = req_index[requester], rsp_index[responder]
        rows.append([t, i, j, distance])
        if "requester_offset" in fields:
            offsets_b.setdefault(i, _vector(_field(m, fields["requester_offset"])))
        if "responder_offset" in fields:
            offsets_t.setdefault(j, _vector(_field(m, fields["responder_offset"])))
    if not rows:
        raise topic_map.fail("uwb: no range of the listed antennas", "topics", "uwb")
    rig = dict(rig)
    if "requesters_b" not in rig:
        if len(offsets_b) != len(requesters):
            raise topic_map.fail(
                "uwb: no rig: and no requester_offset for every requester antenna",
                "topics",
                "uwb",
                "fields",
            )
        rig["requesters_b"] = [offsets_b[k] for k in range(len(requesters))]
    if "responders_t" not in rig:
        if len(offsets_t) != len(responders):
            raise topic_map.fail(
                "uwb: no rig: and no responder_offset for every responder",
                "topics",
                "uwb",
                "fields",
            )
        rig["responders_t"] = [offsets_t[k] for k in range(len(responders))]
    return np.array(rows, dtype=np.float64), rig


def _keys(topic_map: _Map, entry: Mapping[str, Any], name: str, seen: list, *, pair: bool) -> list:
    given = entry.get(name)
    if given is None:
        return seen
    if not isinstance(given, list) or not given:
        raise topic_map.fail(f"uwb: {name}: must be a non-empty list", "topics", "uwb", name)
    keys = []
    for item in given:
        try:
            key = (int(item[0]), int(item[1])) if pair else int(item)
        except (TypeError, ValueError, IndexError):
            shape = "[requester id, antenna] pairs" if pair else "responder ids"
            raise topic_map.fail(f"uwb: {name}: must list {shape}", "topics", "uwb", name) from None
        if isinstance(item, float) and not math.isfinite(item):
            raise topic_map.fail(f"uwb: {name}: ids must be integers", "topics", "uwb", name)
        keys.append(key)
    return keys
