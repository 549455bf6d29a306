"""Replay a folder of recorded flights: ``relnav reproduce --data DIR --out DIR``.

For every log listed in ``DIR/MANIFEST.yaml`` (the format of
``shared/data/icra2018/``):

1. import it (:mod:`relnav.importers.icra2018`) into ``OUT/logs/NAME``;
2. calibrate the rig **without that log** (leave-one-out): the responder
   positions and per-pair range offsets fitted jointly to the ranges of the
   other logs that use the same responder set (when there is none, the
   manifest's responders and the mean offset of all pairs of the other
   logs), and ``target_height`` (the rangefinder's offset) pooled over all
   other logs — written to ``OUT/calibration/NAME.yaml``;
3. run the causal filter (``run_batch``) and the RTS smoother
   (``run_batch_smoothed``) with relnav's one configuration for these logs
   (``relnav/data/icra2018.yaml``) plus that calibration;
4. evaluate the onboard estimator (``onboard.csv``), the filter and the
   smoother over the manifest's window with the paper's error definition
   (:func:`relnav.evaluate.evaluate`: truth − estimate, the estimate
   interpolated to every truth row);
5. draw the 3D path with truth, the error per axis over time, and the
   filter's Stanford plot (error against protection level);
6. fit the range error model (:mod:`relnav.errormodel`) to all logs, each
   with its calibration (``OUT/error_model.yaml``: the noise keys, an
   override for ``--config``), and, per log, run the filter on replicas of its
   ranges simulated with the model of the *other* logs
   (:func:`replica_rmse`): the RMSE the model predicts for the flight.

It writes ``OUT/results.json`` (``{"logs": {NAME: {"onboard":
EVAL, "filter": EVAL, "smoother": EVAL}}, "scenarios": {}}``) and
``OUT/report.md``, a Markdown table with the ratios to the onboard estimator.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from relnav import config as _config
from relnav.calibrate import (
    Calibration,
    calibrate_log,
    fit_responders,
    merge_calibrations,
    write_rig,
)
from relnav.errormodel import ErrorModel, fit_error_model, format_error_model
from relnav.errors import RelnavError
from relnav.evaluate import evaluate
from relnav.importers import icra2018
from relnav.integrity import (
    ELLIPSOID_PROBABILITY,
    WARMUP_S,
    WRONG_DISTANCE_M,
    format_integrity_table,
    format_start_anywhere,
    run_filter,
    start_anywhere,
)
from relnav.logio import Log, read_estimate, read_log, write_estimate
from relnav.native import core as _core
from relnav.replica import replica
from relnav.safeio import save_figure, write_text

__all__ = ["LogResult", "calibration_for", "log_config_json", "reproduce", "run_log"]

ESTIMATORS = ("onboard", "filter", "smoother")


@dataclass
class LogResult:
    """One log's outcome: the three evaluations and the estimates behind them."""

    name: str
    log: Log
    window: tuple[float, float] | None
    evals: dict[str, dict[str, Any]]
    estimates: dict[str, tuple[np.ndarray, list[str]]]
    calibration_note: str


