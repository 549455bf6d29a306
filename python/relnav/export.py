"""``relnav export FILE --format tum OUT.tum``: trajectories for other tools.

The TUM trajectory format (one pose a line, ``timestamp tx ty tz qx qy qz
qw``, space separated, ``#`` comments) is what ``evo_ape tum`` and
``evo_traj tum`` read. relnav writes the relative position ``p_tb_w`` (m)
as the translation and ``q_wb`` as the orientation — note TUM's **w-last**
quaternion order, the reverse of relnav's w-first files.

``FILE`` is an estimate file (``relnav run``'s output) or a truth file; a
log folder means its ``truth.csv``. Both hold ``TRUTH_COLUMNS`` first.

``--at TRUTH`` writes the estimate at the truth's timestamps (linearly
interpolated, quaternions normalised after the interpolation, inside the
estimate's time span only), exactly as ``relnav eval`` compares them. evo
pairs poses by nearest timestamp; without ``--at`` an estimate on its own
grid is paired with truth rows up to ``--t_max_diff`` away, which moves the
error by the distance flown in that time.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from relnav.errors import RelnavError

__all__ = ["FORMATS", "export", "to_tum", "write_tum"]

FORMATS = ("tum",)
"""Formats ``relnav export`` writes."""

_TUM_COLUMNS = ("t", "px", "py", "pz", "qx", "qy", "qz", "qw")


def export(
    source: str | os.PathLike[str],
    out: str | os.PathLike[str],
    fmt: str = "tum",
    at: str | os.PathLike[str] | None = None,
) -> int:
    """Write the estimate or truth ``source`` (an estimate CSV, a truth CSV,
    or a log folder: its truth.csv) as a trajectory file ``out``.

    Args:
        fmt: one of :data:`FORMATS`.
        at: a truth (log folder or CSV) whose timestamps the trajectory is
            interpolated to (:func:`to_tum`); None keeps its own rows.

    Returns:
        The number of poses written.

    Raises:
        RelnavError: ``out`` is one of the inputs, an input is not a valid
            estimate or truth, or no time of ``at`` lies in the estimate's span.
    """
    from relnav.logio import TRUTH_COLUMNS, read_estimate, read_truth

    if fmt not in FORMATS:
        raise RelnavError(f"--format: expected one of {', '.join(FORMATS)}, got {fmt!r}")
    source, out = Path(source), Path(out)
    inputs = [source / "truth.csv" if source.is_dir() else source]
    if at is not None:
        at = Path(at)
        inputs.append(at / "truth.csv" if at.is_dir() else at)
    for path in inputs:
        if path.exists() and out.exists() and os.path.samefile(path, out):
            raise RelnavError("the output is an input of the command; choose another name", out)

    if source.is_dir():
        values, columns = read_truth(source), list(TRUTH_COLUMNS)
    else:
        values, columns = read_estimate(source)
    times = None if at is None else read_truth(at)[:, 0]
    rows = to_tum(values, columns, times)
    if len(rows) == 0:
        raise RelnavError(
            f"no truth time of {at} lies inside the estimate's time span "
            f"[{values[0, 0]:.6f}, {values[-1, 0]:.6f}] s",
            source,
        )
    write_tum(out, rows)
    return len(rows)


def to_tum(values: np.ndarray, columns: list[str], times: np.ndarray | None = None) -> np.ndarray:
    """TUM rows ``t, px, py, pz, qx, qy, qz, qw`` of an estimate or truth.

    Args:
        values: (n, k) rows, ``t`` strictly increasing.
        columns: the k names, holding ``t, px, py, pz, qw, qx, qy, qz``.
        times: write the trajectory at these times (inside its span only),
            by linear interpolation; ``None`` keeps its own rows.
    """
    index = {name: k for k, name in enumerate(columns)}
    table = values[:, [index[name] for name in _TUM_COLUMNS]]
    if times is None:
        return table
    t = table[:, 0]
    times = np.asarray(times, dtype=np.float64)
    times = times[(times >= t[0]) & (times <= t[-1])]
    out = np.empty((len(times), len(_TUM_COLUMNS)))
    out[:, 0] = times
    # Quaternions are made one hemisphere before interpolating (q and -q are
    # the same rotation), then normalised.
    quat = table[:, 4:8].copy()
    flip = np.einsum("ij,ij->i", quat[1:], quat[:-1]) < 0
    sign = np.cumprod(np.where(np.concatenate([[False], flip]), -1.0, 1.0))
    quat *= sign[:, None]
    for k in range(1, 4):
        out[:, k] = np.interp(times, t, table[:, k])
    for k in range(4):
        out[:, 4 + k] = np.interp(times, t, quat[:, k])
    norm = np.linalg.norm(out[:, 4:8], axis=1)
    out[:, 4:8] /= np.where(norm > 0, norm, 1.0)[:, None]
    return out


def write_tum(path: str | os.PathLike[str], rows: np.ndarray) -> Path:
    """Write TUM rows atomically (a temporary file renamed over ``path``,
    :func:`relnav.safeio.atomic_file`).

    Raises:
        RelnavError: ``path`` is a folder, or another command is writing it.
    """
    from relnav.safeio import atomic_file

    path = Path(path)
    with atomic_file(path, option="OUT") as stream:
        stream.write("# timestamp tx ty tz qx qy qz qw (relnav: p_tb_w [m], q_wb)\n")
        row_format = "%.9f %.9f %.9f %.9f %.9f %.9f %.9f %.9f\n"
        for start in range(0, len(rows), 4096):
            block = rows[start : start + 4096]
            stream.write((row_format * len(block)) % tuple(block.ravel().tolist()))
    return path
