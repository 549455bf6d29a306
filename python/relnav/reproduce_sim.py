"""The simulation part of ``relnav reproduce``: every scenario of the paper's
three tables, flown closed loop over several seeds, run, scored, and set
side by side with the paper's numbers in a Markdown report with figures.

Call :func:`reproduce_scenarios`; its result is the ``"scenarios"`` part of
``results.json``: one EVAL per scenario, the ``eval --json``
object with the mean over seeds, plus ``*_spread`` (standard deviation over
seeds), ``seeds`` and ``runs`` (each seed's own EVAL).
"""

from __future__ import annotations

import functools
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from relnav.evaluate import evaluate
from relnav.integrity import WARMUP_S, WRONG_DISTANCE_M, format_start_anywhere, start_anywhere
from relnav.native import core as _core
from relnav.safeio import write_text
from relnav.scenarios import SimulatedFlight, list_scenarios, simulate

__all__ = ["DEFAULT_SEEDS", "PAPER_TABLES", "format_report", "reproduce_scenarios"]

DEFAULT_SEEDS = (1, 2, 3, 4, 5)
"""Seeds flown per scenario by default."""

# The paper's Tables I–III: scenario -> (row label, RMSE x y z, SD x y z), m.
# Table II numbers its rows 1–5 without naming the letters; they are listed
# here in the order N, T, U, S, G.
PAPER_TABLES: dict[str, dict[str, tuple[str, tuple[float, ...], tuple[float, ...]]]] = {
    "I": {
        "static-square-0.6": ("0.6 m", (0.053, 0.094, 0.070), (0.044, 0.094, 0.025)),
        "static-square-0.9": ("0.9 m", (0.043, 0.074, 0.074), (0.040, 0.074, 0.038)),
        "static-square-1.2": ("1.2 m", (0.054, 0.086, 0.139), (0.049, 0.084, 0.032)),
    },
    "II": {
        "far-N": ("1", (0.094, 0.040, 0.029), (0.069, 0.040, 0.025)),
        "far-T": ("2", (0.061, 0.044, 0.093), (0.047, 0.020, 0.016)),
        "far-U": ("3", (0.112, 0.068, 0.078), (0.069, 0.042, 0.022)),
        "far-S": ("4", (0.099, 0.040, 0.074), (0.041, 0.018, 0.023)),
        "far-G": ("5", (0.123, 0.046, 0.084), (0.063, 0.046, 0.019)),
    },
    "III": {
        "moving-1": ("1", (0.062, 0.023, 0.035), (0.059, 0.018, 0.023)),
        "moving-2": ("2", (0.081, 0.047, 0.072), (0.064, 0.039, 0.021)),
        "moving-3": ("3", (0.097, 0.048, 0.076), (0.028, 0.020, 0.019)),
        "rotating": ("4", (0.132, 0.065, 0.081), (0.132, 0.047, 0.020)),
    },
}

_TITLES = {
    "I": "Table I — static target, 4 m square at three altitudes",
    "II": "Table II — far responders, letter paths at 0.6 m",
    "III": "Table III — moving target (rows 1–3 driven, row 4 turning)",
}


def _run(flight: SimulatedFlight) -> tuple[np.ndarray, list[str]]:
    return _run_streams(flight.rig, flight.streams)


def _run_streams(
    rig: Mapping[str, Any], streams: Mapping[str, np.ndarray]
) -> tuple[np.ndarray, list[str]]:
    core = _core()
    est, _ = core.run_batch(json.dumps(rig), dict(streams))
    return np.asarray(est), list(core.ESTIMATE_COLUMNS)


def _aggregate(runs: Sequence[Mapping[str, Any]], seeds: Sequence[int]) -> dict[str, Any]:
    """Mean of the seeds' EVALs, with the spread (SD over seeds)."""
    out: dict[str, Any] = {}
    for key in ("rmse", "sd", "mean"):
        values = np.array([run[key] for run in runs])
        out[key] = values.mean(axis=0).tolist()
        out[f"{key}_spread"] = values.std(axis=0).tolist()
    rmse_3d = np.array([run["rmse_3d"] for run in runs])
    out["rmse_3d"] = float(rmse_3d.mean())
    out["rmse_3d_spread"] = float(rmse_3d.std())
    out["n"] = int(sum(run["n"] for run in runs))
    out["window"] = runs[0]["window"]
    nees = [run["nees_mean"] for run in runs if run.get("nees_mean") is not None]
    out["nees_mean"] = float(np.mean(nees)) if nees else None
    out["nees_in_band"] = [run.get("nees_in_band") for run in runs]
    out["seeds"] = list(seeds)
    out["runs"] = list(runs)
    return out


