"""Calibrate a rig against motion capture: ``relnav calibrate LOG --out RIG.yaml``.

With the truth of a log (``truth.csv``: ``p_tb_w``, ``q_wb``) and, for a
moving target, its attitude (``target.csv``), every measurement can be
predicted; the calibration fits what the models leave as parameters:

- ``range_offsets`` (m), one per antenna pair: the UWB model is
  ``d_ij = ‖p_tb_w + R_wb a_i_b − R_wt a_j_t‖ + offset_ij`` (paper eq. 7),
  so each offset is a robust location estimate of ``d_meas − d_truth``;
- ``responders_t`` (m, optional), the responder antennas in the target
  frame, fitted jointly with the offsets (:func:`fit_responders`, one or
  several logs of the same rig): Gauss–Newton on the ranges with Huber
  weights, a weak prior (``RESPONDER_PRIOR_SIGMA``) holding each antenna
  near its nominal place so that what the flight cannot tell apart from an
  offset stays put;
- ``target_height`` (m, optional): the altimeters see ``p_tb_w.z +
  target_height``; from the rangefinder, ``l cos(tilt) − p_tb_w.z``;
- ``flow_scale`` (optional): ``measured = s · model`` with the model flow
  ``[I₂ 0] R_wbᵀ v / h`` from truth (``v`` over ground: truth is relative,
  so this needs a static target); least squares through the origin.

Every fit is robust: Huber M-estimation by iteratively reweighted least
squares (IRLS), the scale re-estimated each iteration from the median
absolute deviation, so a few gross outliers (multipath, a dropped mocap
frame) cannot move the result. numpy only.

Truth is interpolated to each measurement's time: positions linearly,
attitudes by normalised linear interpolation of the quaternion components
(the truth rate, ≈ 35–69 Hz, makes the difference to slerp negligible).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from relnav.errors import RelnavError
from relnav.logio import Log, read_log

__all__ = [
    "HUBER_K",
    "Calibration",
    "calibrate_log",
    "calibrate_logs",
    "check_one_rig",
    "check_window",
    "fit_responders",
    "huber_location",
    "huber_scale_fit",
    "range_residuals",
]

HUBER_K = 1.345
"""Huber threshold in robust standard deviations (95% efficiency under Gaussian noise)."""

RESPONDER_PRIOR_SIGMA = 0.01
"""σ of the prior holding each fitted responder coordinate near its nominal
value, m. The ranges enter as independent samples, so the thousands of a
flight outweigh it wherever they determine the antenna (the far-responder
logs move them 2-16 cm); it holds the directions they leave undetermined.
Chosen, like relnav's configuration for these logs, over the leave-one-out
results of the five ICRA 2018 logs (1 cm: the best worst case; 5 cm and
2 cm are within 0.1 of it on every log)."""

_MAD_TO_SIGMA = 1.4826
_MIN_SAMPLES = 20
_IRLS_ITERATIONS = 50
_IRLS_TOLERANCE = 1e-9


def _robust_sigma(residual: np.ndarray) -> float:
    mad = float(np.median(np.abs(residual - np.median(residual))))
    return max(_MAD_TO_SIGMA * mad, 1e-9)


def huber_location(samples: np.ndarray, k: float = HUBER_K) -> tuple[float, float]:
    """Huber M-estimate of location of ``samples`` by IRLS.

    Returns:
        (location, robust standard deviation of the samples about it), in the
        samples' unit.
    """
    samples = np.asarray(samples, dtype=np.float64)
    if samples.size == 0:
        raise ValueError("no samples")
    location = float(np.median(samples))
    sigma = _robust_sigma(samples)
    for _ in range(_IRLS_ITERATIONS):
        residual = samples - location
        sigma = _robust_sigma(residual)
        scaled = np.abs(residual) / (k * sigma)
        weight = np.where(scaled <= 1.0, 1.0, 1.0 / np.maximum(scaled, 1e-12))
        new = float(np.sum(weight * samples) / np.sum(weight))
        if abs(new - location) < _IRLS_TOLERANCE:
            location = new
            break
        location = new
    return location, sigma


def huber_scale_fit(model: np.ndarray, measured: np.ndarray, k: float = HUBER_K) -> float:
    """Huber M-estimate of ``s`` in ``measured ≈ s · model`` (through the origin), by IRLS."""
    model = np.asarray(model, dtype=np.float64).ravel()
    measured = np.asarray(measured, dtype=np.float64).ravel()
    denominator = float(np.dot(model, model))
    if denominator <= 0:
        raise ValueError("the model is zero: nothing to scale")
    scale = float(np.dot(model, measured)) / denominator
    for _ in range(_IRLS_ITERATIONS):
        residual = measured - scale * model
        sigma = _robust_sigma(residual)
        scaled = np.abs(residual) / (k * sigma)
        weight = np.where(scaled <= 1.0, 1.0, 1.0 / np.maximum(scaled, 1e-12))
        new = float(np.sum(weight * model * measured) / np.sum(weight * model * model))
        if abs(new - scale) < _IRLS_TOLERANCE:
            return new
        scale = new
    return scale


# --------------------------------------------------------------------------
# Truth at measurement times
# --------------------------------------------------------------------------


def rotation_matrices(q_wxyz: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotation matrices of (n, 4) w-first quaternions (normalised here)."""
    q = q_wxyz / np.linalg.norm(q_wxyz, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def interp_quat(t: np.ndarray, t_q: np.ndarray, q: np.ndarray) -> np.ndarray:
    """w-first quaternions at times ``t``: sign-continuous, component-wise linear, normalised."""
    q = q.copy()
    flips = np.cumsum(np.r_[False, np.sum(q[1:] * q[:-1], axis=1) < 0]) % 2 == 1
    q[flips] *= -1
    out = np.column_stack([np.interp(t, t_q, q[:, k]) for k in range(4)])
    return out / np.linalg.norm(out, axis=1, keepdims=True)


@dataclass
class _TruthAt:
    p_tb_w: np.ndarray
    v_tb_w: np.ndarray
    r_wb: np.ndarray
    r_wt: np.ndarray
    inside: np.ndarray


def _truth_at(log: Log, t: np.ndarray) -> _TruthAt:
    truth = log.truth
    if truth is None:
        raise RelnavError("the log has no truth.csv: calibration needs motion capture", log.path)
    t_truth = truth[:, 0]
    inside = (t >= t_truth[0]) & (t <= t_truth[-1])
    p = np.column_stack([np.interp(t, t_truth, truth[:, 1 + k]) for k in range(3)])
    v = np.column_stack([np.interp(t, t_truth, truth[:, 4 + k]) for k in range(3)])
    r_wb = rotation_matrices(interp_quat(t, t_truth, truth[:, 7:11]))
    target = log.streams.get("target")
    if target is None:
        r_wt = np.broadcast_to(np.eye(3), (len(t), 3, 3))
    else:
        # the last message received, as the engine holds it
        last = np.clip(np.searchsorted(target[:, 0], t, side="right") - 1, 0, len(target) - 1)
        r_wt = rotation_matrices(target[last, 1:5])
    return _TruthAt(p, v, r_wb, r_wt, inside)


@dataclass
class _RangeRows:
    """Every UWB range of some logs inside their truth's span (and windows),
    with the truth the range model needs, one row per range."""

    t: np.ndarray
    requester: np.ndarray
    responder: np.ndarray
    pair: np.ndarray  # requester · n_responders + responder
    measured: np.ndarray
    base_w: np.ndarray  # p_tb_w + R_wb a_i_b, the requester antenna in w
    r_wt: np.ndarray

    def distance(self, responders_t: np.ndarray) -> np.ndarray:
        """``‖p_tb_w + R_wb a_i_b − R_wt a_j_t‖`` with responders ``responders_t``."""
        a_j_w = np.einsum("nab,nb->na", self.r_wt, responders_t[self.responder])
        return np.linalg.norm(self.base_w - a_j_w, axis=1)


def _uwb_ranges(log: Log) -> np.ndarray:
    """The log's two-way ranges (``uwb.csv``), or a one-line error saying
    what the log has instead."""
    uwb = log.streams.get("uwb")
    if uwb is None:
        has = "time differences (tdoa.csv), not ranges" if "tdoa" in log.streams else "no uwb.csv"
        raise RelnavError(
            f"calibration needs two-way UWB ranges (uwb.csv); this log has {has}", log.path
        )
    return uwb


def check_window(window: Sequence[float] | None) -> tuple[float, float] | None:
    """``window`` as ``(start, end)`` s, or a one-line error unless
    ``start < end`` (as ``relnav eval --window`` checks it: NaN fails)."""
    if window is None:
        return None
    start, end = (float(value) for value in window)
    if not start < end:
        raise RelnavError(f"window [{start:g}, {end:g}]: the start must be before the end")
    return start, end


def _no_fit(log: Log, ranges: int, window: tuple[float, float] | None) -> RelnavError:
    where = "" if window is None else f" and the window [{window[0]:g}, {window[1]:g}] s"
    return RelnavError(
        f"{ranges} UWB ranges inside the truth's span{where} (times from the first truth "
        f"row), fewer than {_MIN_SAMPLES} for every antenna pair: nothing to fit",
        log.path,
    )


def _range_rows(logs: list[Log], windows: list[tuple[float, float] | None]) -> _RangeRows:
    parts = []
    for log, window in zip(logs, windows):
        uwb = _uwb_ranges(log)
        t = uwb[:, 0]
        at = _truth_at(log, t)
        keep = at.inside & _window_mask(log, t, window)
        requesters_b = np.asarray(log.rig["requesters_b"], dtype=np.float64)
        i = uwb[:, 1].astype(int)
        j = uwb[:, 2].astype(int)
        base = at.p_tb_w + np.einsum("nab,nb->na", at.r_wb, requesters_b[i])
        pair = i * len(log.rig["responders_t"]) + j
        parts.append([t, i, j, pair, uwb[:, 3], base, at.r_wt])
        parts[-1] = [column[keep] for column in parts[-1]]
    return _RangeRows(*(np.concatenate([part[k] for part in parts]) for k in range(7)))


def range_residuals(log: Log, window: tuple[float, float] | None = None) -> np.ndarray:
    """``d_meas − d_truth`` (m) of every UWB range inside the truth's span
    (and ``window``, s from the first truth row), with no offsets applied.

    Returns:
        (n, 4): t, requester, responder, residual.
    """
    rows = _range_rows([log], [window])
    responders_t = np.asarray(log.rig["responders_t"], dtype=np.float64)
    residual = rows.measured - rows.distance(responders_t)
    return np.column_stack([rows.t, rows.requester, rows.responder, residual])


def check_one_rig(logs: list[Log]) -> None:
    """Raise unless every log has the first log's antennas (both sets).

    Raises:
        RelnavError: naming the first log that differs.
    """
    first = logs[0].rig
    for log in logs[1:]:
        if (
            log.rig["responders_t"] != first["responders_t"]
            or log.rig["requesters_b"] != first["requesters_b"]
        ):
            raise RelnavError("the logs do not share one rig", log.path)


# --------------------------------------------------------------------------
# The calibration
# --------------------------------------------------------------------------


@dataclass
class Calibration:
    """What :func:`calibrate_log` fitted, with how well.

    Attributes:
        range_offsets: n_requesters × n_responders, m (0 for a pair with too
            few ranges, listed in ``missing_pairs``).
        range_sigma: same shape, robust SD of each pair's residual, m (NaN
            where missing).
        range_count: ranges per pair.
        responders_t: fitted responder antennas in t (m), or None.
        target_height: m, or None when not fitted.
        flow_scale: or None when not fitted.
        notes: human-readable lines on what was fitted and what not.
    """

    range_offsets: list[list[float]]
    range_sigma: list[list[float]]
    range_count: list[list[int]]
    missing_pairs: list[tuple[int, int]] = field(default_factory=list)
    target_height: float | None = None
    flow_scale: float | None = None
    notes: list[str] = field(default_factory=list)
    responders_t: list[list[float]] | None = None

    def rig_keys(self) -> dict[str, Any]:
        """The fitted engine keys, for ``rig.yaml`` or a ``--config`` file."""
        keys: dict[str, Any] = {"range_offsets": self.range_offsets}
        if self.responders_t is not None:
            keys["responders_t"] = self.responders_t
        if self.target_height is not None:
            keys["target_height"] = self.target_height
        if self.flow_scale is not None:
            keys["flow_scale"] = self.flow_scale
        return keys


def calibrate_log(
    log: Log | str | os.PathLike[str],
    *,
    window: tuple[float, float] | None = None,
    fit_target_height: bool = False,
    fit_flow_scale: bool = False,
) -> Calibration:
    """Fit per-pair range offsets (and optionally the altimeter height and
    the flow scale) of a log against its motion capture.

    Args:
        log: a :class:`~relnav.logio.Log` or its folder.
        window: only measurements ``[a, b]`` s after the first truth row.
        fit_target_height: fit ``target_height`` from the rangefinder.
        fit_flow_scale: fit ``flow_scale`` from the flow (static target only).

    Raises:
        RelnavError: no truth, no ``uwb.csv`` (a TDoA log), a reversed or
            NaN window, no antenna pair with enough ranges inside the truth
            and the window, or no rangefinder / flow when asked to fit it.
    """
    if not isinstance(log, Log):
        log = read_log(log)
    window = check_window(window)
    residuals = range_residuals(log, window)
    n_req, n_resp = len(log.rig["requesters_b"]), len(log.rig["responders_t"])
    offsets = [[0.0] * n_resp for _ in range(n_req)]
    sigmas = [[float("nan")] * n_resp for _ in range(n_req)]
    counts = [[0] * n_resp for _ in range(n_req)]
    calibration = Calibration(offsets, sigmas, counts)
    for i in range(n_req):
        for j in range(n_resp):
            pair = residuals[(residuals[:, 1] == i) & (residuals[:, 2] == j), 3]
            counts[i][j] = int(pair.size)
            if pair.size < _MIN_SAMPLES:
                calibration.missing_pairs.append((i, j))
                continue
            offsets[i][j], sigmas[i][j] = huber_location(pair)
    if len(calibration.missing_pairs) == n_req * n_resp:
        raise _no_fit(log, len(residuals), window)
    calibration.notes.append(
        f"range offsets from {len(residuals)} ranges, Huber k={HUBER_K}; "
        + (
            f"pairs with fewer than {_MIN_SAMPLES} ranges left at 0: {calibration.missing_pairs}"
            if calibration.missing_pairs
            else "every pair fitted"
        )
    )
    if fit_target_height:
        calibration.target_height = _fit_target_height(log, window)
        calibration.notes.append(
            f"target_height {calibration.target_height:+.4f} m from the rangefinder"
        )
    if fit_flow_scale:
        calibration.flow_scale = _fit_flow_scale(log, window)
        calibration.notes.append(f"flow_scale {calibration.flow_scale:.4f} from the flow")
    return calibration


def _window_mask(log: Log, t: np.ndarray, window: tuple[float, float] | None) -> np.ndarray:
    if window is None or log.truth is None:
        return np.ones(len(t), dtype=bool)
    since = t - log.truth[0, 0]
    return (since >= window[0]) & (since <= window[1])


def _fit_target_height(log: Log, window: tuple[float, float] | None) -> float:
    rangefinder = log.streams.get("rangefinder")
    if rangefinder is None:
        raise RelnavError("no rangefinder.csv: cannot fit target_height", log.path)
    t = rangefinder[:, 0]
    at = _truth_at(log, t)
    keep = at.inside & _window_mask(log, t, window)
    cos_tilt = at.r_wb[:, 2, 2]
    keep &= cos_tilt > 0.9
    if keep.sum() < _MIN_SAMPLES:
        raise RelnavError("too few rangefinder readings inside the truth's span", log.path)
    height_seen = rangefinder[keep, 1] * cos_tilt[keep]
    return huber_location(height_seen - at.p_tb_w[keep, 2])[0]


def _fit_flow_scale(log: Log, window: tuple[float, float] | None) -> float:
    flow = log.streams.get("flow")
    if flow is None:
        raise RelnavError("no flow.csv: cannot fit flow_scale", log.path)
    if "target" in log.streams:
        raise RelnavError(
            "flow_scale needs the velocity over ground; with a moving target the truth "
            "is relative: calibrate it on a static-target log",
            log.path,
        )
    t = flow[:, 0]
    at = _truth_at(log, t)
    height = at.p_tb_w[:, 2] + float(log.rig.get("target_height", 0.0))
    keep = at.inside & _window_mask(log, t, window) & (height > 0.2)
    if keep.sum() < _MIN_SAMPLES:
        raise RelnavError("too few flow rows inside the truth's span", log.path)
    u_b = np.einsum("nba,nb->na", at.r_wb[keep], at.v_tb_w[keep])
    model = u_b[:, :2] / height[keep, None]
    return huber_scale_fit(model, flow[keep, 1:3])


def fit_responders(
    logs: list[Log],
    windows: list[tuple[float, float] | None] | None = None,
) -> Calibration:
    """Fit the responder antennas (in t) and the per-pair range offsets
    jointly to the ranges of ``logs`` (one rig: the first log's; the others
    must have the same antennas) against their motion capture.

    Residual ``d − ‖p + R_wb a_i − R_wt a_j‖ − o_ij``; Gauss–Newton with
    Huber weights (threshold ``HUBER_K`` robust SDs, the scale from the MAD
    each iteration) and the prior ``a_j ~ N(nominal, RESPONDER_PRIOR_SIGMA²)``.

    Raises:
        RelnavError: a log has no truth, or not the first log's antennas.
    """
    if not logs:
        raise ValueError("no logs to fit")
    check_one_rig(logs)
    rig = logs[0].rig
    windows = [check_window(w) for w in windows] if windows is not None else [None] * len(logs)
    rows = _range_rows(logs, windows)
    nominal = np.asarray(rig["responders_t"], dtype=np.float64)
    n_resp, n_pairs = len(nominal), len(rig["requesters_b"]) * len(nominal)
    counts = np.bincount(rows.pair, minlength=n_pairs)
    fitted = counts >= _MIN_SAMPLES
    if not fitted.any():
        raise _no_fit(logs[0], len(rows.t), windows[0])
    n_param = 3 * n_resp + n_pairs
    responders, offsets = nominal.copy(), np.zeros(n_pairs)
    prior = np.zeros((n_param, n_param))
    prior[: 3 * n_resp, : 3 * n_resp] = np.eye(3 * n_resp) / RESPONDER_PRIOR_SIGMA**2
    for k in np.flatnonzero(~fitted):
        prior[3 * n_resp + k, 3 * n_resp + k] = 1e12  # an absent pair stays at 0
    for _ in range(_IRLS_ITERATIONS):
        r_w = rows.base_w - np.einsum("nab,nb->na", rows.r_wt, responders[rows.responder])
        distance = np.linalg.norm(r_w, axis=1)  # rows.distance(), with r_w kept for u
        residual = rows.measured - distance - offsets[rows.pair]
        sigma = max(_robust_sigma(residual), 1e-6)
        e = np.abs(residual) / sigma
        weight = np.where(e <= HUBER_K, 1.0, HUBER_K / np.maximum(e, 1e-12)) / sigma**2
        # ∂residual/∂a_j = uᵀ R_wt, ∂residual/∂o_ij = −1
        u = r_w / distance[:, None]
        d_a = np.einsum("na,nab->nb", u, rows.r_wt)
        jac = np.zeros((len(residual), n_param))
        for j in range(n_resp):
            mine = rows.responder == j
            jac[mine, 3 * j : 3 * j + 3] = d_a[mine]
        jac[np.arange(len(residual)), 3 * n_resp + rows.pair] = -1.0
        normal = jac.T @ (jac * weight[:, None]) + prior
        params = np.r_[(responders - nominal).ravel(), offsets]
        gradient = jac.T @ (weight * residual) + prior @ params
        step = -np.linalg.solve(normal, gradient)
        responders += step[: 3 * n_resp].reshape(n_resp, 3)
        offsets += step[3 * n_resp :]
        if np.max(np.abs(step)) < 1e-7:
            break
    n_req = len(rig["requesters_b"])
    residual = rows.measured - rows.distance(responders) - offsets[rows.pair]
    sigmas = [
        float(_robust_sigma(residual[rows.pair == k])) if fitted[k] else float("nan")
        for k in range(n_pairs)
    ]

    def grid(values: list[Any]) -> list[list[Any]]:
        return [[values[i * n_resp + j] for j in range(n_resp)] for i in range(n_req)]

    moved = np.linalg.norm(responders - nominal, axis=1)
    return Calibration(
        range_offsets=grid([float(v) for v in offsets]),
        range_sigma=grid(sigmas),
        range_count=grid([int(c) for c in counts]),
        missing_pairs=[(k // n_resp, k % n_resp) for k in np.flatnonzero(~fitted)],
        notes=[
            f"responders and range offsets fitted jointly to {len(residual)} ranges of "
            f"{len(logs)} log{'s' if len(logs) != 1 else ''} (Huber k={HUBER_K}, prior "
            f"σ {RESPONDER_PRIOR_SIGMA:g} m); responders moved "
            + ", ".join(f"{m * 100:.1f} cm" for m in moved)
        ],
        responders_t=[[float(v) for v in row] for row in responders],
    )


def calibrated_rig(log: Log, calibration: Calibration) -> dict[str, Any]:
    """The log's rig with the calibration's keys replacing its own."""
    rig: dict[str, Any] = dict(log.rig)
    rig.update(calibration.rig_keys())
    return rig


def format_calibration(calibration: Calibration) -> str:
    """A small table of the fitted offsets (cm) and their scatter, then the notes."""
    lines = ["range offsets [m] (robust SD) per requester x responder"]
    for i, row in enumerate(calibration.range_offsets):
        cells = []
        for j, offset in enumerate(row):
            if (i, j) in calibration.missing_pairs:
                cells.append(f"{'-':>16}")
            else:
                cells.append(f"{offset:+8.4f} ({calibration.range_sigma[i][j]:.3f})")
        lines.append(f"  requester {i}: " + "  ".join(cells))
    if calibration.responders_t is not None:
        lines.append("responders_t [m]")
        lines.extend(
            f"  responder {j}: " + "  ".join(f"{v:+.4f}" for v in position)
            for j, position in enumerate(calibration.responders_t)
        )
    lines.extend(calibration.notes)
    return "\n".join(lines)


def merge_calibrations(calibrations: list[Calibration]) -> Calibration:
    """Pool several logs' calibrations of the same rig: per pair, the mean of
    the logs that fitted it, weighted by their range counts (targets/scales
    likewise, unweighted)."""
    if not calibrations:
        raise ValueError("nothing to merge")
    first = calibrations[0]
    n_req, n_resp = len(first.range_offsets), len(first.range_offsets[0])
    offsets = [[0.0] * n_resp for _ in range(n_req)]
    sigmas = [[float("nan")] * n_resp for _ in range(n_req)]
    counts = [[0] * n_resp for _ in range(n_req)]
    missing = []
    for i in range(n_req):
        for j in range(n_resp):
            used = [c for c in calibrations if (i, j) not in c.missing_pairs]
            total = sum(c.range_count[i][j] for c in used)
            counts[i][j] = total
            if not used:
                missing.append((i, j))
                continue
            offsets[i][j] = sum(c.range_offsets[i][j] * c.range_count[i][j] for c in used) / total
            sigmas[i][j] = float(np.nanmean([c.range_sigma[i][j] for c in used]))
    heights = [c.target_height for c in calibrations if c.target_height is not None]
    scales = [c.flow_scale for c in calibrations if c.flow_scale is not None]
    return Calibration(
        offsets,
        sigmas,
        counts,
        missing,
        float(np.mean(heights)) if heights else None,
        float(np.mean(scales)) if scales else None,
        [f"pooled from {len(calibrations)} logs"],
    )


def calibrate_logs(
    logs: list[Log],
    *,
    window: tuple[float, float] | None = None,
    fit_target_height: bool = False,
    fit_flow_scale: bool = False,
    fit_responder_positions: bool = False,
) -> Calibration:
    """Calibrate one rig from several of its logs (``relnav calibrate``).

    Each log is fitted alone (:func:`calibrate_log`) and the fits are pooled
    (:func:`merge_calibrations`); with ``fit_responder_positions`` the
    offsets and responder positions are then fitted jointly over every log
    (:func:`fit_responders`), keeping the pooled height and flow scale.

    Raises:
        RelnavError: the logs are not of one rig (:func:`check_one_rig`), or
            any error of :func:`calibrate_log`.
    """
    check_one_rig(logs)
    per_log = [
        calibrate_log(
            log,
            window=window,
            fit_target_height=fit_target_height,
            fit_flow_scale=fit_flow_scale,
        )
        for log in logs
    ]
    calibration = per_log[0] if len(per_log) == 1 else merge_calibrations(per_log)
    if fit_responder_positions:
        joint = fit_responders(logs, [window] * len(logs))
        joint.target_height, joint.flow_scale = calibration.target_height, calibration.flow_scale
        joint.notes += calibration.notes[1:] if len(per_log) == 1 else calibration.notes
        calibration = joint
    return calibration


def _plain(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return round(float(value), 6)
    return value


def write_rig(
    path: str | os.PathLike[str],
    rig: Mapping[str, Any],
    inputs: Sequence[str | os.PathLike[str]] = (),
) -> Path:
    """Write a rig (or a partial one, for ``--config``) as YAML, atomically;
    ``path`` must not be one of ``inputs``."""
    import yaml

    from relnav.safeio import atomic_file

    path = Path(path)
    with atomic_file(path, inputs=inputs) as stream:
        yaml.safe_dump(_plain(dict(rig)), stream, sort_keys=False, default_flow_style=None)
    return path