def calibration_for(
    name: str,
    logs: Mapping[str, Log],
    calibrations: Mapping[str, Calibration],
    windows: Mapping[str, tuple[float, float] | None] | None = None,
) -> tuple[dict[str, Any], str]:
    """The leave-one-out calibration keys for log ``name`` and a note saying
    which logs they come from (never ``name`` itself).

    The other logs with the same antennas give the responder positions and
    the per-pair range offsets, fitted jointly to all their ranges
    (:func:`relnav.calibrate.fit_responders`, each over its ``windows``
    entry); with none, one common offset from every other log, and the
    responders as the manifest places them. ``target_height`` is the mean
    of the other logs' fits."""
    log = logs[name]
    others = [other for other in logs if other != name]
    if not others:
        return {}, "no calibration (no other log)"
    responders = log.rig["responders_t"]
    same_rig = [
        other
        for other in others
        if logs[other].rig["responders_t"] == responders
        and len(logs[other].rig["requesters_b"]) == len(log.rig["requesters_b"])
    ]
    heights = [
        calibrations[o].target_height for o in others if calibrations[o].target_height is not None
    ]
    keys: dict[str, Any] = {}
    if heights:
        keys["target_height"] = float(np.mean(heights))
    if same_rig:
        windows = windows or {}
        joint = fit_responders([logs[o] for o in same_rig], [windows.get(o) for o in same_rig])
        keys["range_offsets"] = joint.range_offsets
        keys["responders_t"] = joint.responders_t
        moved = ", ".join(
            f"{np.linalg.norm(np.subtract(a, b)) * 100:.1f} cm"
            for a, b in zip(joint.responders_t, responders)
        )
        note = (
            f"responder positions (moved {moved}) and range offsets per pair fitted jointly "
            f"to {', '.join(same_rig)}"
        )
    else:
        pooled = merge_calibrations([calibrations[o] for o in others])
        fitted = [
            pooled.range_offsets[i][j]
            for i in range(len(pooled.range_offsets))
            for j in range(len(pooled.range_offsets[i]))
            if (i, j) not in pooled.missing_pairs
        ]
        common = float(np.mean(fitted))
        keys["range_offsets"] = [
            [common] * len(responders) for _ in range(len(log.rig["requesters_b"]))
        ]
        note = f"one common range offset ({common:+.4f} m) from {', '.join(others)} (no other log has this responder set)"
    if heights:
        note += f"; target_height {keys['target_height']:+.4f} m from {', '.join(others)}"
    return keys, note


def log_config_json(
    log: Log, calibration_keys: Mapping[str, Any], settings_path: str | os.PathLike[str] | None
) -> str:
    """The engine configuration (JSON) of one imported log with its calibration."""
    config = _config.engine_config(
        log.path / "rig.yaml", settings_path, has_imu="imu" in log.streams
    )
    keys = dict(calibration_keys)
    if "noise" in keys:
        # A fitted noise model overrides the configuration's noise keys it
        # names, not the whole noise block.
        config["noise"] = {**config.get("noise", {}), **keys.pop("noise")}
    config.update(keys)
    config = _config.validate(config, default_path=str(log.path / "rig.yaml"))
    return _config.to_json(config)


CALIBRATED_KEYS = (
    ("responders_t",),
    ("range_offsets",),
    ("target_height",),
    ("noise", "uwb_range"),
    ("noise", "uwb_range_correlated"),
    ("noise", "uwb_range_correlation_time"),
)
"""The settings the leave-one-out calibration fits per log (where its
other logs allow it) and sets over the configuration's."""


def _check_settings(
    path: str | os.PathLike[str],
    manifest: icra2018.Manifest,
    calibrate: bool = True,
    warn: Callable[[str], None] | None = None,
) -> None:
    """``--config`` checked where it was written: merged over each rig of the
    manifest its logs use (its requesters and a responder set, as the
    import merges it), so that a bad key is named at its line of the file
    rather than in the ``rig.yaml`` imported from it. With ``calibrate``,
    ``warn`` (default :func:`relnav.report.warn`) is told, in one line, of
    the file's keys the calibration replaces."""
    loaded = _config.load_yaml(path)
    for name in dict.fromkeys(entry.responder_set for entry in manifest.logs.values()):
        rig = {"requesters_b": manifest.requesters_b, "responders_t": manifest.responder_sets[name]}
        merged = _config.merge(rig, loaded.data)
        _config.validate(merged, loaded.sources(), default_path=str(manifest.path))
    if not calibrate:
        return
    stated = []
    for key in CALIBRATED_KEYS:
        value: Any = loaded.data
        for part in key:
            value = value.get(part) if isinstance(value, Mapping) else None
        if value is not None:
            stated.append(".".join(key))
    if stated:
        if warn is None:
            from relnav.report import warn
        warn(
            f"{path}: {', '.join(stated)} replaced in each log by its leave-one-out calibration "
            "where it fits them (--no-calibration keeps the file's)"
        )


