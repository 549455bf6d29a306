"""Integrity of an estimate: is it ever wrong while it says it is right?

Two measures, both against motion capture (or a simulation's truth):

- **Confidently wrong**: a truth row whose position error (truth − estimate,
  the estimate interpolated to the row) is more than
  :data:`WRONG_DISTANCE_M` *and* outside the estimate's own 99.9%
  ellipsoid (``eᵀ P⁻¹ e > χ²⁻¹(0.999; 3)``). A filter that is honest about
  what it does not know never produces such a row, wherever it starts.
- **Protection levels**: with the engine's ``hpl`` and ``vpl`` columns
  (horizontal and vertical, at the integrity risk the engine states), the
  share of rows whose horizontal error exceeds the HPL or whose vertical
  error exceeds the VPL, and how large the levels are against the actual
  99.9% error (a level many times the error it bounds is of no use).

:func:`start_anywhere` measures the first over cut logs: the log's streams
cut to begin ``s`` seconds in, for every ``s`` of ``starts``, the filter run
on each, and the rows scored from :data:`WARMUP_S` after the first estimate
to the end. This is how an estimator started by a user at an arbitrary
moment is judged.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from relnav.errors import RelnavError
from relnav.evaluate import chi2_ppf
from relnav.logio import ESTIMATE_PROTECTION_COLUMNS

__all__ = [
    "DEFAULT_STARTS",
    "ELLIPSOID_PROBABILITY",
    "WARMUP_S",
    "WRONG_DISTANCE_M",
    "cut_streams",
    "format_integrity_table",
    "format_start_anywhere",
    "integrity_rows",
    "run_filter",
    "stanford_plot",
    "start_anywhere",
    "summarize",
]

WRONG_DISTANCE_M = 0.3
"""An error larger than this (3D, m) is wrong enough to matter for a landing."""
ELLIPSOID_PROBABILITY = 0.999
"""The estimate's own confidence region a wrong row must also be outside of."""
WARMUP_S = 20.0
"""Rows are scored from this long after the first estimate (s)."""
DEFAULT_STARTS = (0.0, 10.0, 20.0, 30.0, 40.0, 60.0)
"""Start offsets into each log, s."""

_POSITION = ("px", "py", "pz")
_VARIANCE = ("var_px", "var_py", "var_pz")
_COVARIANCE = {"cov_pxpy": (0, 1), "cov_pxpz": (0, 2), "cov_pypz": (1, 2)}


def cut_streams(streams: Mapping[str, np.ndarray], offset: float) -> dict[str, np.ndarray]:
    """Every stream without its rows before ``offset`` seconds after the
    earliest row of any stream."""
    starts = [float(values[0, 0]) for values in streams.values() if len(values)]
    t0 = min(starts) if starts else 0.0
    return {
        name: np.ascontiguousarray(values[values[:, 0] >= t0 + offset])
        for name, values in streams.items()
    }


