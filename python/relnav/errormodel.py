"""The error model of a rig's ranges and motion, fitted to recorded flights
against their motion capture (``relnav calibrate --error-model``).

A range's error against the truth, with the rig's calibration applied
(``d − ‖p + R_wb a_i − R_wt a_j‖ − o_ij``), is split per antenna pair into

- a white part (``noise.uwb_range``): half the mean square of the
  differences of consecutive ranges of one pair (≈ 0.1 s apart, where the
  slow part has not moved);
- a time-correlated part (``noise.uwb_range_correlated``,
  ``noise.uwb_range_correlation_time``): what remains of the mean square
  about zero, so that the calibration's own error on that flight counts,
  with the correlation time ``τ = ∫ ρ(l) dl`` (the integral of the slow
  part's autocorrelation, that of a first-order Gauss–Markov process, up to
  its first zero or ``MAX_LAG``).

The kinematic model's white acceleration (``noise.kinematic_accel``) is
fitted from the truth's velocity: ``σ_a² = E[|Δv|²] / (3 Δt)`` over steps of
``ACCEL_STEP``. The tails (share of ranges beyond 4 robust SDs) and NLOS
bursts (share more than 0.3 m long) are reported. Pooled over several
flights: the root mean square of the variances, the median of ``τ``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from relnav.calibrate import _range_rows, _window_mask
from relnav.logio import Log

__all__ = ["ErrorModel", "fit_error_model", "format_error_model"]

MAX_LAG = 60.0
"""Longest lag of the autocorrelation integral, s."""
GRID = 0.1
"""Resampling step of each pair's residual series for the autocorrelation, s."""
ACCEL_STEP = 1.0
"""Velocity step of the acceleration fit, s."""
NLOS_EXCESS = 0.3
"""A range this much longer than the truth counts as NLOS, m."""
_MIN_PAIR_SAMPLES = 50


@dataclass
class ErrorModel:
    """Fitted error model; ``per_log`` holds each flight's own fit."""

    uwb_white: float
    uwb_correlated: float
    correlation_time: float
    kinematic_accel: float | None
    tail_share: float
    nlos_share: float
    per_log: list[dict[str, Any]] = field(default_factory=list)

    def noise_keys(self) -> dict[str, Any]:
        """The rig's ``noise`` keys this model sets."""
        keys: dict[str, Any] = {
            "uwb_range": round(self.uwb_white, 4),
            "uwb_range_correlated": round(self.uwb_correlated, 4),
            "uwb_range_correlation_time": round(self.correlation_time, 2),
        }
        if self.kinematic_accel is not None:
            keys["kinematic_accel"] = round(self.kinematic_accel, 3)
        return keys


def _pair_fit(t: np.ndarray, r: np.ndarray) -> tuple[float, float, float, int] | None:
    """(white variance, mean square, τ, n) of one pair's residual series."""
    if r.size < _MIN_PAIR_SAMPLES:
        return None
    order = np.argsort(t)
    t, r = t[order], r[order]
    white = 0.5 * float(np.mean(np.diff(r) ** 2))
    square = float(np.mean(r**2))
    slow = square - white
    if slow <= 0.0:
        return white, square, 0.0, r.size
    grid = np.arange(t[0], t[-1], GRID)
    series = np.interp(grid, t, r)
    n = series.size
    lags = min(int(MAX_LAG / GRID), n - 1)
    tau = 0.0
    for lag in range(1, lags + 1):
        rho = float(np.dot(series[:-lag], series[lag:])) / (n - lag) / slow
        if rho <= 0.0:
            break
        tau += min(rho, 1.0) * GRID
    return white, square, tau, r.size


