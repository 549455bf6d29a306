"""A log read whole and run through the engine: the whole-log batch run and
the RTS-smoothed run (``relnav run --smooth``).

The default ``relnav run`` streams the log in bounded memory instead
(:func:`relnav.streaming.stream_run`); both give the same filtered estimate.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from relnav import config as _config
from relnav.native import core as _core

if TYPE_CHECKING:
    from relnav.logio import Log

__all__ = ["LoadedRun", "load_run", "run_log", "run_smoothed"]


def run_log(log: Log, override: Path | None) -> tuple[np.ndarray, list[str], dict[str, Any]]:
    """Build the log's engine configuration and run the whole log.

    Returns:
        (estimate rows, their column names, the engine's per-sensor counters).
    """
    engine_config = _config.engine_config(
        log.path / "rig.yaml", override, has_imu="imu" in log.streams
    )
    core = _core()
    est, counters = core.run_batch(_config.to_json(engine_config), log.streams)
    return np.asarray(est), list(core.ESTIMATE_COLUMNS), counters


@dataclass
class LoadedRun:
    """A log read for a whole-log run, with its checked configuration.

    Attributes:
        log: the log.
        engine_config: the rig merged with the override, checked.
        inputs: the files read (the output must be none of them).
    """

    log: Log
    engine_config: dict[str, Any]
    inputs: list[Path]


def load_run(log_dir: Path, out_path: Path, override: Path | None) -> LoadedRun:
    """Check the log folder, refuse ``out_path`` if it is one of the log's
    files, check the configuration (before any log file is read), then read
    the log."""
    from relnav.logio import STREAM_COLUMNS, check_log_folder, read_log
    from relnav.safeio import input_exists, log_inputs, refuse_inputs

    check_log_folder(log_dir)
    inputs = log_inputs(log_dir, STREAM_COLUMNS) + ([override] if override else [])
    refuse_inputs(out_path, inputs)
    engine_config = _config.engine_config(
        log_dir / "rig.yaml", override, has_imu=input_exists(log_dir / "imu.csv")
    )
    return LoadedRun(read_log(log_dir), engine_config, inputs)


def run_smoothed(run: LoadedRun, out_path: Path) -> dict[str, Any]:
    """Filter and RTS-smooth the whole log, write the smoothed estimate.

    Returns:
        ``rows`` (estimate rows written) and ``counters`` (per sensor).
    """
    from relnav.logio import write_estimate

    core = _core()
    _, smoothed, counters = core.run_batch_smoothed(
        _config.to_json(run.engine_config), run.log.streams
    )
    write_estimate(out_path, np.asarray(smoothed), list(core.ESTIMATE_COLUMNS), inputs=run.inputs)
    return {"rows": len(smoothed), "counters": counters}
