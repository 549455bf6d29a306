"""What the UTIL Crazyflie flights' sensors do against motion capture: the
figures docs/models.md and python/relnav/data/crazyflie.yaml quote.

    relnav reproduce --data DATA/util --no-scenarios --out OUT
    python scripts/util_sensor_facts.py OUT DATA/util/MANIFEST.yaml

Per log, from the imported logs and the estimates under OUT:

- tdoa: per anchor pair over the airborne window (residual against motion
  capture, |r| < 1 m), the median spread, its white part (half the mean
  square of consecutive differences) and the autocorrelation of the
  residual's 0.1 s means at 0.1, 0.5 and 1 s;
- ground: the residuals r = measured − true difference after the airborne
  window (median |r|, the shares beyond 1 m and within 0.1 m), and per
  pair: the median spread about its own median; for the pairs whose anchors
  differ in height by more than 1 m, the median of r × sign(z_b − z_a),
  that is of the difference taken as (distance to the higher anchor −
  distance to the lower), measured − true (negative: the higher anchor
  seems nearer); |median r| for the others;
- start support: the share of each 0.3 s burst of time differences that
  motion capture's position explains within 0.5 m, median over the bursts
  in the air (and its 5th percentile) and before the take-off;
- baro: the spread of the change of (barometer − height) over 0.5, 1 and
  2 s, divided by the square root of the time (a random walk's density);
- tof: motion capture's height less the rangefinder's reading times the
  cosine of the tilt (what the reading misses of the body origin's
  height), median in the air (2 s inside the window, readings under 3.5 m)
  and its spread (1.4826 MAD), per band of height (0.3 m), and the same
  before the take-off;
- flow: the least-squares scale of the flow against motion capture's
  (body velocity / height), per axis, the spread of the residual (flow −
  motion capture's) and the autocorrelation of its 0.1 s means at 1 s;
- imu: the largest per-axis spread of the specific force over 0.5 s
  windows, median over the windows on the ground and in the air, and the
  median of the windows' mean specific force in body x in the air (the
  offset the motors' vibration gives it; a level vehicle reads 0); in the
  air (2 s inside the window), the accelerometer's slow error in body x
  and y against motion capture: over 0.5 s windows, the velocity change
  the readings integrate to with motion capture's attitude less motion
  capture's, after one constant offset fitted to the flight, as the
  density of a white noise that spreads as much (RMS over the windows, x
  and y), and the same of what the engine measures online from the
  readings alone (`noise.accel_measured`: the same windows, about the
  readings' 2-s mean);
- touchdown: the filter's largest error in the 1.5 s after the airborne
  window and its σ_z there; the smoother's largest error in the last second
  of the window;
- air: the filter's and the smoother's largest error from 1 s after the
  take-off to 1 s before the landing (the span tests/test_crazyflie.py
  holds under 0.75 m), with σ_z there;
- scale: the slope of the filter's and the smoother's horizontal position
  (about its mean) and velocity against motion capture's, per world axis,
  over the airborne window;
- anchors: what the time differences say about the anchors, at motion
  capture's positions over the airborne window (|r| < 1 m): per-anchor
  constant offsets fitted to the pairs' median residuals (a difference of
  anchors a, b carries o_b − o_a; their mean is not observable and is set
  to 0), their RMS and largest; and the affine map of motion capture's
  trajectory (about its mean) that the differences fit best (Huber
  weights, 0.1 m), as its scale per axis, its rotation about z (degrees)
  and its shift: errors of the anchors' survey and antennas that no
  estimator of these anchors can remove, since they are in every
  difference;
- lost paths: each link's error (tag to anchor) fitted to the residuals
  of every 0.1 s of the airborne window at motion capture's positions
  (|r| < 3 m; a difference of anchors a, b carries link b's error less
  link a's; least squares, less the median link's): the share of the
  links' time they are 0.3 m or more longer than the median link (and
  0.6 m or more), the median and 90th percentile of how long such a run
  lasts, the share of the differences that take part in one, and the
  longest run (its link, its start in seconds from the first truth row,
  its length and its largest excess);
- ranges (two-way ranging logs): per anchor, the median of measured −
  true range at motion capture's positions (|r| < 1 m; the tag's lever arm
  with motion capture's attitude), split into their mean (the part common
  to every range: the tag's antenna delay) and the anchors' deviations
  from it (RMS, largest), and each anchor's with its height; and how far from motion capture's mean position
  the per-anchor median ranges put the tag, the height held at motion
  capture's, by least squares with and without a common offset as an
  unknown.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import yaml

from relnav.calibrate import interp_quat, rotation_matrices
from relnav.logio import read_estimate, read_log


def tdoa_residuals(log, t: np.ndarray, rows: np.ndarray) -> np.ndarray:
    anchors = np.asarray(log.rig["responders_t"], dtype=float)
    tag = np.asarray(log.rig["requesters_b"][0], dtype=float)
    truth = log.truth
    p = np.stack([np.interp(t, truth[:, 0], truth[:, 1 + k]) for k in range(3)], axis=1) + tag
    a, b = rows[:, 2].astype(int), rows[:, 3].astype(int)
    model = np.linalg.norm(p - anchors[b], axis=1) - np.linalg.norm(p - anchors[a], axis=1)
    return rows[:, 4] - model


def _autocorrelation(t: np.ndarray, r: np.ndarray, lags: tuple[int, ...]) -> list[float]:
    edges = np.arange(t[0], t[-1], 0.1)
    index = np.digitize(t, edges)
    means = np.array(
        [r[index == i].mean() if np.any(index == i) else np.nan for i in range(1, len(edges))]
    )
    means = means - np.nanmean(means)
    out = []
    for lag in lags:
        u, v = means[:-lag], means[lag:]
        ok = ~np.isnan(u) & ~np.isnan(v)
        out.append(float(np.sum(u[ok] * v[ok]) / np.sqrt(np.sum(u[ok] ** 2) * np.sum(v[ok] ** 2))))
    return out


def tdoa_facts(log, window: tuple[float, float]) -> str:
    rows = log.streams["tdoa"]
    t = rows[:, 0]
    inside = (t > window[0]) & (t < window[1]) & (t < log.truth[-1, 0])
    r = tdoa_residuals(log, t[inside], rows[inside])
    good = np.abs(r) < 1.0
    spreads, whites, correlations = [], [], []
    pairs = {(int(x), int(y)) for x, y in rows[inside][:, 2:4]}
    for a, b in sorted(pairs):
        mine = good & (rows[inside][:, 2] == a) & (rows[inside][:, 3] == b)
        if mine.sum() < 200:
            continue
        x = r[mine]
        spreads.append(np.std(x))
        whites.append(np.sqrt(0.5 * np.mean(np.diff(x) ** 2)))
        correlations.append(_autocorrelation(t[inside][mine], x, (1, 5, 10)))
    text = "tdoa: no pair with 200 differences"
    if spreads:
        acf = np.median(np.array(correlations), axis=0)
        text = (
            f"tdoa: {len(spreads)} pairs, spread {np.median(spreads):.3f} m, white "
            f"{np.median(whites):.3f} m, autocorrelation 0.1/0.5/1 s "
            + " / ".join(f"{v:.2f}" for v in acf)
        )
    after = (t > window[1]) & (t < log.truth[-1, 0])
    if after.sum() > 20:
        r_after = tdoa_residuals(log, t[after], rows[after])
        g = np.abs(r_after)
        text += (
            f"; ground after landing: median |r| {np.median(g):.2f} m, beyond 1 m "
            f"{np.mean(g > 1.0):.0%}, within 0.1 m {np.mean(g < 0.1):.0%}"
        )
        text += _ground_pairs(log, rows[after], r_after)
    return text


def _ground_pairs(log, rows: np.ndarray, r: np.ndarray) -> str:
    """Each pair's median residual on the ground, signed toward the higher
    anchor (r × sign(z_b − z_a)), for the pairs whose anchors are more than
    1 m apart in height and for the others, and the median spread of a
    pair's residuals about its own median."""
    z = np.asarray(log.rig["responders_t"], dtype=float)[:, 2]
    across, level, spreads = [], [], []
    for a, b in {(int(x), int(y)) for x, y in rows[:, 2:4]}:
        mine = (rows[:, 2] == a) & (rows[:, 3] == b)
        if mine.sum() < 10:
            continue
        median = float(np.median(r[mine]))
        spreads.append(float(np.median(np.abs(r[mine] - median))))
        if abs(z[b] - z[a]) > 1.0:
            across.append(median * np.sign(z[b] - z[a]))
        else:
            level.append(abs(median))
    if not spreads:
        return ""
    text = f"; per pair: spread about its median {np.median(spreads):.2f} m"
    if across:
        text += f", across heights {np.median(across):+.2f} m toward the higher anchor"
    if level:
        text += f", at one height |median| {np.median(level):.2f} m"
    return text


