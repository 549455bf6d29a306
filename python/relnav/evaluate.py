"""Accuracy of an estimate against motion capture, as the paper reports it.

The paper's tables give, per axis of the relative position p_tb_w (the MAV
relative to the target, world frame, m), the RMSE and the standard deviation
of the error ``truth − estimate``. Here the estimate is linearly
interpolated to each truth row's time; truth rows outside the estimate's
time span are dropped, and a window ``[a, b]`` in seconds from the first
truth row's time (the convention of the paper's scripts and of
``shared/data/icra2018/MANIFEST.yaml``) selects the rows evaluated.

When the estimate carries its position covariance (``var_px, var_py,
var_pz`` and, if present, ``cov_pxpy, cov_pxpz, cov_pypz``) the normalized
estimation error squared ``NEES = eᵀ P⁻¹ e`` (3 degrees of freedom) tests
whether the filter's claimed uncertainty is honest. Errors of a filter are
strongly correlated over a fraction of a second, so averaging every 35 Hz
sample and comparing with the band for that many *independent* samples
would reject every real filter. The test therefore counts the independent
samples the series is worth, ``n_ind = n / tau`` with ``tau`` its integrated
autocorrelation time, and compares the mean NEES with the
two-sided 95% band of the mean of ``n_ind`` independent χ²(3) variables,
``[χ²⁻¹(0.025; 3 n_ind), χ²⁻¹(0.975; 3 n_ind)] / n_ind``.

The scoring itself is the engine's (``relnav::metrics``, the same code the
simulator's scores use): error statistics, the NEES, the independent
samples and the χ² band; this module selects and interpolates the rows.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from relnav.errors import RelnavError
from relnav.native import core as _core

__all__ = [
    "chi2_ppf",
    "effective_sample_size",
    "evaluate",
    "format_table",
]

_POSITION = ("px", "py", "pz")
_VARIANCE = ("var_px", "var_py", "var_pz")
# (row, column) of the 3x3 position covariance each off-diagonal column fills
_COVARIANCE = {"cov_pxpy": (0, 1), "cov_pxpz": (0, 2), "cov_pypz": (1, 2)}


def __getattr__(name: str) -> Any:
    if name == "NEES_BAND_PROBABILITY":
        # Two-sided probability of the NEES consistency band
        # (relnav::metrics::NEES_BAND_PROBABILITY).
        return _core().NEES_BAND_PROBABILITY
    raise AttributeError(f"module 'relnav.evaluate' has no attribute {name!r}")


def chi2_ppf(probability: float, dof: float) -> float:
    """Quantile of the chi-square distribution with ``dof`` degrees of freedom
    (``relnav::metrics::chi2_quantile``: Wilson–Hilferty's approximation for
    ``dof >= 30``, else bisection to 1e-12 relative).

    Raises:
        ValueError: ``probability`` outside (0, 1) or ``dof <= 0``.
    """
    return float(_core().chi2_quantile(float(probability), float(dof)))


def effective_sample_size(series: np.ndarray) -> int:
    """How many independent samples a time-correlated series is worth
    (``relnav::metrics::effective_sample_size``: ``n / tau``, ``tau = 1 +
    2 Σ ρ_k`` summed while the autocorrelations stay positive)."""
    return int(_core().effective_sample_size(np.ascontiguousarray(series, dtype=np.float64)))


# --------------------------------------------------------------------------
# Evaluation
# --------------------------------------------------------------------------


def evaluate(
    est: np.ndarray,
    est_columns: Sequence[str],
    truth: np.ndarray,
    window: Sequence[float] | None = None,
) -> dict[str, Any]:
    """Compare an estimate's relative position with motion capture.

    Args:
        est: (m, k) estimate rows; ``t`` strictly increasing (s).
        est_columns: the k names; must hold ``t, px, py, pz`` (p_tb_w, m);
            ``var_px, var_py, var_pz`` (m²) enable NEES, with
            ``cov_pxpy, cov_pxpz, cov_pypz`` (m²) if present, else diagonal.
        truth: (n, >= 4) truth rows ``t, px, py, pz, ...`` (``truth.csv``).
        window: ``[a, b]``, seconds from the first truth row's time; the
            default is the whole overlap of truth and estimate.

    Returns:
        A JSON-ready dict: ``rmse``, ``sd`` (population, ddof = 0), ``mean``
        — per axis [x, y, z], m; ``rmse_3d = sqrt(mean |e|²)`` (m); ``n``
        (truth rows used); ``window`` [a, b] (s from the first truth row);
        ``nees_mean``, ``nees_band`` [low, high], ``nees_in_band``,
        ``nees_n`` (the independent samples the correlated series is worth), ``nees_mean_all`` (every
        sample, for reference) and ``nees_covariance`` ("full" or
        "diagonal") — all None when the estimate has no variances. A
        covariance that is not positive definite also gives None, with
        ``nees_note`` saying where. ``warnings``: one line each when the
        estimate covers less of the truth than asked for (with how much was
        scored) or has gaps longer than ``MAX_GAP_S`` in the scored span.
        ``integrity``: the rows confidently
        wrong and, with ``hpl`` and ``vpl`` columns, those whose error
        exceeds the protection level (:func:`relnav.integrity.summarize`);
        None without variances.

    Raises:
        ValueError: missing position columns or wrongly shaped arrays.
        RelnavError: an empty or reversed window, or no truth row inside
            both the estimate's time span and the window.
    """
    est = np.asarray(est, dtype=np.float64)
    truth = np.asarray(truth, dtype=np.float64)
    columns = {str(name): index for index, name in enumerate(est_columns)}
    if est.ndim != 2 or est.shape[1] != len(columns) or len(est) == 0:
        raise ValueError(
            f"estimate: expected ({len(columns)} named columns) x rows, got shape {est.shape}"
        )
    missing = [name for name in ("t", *_POSITION) if name not in columns]
    if missing:
        raise ValueError(f"estimate: missing columns {missing}")
    if truth.ndim != 2 or truth.shape[1] < 4 or len(truth) == 0:
        raise ValueError(f"truth: expected rows of t, px, py, pz, ..., got shape {truth.shape}")

    t_est = est[:, columns["t"]]
    if np.any(np.diff(t_est) <= 0):
        raise ValueError("estimate: t must strictly increase")
    t_truth = truth[:, 0]
    t_zero = float(t_truth[0])

    keep_window = np.ones(len(t_truth), dtype=bool)
    if window is not None:
        start, end = (float(value) for value in window)
        if not start < end:
            raise RelnavError(f"window [{start:g}, {end:g}]: the start must be before the end")
        since = t_truth - t_zero
        keep_window = (since >= start) & (since <= end)
    keep = keep_window & (t_truth >= t_est[0]) & (t_truth <= t_est[-1])
    rows = np.flatnonzero(keep)
    if rows.size == 0:
        where = "" if window is None else f" and the window [{start:g}, {end:g}] s"
        raise RelnavError(
            "no truth rows inside the estimate's time span "
            f"[{t_est[0] - t_zero:.3f}, {t_est[-1] - t_zero:.3f}] s{where} "
            "(times from the first truth row)"
        )

    t = t_truth[rows]
    p_tb_w_est = np.column_stack([np.interp(t, t_est, est[:, columns[name]]) for name in _POSITION])
    error_w = truth[rows, 1:4] - p_tb_w_est

    stats = _core().error_stats(np.ascontiguousarray(error_w))
    result: dict[str, Any] = {
        "rmse": stats["rmse"],
        "sd": stats["sd"],
        "mean": stats["mean"],
        "rmse_3d": stats["rmse_3d"],
        "n": int(stats["n"]),
        "window": (
            [float(start), float(end)]
            if window is not None
            else [float(t[0] - t_zero), float(t[-1] - t_zero)]
        ),
    }
    result.update(_nees(est, columns, t, t_est, error_w, t_zero))
    result["warnings"] = _coverage_warnings(t_est, t_truth, rows, keep_window, t_zero)
    result["integrity"] = _integrity(est, est_columns, truth[rows])
    return result


MAX_GAP_S = 0.5
"""An estimate gap longer than this, s, is interpolated across with a warning."""


def _coverage_warnings(
    t_est: np.ndarray,
    t_truth: np.ndarray,
    rows: np.ndarray,
    wanted: np.ndarray,
    t_zero: float,
) -> list[str]:
    """Why a score may flatter the estimate: truth it did not cover, gaps
    it was interpolated across."""
    warnings = []
    n_wanted = int(np.count_nonzero(wanted))
    span = float(t_truth[wanted][-1] - t_truth[wanted][0]) if n_wanted > 1 else 0.0
    scored = float(t_truth[rows[-1]] - t_truth[rows[0]]) if rows.size > 1 else 0.0
    if rows.size < n_wanted and span - scored > MAX_GAP_S:
        warnings.append(
            f"the estimate covers {scored:.1f} s of the {span:.1f} s of truth asked for: "
            f"scored {rows.size} of {n_wanted} truth rows ({100.0 * rows.size / n_wanted:.0f}%)"
        )
    t_first, t_last = t_truth[rows[0]], t_truth[rows[-1]]
    inside = (t_est >= t_first) & (t_est <= t_last)
    # the steps of the estimate over the scored span, with its ends
    lo = max(int(np.searchsorted(t_est, t_first, side="right")) - 1, 0)
    hi = min(int(np.searchsorted(t_est, t_last, side="left")) + 1, len(t_est))
    steps = np.diff(t_est[lo:hi])
    long = np.flatnonzero(steps > MAX_GAP_S)
    if long.size and inside.any():
        worst = int(long[np.argmax(steps[long])])
        warnings.append(
            f"the estimate has {long.size} gap(s) longer than {MAX_GAP_S:g} s inside the scored "
            f"span, interpolated across (longest {steps[worst]:.2f} s from "
            f"t = {t_est[lo + worst] - t_zero:.2f} s after the first truth row)"
        )
    return warnings


def _integrity(est: np.ndarray, columns: Sequence[str], truth: np.ndarray) -> dict[str, Any] | None:
    """:func:`relnav.integrity.summarize` over the evaluated rows, or None
    without position variances."""
    from relnav.integrity import integrity_rows, summarize

    if not all(name in columns for name in _VARIANCE):
        return None
    return summarize(integrity_rows(est, columns, truth))


def _nees(
    est: np.ndarray,
    columns: Mapping[str, int],
    t: np.ndarray,
    t_est: np.ndarray,
    error_w: np.ndarray,
    t_zero: float,
) -> dict[str, Any]:
    empty: dict[str, Any] = {
        "nees_mean": None,
        "nees_band": None,
        "nees_in_band": None,
        "nees_n": None,
        "nees_mean_all": None,
        "nees_covariance": None,
    }
    if not all(name in columns for name in _VARIANCE):
        return empty
    full = all(name in columns for name in _COVARIANCE)

    # Element-wise interpolation is a convex combination of the two
    # neighbouring covariances, so it stays positive definite.
    p_w = np.zeros((len(t), 3, 3))
    for axis, name in enumerate(_VARIANCE):
        p_w[:, axis, axis] = np.interp(t, t_est, est[:, columns[name]])
    if full:
        for name, (i, j) in _COVARIANCE.items():
            p_w[:, i, j] = p_w[:, j, i] = np.interp(t, t_est, est[:, columns[name]])

    core = _core()
    nees, bad = core.position_nees(np.ascontiguousarray(error_w), p_w)
    if nees is None:
        return empty | {
            "nees_note": "position covariance not positive definite at "
            f"t = {t[bad] - t_zero:.3f} s from the first truth row",
        }
    # Filter errors are correlated in time: the mean over n samples varies
    # like the mean of n / tau independent ones, tau the NEES series'
    # integrated autocorrelation time. The band is that of n_eff samples.
    test = core.nees_consistency(nees, core.NEES_BAND_PROBABILITY)
    return {
        "nees_mean": test["mean"],
        "nees_band": test["band"],
        "nees_in_band": test["in_band"],
        "nees_n": int(test["n_independent"]),
        "nees_mean_all": test["mean"],
        "nees_covariance": "full" if full else "diagonal",
    }


def format_table(result: Mapping[str, Any]) -> str:
    """The paper's table row for an :func:`evaluate` result, as text.

    RMSE ``e_x e_y e_z`` and SD ``sigma_x sigma_y sigma_z`` in metres with 3
    decimals, then the 3D RMSE, the number of rows and the window, and a line
    on NEES (or why there is none).
    """
    rmse, sd = result["rmse"], result["sd"]
    start, end = result["window"]
    names = ["e_x", "e_y", "e_z", "sigma_x", "sigma_y", "sigma_z", "rmse_3d"]
    values = [*rmse, *sd, result["rmse_3d"]]
    head = "  ".join(f"{name:>7}" for name in names) + f"  {'n':>7}  window [s]"
    row = "  ".join(f"{value:7.3f}" for value in values) + (
        f"  {result['n']:7d}  {start:.2f} .. {end:.2f}"
    )
    lines = [
        "relative position error p_tb_w, truth - estimate [m]",
        head,
        row,
    ]
    if result.get("nees_mean") is not None:
        low, high = result["nees_band"]
        verdict = "in band" if result["nees_in_band"] else "OUT of band"
        lines.append(
            f"NEES (3 dof, {result['nees_covariance']} covariance) "
            f"{result['nees_mean']:.2f}, worth {result['nees_n']} independent samples; "
            f"95% band of a consistent filter [{low:.2f}, {high:.2f}]: {verdict}"
        )
        integrity = result.get("integrity") or {}
        if integrity.get("pl_exceeded") is not None:
            lines.append(
                f"protection level (integrity risk 1e-3 per row): error > PL on {integrity['pl_exceeded']} "
                f"of {integrity['n']} rows ({100.0 * integrity['pl_exceeded_share']:.2f}%); "
                f"median HPL {integrity['hpl_median']:.3f} m against a 99.9% horizontal error "
                f"of {integrity['horizontal_error_999']:.3f} m, median VPL "
                f"{integrity['vpl_median']:.3f} m against {integrity['vertical_error_999']:.3f} m"
            )
        if integrity.get("wrong") is not None:
            lines.append(
                f"confidently wrong (> 0.3 m off and outside the 99.9% ellipsoid): "
                f"{integrity['wrong']} of {integrity['n']} rows"
            )
    elif result.get("nees_note"):
        lines.append(f"NEES: not computed, {result['nees_note']}")
    else:
        lines.append("NEES: not computed, the estimate has no var_px, var_py, var_pz")
    return "\n".join(lines)
