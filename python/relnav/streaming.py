"""``relnav run LOG --out EST.csv --stream``: a log of any length in bounded
memory.

The default ``relnav run`` reads every file into memory and runs the engine
once over the whole log (fastest). ``--stream`` instead reads each CSV in
chunks (the standard library's csv reader, no pandas), merges the streams in time order, pushes one
event at a time into the engine (``relnav._core.Estimator``, which holds
only the reorder window, ``filter.lag``) and writes estimate rows as they
come, in blocks. Memory is a few chunks per stream, whatever the length of
the log (docs/benchmarks.md measures it).

Rows are written on the batch run's grid, at most one per
``1 / filter.output_rate``: the engine's latest estimate once it has passed
the next grid time (checked when the events up to ``filter.lag`` later have
been offered, so a row can come a few events after its grid time).
"""

from __future__ import annotations

import argparse
import csv
import heapq
import importlib
import itertools
import math
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from relnav import config as _config
from relnav.errors import RelnavError

__all__ = ["CHUNK_ROWS", "register", "stream_run"]

CHUNK_ROWS = 2_000
"""Rows read at a time from each CSV file."""
_WRITE_BLOCK = 2_000
"""Estimate rows formatted and written at a time."""
_TIME_FORMAT = "%.6f"
_VALUE_FORMAT = "%.9g"


def _core() -> Any:
    import relnav

    try:
        relnav._load_core()
    except ImportError as exc:
        raise RelnavError(str(exc)) from None
    return importlib.import_module("relnav._core")


def _rows(
    path: Path, columns: list[str], chunk_rows: int, n_requesters: int, n_responders: int
) -> Iterator[tuple[float, list[float]]]:
    """(t, row) of one CSV file, in file order, checked as they are read:
    the documented columns first, numbers only, finite, time not going
    backwards, antenna indices inside the rig (uwb).

    Parsed with the standard library's csv reader, a block of rows at a
    time: no pandas, so the whole command stays small in memory."""
    width = len(columns)
    index_columns = {
        "uwb": ((1, n_requesters, "requester"), (2, n_responders, "responder")),
        "tdoa": (
            (1, n_requesters, "requester"),
            (2, n_responders, "responder_a"),
            (3, n_responders, "responder_b"),
        ),
    }.get(path.stem, ())
    with path.open("r", encoding="utf-8", newline="") as handle:
        reader = csv.reader(handle)
        header = [name.strip() for name in next(reader, [])]
        if header[:width] != columns:
            raise RelnavError(
                f"expected the header to start with {', '.join(columns)}, got {', '.join(header)}",
                path,
                1,
            )
        first_line = 2
        previous = -math.inf
        while True:
            block = list(itertools.islice(reader, chunk_rows))
            if not block:
                return
            values = np.empty((len(block), width))
            for k, row in enumerate(block):
                if len(row) < width:
                    raise RelnavError(
                        f"the row has {len(row)} of the {width} columns (cut short?)",
                        path,
                        first_line + k,
                    )
                for c in range(width):
                    try:
                        values[k, c] = float(row[c])
                    except ValueError:
                        raise RelnavError(
                            f"{columns[c]}: not a number: {row[c].strip()!r}", path, first_line + k
                        ) from None
            bad = ~np.isfinite(values)
            if bad.any():
                row_index, column = (int(i) for i in np.argwhere(bad)[0])
                raise RelnavError(
                    f"{columns[column]} is missing or not finite", path, first_line + row_index
                )
            t = values[:, 0]
            steps = np.diff(np.concatenate([[previous], t]))
            if (steps < 0).any():
                row_index = int(np.argmax(steps < 0))
                raise RelnavError("time goes backwards", path, first_line + row_index)
            if index_columns:
                for column, limit, what in index_columns:
                    index = values[:, column]
                    wrong = (index != np.round(index)) | (index < 0) | (index >= limit)
                    if wrong.any():
                        row_index = int(np.argmax(wrong))
                        raise RelnavError(
                            f"unknown {what} {index[row_index]:g}: rig.yaml has "
                            f"{limit} (indices 0..{limit - 1})",
                            path,
                            first_line + row_index,
                        )
            previous = float(t[-1])
            first_line += len(values)
            yield from zip(t.tolist(), values.tolist())


def _tagged(
    rows: Iterator[tuple[float, list[float]]], rank: int, name: str
) -> Iterator[tuple[float, int, str, list[float]]]:
    for t, row in rows:
        yield t, rank, name, row