REPLICA_SEEDS = (1, 2, 3)
"""Seeds of the simulated replica of each flight's ranges."""


def replica_rmse(
    log: Log,
    calibration_keys: Mapping[str, Any],
    model: ErrorModel,
    window: tuple[float, float] | None,
    settings_path: str | os.PathLike[str] | None = None,
) -> float:
    """The filter's 3D RMSE over ``window`` on simulated replicas of
    ``log``'s ranges (:func:`relnav.replica.replica` with the error
    ``model``), averaged over :data:`REPLICA_SEEDS`: what the model
    predicts the flight's RMSE to be."""
    core = _core()
    config_json = log_config_json(log, calibration_keys, settings_path)
    calibrated = dataclasses.replace(log, rig={**log.rig, **calibration_keys})
    assert log.truth is not None
    scores = []
    for seed in REPLICA_SEEDS:
        simulated = replica(calibrated, model, 0.0, seed)
        rows, _ = core.run_batch(config_json, simulated.streams)
        scores.append(
            evaluate(np.asarray(rows), list(core.ESTIMATE_COLUMNS), log.truth, window)["rmse_3d"]
        )
    return float(np.mean(scores))


def run_log(
    log: Log, calibration_keys: Mapping[str, Any], settings_path: str | os.PathLike[str] | None
) -> tuple[np.ndarray, np.ndarray, list[str], dict[str, Any]]:
    """Filter and smoother on one imported log.

    Returns:
        (filter rows, smoother rows, their column names, the counters).
    """
    core = _core()
    config_json = log_config_json(log, calibration_keys, settings_path)
    filtered, counters = core.run_batch(config_json, log.streams)
    _, smoothed, _ = core.run_batch_smoothed(config_json, log.streams)
    return np.asarray(filtered), np.asarray(smoothed), list(core.ESTIMATE_COLUMNS), counters