def baro_facts(log) -> str:
    if "baro" not in log.streams:
        return "baro: none"
    rows = log.streams["baro"]
    truth = log.truth
    keep = (rows[:, 0] > truth[0, 0]) & (rows[:, 0] < truth[-1, 0])
    t, b = rows[keep, 0], rows[keep, 1]
    x = b - np.interp(t, truth[:, 0], truth[:, 3])
    edges = np.arange(t[0], t[-1], 0.5)
    means = np.array(
        [
            x[(t >= e) & (t < e + 0.5)].mean() if np.any((t >= e) & (t < e + 0.5)) else np.nan
            for e in edges
        ]
    )
    densities = []
    for lag in (1, 2, 4):
        d = means[lag:] - means[:-lag]
        densities.append(np.std(d[~np.isnan(d)]) / np.sqrt(0.5 * lag))
    return (
        "baro: random-walk density over 0.5/1/2 s "
        + " / ".join(f"{v:.2f}" for v in densities)
        + " m/sqrt(s)"
    )


def tof_facts(log, window: tuple[float, float] | None) -> str:
    if "rangefinder" not in log.streams:
        return "tof: none"
    truth, rows = log.truth, log.streams["rangefinder"]
    t = rows[:, 0]
    keep = (t > truth[0, 0]) & (t < truth[-1, 0]) & (rows[:, 1] < 3.5)
    t, reading = t[keep], rows[keep, 1]
    height = np.interp(t, truth[:, 0], truth[:, 3])
    missed = height - reading * _r_wb_at(truth, t)[:, 2, 2]

    def spread(x: np.ndarray) -> str:
        median = np.median(x)
        return f"{median:.3f} ± {1.4826 * np.median(np.abs(x - median)):.3f}"

    parts = []
    if window is not None:
        air = (t > window[0] + 2.0) & (t < window[1] - 2.0)
        if air.any():
            parts.append(f"in the air {spread(missed[air])} m")
            bands = []
            for low in np.arange(0.0, 3.0, 0.3):
                band = air & (height >= low) & (height < low + 0.3)
                if np.count_nonzero(band) > 30:
                    bands.append(f"{low:.1f}-{low + 0.3:.1f} m {np.median(missed[band]):.3f}")
            parts.append("by height " + ", ".join(bands))
        before = t < window[0]
    else:
        before = np.ones_like(t, dtype=bool)
    if before.any():
        parts.append(f"before the take-off {spread(missed[before])} m")
    return "tof: height less reading " + "; ".join(parts)


