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
    "format_learned",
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
    counters = {name: row for name, row in counters.items() if name not in ("integrity", "learned")}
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


def format_learned(learned: Mapping[str, Any]) -> str:
    """What the engine learned and used: the per-pair range biases (± σ)
    and how they were handled, the noise σ of each sensor as a factor of the
    configured one, whether the target's velocity was estimated, and the
    flow scale factor when it was."""
    mode = learned.get("range_bias", "off")
    how = {
        "calibrated": "not estimated: the rig's range_offsets are used",
        "learned": "estimated online (used)",
        "held": "estimated online, but held at their prior (the MAV never moved "
        "1 m once its position was known to 1 m): their uncertainty is in the estimate",
        "off": "not estimated, and no range_offsets given",
    }.get(mode, mode)
    if mode == "held" and learned.get("range_bias_common"):
        how = (
            "estimated online: each requester's common part learned, the pairs' own parts held "
            "at their prior (the MAV never moved 1 m once its position was known to 1 m): their "
            "uncertainty is in the estimate"
        )
    lines = [f"range biases: {how}"]
    pairs = learned.get("range_biases") or []
    if pairs:
        lines.append(
            "  "
            + ", ".join(
                f"{p['requester']}-{p['responder']} {p['bias']:+.3f}±{p['sigma']:.3f}"
                for p in pairs
            )
            + " m"
        )
    noise = learned.get("noise") or {}
    if learned.get("noise_estimated") and noise:
        lines.append(
            "noise (σ learned online, × configured; used): "
            + ", ".join(
                f"{name} ×{row['sigma_factor']:.2f} ({row['measurements']})"
                for name, row in noise.items()
            )
        )
    elif learned.get("noise_estimated"):
        lines.append("noise: estimated online, nothing learned yet (configured σ used)")
    else:
        lines.append("noise: as configured (filter.estimate_noise off)")
    lines.append(
        "target velocity: "
        + ("estimated" if learned.get("target_velocity") else "not estimated (static target)")
    )
    flow_scale = learned.get("flow_scale")
    if flow_scale:
        lines.append(
            f"flow scale: × {flow_scale['factor']:.3f} ± {flow_scale['sigma']:.3f} of the rig's "
            "(estimated online, used)"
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
    print(format_learned(result["learned"]))
    for message in result["warnings"]:
        warn(message)
    print(f"wrote {out} ({result['rows']} rows)")


def write_json(path: Path, result: Mapping[str, Any], inputs: Sequence[Path] = ()) -> None:
    """``result`` as indented JSON, atomically (``--json``: never one of ``inputs``)."""
    from relnav.safeio import atomic_file

    with atomic_file(path, inputs=inputs, option="--json") as stream:
        stream.write(json.dumps(result, indent=2, allow_nan=False) + "\n")
