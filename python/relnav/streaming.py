"""``relnav run``: a log of any length through the engine in bounded memory.

Each stream's CSV file is read a block at a time by the one reader of the
log format (:class:`relnav.logio.CsvReader`, which checks every row and names
the file and line of a bad one); the blocks of all streams are merged in
time order (a k-way merge: every row up to the earliest last time among the
streams' current blocks goes to the engine, sorted by the engine's event
order) and pushed into ``relnav._core.Estimator`` a block per call. The
engine holds only its reorder window (``filter.lag``) and hands back
estimate rows on its regular grid (one every ``1 / filter.output_rate``
from the first estimate on, exactly as ``run_batch``), which are written as
they come into a temporary file renamed into place at the end. Memory is a
few blocks per stream, whatever the length of the log (docs/benchmarks.md
measures it); speed is that of the whole-log run.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from relnav import config as _config
from relnav.errors import RelnavError
from relnav.logio import CHUNK_BYTES, TRUTH_COLUMNS, CsvReader, check_log_folder
from relnav.native import core as _core
from relnav.plausibility import RangePlausibility, sensor_warnings
from relnav.safeio import atomic_file, input_exists, log_inputs

__all__ = ["StreamResult", "format_rows", "merged_blocks", "stream_run"]

_TIME_DECIMALS = 6
_VALUE_DIGITS = 9


def format_rows(rows: np.ndarray) -> bytes:
    """Estimate rows as CSV lines: ``t`` as ``%.6f`` (a microsecond, also for
    Unix times), the other values as ``%.9g``; formatted by the engine
    (``_core.format_csv_rows``), in C speed without a Python object per value."""
    core = _core()
    if hasattr(core, "format_csv_rows"):
        return bytes(
            core.format_csv_rows(np.ascontiguousarray(rows), _TIME_DECIMALS, _VALUE_DIGITS)
        )
    line = ",".join([f"%.{_TIME_DECIMALS}f"] + [f"%.{_VALUE_DIGITS}g"] * (rows.shape[1] - 1))
    return (((line + "\n") * len(rows)) % tuple(rows.ravel().tolist())).encode()


class StreamResult(dict):
    """What :func:`stream_run` reports: ``rows`` (estimate rows written),
    ``counters`` (per sensor), ``learned`` (what the engine learned: range
    biases and noise scales, see ``Estimator.learned``), ``duration`` (s of log), ``streams``
    (rows read per stream), ``plausibility`` (the range checks' counts),
    ``warnings`` (one line each), ``inputs`` (the files read)."""


def merged_blocks(
    readers: Sequence[CsvReader],
    ranks: Sequence[int],
    uwb_rank: int,
    tdoa_rank: int | None = None,
) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """The rows of every reader in the engine's event order, a block at a time.

    Yields (sensor ranks (n,) int64, rows (n, widest stream) float64): the
    rows of every stream up to the earliest last time of the blocks at hand,
    sorted by (t, sensor rank, requester, responder) as the engine orders
    events (a tdoa row's responder is its pair, responder_a * 2^16 +
    responder_b, as in the engine's order key). Each stream is in time order (the reader checks it), so no later
    block can hold an earlier row.
    """
    width = max(len(reader.names) for reader in readers)
    sources = [reader.chunks() for reader in readers]
    held: list[np.ndarray | None] = [None] * len(readers)
    done = [False] * len(readers)
    while True:
        for k, source in enumerate(sources):
            if held[k] is None and not done[k]:
                block = next(source, None)
                if block is None:
                    done[k] = True
                else:
                    held[k] = block[0]
        active = [k for k in range(len(readers)) if held[k] is not None]
        if not active:
            return
        frontier = min(float(held[k][-1, 0]) for k in active)
        parts: list[tuple[int, np.ndarray]] = []
        for k in active:
            values = held[k]
            cut = int(np.searchsorted(values[:, 0], frontier, side="right"))
            if cut:
                parts.append((ranks[k], values[:cut]))
                held[k] = values[cut:] if cut < len(values) else None
        total = sum(len(part) for _, part in parts)
        rows = np.zeros((total, width))
        codes = np.empty(total, dtype=np.int64)
        start = 0
        for rank, part in parts:
            rows[start : start + len(part), : part.shape[1]] = part
            codes[start : start + len(part)] = rank
            start += len(part)
        is_uwb = codes == uwb_rank
        is_tdoa = codes == tdoa_rank if tdoa_rank is not None else np.zeros(total, dtype=bool)
        requester = np.where(is_uwb | is_tdoa, rows[:, 1], 0.0)
        responder = np.where(is_uwb, rows[:, 2], 0.0)
        if is_tdoa.any():
            responder = np.where(is_tdoa, rows[:, 2] * 65536.0 + rows[:, 3], responder)
        order = np.lexsort((responder, requester, codes, rows[:, 0]))
        yield codes[order], rows[order]


def stream_run(
    log_dir: str | Path,
    out_path: str | Path,
    override: str | Path | None = None,
    *,
    chunk_bytes: int = CHUNK_BYTES,
    progress: bool | None = None,
) -> StreamResult:
    """Run the log folder ``log_dir`` through the engine into ``out_path``.

    The configuration (rig and override) is checked before any log file is
    read; ``out_path`` must not be one of the log's files. ``progress``:
    a progress bar on stderr (None: only on a terminal).

    Raises:
        RelnavError: a missing folder, rig or ``uwb.csv``; a bad header,
            value, antenna index or time going backwards (``file:LINE``);
            a filter that never started (no estimate: nothing is written).
    """
    core = _core()
    log_dir = Path(log_dir)
    check_log_folder(log_dir)
    names = [name for name in core.STREAMS if input_exists(log_dir / f"{name}.csv")]
    engine_config = _config.engine_config(log_dir / "rig.yaml", override, has_imu="imu" in names)
    rig = engine_config
    inputs = log_inputs(log_dir, names) + ([Path(override)] if override is not None else [])
    ranks = {name: k for k, name in enumerate(core.STREAMS)}

    columns = list(core.ESTIMATE_COLUMNS)
    estimator = core.Estimator(_config.to_json(engine_config))
    written = 0
    first_t: float | None = None
    last_t = 0.0
    counts = dict.fromkeys(names, 0)

    with atomic_file(out_path, inputs=inputs, mode="wb") as out:
        readers = [
            CsvReader(
                log_dir / f"{name}.csv", core.STREAMS[name], name, rig, chunk_bytes=chunk_bytes
            )
            for name in names
        ]
        plausibility = RangePlausibility(rig)
        for reader in readers:
            if reader.kind == "uwb":
                reader.on_block = plausibility.add
        total_bytes = sum((log_dir / f"{name}.csv").stat().st_size for name in names)
        bar = _progress(total_bytes, progress)
        out.write((",".join(columns) + "\n").encode())

        def write(rows: np.ndarray) -> None:
            nonlocal written
            if len(rows) == 0:
                return
            bad = ~np.isfinite(rows)
            if bad.any():
                row, column = (int(i) for i in np.argwhere(bad)[0])
                raise RelnavError(
                    f"estimate at t = {float(rows[row, 0])!r} s has {columns[column]} = "
                    f"{rows[row, column]} (the engine produced a non-finite value)",
                    out_path,
                )
            out.write(format_rows(rows))
            written += len(rows)

        by_rank = {ranks[name]: name for name in names}
        try:
            for codes, rows in merged_blocks(
                readers, [ranks[name] for name in names], ranks["uwb"], ranks.get("tdoa")
            ):
                if first_t is None:
                    first_t = float(rows[0, 0])
                last_t = float(rows[-1, 0])
                for rank, count in zip(*np.unique(codes, return_counts=True)):
                    counts[by_rank[int(rank)]] += int(count)
                estimator.push_block(codes, rows)
                write(np.asarray(estimator.take_rows()))
                if bar is not None:
                    bar.update(sum(reader.bytes_read for reader in readers) - bar.n)
            estimator.flush()
            write(np.asarray(estimator.take_rows()))
        finally:
            if bar is not None:
                bar.close()
            for reader in readers:
                reader.close()
        counters = dict(estimator.counters())
        learned = dict(estimator.learned())
        truth_path = log_dir / "truth.csv"
        if input_exists(truth_path):
            # Not an input of the engine, but part of the log: a damaged
            # truth.csv is reported now, not at the first `relnav eval`.
            for _ in CsvReader(
                truth_path, TRUTH_COLUMNS, "truth", chunk_bytes=chunk_bytes
            ).chunks():
                pass
        if written == 0:
            uwb = counters.get("uwb", {})
            raise RelnavError(
                "the filter never started: no burst of ranges gave a multilateration start "
                f"({uwb.get('skipped', 0)} ranges waited for it, {uwb.get('invalid', 0)} "
                "invalid); check rig.yaml's antennas and range_offsets against the ranges",
                log_dir,
            )
    duration = 0.0 if first_t is None else last_t - first_t
    return StreamResult(
        rows=written,
        counters=counters,
        learned=learned,
        duration=duration,
        streams=counts,
        plausibility=plausibility.summary(),
        warnings=plausibility.warnings() + sensor_warnings(counters),
        inputs=[str(path) for path in inputs],
    )


def _progress(total: int, wanted: bool | None) -> Any:
    """A tqdm bar over bytes read, on stderr when it is a terminal; None when
    not wanted."""
    if wanted is False:
        return None
    from tqdm import tqdm

    return tqdm(
        total=total,
        unit="B",
        unit_scale=True,
        desc="reading",
        file=sys.stderr,
        leave=False,
        disable=None,
        delay=2.0,
    )