def stream_run(
    log_dir: str | Path,
    out_path: str | Path,
    override: Path | None = None,
    *,
    chunk_rows: int = CHUNK_ROWS,
) -> tuple[int, dict[str, Any], float]:
    """Stream the log folder ``log_dir`` through the engine into ``out_path``.

    Returns:
        (estimate rows written, per-sensor counters, seconds of log).

    Raises:
        RelnavError: a missing folder, rig or ``uwb.csv``; a bad header,
            value, antenna index or time going backwards (``file:LINE``).
    """
    core = _core()
    log_dir = Path(log_dir)
    if not log_dir.is_dir():
        raise RelnavError("log folder not found", log_dir)
    if not any((log_dir / f"{name}.csv").is_file() for name in ("uwb", "tdoa")):
        raise RelnavError(
            "file not found (every log needs uwb.csv or tdoa.csv)", log_dir / "uwb.csv"
        )
    rig = _config.load_rig(log_dir / "rig.yaml")
    has_imu = (log_dir / "imu.csv").is_file()
    engine_config = _config.engine_config(log_dir / "rig.yaml", override, has_imu=has_imu)
    n_requesters = len(rig["requesters_b"])
    n_responders = len(rig["responders_t"])
    period = 1.0 / float(engine_config.get("filter", {}).get("output_rate", 100.0))
    lag = float(engine_config.get("filter", {}).get("lag", 0.2))

    # Equal times are offered in the engine's sensor order (targets and IMU
    # first), as the batch run sorts them.
    order = {name: k for k, name in enumerate(core.STREAMS)}
    sources = [
        _tagged(
            _rows(log_dir / f"{name}.csv", list(columns), chunk_rows, n_requesters, n_responders),
            order[name],
            name,
        )
        for name, columns in core.STREAMS.items()
        if (log_dir / f"{name}.csv").is_file()
    ]
    events = heapq.merge(*sources, key=lambda event: (event[0], event[1]))

    estimator = core.Estimator(_config.to_json(engine_config))
    columns = list(core.ESTIMATE_COLUMNS)
    formats = [_TIME_FORMAT] + [_VALUE_FORMAT] * (len(columns) - 1)
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    written = 0
    first_t: float | None = None
    last_t = 0.0
    with out_path.open("w", encoding="utf-8", newline="\n") as out:
        out.write(",".join(columns) + "\n")
        block: list[np.ndarray] = []
        next_output = -math.inf
        check_at = -math.inf

        last_written = -math.inf

        def take(row: np.ndarray | None) -> None:
            nonlocal next_output, written, last_written
            # Also at least a microsecond (the written precision of t) apart.
            if row is None or row[0] < next_output or row[0] < last_written + 1e-6:
                return
            block.append(row)
            written += 1
            last_written = float(row[0])
            next_output = (math.floor(row[0] / period) + 1.0) * period
            if len(block) >= _WRITE_BLOCK:
                flush_block()

        def flush_block() -> None:
            if block:
                np.savetxt(out, np.vstack(block), fmt=formats, delimiter=",")
                block.clear()

        push = estimator.push
        for t, _, name, row in events:
            if first_t is None:
                first_t = t
            last_t = t
            push(name, row)
            # The engine fuses an event once `lag` of newer ones have been
            # offered: only then can an estimate past the grid time exist.
            if t >= check_at:
                take(estimator.estimate())
                check_at = next_output + lag
        estimator.flush()
        take(estimator.estimate())
        flush_block()
    duration = 0.0 if first_t is None else last_t - first_t
    return written, dict(estimator.counters()), duration


def register(commands: Any) -> None:
    """Add ``--stream`` to ``relnav run``."""
    run = commands.choices.get("run")
    if run is None:
        return
    run.add_argument(
        "--stream",
        action="store_true",
        help="read the log in chunks and write estimates as they come: bounded memory "
        "for logs of any length (slower than the default whole-log run)",
    )
    run.set_defaults(handler=_streamable(run.get_default("handler")))


def _streamable(
    run_handler: Callable[[argparse.Namespace], int],
) -> Callable[[argparse.Namespace], int]:
    def handler(args: argparse.Namespace) -> int:
        if not getattr(args, "stream", False):
            return run_handler(args)
        if getattr(args, "smooth", False):
            raise RelnavError("run: --stream and --smooth cannot be combined")
        return _cmd_run_stream(args)

    return handler


def _cmd_run_stream(args: argparse.Namespace) -> int:
    from relnav.cli import _format_counters

    written, counters, duration = stream_run(args.log, args.out, args.config)
    print(f"log {args.log}: {duration:.1f} s, streamed")
    print(_format_counters(counters))
    print(f"wrote {args.out} ({written} rows)")
    return 0