def flow_facts(log) -> str:
    if "flow" not in log.streams:
        return "flow: none"
    truth, flow = log.truth, log.streams["flow"]
    t = flow[:, 0]
    keep = (t > truth[0, 0]) & (t < truth[-1, 0])
    t, flow = t[keep], flow[keep]
    v_w = np.stack([np.interp(t, truth[:, 0], truth[:, k]) for k in (4, 5, 6)], axis=1)
    v_b = np.einsum("nji,nj->ni", _r_wb_at(truth, t), v_w)
    height = np.interp(t, truth[:, 0], truth[:, 3])
    air = height > 0.4
    if not air.any():
        return "flow: never in the air"
    scales, spreads, lagged = [], [], []
    for axis in range(2):
        predicted, measured = v_b[air, axis] / height[air], flow[air, 1 + axis]
        scales.append(predicted @ measured / (predicted @ predicted))
        residual = measured - predicted
        spreads.append(float(np.std(residual)))
        lagged.append(_autocorrelation(t[air], residual, (10,))[0])
    return (
        "flow: scale x / y "
        + " / ".join(f"{s:.2f}" for s in scales)
        + ", residual spread "
        + " / ".join(f"{s:.2f}" for s in spreads)
        + " 1/s, autocorrelation at 1 s "
        + " / ".join(f"{c:.2f}" for c in lagged)
    )


