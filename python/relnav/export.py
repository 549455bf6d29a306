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

import argparse
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from relnav.errors import RelnavError

__all__ = ["FORMATS", "register", "to_tum", "write_tum"]

FORMATS = ("tum",)
"""Formats ``relnav export`` writes."""

_TUM_COLUMNS = ("t", "px", "py", "pz", "qx", "qy", "qz", "qw")


def register(commands: Any) -> None:
    """Add ``export`` to the sub-command set ``commands``."""
    export = commands.add_parser(
        "export",
        help="write an estimate or a truth as a TUM trajectory (for evo)",
        description="Write an estimate file or a log's truth (a log folder, or a truth CSV) "
        "as a TUM trajectory: 'timestamp tx ty tz qx qy qz qw' per line, p_tb_w and q_wb, "
        "for evo_ape / evo_traj tum. With --at, the estimate is interpolated to the truth's "
        "timestamps, as relnav eval compares them.",
    )
    export.add_argument(
        "source", metavar="FILE", type=Path, help="estimate CSV, truth CSV or log folder"
    )
    export.add_argument("out", metavar="OUT", type=Path, help="trajectory file to write")
    export.add_argument("--format", choices=FORMATS, required=True, help="trajectory format (tum)")
    export.add_argument(
        "--at",
        metavar="TRUTH",
        type=Path,
        help="write the estimate at this truth's timestamps (log folder or truth CSV)",
    )
    export.set_defaults(handler=_cmd_export)


def _cmd_export(args: argparse.Namespace) -> int:
    from relnav.logio import TRUTH_COLUMNS, read_estimate, read_truth

    source: Path = args.source
    out: Path = args.out
    inputs = [source / "truth.csv" if source.is_dir() else source]
    if args.at is not None:
        inputs.append(args.at / "truth.csv" if args.at.is_dir() else args.at)
    for path in inputs:
        if path.exists() and out.exists() and os.path.samefile(path, out):
            raise RelnavError("the output is an input of the command; choose another name", out)

    if source.is_dir():
        values, columns = read_truth(source), list(TRUTH_COLUMNS)
    else:
        values, columns = read_estimate(source)
    times = None if args.at is None else read_truth(args.at)[:, 0]
    rows = to_tum(values, columns, times)
    if len(rows) == 0:
        raise RelnavError(
            f"no truth time of {args.at} lies inside the estimate's time span "
            f"[{values[0, 0]:.6f}, {values[-1, 0]:.6f}] s",
            source,
        )
    write_tum(out, rows)
    print(f"wrote {out} ({len(rows)} poses, TUM: t px py pz qx qy qz qw)")
    return 0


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
    """Write TUM rows atomically (a temporary file renamed over ``path``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    descriptor, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(descriptor, "w", encoding="utf-8", newline="\n") as stream:
            stream.write("# timestamp tx ty tz qx qy qz qw (relnav: p_tb_w [m], q_wb)\n")
            row_format = "%.9f %.9f %.9f %.9f %.9f %.9f %.9f %.9f\n"
            for start in range(0, len(rows), 4096):
                block = rows[start : start + 4096]
                stream.write((row_format * len(block)) % tuple(block.ravel().tolist()))
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return path
