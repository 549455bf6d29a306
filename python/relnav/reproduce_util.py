"""Replay the UTIL Crazyflie flights: ``relnav reproduce --data DIR`` when
``DIR/MANIFEST.yaml`` has the UTIL layout (``rig.anchor_sets`` and
``logs.NAME.anchor_set``).

For every log of the manifest:

1. import its uSD-card event log (:mod:`relnav.importers.crazyflie`) with
   the manifest's anchors into ``OUT/logs/NAME``;
2. run the causal filter and the RTS smoother with the default engine
   configuration and the Crazyflie platform's sensor settings
   (``relnav/data/crazyflie.yaml``), the same for every log;
3. evaluate both against motion capture over the log's airborne window
   (the whole log when it never flies), next to the dataset's own
   error-state EKF (the manifest's ``util_eskf_rmse_3d``, the ``baseline``);
4. draw the 3D path, the error per axis over time and the filter's
   Stanford plot (error against protection level).

``results.json`` gets ``logs.NAME.{filter, smoother}`` (the evaluations of
:func:`relnav.evaluate.evaluate`, as for the ICRA 2018 logs), plus
``baseline.NAME`` with the ESKF's figures and ``learned.NAME`` with what
the filter learned online (its range biases, noise factors and, with the
platform's flow deck, the flow scale factor); ``report.md`` the tables
(accuracy, then integrity: NEES, the share of rows whose error exceeds the
protection level, the protection levels against the actual 99.9% errors).
"""

from __future__ import annotations

import functools
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from relnav.errors import RelnavError

__all__ = ["ESTIMATORS", "is_util_manifest", "reproduce_util"]

ESTIMATORS = ("filter", "smoother")


def is_util_manifest(path: str | os.PathLike[str]) -> bool:
    """True when the manifest has the UTIL layout (anchor sets and Crazyflie logs)."""
    from relnav.config import load_yaml

    data = load_yaml(path).data
    rig = data.get("rig") if isinstance(data, Mapping) else None
    return isinstance(rig, Mapping) and "anchor_sets" in rig


def reproduce_util(
    data: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    settings_path: str | os.PathLike[str] | None = None,
    figures: bool = True,
    progress: bool = True,
    starts: Sequence[float] | None = None,
) -> dict[str, Any]:
    """Run the replay (module docstring); returns ``results.json``'s content.

    With ``starts`` (s), each log is also run by the filter cut to begin at
    every one of them and scored by :func:`relnav.integrity.start_anywhere`;
    the results go to ``results.json``'s ``"start_anywhere"`` and to
    ``report.md``."""
    from tqdm import tqdm

    from relnav import config as _config
    from relnav.evaluate import evaluate
    from relnav.importers import crazyflie
    from relnav.integrity import run_filter, start_anywhere
    from relnav.logio import read_log, write_estimate
    from relnav.native import core as _core
    from relnav.report import warn
    from relnav.safeio import write_text

    data, out = Path(data), Path(out)
    manifest_path = data / "MANIFEST.yaml"
    logs = crazyflie.load_manifest(manifest_path)["logs"]
    if not isinstance(logs, Mapping) or not logs:
        raise RelnavError("the manifest lists no logs", manifest_path)
    core = _core()
    document: dict[str, Any] = {"logs": {}, "baseline": {}, "learned": {}, "scenarios": {}}
    rows: list[tuple[str, Mapping[str, Any], dict[str, Any], tuple[float, float] | None]] = []
    anywhere: dict[str, Any] = {}
    bar = tqdm(total=len(logs), desc="reproduce", unit="log", disable=None if progress else True)
    for name, entry in logs.items():
        bar.set_postfix_str(name)
        source = data / str(entry.get("file", name))
        folder, _, _, _ = crazyflie.import_log(
            source, out / "logs" / name, manifest=manifest_path, warn=warn
        )
        log = read_log(folder)
        config = _config.engine_config(folder / "rig.yaml", settings_path, has_imu=True)
        config_json = _config.to_json(config)
        filtered, smoothed, counters = core.run_batch_smoothed(config_json, log.streams)
        document["learned"][name] = counters["learned"]
        columns = list(core.ESTIMATE_COLUMNS)
        estimates = {"filter": np.asarray(filtered), "smoother": np.asarray(smoothed)}
        for key, values in estimates.items():
            write_estimate(out / "estimates" / name / f"{key}.csv", values, columns)
        assert log.truth is not None
        t0 = float(log.truth[0, 0])
        airborne = entry.get("airborne_window")
        window = None if airborne is None else (airborne[0] - t0, airborne[1] - t0)
        evals = {key: evaluate(v, columns, log.truth, window) for key, v in estimates.items()}
        document["logs"][name] = evals
        if entry.get("util_eskf_rmse_3d") is not None:
            document["baseline"][name] = {
                "estimator": "UTIL error-state EKF (IMU + TDoA), cropped to the airborne window",
                "rmse_3d": entry["util_eskf_rmse_3d"],
                "rmse": entry.get("util_eskf_rmse"),
            }
        rows.append((name, entry, evals, window))
        if starts:
            bar.set_postfix_str(f"start anywhere {name}")
            anywhere[name] = start_anywhere(
                functools.partial(run_filter, config_json),
                log.streams,
                log.truth,
                starts,
                airborne=airborne,
            )
        if figures:
            _figures(name, log.truth, estimates, evals, window, out / "figures")
        bar.update()
    bar.close()
    if starts:
        document["start_anywhere"] = anywhere
    out.mkdir(parents=True, exist_ok=True)
    report = _report(
        rows, document["baseline"], data, out, anywhere, document["learned"], settings_path
    )
    write_text(out / "report.md", report)
    return document