def imu_facts(log, window: tuple[float, float] | None) -> str:
    imu = log.streams["imu"]
    spreads, in_air, means_x = [], [], []
    for start in np.arange(imu[0, 0], imu[-1, 0] - 0.5, 0.5):
        rows = imu[(imu[:, 0] >= start) & (imu[:, 0] < start + 0.5)]
        if len(rows) < 50:
            continue
        spreads.append(rows[:, 4:7].std(axis=0).max())
        means_x.append(rows[:, 4].mean())
        in_air.append(window is not None and window[0] <= start <= window[1])
    spreads, in_air, means_x = np.array(spreads), np.array(in_air), np.array(means_x)
    parts = [
        f"{label} {np.median(spreads[mask]):.2f}"
        for label, mask in (("ground", ~in_air), ("air", in_air))
        if mask.any()
    ]
    line = "imu: specific-force spread over 0.5 s (m/s^2), median " + ", ".join(parts)
    if in_air.any():
        line += f"; body-x specific force in the air, median {np.median(means_x[in_air]):+.2f}"
    if window is not None:
        truth_density, online_density = _slow_accel_noise(log, window)
        line += (
            f"; slow noise in body x/y (m/s^2/sqrt(Hz)): against motion capture "
            f"{truth_density:.2f}, measured online {online_density:.2f}"
        )
    return line


SLOW_WINDOW = 0.5
"""Window of the slow accelerometer noise, s (the engine's)."""
SLOW_MEAN_TIME = 2.0
"""Time constant of the mean the online measure is taken about, s (the engine's)."""


def support_facts(log, window: tuple[float, float]) -> str:
    """The share of each 0.3 s burst of time differences (a TDoA start's
    burst) that motion capture's position explains within 0.5 m (a start's
    inliers), in the air and on the ground before the take-off."""
    rows = log.streams["tdoa"]
    t = rows[:, 0]
    rows = rows[(t > log.truth[0, 0]) & (t < log.truth[-1, 0])]
    explained = np.abs(tdoa_residuals(log, rows[:, 0], rows)) < 0.5
    air, ground = [], []
    for begin in np.arange(log.truth[0, 0], log.truth[-1, 0] - 0.3, 0.3):
        mine = (rows[:, 0] >= begin) & (rows[:, 0] < begin + 0.3)
        if mine.sum() < 4:
            continue
        share = float(explained[mine].mean())
        if window[0] + 0.5 < begin < window[1] - 0.5:
            air.append(share)
        elif begin + 0.3 < window[0]:
            ground.append(share)
    text = (
        f"start support: in the air median {np.median(air):.2f} "
        f"(5th percentile {np.percentile(air, 5):.2f}, {len(air)} bursts)"
    )
    if ground:
        text += f", on the ground before the take-off median {np.median(ground):.2f}"
    return text


