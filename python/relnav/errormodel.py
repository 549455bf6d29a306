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
  its first zero or ``MAX_LAG``). The part of it common to every pair is
  the mean product of two different pairs' errors, taken at the same times (each
  pair's series interpolated to a common grid: the white parts of two
  pairs are independent, so only what they share is left). It is
  reported, not a key of the model: the engine's correlated errors are
  independent per pair (``docs/models.md``, "Time-correlated range
  errors", says what modelling the common part did on the paper's
  flights).

The truth's latency against the ranges is reported too: the shift of the
truth's stamps, within ``±MAX_TRUTH_LAG`` in steps of ``TRUTH_LAG_STEP``,
that fits the ranges best (the least mean square of the residuals, each
pair's median removed, each clipped at ``NLOS_EXCESS``); positive when the
truth is late (a pose stamped ``t`` held at ``t − lag``). It is a property
of the recording, not of the ranges: a late truth makes every estimator
look ahead of it by the velocity times the lag.

The kinematic model's white acceleration (``noise.kinematic_accel``) is
fitted from the truth's velocity: ``σ_a² = E[|Δv|²] / (3 Δt)`` over steps of
``ACCEL_STEP``. The tails (share of ranges beyond 4 robust SDs) and NLOS
bursts (share more than 0.3 m long) are reported. Pooled over several
flights: the root mean square of the variances, the median of ``τ``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from relnav.calibrate import _range_rows, _RangeRows, _window_mask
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
MAX_TRUTH_LAG = 0.3
"""Largest truth latency tried, s."""
TRUTH_LAG_STEP = 0.01
"""Step of the truth latencies tried, s."""
_MIN_PAIR_SAMPLES = 50


@dataclass
class ErrorModel:
    """Fitted error model; ``per_log`` holds each flight's own fit."""

    uwb_white: float
    uwb_correlated: float
    correlation_time: float
    uwb_correlated_common: float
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


def _common_square(rows: _RangeRows, residual: np.ndarray) -> float:
    """Mean product of two pairs' residuals at the same times (each pair's
    series interpolated to a grid of ``GRID`` over the span all of them
    cover), m², over the pairs that share neither antenna when the rig has
    such pairs (what two pairs of one antenna share besides is that
    antenna's, not every pair's), else over every two pairs; 0 with fewer
    than two pairs."""
    pairs = [
        p for p in np.unique(rows.pair) if np.count_nonzero(rows.pair == p) >= _MIN_PAIR_SAMPLES
    ]
    if len(pairs) < 2:
        return 0.0
    series: list[np.ndarray] = []
    antennas: list[tuple[int, int]] = []
    for p in pairs:
        mine = rows.pair == p
        order = np.argsort(rows.t[mine])
        series.append(np.column_stack([rows.t[mine][order], residual[mine][order]]))
        antennas.append((int(rows.requester[mine][0]), int(rows.responder[mine][0])))
    start = max(s[0, 0] for s in series)
    stop = min(s[-1, 0] for s in series)
    if stop - start < 10 * GRID:
        return 0.0
    grid = np.arange(start, stop, GRID)
    values = [np.interp(grid, s[:, 0], s[:, 1]) for s in series]
    two = [(a, b) for a in range(len(pairs)) for b in range(a + 1, len(pairs))]
    apart = [
        (a, b)
        for a, b in two
        if antennas[a][0] != antennas[b][0] and antennas[a][1] != antennas[b][1]
    ]
    return float(np.mean([np.mean(values[a] * values[b]) for a, b in apart or two]))


def _truth_lag(log: Log, window: tuple[float, float] | None) -> float | None:
    """The truth's latency against the ranges, s (module docstring), or
    None when no shift leaves ranges inside the truth's span."""
    assert log.truth is not None
    responders_t = np.asarray(log.rig["responders_t"], dtype=np.float64)
    lags = np.arange(-MAX_TRUTH_LAG, MAX_TRUTH_LAG + TRUTH_LAG_STEP / 2, TRUTH_LAG_STEP)
    costs = []
    for lag in lags:
        truth = log.truth.copy()
        truth[:, 0] -= lag
        # The window is from the first truth row: it moves with the stamps.
        moved = None if window is None else (window[0] + lag, window[1] + lag)
        rows = _range_rows([dataclasses.replace(log, truth=truth)], [moved])
        if rows.t.size == 0:
            costs.append(np.inf)
            continue
        residual = rows.measured - rows.distance(responders_t)
        for p in np.unique(rows.pair):
            mine = rows.pair == p
            residual[mine] -= np.median(residual[mine])
        costs.append(float(np.mean(np.clip(residual, -NLOS_EXCESS, NLOS_EXCESS) ** 2)))
    best = int(np.argmin(costs))
    return float(lags[best]) if np.isfinite(costs[best]) else None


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
    common = min(max(_common_square(rows, residual), 0.0), slow)
    tau = float(np.average([f[2] for f in fits], weights=weights))
    median = float(np.median(residual))
    robust = 1.4826 * float(np.median(np.abs(residual - median)))
    result: dict[str, Any] = {
        "log": log.path.name,
        "ranges": int(residual.size),
        "uwb_white": float(np.sqrt(white)),
        "uwb_correlated": float(np.sqrt(slow)),
        "uwb_correlated_common": float(np.sqrt(common)),
        "correlation_time": tau,
        "tail_share": float(np.mean(np.abs(residual - median) > 4.0 * robust)),
        "nlos_share": float(np.mean(residual > NLOS_EXCESS)),
        "kinematic_accel": None,
        "truth_lag": _truth_lag(log, window),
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
        uwb_correlated_common=float(
            np.sqrt(np.mean([f["uwb_correlated_common"] ** 2 for f in per_log]))
        ),
        correlation_time=float(np.median([f["correlation_time"] for f in per_log])),
        kinematic_accel=float(np.sqrt(np.mean(np.square(accels)))) if accels else None,
        tail_share=float(np.mean([f["tail_share"] for f in per_log])),
        nlos_share=float(np.mean([f["nlos_share"] for f in per_log])),
        per_log=per_log,
    )


def format_error_model(model: ErrorModel) -> str:
    """A few lines saying what was fitted, per flight and pooled."""
    header = (
        "range error against the truth (white / correlated σ, m, and of the correlated the "
        "part common to every pair; τ, s; tails, NLOS %; the truth's latency against the "
        "ranges):"
    )
    lines = [header]
    for f in model.per_log:
        accel = "" if f["kinematic_accel"] is None else f"; accel {f['kinematic_accel']:.3f}"
        lag = "" if f["truth_lag"] is None else f"; truth late by {1000 * f['truth_lag']:.0f} ms"
        lines.append(
            f"  {f['log']}: {f['uwb_white']:.4f} / {f['uwb_correlated']:.4f} "
            f"({f['uwb_correlated_common']:.4f} common), "
            f"τ {f['correlation_time']:.1f}, {100 * f['tail_share']:.2f} / "
            f"{100 * f['nlos_share']:.2f}{accel}{lag} ({f['ranges']} ranges)"
        )
    accel = "" if model.kinematic_accel is None else f"; accel {model.kinematic_accel:.3f}"
    lines.append(
        f"  pooled: {model.uwb_white:.4f} / {model.uwb_correlated:.4f} "
        f"({model.uwb_correlated_common:.4f} common), "
        f"τ {model.correlation_time:.1f}, {100 * model.tail_share:.2f} / "
        f"{100 * model.nlos_share:.2f}{accel}"
    )
    return "\n".join(lines)
