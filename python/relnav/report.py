"""What the commands tell the user about a run: the log read, the engine's
per-sensor counters, warnings, and results written as JSON.

One module for every command, so that ``relnav run``, ``relnav run
--smooth`` and ``relnav demo`` describe a log and its counters in the same
words and columns. Results go to stdout, warnings to stderr.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from relnav.logio import Log

__all__ = [
    "describe_log",
    "describe_streams",
    "format_counters",
    "print_run_summary",
    "warn",
    "write_json",
]


def describe_streams(
    path: str | Path, duration: float, rows: Mapping[str, int], truth: int | None = None
) -> str:
    """One line: the log, the seconds it spans and the rows of each stream
    (``log LOG: 12.3 s; rows: uwb 1000, imu 5000``)."""
    parts = [f"{name} {count}" for name, count in rows.items()]
    if truth is not None:
        parts.append(f"truth {truth}")
    return f"log {path}: {duration:.1f} s; rows: {', '.join(parts)}"


def describe_log(log: Log) -> str:
    """:func:`describe_streams` of a log read whole, its truth rows included."""
    t_first = min(values[0, 0] for values in log.streams.values())
    t_last = max(values[-1, 0] for values in log.streams.values())
    rows = {name: len(values) for name, values in log.streams.items()}
    truth = None if log.truth is None else len(log.truth)
    return describe_streams(log.path, t_last - t_first, rows, truth)


def format_counters(counters: Mapping[str, Mapping[str, int]]) -> str:
    """The engine's per-sensor counters as a small table, one sensor a row,
    then a line on what the hypothesis bank and the fault monitor did."""
    integrity = counters.get("integrity")
    counters = {name: row for name, row in counters.items() if name != "integrity"}
    known = ["fused", "gated", "late", "invalid"]
    extra = sorted({key for row in counters.values() for key in row} - set(known))
    keys = known + extra
    width = max([len("sensor"), *(len(name) for name in counters)])
    lines = [f"{'sensor':<{width}}" + "".join(f"  {key:>8}" for key in keys)]
    for name, row in counters.items():
        lines.append(f"{name:<{width}}" + "".join(f"  {row.get(key, 0):>8}" for key in keys))
    if integrity:
        lines.append(
            "integrity: "
            + ", ".join(f"{key.replace('_', ' ')} {value}" for key, value in integrity.items())
        )
    return "\n".join(lines)


def warn(message: str) -> None:
    """A warning: one line ``relnav: warning: ...`` on stderr."""
    print(f"relnav: warning: {message}", file=sys.stderr, flush=True)


def print_run_summary(log_dir: str | Path, out: str | Path, result: Mapping[str, Any]) -> None:
    """``relnav run``'s report of :func:`relnav.streaming.stream_run`'s
    result: the log's length and rows, the counters, each warning (stderr)
    and the estimate file written."""
    print(describe_streams(log_dir, result["duration"], result["streams"]))
    print(format_counters(result["counters"]))
    for message in result["warnings"]:
        warn(message)
    print(f"wrote {out} ({result['rows']} rows)")


def write_json(path: Path, result: Mapping[str, Any], inputs: Sequence[Path] = ()) -> None:
    """``result`` as indented JSON, atomically (``--json``: never one of ``inputs``)."""
    from relnav.safeio import atomic_file

    with atomic_file(path, inputs=inputs, option="--json") as stream:
        stream.write(json.dumps(result, indent=2, allow_nan=False) + "\n")