def reproduce(
    data: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    settings_path: str | os.PathLike[str] | None = None,
    calibrate: bool = True,
    figures: bool = True,
    progress: bool = True,
    starts: Sequence[float] | None = None,
) -> dict[str, Any]:
    """Run the whole replay (module docstring) and return ``results.json``'s content.

    With ``starts`` (s), each log is also run cut to begin at every one of
    them and scored by :func:`relnav.integrity.start_anywhere`; the results
    go to ``results.json``'s ``"start_anywhere"`` and to ``report.md``."""
    from tqdm import tqdm

    data, out = Path(data), Path(out)
    manifest = icra2018.load_manifest(data / "MANIFEST.yaml")
    if not manifest.logs:
        raise RelnavError("the manifest lists no logs", manifest.path)
    settings = icra2018.load_config(settings_path)
    if settings_path is not None:
        _check_settings(settings_path, manifest, calibrate)
    names = list(manifest.logs)

    bar = tqdm(
        total=3 * len(names), desc="reproduce", unit="step", disable=None if progress else True
    )
    logs: dict[str, Log] = {}
    for name in names:
        entry = manifest.logs[name]
        bar.set_postfix_str(f"import {name}")
        folder, _, _ = icra2018.import_log(
            data / entry.file, out / "logs" / name, manifest.path, settings=settings
        )
        logs[name] = read_log(folder)
        bar.update()

    calibrations: dict[str, Calibration] = {}
    for name in names:
        bar.set_postfix_str(f"calibrate {name}")
        calibrations[name] = calibrate_log(
            logs[name],
            window=manifest.logs[name].window,
            fit_target_height="rangefinder" in logs[name].streams,
        )
        bar.update(0)

    windows = [manifest.logs[name].window for name in names]
    keys_of: dict[str, dict[str, Any]] = {}
    notes: dict[str, str] = {}
    calibrated: list[Log] = []
    for name in names:
        keys, note = (
            calibration_for(
                name, logs, calibrations, {n: e.window for n, e in manifest.logs.items()}
            )
            if calibrate
            else ({}, "no calibration")
        )
        keys_of[name], notes[name] = keys, note
        calibrated.append(dataclasses.replace(logs[name], rig={**logs[name].rig, **keys}))
    # Each flight is run, and its replica simulated, with the range error
    # model of the *other* flights (each fitted with its own calibration):
    # the figures are those of a flight the model has not seen.
    loo_models: dict[str, ErrorModel] = {}
    if calibrate and len(names) > 1:
        for k, name in enumerate(names):
            others = [i for i in range(len(names)) if i != k]
            loo_models[name] = fit_error_model(
                [calibrated[i] for i in others], [windows[i] for i in others]
            )
            keys_of[name]["noise"] = loo_models[name].noise_keys()
            notes[name] += f"; range error model from {', '.join(names[i] for i in others)}"

    results: dict[str, LogResult] = {}
    anywhere: dict[str, Any] = {}
    for name in names:
        entry = manifest.logs[name]
        log = logs[name]
        bar.set_postfix_str(f"run {name}")
        keys, note = keys_of[name], notes[name]
        write_rig(out / "calibration" / f"{name}.yaml", keys)
        filtered, smoothed, columns, _ = run_log(log, keys, None)
        estimates_dir = out / "estimates" / name
        write_estimate(estimates_dir / "filter.csv", filtered, columns)
        write_estimate(estimates_dir / "smoother.csv", smoothed, columns)
        onboard, onboard_columns = read_estimate(log.path / icra2018.ONBOARD_FILE)
        estimates = {
            "onboard": (onboard, onboard_columns),
            "filter": (filtered, columns),
            "smoother": (smoothed, columns),
        }
        assert log.truth is not None
        evals = {
            key: evaluate(values, cols, log.truth, entry.window)
            for key, (values, cols) in estimates.items()
        }
        results[name] = LogResult(name, log, entry.window, evals, estimates, note)
        if starts:
            bar.set_postfix_str(f"start anywhere {name}")
            config_json = log_config_json(log, keys, None)
            anywhere[name] = start_anywhere(
                functools.partial(run_filter, config_json), log.streams, log.truth, starts
            )
        bar.update()
        if figures:
            bar.set_postfix_str(f"figures {name}")
            _figures(results[name], out / "figures")
        bar.update()
    bar.close()

    model = fit_error_model(calibrated, windows)
    for k, name in enumerate(names):
        if name in loo_models:
            replica_keys = {
                key: value
                for key, value in keys_of[name].items()
                if key in ("responders_t", "range_offsets", "target_height", "noise")
            }
            predicted = replica_rmse(logs[name], replica_keys, loo_models[name], windows[k])
            results[name].evals["filter"]["replica_rmse_3d"] = predicted
    document = {
        "logs": {name: {key: r.evals[key] for key in ESTIMATORS} for name, r in results.items()},
        "scenarios": {},
    }
    if starts:
        document["start_anywhere"] = anywhere
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "results.json", json.dumps(document, indent=2, allow_nan=False) + "\n")
    write_rig(out / "error_model.yaml", {"noise": model.noise_keys()})
    rerun = f"relnav reproduce --data {data} --out {out}"
    if settings_path is not None:
        rerun += f" --config {settings_path}"
    if starts:
        rerun += " --starts " + " ".join(f"{s:g}" for s in starts)
    write_text(
        out / "report.md", _report(results, manifest, calibrate, data, out, model, anywhere, rerun)
    )
    return document


def _rmse3(result: Mapping[str, Any]) -> str:
    return f"{result['rmse_3d']:.3f}"


def _axes(result: Mapping[str, Any]) -> str:
    return " / ".join(f"{v:.3f}" for v in result["rmse"])


