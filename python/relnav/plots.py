"""Figures of a flight in the style of the paper's Fig. 5: the 3D path, and
position, velocity and Euler angles against motion capture over time; and
the Stanford plot of the protection levels (:func:`plot_stanford`).

Figures are drawn with matplotlib's Agg renderer on ``Figure`` objects, not
through pyplot, so that importing this module never changes the backend of
the caller's session (a notebook, a GUI) and nothing is left open.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from relnav.safeio import save_figure

__all__ = ["STANFORD_ALERT_LIMIT_M", "euler_zyx_from_quaternion", "plot_flight", "plot_stanford"]

_TRUTH_STYLE = {"color": "black", "linewidth": 1.0, "label": "truth"}
_ESTIMATE_STYLE = {"color": "tab:red", "linewidth": 1.0, "label": "estimate"}
_BAND_SIGMAS = 3.0
_DPI = 120


def euler_zyx_from_quaternion(q_wb: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (rad) of ``R_wb = Rz(yaw) · Ry(pitch) · Rx(roll)``.

    Args:
        q_wb: (n, 4) Hamilton quaternions, **w-first** (qw, qx, qy, qz),
            taking body vectors to world; normalised here.

    Returns:
        (n, 3): roll and yaw in (-π, π], pitch in [-π/2, π/2]. At pitch
        ±π/2 (gimbal lock) roll and yaw are not separable; the formulas
        still return finite angles.
    """
    q = np.asarray(q_wb, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    qw, qx, qy, qz = q.T
    roll = np.arctan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx**2 + qy**2))
    pitch = np.arcsin(np.clip(2.0 * (qw * qy - qz * qx), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy**2 + qz**2))
    return np.column_stack([roll, pitch, yaw])