def _axes(values: Any) -> str:
    return " / ".join(f"{v:.3f}" for v in values)


def _report(
    rows: list[tuple[str, Mapping[str, Any], dict[str, Any], tuple[float, float] | None]],
    baseline: Mapping[str, Any],
    data: Path,
    out: Path,
    anywhere: Mapping[str, Any] | None = None,
    learned: Mapping[str, Any] | None = None,
    settings_path: str | os.PathLike[str] | None = None,
) -> str:
    from relnav.integrity import format_integrity_table, format_start_anywhere

    lines = [
        "# UTIL Crazyflie flights: relnav against the dataset's ESKF",
        "",
        (
            f"Logs: `{data}`. Error: motion capture − estimate of the position, the "
            "estimate interpolated to every truth row of the airborne window (the whole log "
            "when the vehicle never flies). RMSE in metres; ratio = relnav / the dataset's "
            "error-state EKF (IMU + TDoA, fed the log cropped to the window). One "
            "configuration for every log: the engine defaults and the Crazyflie platform "
            "settings (`relnav/data/crazyflie.yaml`)."
        ),
        "",
        (
            "| log | kind | ESKF x / y / z | ESKF 3D | filter x / y / z | filter 3D | ratio | "
            "NEES | smoother x / y / z | smoother 3D | ratio | NEES |"
        ),
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, entry, evals, _ in rows:
        base = baseline.get(name)
        cells = [name, str(entry.get("mode", ""))]
        if base is not None:
            cells += [_axes(base["rmse"]) if base.get("rmse") else "", f"{base['rmse_3d']:.3f}"]
        else:
            cells += ["—", "—"]
        for key in ESTIMATORS:
            e = evals[key]
            ratio = f"{e['rmse_3d'] / base['rmse_3d']:.2f}" if base is not None else "—"
            nees = "—" if e["nees_mean"] is None else f"{e['nees_mean']:.1f}"
            cells += [_axes(e["rmse"]), f"{e['rmse_3d']:.3f}", ratio, nees]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", *format_integrity_table({name: evals for name, _, evals, _ in rows})]
    scales = []
    for name, *_ in rows:
        scale = ((learned or {}).get(name) or {}).get("flow_scale")
        if scale:
            scales.append(f"`{name}` ×{scale['factor']:.3f} ± {scale['sigma']:.3f}")
    if scales:
        lines += [
            "",
            (
                "Flow scale learned online (the filter's factor on the rig's `flow_scale` at "
                "the end of the log, ± 1σ): " + ", ".join(scales) + "."
            ),
        ]
    lines += [
        "",
        (
            "Figures: `figures/NAME_path.png` (3D path with truth), `figures/NAME_error.png` "
            "(error per axis over time), `figures/NAME_stanford.png` (the filter's Stanford "
            "plot). Estimates: `estimates/NAME/{filter,smoother}.csv`."
        ),
        "",
    ]
    rerun = f"relnav reproduce --data {data} --no-scenarios --out {out}"
    if settings_path is not None:
        rerun += f" --config {settings_path}"
    if anywhere:
        starts = sorted({s["start"] for r in anywhere.values() for s in r["starts"]})
        rerun += " --starts " + " ".join(f"{s:g}" for s in starts)
        lines += [
            "## Started anywhere",
            "",
            (
                "The filter run on each log cut to begin at each start, scored from 20 s after "
                "its first estimate: rows more than 0.3 m off and outside the estimate's own "
                "99.9% ellipsoid (confidently wrong), and rows whose error exceeds the "
                "protection level; the last two columns count the rows inside the log's "
                "airborne window apart (the rest are on the ground, before the take-off or "
                "after the landing)."
            ),
            "",
            format_start_anywhere(anywhere),
            "",
        ]
    lines += [f"Rerun: `{rerun}`", ""]
    return "\n".join(lines)


def _figures(
    name: str,
    truth: np.ndarray,
    estimates: Mapping[str, np.ndarray],
    evals: Mapping[str, Mapping[str, Any]],
    window: tuple[float, float] | None,
    folder: Path,
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from relnav.integrity import integrity_rows
    from relnav.native import core as _core
    from relnav.plots import plot_stanford
    from relnav.safeio import save_figure

    folder.mkdir(parents=True, exist_ok=True)
    t0 = truth[0, 0]
    a, b = evals["filter"]["window"]
    keep_truth = (truth[:, 0] - t0 >= a) & (truth[:, 0] - t0 <= b)
    styles = {"filter": ("tab:blue", 1.0), "smoother": ("tab:green", 1.2)}

    figure = plt.figure(figsize=(7, 6))
    axes = figure.add_subplot(projection="3d")
    axes.plot(*truth[keep_truth, 1:4].T, color="black", lw=1.5, label="motion capture")
    for key, values in estimates.items():
        t = values[:, 0] - t0
        keep = (t >= a) & (t <= b)
        color, width = styles[key]
        label = f"{key} ({evals[key]['rmse_3d']:.3f} m)"
        axes.plot(*values[keep, 1:4].T, color=color, lw=width, alpha=0.8, label=label)
    axes.set_xlabel("x [m]")
    axes.set_ylabel("y [m]")
    axes.set_zlabel("z [m]")
    axes.set_title(f"{name}: position in w")
    axes.legend(loc="upper left", fontsize=8)
    figure.tight_layout()
    save_figure(figure, folder / f"{name}_path.png", dpi=110)
    plt.close(figure)

    figure, axes_list = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    t_truth = truth[keep_truth, 0]
    for key, values in estimates.items():
        color, width = styles[key]
        for axis, ax in enumerate(axes_list):
            estimate = np.interp(t_truth, values[:, 0], values[:, 1 + axis])
            sigma = np.sqrt(np.interp(t_truth, values[:, 0], values[:, 11 + axis]))
            error = truth[keep_truth, 1 + axis] - estimate
            ax.plot(t_truth - t0, error, color=color, lw=width, label=f"{key}")
            ax.fill_between(t_truth - t0, -3 * sigma, 3 * sigma, color=color, alpha=0.12, lw=0)
    for axis, ax in enumerate(axes_list):
        ax.axhline(0.0, color="black", lw=0.5)
        ax.set_ylabel(f"e_{'xyz'[axis]} [m]")
        ax.legend(loc="upper right", fontsize=7)
    axes_list[-1].set_xlabel("t from the first truth row [s]")
    axes_list[0].set_title(f"{name}: motion capture − estimate, ±3σ shaded")
    figure.tight_layout()
    save_figure(figure, folder / f"{name}_error.png", dpi=110)
    plt.close(figure)
    values = estimates["filter"]
    columns = list(_core().ESTIMATE_COLUMNS)
    if "hpl" in columns:
        rows = integrity_rows(values, columns, truth[keep_truth])
        plot_stanford(
            rows, folder / f"{name}_stanford.png", f"{name}: filter, window {a:.1f}–{b:.1f} s"
        )