def integrity_rows(
    est: np.ndarray, columns: Sequence[str], truth: np.ndarray, since: float | None = None
) -> dict[str, np.ndarray]:
    """Per truth row inside the estimate's span (and from time ``since``,
    absolute s, when given): the error ``e_w`` (truth − estimate, m), the
    interpolated position covariance ``p_w`` (m², w), the error's NEES
    against it, and ``hpl``, ``vpl`` (m) when the estimate has them."""
    index = {str(name): k for k, name in enumerate(columns)}
    est = np.asarray(est, dtype=np.float64)
    truth = np.asarray(truth, dtype=np.float64)
    empty = {
        "t": np.zeros(0),
        "error_w": np.zeros((0, 3)),
        "p_w": np.zeros((0, 3, 3)),
        "nees": np.zeros(0),
    }
    if len(est) == 0 or len(truth) == 0:
        return empty
    t_est = est[:, index["t"]]
    t = truth[:, 0]
    keep = (t >= t_est[0]) & (t <= t_est[-1])
    if since is not None:
        keep &= t >= since
    t = t[keep]
    if len(t) == 0:
        return empty
    interp = {name: np.interp(t, t_est, est[:, k]) for name, k in index.items() if name != "t"}
    error_w = truth[keep, 1:4] - np.column_stack([interp[name] for name in _POSITION])
    p_w = np.zeros((len(t), 3, 3))
    for axis, name in enumerate(_VARIANCE):
        p_w[:, axis, axis] = interp[name]
    for name, (i, j) in _COVARIANCE.items():
        if name in interp:
            p_w[:, i, j] = p_w[:, j, i] = interp[name]
    # A covariance that is not positive definite bounds nothing: its rows
    # count as outside their ellipsoid.
    smallest = np.linalg.eigvalsh(p_w)[:, 0]
    good = smallest > 0
    nees = np.full(len(t), np.inf)
    if good.any():
        solved = np.linalg.solve(p_w[good], error_w[good][:, :, None])[:, :, 0]
        nees[good] = np.einsum("ni,ni->n", error_w[good], solved)
    out = {"t": t, "error_w": error_w, "p_w": p_w, "nees": nees}
    hpl, vpl = ESTIMATE_PROTECTION_COLUMNS
    if hpl in interp and vpl in interp:
        out["hpl"] = interp[hpl]
        out["vpl"] = interp[vpl]
    return out


def stanford_plot(
    est: np.ndarray,
    columns: Sequence[str],
    truth: np.ndarray,
    window: Sequence[float] | None,
    path: str | os.PathLike[str],
    title: str,
) -> Path:
    """Draw the Stanford plot (:func:`relnav.plots.plot_stanford`) of the
    truth rows from ``window[0]`` to ``window[1]`` s after the first truth row
    (None: every row inside the estimate's span).

    Raises:
        RelnavError: the estimate has no ``hpl``, ``vpl`` columns.
    """
    from relnav.plots import plot_stanford

    if "hpl" not in columns or "vpl" not in columns:
        raise RelnavError("the estimate has no hpl, vpl columns: no Stanford plot")
    if window is not None:
        since = truth[:, 0] - truth[0, 0]
        truth = truth[(since >= window[0]) & (since <= window[1])]
    return plot_stanford(integrity_rows(est, columns, truth), path, title)