def _r_wb_at(truth: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Motion capture's R_wb at times ``t``, (n, 3, 3)."""
    return rotation_matrices(interp_quat(t, truth[:, 0], truth[:, 7:11]))


def _slow_accel_noise(log, window: tuple[float, float]) -> tuple[float, float]:
    """In the air: the accelerometer's slow error in body x and y against
    motion capture, and as the engine measures it online, both as white
    densities (m/s^2/sqrt(Hz))."""
    imu, truth = log.streams["imu"], log.truth
    rows = imu[(imu[:, 0] > window[0] + 2.0) & (imu[:, 0] < window[1] - 2.0)]
    t, accel_b = rows[:, 0], rows[:, 4:7]
    dt = np.gradient(t)
    r_wb = _r_wb_at(truth, t)
    v_true = np.stack([np.interp(t, truth[:, 0], truth[:, 4 + k]) for k in range(3)], axis=1)
    block = ((t - t[0]) // SLOW_WINDOW).astype(int)
    blocks = range(block.max())
    r_mean = np.array([r_wb[block == b].mean(0) for b in blocks])
    offset_b = np.zeros(3)
    for _ in range(3):
        a_w = np.einsum("kij,kj->ki", r_wb, accel_b - offset_b) - [0.0, 0.0, 9.81]
        error = np.array(
            [
                (a_w[block == b] * dt[block == b, None]).sum(0)
                - (v_true[block == b][-1] - v_true[block == b][0])
                for b in blocks
            ]
        )
        offset_b += np.mean(np.einsum("kji,kj->ki", r_mean, error / SLOW_WINDOW), axis=0)
    error_b = np.einsum("kji,kj->ki", r_mean, error)[:, :2]
    truth_density = float(np.sqrt(np.mean(error_b**2) / SLOW_WINDOW))
    mean = accel_b[0, :2].copy()
    deviation = np.empty((len(t), 2))
    for k in range(len(t)):
        deviation[k] = accel_b[k, :2] - mean
        mean += deviation[k] * (1.0 - np.exp(-dt[k] / SLOW_MEAN_TIME))
    change = np.array([(deviation[block == b] * dt[block == b, None]).sum(0) for b in blocks])
    scale = SLOW_WINDOW * (1.0 - SLOW_WINDOW / (2.0 * SLOW_MEAN_TIME))
    online_density = float(np.sqrt(np.mean(change**2) / scale))
    return truth_density, online_density


def _largest_error(out: Path, name: str, log, key: str, since: float, until: float):
    """The estimate ``key``'s largest error over the truth rows in [since,
    until] and its σ_z there; ``None`` without estimates or rows."""
    path = out / "estimates" / name / f"{key}.csv"
    if not path.is_file():
        return None
    est, columns = read_estimate(path)
    truth = log.truth
    rows = truth[(truth[:, 0] >= since) & (truth[:, 0] <= min(until, est[-1, 0]))]
    if not len(rows):
        return None
    error = np.stack(
        [rows[:, 1 + k] - np.interp(rows[:, 0], est[:, 0], est[:, 1 + k]) for k in range(3)],
        axis=1,
    )
    norm = np.linalg.norm(error, axis=1)
    worst = int(np.argmax(norm))
    sigma_z = np.sqrt(np.interp(rows[worst, 0], est[:, 0], est[:, columns.index("var_pz")]))
    return norm[worst], sigma_z


def touchdown_facts(out: Path, name: str, log, window: tuple[float, float]) -> str:
    if not (out / "estimates" / name / "filter.csv").is_file():
        return "touchdown: no estimates"
    parts = []
    for key, since, until in (
        ("filter", window[1], window[1] + 1.5),
        ("smoother", window[1] - 1.0, window[1]),
    ):
        found = _largest_error(out, name, log, key, since, until)
        if found is not None:
            parts.append(f"{key} {found[0]:.2f} m (σ_z {found[1]:.2f} m)")
    return "touchdown: " + ", ".join(parts) if parts else "touchdown: log ends with the window"


def air_facts(out: Path, name: str, log, window: tuple[float, float]) -> str:
    parts = []
    for key in ("filter", "smoother"):
        found = _largest_error(out, name, log, key, window[0] + 1.0, window[1] - 1.0)
        if found is not None:
            parts.append(f"{key} {found[0]:.2f} m (σ_z {found[1]:.2f} m)")
    return "air: largest error " + ", ".join(parts) if parts else "air: no estimates"


def scale_facts(out: Path, name: str, log, window: tuple[float, float]) -> str:
    """Over the airborne window, the least-squares slope of each estimate's
    horizontal position and velocity (w x, y) against motion capture's, the
    position's about its own mean: above 1, the estimate makes the flight
    wider or faster than it was."""
    truth = log.truth
    parts = []
    for key in ("filter", "smoother"):
        path = out / "estimates" / name / f"{key}.csv"
        if not path.is_file():
            return "scale: no estimates"
        est, columns = read_estimate(path)
        rows = truth[(truth[:, 0] >= window[0]) & (truth[:, 0] <= min(window[1], est[-1, 0]))]
        slopes = []
        # truth.csv's columns: t, px, py, pz, vx, vy, vz, ...
        for first, name_x in ((1, "px"), (4, "vx")):
            for axis in range(2):
                true = rows[:, first + axis]
                column = columns.index(name_x) + axis
                estimated = np.interp(rows[:, 0], est[:, 0], est[:, column])
                true, estimated = true - true.mean(), estimated - estimated.mean()
                slopes.append(true @ estimated / (true @ true))
        parts.append(
            f"{key} position x / y {slopes[0]:.3f} / {slopes[1]:.3f}, "
            f"velocity {slopes[2]:.3f} / {slopes[3]:.3f}"
        )
    return "scale: " + "; ".join(parts)


def _tdoa_at_truth(log, window: tuple[float, float]):
    """The airborne window's time differences with |r| < 1 m: anchors a, b,
    the difference, the tag's position by motion capture, the residual."""
    rows = log.streams["tdoa"]
    t = rows[:, 0]
    inside = (t > window[0]) & (t < window[1]) & (t < log.truth[-1, 0])
    rows = rows[inside]
    r = tdoa_residuals(log, rows[:, 0], rows)
    good = np.abs(r) < 1.0
    truth = log.truth
    tag = np.asarray(log.rig["requesters_b"][0], dtype=float)
    p = np.stack([np.interp(rows[:, 0], truth[:, 0], truth[:, 1 + k]) for k in range(3)], 1)
    rows = rows[good]
    return rows[:, 2].astype(int), rows[:, 3].astype(int), rows[:, 4], p[good] + tag, r[good]


LINK_BIN_S = 0.1
"""Span of time differences each link's error is fitted to, s."""
LINK_FIT_OFF_M = 3.0
"""A difference this far off or more is left out of the links' fit, m."""


def link_excess(rows: np.ndarray, r: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Each link's error less the median link's, per bin of [`LINK_BIN_S`]
    from the first row: ``(bin of each row, excess[bin, link])``, NaN where
    a bin has too few differences or links to fit.

    ``rows`` are ``tdoa.csv`` rows (t, tag, a, b, diff) in time order and
    ``r`` their measured − true differences. A difference of anchors a, b
    carries link b's error less link a's, so each bin's differences within
    [`LINK_FIT_OFF_M`] are fitted by least squares with the links' errors
    summing to zero (the differences alone fix them only up to a common
    part)."""
    a, b = rows[:, 2].astype(int), rows[:, 3].astype(int)
    bins = np.floor((rows[:, 0] - rows[0, 0]) / LINK_BIN_S).astype(int)
    excess = np.full((bins.max() + 1, n), np.nan)
    for k in np.unique(bins):
        mine = np.flatnonzero((bins == k) & (np.abs(r) < LINK_FIT_OFF_M))
        links = np.unique(np.concatenate([a[mine], b[mine]]))
        if len(mine) < 4 or len(links) < 4:
            continue
        design = np.zeros((len(mine) + 1, n))
        design[np.arange(len(mine)), b[mine]] = 1.0
        design[np.arange(len(mine)), a[mine]] = -1.0
        design[-1, links] = 1.0
        fit = np.linalg.lstsq(design, np.append(r[mine], 0.0), rcond=None)[0]
        excess[k, links] = fit[links] - np.median(fit[links])
    return bins, excess


def lost_facts(log, window: tuple[float, float]) -> str:
    """Links longer than the median link's (module docstring)."""
    rows = log.streams["tdoa"]
    t = rows[:, 0]
    inside = (t > window[0]) & (t < window[1]) & (t < log.truth[-1, 0])
    rows, t = rows[inside], t[inside]
    r = tdoa_residuals(log, t, rows)
    a, b = rows[:, 2].astype(int), rows[:, 3].astype(int)
    n = len(log.rig["responders_t"])
    bins, excess = link_excess(rows, r, n)
    seen = ~np.isnan(excess)
    long3 = np.where(seen, excess, 0.0) >= 0.3
    long6 = np.where(seen, excess, 0.0) >= 0.6
    runs = []
    for link in range(n):
        edges = np.diff(np.concatenate([[0], long3[:, link].astype(int), [0]]))
        starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        runs += [(link, int(a0), int(e - a0)) for a0, e in zip(starts, ends)]
    touched = long3[bins, a] | long3[bins, b]
    spans = 0.1 * np.array([length for _, _, length in runs]) if runs else np.array([0.0])
    text = (
        f"lost paths: links 0.3 m or more long {long3.sum() / seen.sum():.1%} of the time "
        f"(0.6 m or more {long6.sum() / seen.sum():.1%}), runs of median "
        f"{np.median(spans):.1f} s (90th percentile {np.percentile(spans, 90):.1f} s), "
        f"in {touched.mean():.0%} of the differences"
    )
    if runs:
        link, first, length = max(runs, key=lambda run: run[2])
        largest = np.nanmax(excess[first : first + length, link])
        start = t[0] + 0.1 * first - log.truth[0, 0]
        text += (
            f"; longest: link {link} from {start:.1f} s for {0.1 * length:.1f} s, "
            f"up to {largest:.2f} m"
        )
    return text


def anchor_facts(log, window: tuple[float, float]) -> str:
    """Per-anchor offsets and the best-fitting affine map (module docstring)."""
    anchors = np.asarray(log.rig["responders_t"], dtype=float)
    a, b, diff, p, r = _tdoa_at_truth(log, window)
    n = len(anchors)
    design, medians = [], []
    for i, j in sorted({(int(x), int(y)) for x, y in zip(a, b)}):
        mine = (a == i) & (b == j)
        if mine.sum() < 50:
            continue
        row = np.zeros(n)
        row[j], row[i] = 1.0, -1.0
        design.append(row)
        medians.append(np.median(r[mine]))
    if not design:
        return "anchors: no pair with 50 differences"
    design.append(np.ones(n))
    offsets = np.linalg.lstsq(np.array(design), np.array(medians + [0.0]), rcond=None)[0]

    centre = p.mean(axis=0)

    def residual(theta: np.ndarray) -> np.ndarray:
        q = (p - centre) @ (np.eye(3) + theta[:9].reshape(3, 3)).T + centre + theta[9:]
        model = np.linalg.norm(q - anchors[b], axis=1) - np.linalg.norm(q - anchors[a], axis=1)
        return diff - model

    theta = np.zeros(12)
    for _ in range(20):
        e = residual(theta)
        weight = np.minimum(1.0, 0.1 / np.maximum(np.abs(e), 1e-12))
        jac = np.empty((len(e), 12))
        for k in range(12):
            step = np.zeros(12)
            step[k] = 1e-6
            jac[:, k] = (residual(theta + step) - e) / 1e-6
        w = np.sqrt(weight)
        delta = np.linalg.lstsq(jac * w[:, None], -e * w, rcond=None)[0]
        theta += delta
        if np.abs(delta).max() < 1e-7:
            break
    m = np.eye(3) + theta[:9].reshape(3, 3)
    rotation = np.degrees(0.5 * (m[1, 0] - m[0, 1]))
    return (
        f"anchors: offsets RMS {np.sqrt(np.mean(offsets**2)):.3f} m, largest "
        f"{np.abs(offsets).max():.3f} m; best affine map scale x / y / z "
        + " / ".join(f"{v:.3f}" for v in np.diag(m))
        + f", rotation about z {rotation:+.1f} deg, shift "
        + " / ".join(f"{v:+.3f}" for v in theta[9:])
        + " m"
    )


def range_facts(log) -> str:
    """Per-anchor range offsets and what they do to a fix (module docstring)."""
    rows = log.streams["uwb"]
    truth = log.truth
    t = rows[:, 0]
    inside = (t >= truth[0, 0]) & (t <= truth[-1, 0])
    rows, t = rows[inside], t[inside]
    anchors = np.asarray(log.rig["responders_t"], dtype=float)
    tag_b = np.asarray(log.rig["requesters_b"][0], dtype=float)
    p = np.stack([np.interp(t, truth[:, 0], truth[:, 1 + k]) for k in range(3)], 1)
    tag_w = p + np.einsum(
        "nij,j->ni", rotation_matrices(interp_quat(t, truth[:, 0], truth[:, 7:11])), tag_b
    )
    responder = rows[:, 2].astype(int)
    r = rows[:, 3] - np.linalg.norm(tag_w - anchors[responder], axis=1)
    heard = [
        k for k in range(len(anchors)) if np.count_nonzero((responder == k) & (np.abs(r) < 1)) >= 50
    ]
    if len(heard) < 4:
        return "ranges: fewer than four anchors with 50 ranges"
    offsets = np.array([np.median(r[(responder == k) & (np.abs(r) < 1)]) for k in heard])
    deviations = offsets - offsets.mean()
    measured = np.array([np.median(rows[responder == k, 3]) for k in heard])
    where = tag_w.mean(axis=0)
    fixes = []
    for common in (False, True):
        x, bias = where.copy(), 0.0
        for _ in range(20):
            d = np.linalg.norm(x - anchors[heard], axis=1)
            jac = ((x - anchors[heard]) / d[:, None])[:, :2]
            if common:
                jac = np.column_stack([jac, np.ones(len(heard))])
            step = np.linalg.lstsq(jac, measured - d - bias, rcond=None)[0]
            x[:2] += step[:2]
            if common:
                bias += step[2]
        fixes.append(np.linalg.norm(x[:2] - where[:2]))
    return (
        f"ranges: {len(heard)} anchors, common offset {offsets.mean():+.3f} m, anchors' deviations "
        f"RMS {np.sqrt(np.mean(deviations**2)):.3f} m, largest {np.abs(deviations).max():.3f} m; "
        f"a fix from the median ranges, height known, is {fixes[0]:.3f} m off without a common "
        f"offset, {fixes[1]:.3f} m with it; per anchor (height): "
        + ", ".join(f"{o:+.3f} ({anchors[k, 2]:.1f} m)" for k, o in zip(heard, offsets))
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out", type=Path, help="the folder relnav reproduce wrote")
    parser.add_argument("manifest", type=Path, help="the UTIL dataset's MANIFEST.yaml")
    args = parser.parse_args(argv)
    entries = yaml.safe_load(args.manifest.read_text())["logs"]
    for name, entry in entries.items():
        folder = args.out / "logs" / name
        if not folder.is_dir():
            print(f"{name}: not imported under {args.out / 'logs'}", file=sys.stderr)
            return 2
        log = read_log(folder)
        window = tuple(entry["airborne_window"]) if entry.get("airborne_window") else None
        print(name)
        if "tdoa" in log.streams and window is not None:
            print("  " + tdoa_facts(log, window))
            print("  " + support_facts(log, window))
        print("  " + baro_facts(log))
        print("  " + tof_facts(log, window))
        print("  " + flow_facts(log))
        print("  " + imu_facts(log, window))
        if window is not None:
            print("  " + touchdown_facts(args.out, name, log, window))
            print("  " + air_facts(args.out, name, log, window))
            print("  " + scale_facts(args.out, name, log, window))
        if "tdoa" in log.streams and window is not None:
            print("  " + anchor_facts(log, window))
            print("  " + lost_facts(log, window))
        if "uwb" in log.streams and len(log.streams["uwb"]):
            print("  " + range_facts(log))
    return 0


if __name__ == "__main__":
    sys.exit(main())