def plot_flight(
    est: np.ndarray,
    columns: Sequence[str],
    truth: np.ndarray | None,
    out_dir: str | os.PathLike[str],
) -> list[Path]:
    """Draw a flight's estimate against truth and save the figures as PNG.

    Args:
        est: (m, k) estimate rows; columns named by ``columns``, holding at
            least ``t, px, py, pz, vx, vy, vz, qw, qx, qy, qz`` (p_tb_w m,
            v_tb_w m/s, q_wb w-first); ``var_p*``/``var_v*`` (m², (m/s)²)
            add ±3σ bands.
        columns: the k names.
        truth: (n, 11) ``truth.csv`` rows, or None to draw the estimate only.
        out_dir: folder for the PNG files (created if needed).

    Returns:
        The files written: ``path_3d.png``, ``position.png``,
        ``velocity.png``, ``euler.png``. Time axes are seconds from the first
        truth row (or the first estimate row without truth), as ``eval
        --window`` counts them.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    est = np.asarray(est, dtype=np.float64)
    index = {str(name): i for i, name in enumerate(columns)}

    def column(name: str) -> np.ndarray:
        return est[:, index[name]]

    t_zero = float(truth[0, 0]) if truth is not None else float(column("t")[0])
    t_est = column("t") - t_zero
    t_truth = truth[:, 0] - t_zero if truth is not None else None

    written = [_plot_path_3d(est, index, truth, out_dir / "path_3d.png")]
    for name, labels, first, variance_prefix, unit in (
        ("position", ("px", "py", "pz"), 1, "var_p", "m"),
        ("velocity", ("vx", "vy", "vz"), 4, "var_v", "m/s"),
    ):
        series_est = [column(label) for label in labels]
        bands = [
            np.sqrt(np.maximum(column(variance_prefix + label[1]), 0.0))
            if variance_prefix + label[1] in index
            else None
            for label in labels
        ]
        series_truth = [truth[:, first + axis] for axis in range(3)] if truth is not None else None
        written.append(
            _plot_three(
                out_dir / f"{name}.png",
                f"{name} of the MAV relative to the target, world frame",
                [f"{label} [{unit}]" for label in labels],
                t_est,
                series_est,
                bands,
                t_truth,
                series_truth,
            )
        )

    q_wb_est = est[:, [index[name] for name in ("qw", "qx", "qy", "qz")]]
    euler_est = np.degrees(np.unwrap(euler_zyx_from_quaternion(q_wb_est), axis=0))
    euler_truth = None
    if truth is not None:
        euler_truth = np.degrees(np.unwrap(euler_zyx_from_quaternion(truth[:, 7:11]), axis=0))
        # Unwrapped separately, the two curves may start a turn apart (yaw at
        # +179 deg vs -179 deg); shift the estimate by whole turns onto truth.
        for axis in range(3):
            truth_at_start = np.interp(t_est[0], t_truth, euler_truth[:, axis])
            turns = np.round((truth_at_start - euler_est[0, axis]) / 360.0)
            euler_est[:, axis] += 360.0 * turns
    written.append(
        _plot_three(
            out_dir / "euler.png",
            "attitude of the MAV, q_wb as ZYX Euler angles",
            ["roll [deg]", "pitch [deg]", "yaw [deg]"],
            t_est,
            list(euler_est.T),
            [None, None, None],
            t_truth,
            list(euler_truth.T) if euler_truth is not None else None,
        )
    )
    return written


def _save(figure: Figure, path: Path) -> Path:
    FigureCanvasAgg(figure)
    save_figure(figure, path, dpi=_DPI)
    return path


def _plot_path_3d(
    est: np.ndarray, index: dict[str, int], truth: np.ndarray | None, path: Path
) -> Path:
    import mpl_toolkits.mplot3d  # noqa: F401  (registers the "3d" projection)

    figure = Figure(figsize=(6.4, 5.6), layout="constrained")
    axes = figure.add_subplot(projection="3d")
    if truth is not None:
        axes.plot(truth[:, 1], truth[:, 2], truth[:, 3], **_TRUTH_STYLE)
    axes.plot(est[:, index["px"]], est[:, index["py"]], est[:, index["pz"]], **_ESTIMATE_STYLE)
    axes.set_xlabel("x [m]")
    axes.set_ylabel("y [m]")
    axes.set_zlabel("z [m]")
    # A cube of data: metres are metres on every axis, and a level flight
    # is not blown up to fill the height.
    points = [est[:, [index["px"], index["py"], index["pz"]]]]
    if truth is not None:
        points.append(truth[:, 1:4])
    stacked = np.vstack(points)
    low, high = stacked.min(axis=0), stacked.max(axis=0)
    centre, half = 0.5 * (low + high), max(0.5 * float(np.max(high - low)), 0.25)
    axes.set_xlim(centre[0] - half, centre[0] + half)
    axes.set_ylim(centre[1] - half, centre[1] + half)
    axes.set_zlim(centre[2] - half, centre[2] + half)
    axes.set_box_aspect((1.0, 1.0, 1.0))
    axes.set_title("path of the MAV relative to the target (p_tb_w)")
    axes.legend()
    return _save(figure, path)


def _plot_three(
    path: Path,
    title: str,
    labels: Sequence[str],
    t_est: np.ndarray,
    series_est: Sequence[np.ndarray],
    bands: Sequence[np.ndarray | None],
    t_truth: np.ndarray | None,
    series_truth: Sequence[np.ndarray] | None,
) -> Path:
    figure = Figure(figsize=(8.0, 6.4), layout="constrained")
    axes_list = figure.subplots(3, 1, sharex=True)
    for axis, axes in enumerate(axes_list):
        if series_truth is not None and t_truth is not None:
            axes.plot(t_truth, series_truth[axis], **_TRUTH_STYLE)
        axes.plot(t_est, series_est[axis], **_ESTIMATE_STYLE)
        band = bands[axis]
        if band is not None:
            axes.fill_between(
                t_est,
                series_est[axis] - _BAND_SIGMAS * band,
                series_est[axis] + _BAND_SIGMAS * band,
                color=_ESTIMATE_STYLE["color"],
                alpha=0.15,
                linewidth=0,
                label=f"±{_BAND_SIGMAS:g}σ",
            )
        axes.set_ylabel(labels[axis])
        axes.grid(True, alpha=0.3)
    axes_list[0].set_title(title)
    axes_list[0].legend(loc="upper right", fontsize="small")
    axes_list[-1].set_xlabel("time [s]")
    return _save(figure, path)


STANFORD_ALERT_LIMIT_M = 0.3
"""Alert limit drawn in the Stanford plot, m: an error this large is wrong
enough to matter for a landing (:data:`relnav.integrity.WRONG_DISTANCE_M`)."""


def plot_stanford(
    rows: Mapping[str, np.ndarray],
    path: str | os.PathLike[str],
    title: str,
    alert_limit: float = STANFORD_ALERT_LIMIT_M,
) -> Path:
    """The Stanford plot of an estimate: per row, the position error against
    its protection level, horizontal and vertical side by side, as a 2D
    histogram (log colour scale) on log axes.

    The regions are the standard ones: below the diagonal the error exceeds
    the protection level (misleading information; hazardously misleading
    when the error also exceeds the alert limit while the level does not);
    right of the alert limit the level is too large for the operation
    (unavailable); the rest is nominal. The share of rows in each region is
    printed in it.

    Args:
        rows: :func:`relnav.integrity.integrity_rows` output with ``hpl``
            and ``vpl``.
        path: the PNG written (its folder is created).
        title: figure title.
        alert_limit: alert limit, m, for both panels.
    """
    from matplotlib.colors import LogNorm

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    error_w = rows["error_w"]
    panels = [
        ("horizontal", np.hypot(error_w[:, 0], error_w[:, 1]), rows["hpl"]),
        ("vertical", np.abs(error_w[:, 2]), rows["vpl"]),
    ]
    figure = Figure(figsize=(10.0, 4.8), layout="constrained")
    axes_list = figure.subplots(1, 2)
    for axes, (name, error, level) in zip(axes_list, panels):
        floor = 1e-3
        error = np.maximum(error, floor)
        level = np.maximum(level, floor)
        top = max(float(np.max(error)), float(np.max(level)), 2.0 * alert_limit) * 1.5
        bins = np.geomspace(floor, top, 80)
        counts, _, _ = np.histogram2d(level, error, bins=[bins, bins])
        mesh = axes.pcolormesh(
            bins, bins, counts.T, norm=LogNorm(vmin=1), cmap="viridis", shading="flat"
        )
        figure.colorbar(mesh, ax=axes, label="rows")
        axes.plot([floor, top], [floor, top], color="black", lw=1.0)
        axes.axvline(alert_limit, color="tab:red", lw=1.0, ls="--")
        axes.axhline(alert_limit, color="tab:red", lw=1.0, ls="--")
        n = len(error)
        regions = {
            "nominal": (error <= level) & (level <= alert_limit),
            "unavailable": (error <= level) & (level > alert_limit),
            "misleading": (error > level) & ~((error > alert_limit) & (level <= alert_limit)),
            "hazardously misleading": (error > level)
            & (error > alert_limit)
            & (level <= alert_limit),
        }
        share = {key: 100.0 * np.count_nonzero(mask) / max(n, 1) for key, mask in regions.items()}
        text = {"transform": axes.transAxes, "fontsize": "small", "color": "white"}
        axes.text(0.03, 0.03, f"nominal\n{share['nominal']:.2f}%", **text)
        axes.text(0.97, 0.03, f"unavailable\n{share['unavailable']:.2f}%", ha="right", **text)
        axes.text(0.03, 0.80, f"misleading\n{share['misleading']:.3f}%", **text)
        axes.text(
            0.40,
            0.93,
            f"hazardously misleading {share['hazardously misleading']:.3f}%",
            **text,
        )
        axes.set_xscale("log")
        axes.set_yscale("log")
        axes.set_xlim(floor, top)
        axes.set_ylim(floor, top)
        axes.set_facecolor("#1f1f3a")
        axes.set_xlabel(f"{name} protection level [m]")
        axes.set_ylabel(f"{name} position error [m]")
        axes.set_title(f"{name} ({n} rows; alert limit {alert_limit:g} m)")
    figure.suptitle(title)
    return _save(figure, path)