def _fit_one(log: Log, window: tuple[float, float] | None) -> dict[str, Any]:
    rows = _range_rows([log], [window])
    responders_t = np.asarray(log.rig["responders_t"], dtype=np.float64)
    offsets = log.rig.get("range_offsets") or []
    n_resp = len(responders_t)
    offset = np.array(
        [offsets[p // n_resp][p % n_resp] if offsets else 0.0 for p in rows.pair],
        dtype=np.float64,
    )
    residual = rows.measured - rows.distance(responders_t) - offset
    fits = [
        f
        for p in np.unique(rows.pair)
        if (f := _pair_fit(rows.t[rows.pair == p], residual[rows.pair == p])) is not None
    ]
    if not fits:
        raise ValueError("no antenna pair with enough ranges against the truth")
    weights = np.array([f[3] for f in fits], dtype=np.float64)
    white = float(np.average([f[0] for f in fits], weights=weights))
    square = float(np.average([f[1] for f in fits], weights=weights))
    slow = max(square - white, 0.0)
    tau = float(np.average([f[2] for f in fits], weights=weights))
    median = float(np.median(residual))
    robust = 1.4826 * float(np.median(np.abs(residual - median)))
    result: dict[str, Any] = {
        "log": log.path.name,
        "ranges": int(residual.size),
        "uwb_white": float(np.sqrt(white)),
        "uwb_correlated": float(np.sqrt(slow)),
        "correlation_time": tau,
        "tail_share": float(np.mean(np.abs(residual - median) > 4.0 * robust)),
        "nlos_share": float(np.mean(residual > NLOS_EXCESS)),
        "kinematic_accel": None,
    }
    truth = log.truth
    if truth is not None and truth.shape[0] > 2:
        t = truth[:, 0]
        keep = _window_mask(log, t, window)
        if np.count_nonzero(keep) > 2:
            tk = t[keep]
            grid = np.arange(tk[0], tk[-1], ACCEL_STEP)
            if grid.size > 2:
                v = np.column_stack([np.interp(grid, tk, truth[keep, 4 + k]) for k in range(3)])
                dv = np.diff(v, axis=0)
                result["kinematic_accel"] = float(np.sqrt(np.mean(dv**2) / ACCEL_STEP))
    return result


def fit_error_model(
    logs: Sequence[Log], windows: Sequence[tuple[float, float] | None] | None = None
) -> ErrorModel:
    """Fit the error model (module docstring) to ``logs``, each with its own
    rig (``responders_t``, ``range_offsets``: the calibration it is run
    with) and its ``windows`` entry."""
    if not logs:
        raise ValueError("no logs to fit")
    windows = list(windows) if windows is not None else [None] * len(logs)
    per_log = [_fit_one(log, window) for log, window in zip(logs, windows)]
    accels = [f["kinematic_accel"] for f in per_log if f["kinematic_accel"] is not None]
    return ErrorModel(
        uwb_white=float(np.sqrt(np.mean([f["uwb_white"] ** 2 for f in per_log]))),
        uwb_correlated=float(np.sqrt(np.mean([f["uwb_correlated"] ** 2 for f in per_log]))),
        correlation_time=float(np.median([f["correlation_time"] for f in per_log])),
        kinematic_accel=float(np.sqrt(np.mean(np.square(accels)))) if accels else None,
        tail_share=float(np.mean([f["tail_share"] for f in per_log])),
        nlos_share=float(np.mean([f["nlos_share"] for f in per_log])),
        per_log=per_log,
    )


def format_error_model(model: ErrorModel) -> str:
    """A few lines saying what was fitted, per flight and pooled."""
    lines = ["range error against the truth (white / correlated σ, m; τ, s; tails, NLOS %):"]
    for f in model.per_log:
        accel = "" if f["kinematic_accel"] is None else f"; accel {f['kinematic_accel']:.3f}"
        lines.append(
            f"  {f['log']}: {f['uwb_white']:.4f} / {f['uwb_correlated']:.4f}, "
            f"τ {f['correlation_time']:.1f}, {100 * f['tail_share']:.2f} / "
            f"{100 * f['nlos_share']:.2f}{accel} ({f['ranges']} ranges)"
        )
    accel = "" if model.kinematic_accel is None else f"; accel {model.kinematic_accel:.3f}"
    lines.append(
        f"  pooled: {model.uwb_white:.4f} / {model.uwb_correlated:.4f}, "
        f"τ {model.correlation_time:.1f}, {100 * model.tail_share:.2f} / "
        f"{100 * model.nlos_share:.2f}{accel}"
    )
    return "\n".join(lines)