def reproduce_scenarios(
    out_dir: str | os.PathLike[str],
    seeds: Sequence[int] = DEFAULT_SEEDS,
    progress: bool = True,
    *,
    names: Sequence[str] | None = None,
    duration: float | None = None,
    figures: bool = True,
    starts: Sequence[float] | None = None,
) -> dict[str, dict[str, Any]]:
    """Fly, run and score every scenario over ``seeds``; write the report.

    Args:
        out_dir: created if needed; receives ``scenarios.md`` (the three
            tables, the paper's next to ours, and the figures) and
            ``figures/<scenario>/*.png`` (the first seed's flight).
        seeds: noise seeds flown per scenario (closed loop).
        progress: show a tqdm progress bar on stderr.
        names: only these scenarios (default: all).
        duration: cut every flight short, s (tests; the report says so).
        figures: draw the figures.
        starts: also run the first seed's flight of every scenario cut to
            begin at each of these offsets (s) and score it with
            :func:`relnav.integrity.start_anywhere`: each result's
            ``"start_anywhere"``, and a table in the report.

    Returns:
        ``{scenario: EVAL}``, EVAL the ``eval --json`` object averaged over
        the seeds with ``*_spread``, ``seeds`` and ``runs``: the
        ``"scenarios"`` part of ``results.json``.
    """
    from tqdm import tqdm

    from relnav import crlb

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    registry = [entry["name"] for entry in list_scenarios()]
    chosen = list(registry if names is None else names)
    unknown = sorted(set(chosen) - set(registry))
    if unknown:
        raise ValueError(f"unknown scenarios {unknown}; known: {registry}")
    results: dict[str, dict[str, Any]] = {}
    figure_paths: dict[str, list[Path]] = {}
    sources: dict[str, str] = {}
    jobs = [(name, seed) for name in chosen for seed in seeds]
    bar = tqdm(jobs, desc="scenarios", unit="flight", disable=None if progress else True)
    runs: dict[str, list[dict[str, Any]]] = {name: [] for name in chosen}
    anywhere: dict[str, Any] = {}
    for name, seed in bar:
        bar.set_postfix_str(f"{name} seed {seed}")
        flight = simulate(name, seed, closed_loop=True, duration=duration)
        sources[name] = flight.setpoints
        est, columns = _run(flight)
        run = evaluate(est, columns, flight.truth, flight.window)
        # The posterior Cramér–Rao bound along this very flight (relnav.crlb):
        # for a moving target, of the random process it is driven by; and,
        # for comparison, the bound of an estimator told the target's path.
        run["bound"] = crlb.flight_bound(flight)
        if "target" in flight.streams:
            run["bound_known_path"] = crlb.flight_bound(flight, "known_path")
        runs[name].append(run)
        if starts and seed == seeds[0]:
            anywhere[name] = start_anywhere(
                functools.partial(_run_streams, flight.rig), flight.streams, flight.truth, starts
            )
        if figures and seed == seeds[0]:
            from relnav.plots import plot_flight

            figure_paths[name] = plot_flight(est, columns, flight.truth, out / "figures" / name)
    for name in chosen:
        results[name] = _aggregate(runs[name], seeds)
        results[name]["setpoints"] = sources[name]
        if name in anywhere:
            results[name]["start_anywhere"] = anywhere[name]
    comparison = crlb.compare(results)
    for name, row in comparison.items():
        results[name]["bound"] = row["bound"]
        results[name]["bound_ratio"] = row["ratio"]
    report = format_report(results, figure_paths, out, duration)
    report += (
        "\n## How close to the limit\n\n"
        "Per scenario and axis, our RMSE over the seeds next to the posterior "
        "Cramér–Rao lower bound along the same flights (relnav.crlb; a moving "
        "target is driven with white horizontal acceleration, and its bound is that "
        "of this very process, which the estimator is configured with):\n\n"
        + crlb.format_table(comparison)
    )
    known = {
        name: crlb.compare(
            {name: results[name]},
            {name: [run["bound_known_path"] for run in runs[name]]},
        )[name]
        for name in chosen
        if all("bound_known_path" in run for run in runs[name])
    }
    if known:
        report += (
            "\nWhat not knowing the target's motion costs: against the bound of an "
            "estimator told the target's velocity at every instant, the ratios are "
            + "; ".join(
                f"`{name}` {' / '.join(f'{v:.2f}' for v in row['ratio'])}"
                for name, row in known.items()
            )
            + " (x / y / z).\n"
        )
        for name, row in known.items():
            results[name]["bound_known_path"] = row["bound"]
    report += "\n## Integrity\n\n" + _integrity_table(runs) + "\n"
    if anywhere:
        report += (
            "\n## Started anywhere\n\n"
            f"The first seed's flight cut to begin at each start offset, the filter run on it, "
            f"and the truth rows from {WARMUP_S:g} s after its first estimate scored (a row is "
            f"confidently wrong when more than {WRONG_DISTANCE_M:g} m off and outside the "
            "estimate's own 99.9% ellipsoid):\n\n" + format_start_anywhere(anywhere) + "\n"
        )
    write_text(out / "scenarios.md", report)
    return results