def _report(
    results: Mapping[str, LogResult],
    manifest: icra2018.Manifest,
    calibrate: bool,
    data: Path,
    out: Path,
    model: ErrorModel,
    anywhere: Mapping[str, Any] | None = None,
    rerun: str | None = None,
) -> str:
    """The report; ``rerun`` is the command that reruns it (by default
    ``relnav reproduce --data DATA --out OUT``)."""
    rerun = rerun or f"relnav reproduce --data {data} --out {out}"
    lines = [
        "# Real flights: relnav against the estimator that flew",
        "",
        (
            f"Logs: `{data}` ({manifest.path.name}). Error: motion capture − estimate of the "
            "relative position p_tb_w, the estimate interpolated to every truth row in the "
            "manifest's window (the paper's scripts). RMSE in metres."
        ),
        "",
        (
            "| log | window [s] | onboard x / y / z | onboard 3D | filter x / y / z | filter 3D | "
            "ratio | smoother x / y / z | smoother 3D | ratio |"
        ),
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        onboard, filtered, smoothed = (r.evals[k] for k in ESTIMATORS)
        window = r.evals["onboard"]["window"]
        lines.append(
            f"| {name} | {window[0]:g}–{window[1]:g} | {_axes(onboard)} | {_rmse3(onboard)} | "
            f"{_axes(filtered)} | {_rmse3(filtered)} | "
            f"{filtered['rmse_3d'] / onboard['rmse_3d']:.2f} | {_axes(smoothed)} | "
            f"{_rmse3(smoothed)} | {smoothed['rmse_3d'] / onboard['rmse_3d']:.2f} |"
        )
    lines += ["", *format_integrity_table({name: r.evals for name, r in results.items()})]
    lines += [
        "",
        (
            "Consistency: the mean NEES of the position (3 dof) over the window against the "
            "95% band of a consistent estimator for the independent samples it is worth."
        ),
        "",
        (
            "Replica: the filter's RMSE on simulated replicas of the flight's ranges (same "
            "pairs, times and trajectory; the range error model of the *other* flights; "
            f"{len(REPLICA_SEEDS)} seeds; `relnav.replica`), against the flight's own."
        ),
        "",
        "| log | filter NEES | band | smoother NEES | band | filter RMSE | replica RMSE | ratio |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        cells = []
        for key in ("filter", "smoother"):
            e = r.evals[key]
            band = e.get("nees_band")
            nees = e.get("nees_mean")
            cells.append("–" if nees is None else f"{nees:.2f}")
            cells.append("–" if band is None else f"{band[0]:.2f}–{band[1]:.2f}")
        real = r.evals["filter"]["rmse_3d"]
        predicted = r.evals["filter"].get("replica_rmse_3d")
        cells.append(f"{real:.3f}")
        cells += (
            ["–", "–"] if predicted is None else [f"{predicted:.3f}", f"{predicted / real:.2f}"]
        )
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += [
        "",
        (
            "Range error model of these flights against motion capture, each with its "
            "leave-one-out calibration (`relnav.errormodel`; the source of the noise keys of "
            "`relnav/data/icra2018.yaml`):"
        ),
        "",
        "```",
        format_error_model(model),
        "```",
    ]
    lines += [
        "",
        (
            "One engine configuration for every log (`relnav/data/icra2018.yaml`); per log only "
            "the manifest's facts differ (responder set, attitude convention, window)."
        ),
        "",
        "Calibration (leave-one-out: never from the log it is evaluated on):"
        if calibrate
        else "Calibration: none (`--no-calibration`).",
        "",
    ]
    if calibrate:
        lines += [f"- {name}: {r.calibration_note}" for name, r in results.items()]
        lines.append("")
    lines += [
        (
            "Figures: `figures/NAME_path.png` (3D path with truth), `figures/NAME_error.png` "
            "(error per axis over time). Estimates: `estimates/NAME/{filter,smoother}.csv`; "
            "the onboard one: `logs/NAME/onboard.csv`."
        ),
        "",
        f"Rerun: `{rerun}`",
        "",
    ]
    if anywhere:
        lines += [
            "## Started anywhere",
            "",
            (
                "Each log cut to begin at every start offset, the filter run on it, and the "
                f"truth rows from {WARMUP_S:g} s after its first estimate scored: a row is "
                f"confidently wrong when it is more than {WRONG_DISTANCE_M:g} m off and outside "
                f"the estimate's own {ELLIPSOID_PROBABILITY:.1%} ellipsoid; error > PL counts "
                "rows whose horizontal error exceeds the HPL or vertical error the VPL."
            ),
            "",
            format_start_anywhere(anywhere),
            "",
        ]
    return "\n".join(lines)


def _figures(result: LogResult, folder: Path) -> list[Path]:
    """3D path with truth, and the error per axis over time, of one log."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    truth = result.log.truth
    assert truth is not None
    t0 = truth[0, 0]
    window = result.evals["onboard"]["window"]
    in_window = (truth[:, 0] - t0 >= window[0]) & (truth[:, 0] - t0 <= window[1])
    styles = {
        "onboard": ("tab:orange", 1.0),
        "filter": ("tab:blue", 1.0),
        "smoother": ("tab:green", 1.2),
    }

    path_png = folder / f"{result.name}_path.png"
    figure = plt.figure(figsize=(7, 6))
    axes = figure.add_subplot(projection="3d")
    axes.plot(*truth[in_window, 1:4].T, color="black", lw=1.5, label="motion capture")
    for key, (values, columns) in result.estimates.items():
        t = values[:, 0] - t0
        keep = (t >= window[0]) & (t <= window[1])
        color, width = styles[key]
        axes.plot(
            *values[keep, 1:4].T,
            color=color,
            lw=width,
            alpha=0.8,
            label=f"{key} ({result.evals[key]['rmse_3d']:.3f} m)",
        )
    axes.set_xlabel("x [m]")
    axes.set_ylabel("y [m]")
    axes.set_zlabel("z [m]")
    axes.set_title(f"{result.name}: p_tb_w")
    axes.legend(loc="upper left", fontsize=8)
    figure.tight_layout()
    save_figure(figure, path_png, dpi=110)
    plt.close(figure)

    error_png = folder / f"{result.name}_error.png"
    figure, axes_list = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    t_truth = truth[in_window, 0]
    for key, (values, columns) in result.estimates.items():
        color, width = styles[key]
        for axis, ax in enumerate(axes_list):
            estimate = np.interp(t_truth, values[:, 0], values[:, 1 + axis])
            ax.plot(
                t_truth - t0,
                truth[in_window, 1 + axis] - estimate,
                color=color,
                lw=width,
                label=f"{key} (RMSE {result.evals[key]['rmse'][axis]:.3f} m)",
            )
    for axis, ax in enumerate(axes_list):
        ax.axhline(0.0, color="black", lw=0.5)
        ax.set_ylabel(f"e_{'xyz'[axis]} [m]")
        ax.legend(loc="upper right", fontsize=7)
    axes_list[-1].set_xlabel("t from the first data row [s]")
    axes_list[0].set_title(f"{result.name}: motion capture − estimate")
    figure.tight_layout()
    save_figure(figure, error_png, dpi=110)
    plt.close(figure)
    written = [path_png, error_png]
    values, columns = result.estimates["filter"]
    if "hpl" in columns:
        from relnav.integrity import integrity_rows
        from relnav.plots import plot_stanford

        stanford_png = folder / f"{result.name}_stanford.png"
        rows = integrity_rows(values, columns, truth[in_window])
        plot_stanford(
            rows, stanford_png, f"{result.name}: filter, window {window[0]:g}–{window[1]:g} s"
        )
        written.append(stanford_png)
    return written