def summarize(rows: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """Counts and shares of :func:`integrity_rows`: ``n``, ``wrong``
    (confidently wrong rows) and ``wrong_share``; with protection levels
    ``pl_exceeded`` (rows with horizontal error > HPL or vertical > VPL),
    ``pl_exceeded_share``, the 99.9% horizontal and vertical errors, the
    median HPL and VPL, and their ratios (``hpl_ratio``, ``vpl_ratio``:
    median level over the 99.9% error)."""
    error_w, nees = rows["error_w"], rows["nees"]
    n = len(nees)
    limit = chi2_ppf(ELLIPSOID_PROBABILITY, 3)
    wrong = int(
        np.count_nonzero((np.linalg.norm(error_w, axis=1) > WRONG_DISTANCE_M) & (nees > limit))
    )
    out: dict[str, Any] = {"n": n, "wrong": wrong, "wrong_share": wrong / n if n else None}
    if "hpl" in rows and n:
        horizontal = np.hypot(error_w[:, 0], error_w[:, 1])
        vertical = np.abs(error_w[:, 2])
        exceeded = int(np.count_nonzero((horizontal > rows["hpl"]) | (vertical > rows["vpl"])))
        h999 = float(np.quantile(horizontal, ELLIPSOID_PROBABILITY))
        v999 = float(np.quantile(vertical, ELLIPSOID_PROBABILITY))
        hpl, vpl = float(np.median(rows["hpl"])), float(np.median(rows["vpl"]))
        out.update(
            {
                "pl_exceeded": exceeded,
                "pl_exceeded_share": exceeded / n,
                "horizontal_error_999": h999,
                "vertical_error_999": v999,
                "hpl_median": hpl,
                "vpl_median": vpl,
                "hpl_ratio": hpl / h999 if h999 > 0 else None,
                "vpl_ratio": vpl / v999 if v999 > 0 else None,
            }
        )
    return out


def start_anywhere(
    run: Callable[[Mapping[str, np.ndarray]], tuple[np.ndarray, Sequence[str]]],
    streams: Mapping[str, np.ndarray],
    truth: np.ndarray,
    starts: Sequence[float] = DEFAULT_STARTS,
    airborne: Sequence[float] | None = None,
) -> dict[str, Any]:
    """Run the filter on the log cut at every offset of ``starts`` (s) and
    score each run from :data:`WARMUP_S` after its first estimate.

    Args:
        run: streams -> (estimate rows, their column names); the filter.
        streams: the log's streams.
        truth: its truth rows (``t, px, py, pz, ...``).
        starts: offsets, s from the log's earliest row; an offset that leaves
            no scored truth row is reported with ``n`` 0.
        airborne: the log's airborne window ``(from, to)``, absolute s, when
            it has one: the rows inside it are also counted apart.

    Returns:
        ``{"starts": [{"start", **summarize}, ...], "n", "wrong",
        "wrong_share", "pl_exceeded", "pl_exceeded_share"}`` (the totals over
        every start; the PL keys only when the estimate has the columns),
        with ``airborne``: ``"n_airborne"``, ``"wrong_airborne"``.
    """
    per_start = []
    totals = {"n": 0, "wrong": 0, "pl_exceeded": 0, "n_airborne": 0, "wrong_airborne": 0}
    has_pl = False
    for offset in starts:
        cut = cut_streams(streams, float(offset))
        est, columns = run(cut)
        est = np.asarray(est)
        since = float(est[0, 0]) + WARMUP_S if len(est) else None
        rows = integrity_rows(est, columns, truth, since)
        if since is None:
            rows = {"error_w": np.zeros((0, 3)), "nees": np.zeros(0)}
        summary = summarize(rows)
        if airborne is not None:
            t = rows.get("t", np.zeros(0))
            inside = (t >= airborne[0]) & (t <= airborne[1])
            in_air = summarize({"error_w": rows["error_w"][inside], "nees": rows["nees"][inside]})
            summary["n_airborne"], summary["wrong_airborne"] = in_air["n"], in_air["wrong"]
            totals["n_airborne"] += in_air["n"]
            totals["wrong_airborne"] += in_air["wrong"]
        per_start.append({"start": float(offset), **summary})
        totals["n"] += summary["n"]
        totals["wrong"] += summary["wrong"]
        if "pl_exceeded" in summary:
            has_pl = True
            totals["pl_exceeded"] += summary["pl_exceeded"]
    n = totals["n"]
    out: dict[str, Any] = {
        "starts": per_start,
        "n": n,
        "wrong": totals["wrong"],
        "wrong_share": totals["wrong"] / n if n else None,
    }
    if has_pl:
        out["pl_exceeded"] = totals["pl_exceeded"]
        out["pl_exceeded_share"] = totals["pl_exceeded"] / n if n else None
    if airborne is not None:
        out["n_airborne"] = totals["n_airborne"]
        out["wrong_airborne"] = totals["wrong_airborne"]
    return out


def _integrity_cells(result: Mapping[str, Any]) -> list[str]:
    """An evaluation's (:func:`relnav.evaluate.evaluate`) NEES with its band,
    error > PL share, and HPL and VPL against the 99.9% errors, as cells."""
    nees = result.get("nees_mean")
    band = result.get("nees_band")
    nees_cell = "–" if nees is None else f"{nees:.2f} [{band[0]:.2f}, {band[1]:.2f}]"
    integrity = result.get("integrity") or {}
    if integrity.get("pl_exceeded") is None:
        return [nees_cell, "–", "–", "–"]
    return [
        nees_cell,
        f"{100.0 * integrity['pl_exceeded_share']:.2f}%",
        f"{integrity['hpl_median']:.3f} / {integrity['horizontal_error_999']:.3f}",
        f"{integrity['vpl_median']:.3f} / {integrity['vertical_error_999']:.3f}",
    ]


def format_integrity_table(evals: Mapping[str, Mapping[str, Mapping[str, Any]]]) -> list[str]:
    """The reports' "Integrity" section, as Markdown lines: per log name,
    the filter's and the smoother's evaluations (``evals[name]["filter"]``,
    ``["smoother"]``, from :func:`relnav.evaluate.evaluate`)."""
    lines = [
        "## Integrity",
        "",
        (
            "Over the same windows: NEES (3 dof; 95% band of a consistent filter in brackets), the "
            "rows whose horizontal error exceeds the horizontal protection level or whose vertical "
            "error exceeds the vertical one (integrity risk 1e-3 per row, half each), and the "
            "median protection levels against the actual 99.9% errors (Stanford plots: "
            "`figures/NAME_stanford.png`)."
        ),
        "",
        (
            "| log | filter NEES | error > PL | HPL / 99.9% error [m] | VPL / 99.9% error [m] | "
            "smoother NEES | error > PL | HPL / 99.9% error [m] | VPL / 99.9% error [m] |"
        ),
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, by_estimator in evals.items():
        cells = [c for key in ("filter", "smoother") for c in _integrity_cells(by_estimator[key])]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def run_filter(config_json: str, streams: Mapping[str, np.ndarray]) -> tuple[np.ndarray, list[str]]:
    """The causal filter on ``streams`` with the engine configuration
    ``config_json``: (estimate rows, their column names), the ``run`` that
    :func:`start_anywhere` takes (bind the configuration with
    ``functools.partial``)."""
    from relnav.native import core as _core

    core = _core()
    est, _ = core.run_batch(config_json, dict(streams))
    return np.asarray(est), list(core.ESTIMATE_COLUMNS)


def _share(value: float | None) -> str:
    return "–" if value is None else f"{100.0 * value:.2f}%"


def format_start_anywhere(results: Mapping[str, Mapping[str, Any]]) -> str:
    """A Markdown table of :func:`start_anywhere` results by log name; when
    any log has an airborne window, two more columns: its rows inside that
    window, and how many of them are confidently wrong."""
    split = any("n_airborne" in result for result in results.values())
    header = (
        "| log or scenario | starts [s] | rows | confidently wrong | share | error > PL | share |"
    )
    rule = "|---|---|---|---|---|---|---|"
    if split:
        header += " rows in the air | confidently wrong there |"
        rule += "---|---|"
    lines = [header, rule]
    total_n = total_wrong = total_pl = total_air = total_air_wrong = 0
    for name, result in results.items():
        starts = ", ".join(f"{s['start']:g}" for s in result["starts"])
        pl = result.get("pl_exceeded")
        line = (
            f"| {name} | {starts} | {result['n']} | {result['wrong']} | "
            f"{_share(result['wrong_share'])} | {'–' if pl is None else pl} | "
            f"{_share(result.get('pl_exceeded_share'))} |"
        )
        if split:
            air = result.get("n_airborne")
            line += " – | – |" if air is None else f" {air} | {result['wrong_airborne']} |"
            total_air += air or 0
            total_air_wrong += result.get("wrong_airborne") or 0
        lines.append(line)
        total_n += result["n"]
        total_wrong += result["wrong"]
        total_pl += pl or 0
    total = (
        f"| all | | {total_n} | {total_wrong} | {_share(total_wrong / total_n if total_n else None)} "
        f"| {total_pl} | {_share(total_pl / total_n if total_n else None)} |"
    )
    if split:
        total += f" {total_air} | {total_air_wrong} |"
    lines.append(total)
    return "\n".join(lines)