def _integrity_table(runs: Mapping[str, Sequence[Mapping[str, Any]]]) -> str:
    """Per scenario, over every seed's scored rows: the share whose error
    exceeds the protection level, and the median levels against the 99.9%
    errors (the worst seed's ratio)."""
    lines = [
        (
            "Rows whose horizontal error exceeds the HPL or vertical error the VPL (integrity "
            "risk 1e-3 per row, half each), over every seed's scored window; the median "
            "protection levels over the actual 99.9% errors (the smallest ratio over the seeds)."
        ),
        "",
        "| scenario | rows | error > PL | share | HPL / 99.9% error | VPL / 99.9% error |",
        "|---|---|---|---|---|---|",
    ]
    for name, seed_runs in runs.items():
        summaries = [
            run["integrity"] for run in seed_runs if (run.get("integrity") or {}).get("hpl_ratio")
        ]
        if not summaries:
            continue
        n = sum(x["n"] for x in summaries)
        exceeded = sum(x["pl_exceeded"] for x in summaries)
        lines.append(
            f"| `{name}` | {n} | {exceeded} | {100.0 * exceeded / max(n, 1):.2f}% | "
            f"{min(x['hpl_ratio'] for x in summaries):.2f} | "
            f"{min(x['vpl_ratio'] for x in summaries if x['vpl_ratio']):.2f} |"
        )
    return "\n".join(lines)


def _cell(mean: float, spread: float) -> str:
    return f"{mean:.3f} ± {spread:.3f}"


def format_report(
    results: Mapping[str, Mapping[str, Any]],
    figures: Mapping[str, Sequence[Path]] | None = None,
    base: Path | None = None,
    duration: float | None = None,
) -> str:
    """The Markdown report: per table, the paper's RMSE/SD next to ours."""
    lines = ["# Simulated experiments of the paper", ""]
    any_result = next(iter(results.values()), None)
    if any_result is not None:
        lines.append(
            f"Closed-loop flights (the controller fed by relnav's estimate), "
            f"{len(any_result['seeds'])} seeds per scenario "
            f"({', '.join(map(str, any_result['seeds']))}); ours is the mean ± SD over "
            f"seeds, scored after the first {any_result['window'][0]:g} s. "
            "Errors are truth − estimate of p_tb_w, m."
        )
    lines.append(
        "The simulation holds only the errors it models (white range noise of "
        "3 cm, IMU noise and bias walks, flow, altimeter and magnetometer noise, "
        "sub-millimetre clock-drift range biases, 30 ms target-attitude "
        "latency), all known to the estimator; the paper's real flights also "
        "had multipath, antenna-pattern and calibration errors, so ours are a "
        "lower bound for the rig rather than a replica of its numbers."
    )
    if duration is not None:
        lines.append(f"Flights cut to {duration:g} s.")
    lines.append("")
    for table, rows in PAPER_TABLES.items():
        present = [name for name in rows if name in results]
        if not present:
            continue
        lines += [f"## {_TITLES[table]}", ""]
        lines.append(
            "| row | scenario | paper e_x | e_y | e_z | σ_x | σ_y | σ_z "
            "| ours e_x | e_y | e_z | σ_x | σ_y | σ_z | NEES |"
        )
        lines.append("|" + "---|" * 15)
        for name in present:
            label, rmse, sd = rows[name]
            ours = results[name]
            paper = [f"{v:.3f}" for v in (*rmse, *sd)]
            mine = [_cell(m, s) for m, s in zip(ours["rmse"], ours["rmse_spread"])]
            mine += [_cell(m, s) for m, s in zip(ours["sd"], ours["sd_spread"])]
            nees = "–" if ours.get("nees_mean") is None else f"{ours['nees_mean']:.2f}"
            lines.append(f"| {label} | `{name}` | " + " | ".join([*paper, *mine, nees]) + " |")
        lines.append("")
    sources = {name: result.get("setpoints", "generated") for name, result in results.items()}
    lines.append(
        "Setpoints: "
        + "; ".join(
            f"`{name}` {Path(src).name if src != 'generated' else src}"
            for name, src in sources.items()
        )
        + "."
    )
    lines.append("")
    if figures:
        lines += ["## Figures (first seed)", ""]
        for name, paths in figures.items():
            rel = [Path(os.path.relpath(p, base)) if base else Path(p) for p in paths]
            lines.append(f"### `{name}`")
            lines.append("")
            lines += [f"![{name} {p.stem}]({p.as_posix()})" for p in rel]
            lines.append("")
    return "\n".join(lines) + "\n"
