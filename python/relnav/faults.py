"""``relnav faults``: the robustness study — every fault scenario
of the engine (``relnav_sim::robustness``), over several seeds, scored against
the clean flight with the same seed.

Each scenario is a simulated 120 s flight with one kind of trouble injected
by the engine's simulator (``crates/relnav-sim/src/faults.rs``): NLOS
ranges, a blocked responder, per-pair range biases (ignored or estimated
online), outages of UWB, flow or the rangefinder, bursts of late events.
The engine runs it (``relnav._core.run_fault_scenario``) and this module
scores the estimate with :func:`relnav.evaluate.evaluate`:

- 3D RMSE of ``p_tb_w`` from ``SETTLE_S`` to the end, mean ± SD over seeds,
  and its ratio to the clean flight of the same seed (mean over seeds);
- the mean NEES (with its band for the time-correlated series, :mod:`relnav.evaluate`) and how
  many seeds are inside its 95% band;
- the engine's late / invalid / gated counts (all sensors) and restarts;
- the UWB outage: the largest error during it and how long after it ends
  the error is back under ``RECOVERY_BOUND_M`` for good;
- the bias scenarios: RMSE and NEES over the flight's second half, once the
  online estimate of the biases has converged.

It writes ``faults.md`` (the table), ``faults.json`` (every number, per
seed) and one figure per scenario (``figures/<scenario>.png``: the error
norm against the clean flight, the fault interval shaded, and the error per
axis inside ±3σ of the estimate).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from relnav import native
from relnav.errors import RelnavError
from relnav.evaluate import evaluate
from relnav.safeio import save_figure, write_text

__all__ = [
    "CLEAN",
    "DEFAULT_SEEDS",
    "FAULT_INTERVALS",
    "RECOVERY_BOUND_M",
    "RECOVERY_WITHIN_S",
    "SETTLE_S",
    "ScenarioResult",
    "format_table",
    "run_study",
]

CLEAN = "clean"
"""The reference scenario: the same flights with no fault."""

NEES_WINDOW_S = 20.0
"""NEES is also scored window by window (from ``SETTLE_S``, this long, the
last one shorter): a filter consistent on average can still be
overconfident for a while (learning biases, after an outage), and a user
acts on the σ at every moment, so NEES must be in band throughout."""

SETTLE_S: float = native.core().SETTLE_S
"""Scores start here, s after take-off: the start-up transient is not a fault
(``relnav_sim::scenarios::SETTLE``, which the engine's tests use too)."""

FAULT_START_S = 30.0
"""Start of the outages and the blockage, s (``relnav_sim::robustness::FAULT_START``)."""

FAULT_INTERVALS: dict[str, tuple[float, float]] = {
    "blocked-responder": (FAULT_START_S, FAULT_START_S + 5.0),
    "uwb-outage-5s": (FAULT_START_S, FAULT_START_S + 5.0),
    "flow-outage-10s": (FAULT_START_S, FAULT_START_S + 10.0),
    "rangefinder-outage-10s": (FAULT_START_S, FAULT_START_S + 10.0),
}
"""Scenario -> (start, end) of its fault, s, as ``crates/relnav-sim/src/robustness.rs``
injects it; the other scenarios' faults last the whole flight (NLOS, biases)
or recur (late bursts every 2 s)."""

UWB_OUTAGE = "uwb-outage-5s"
"""The scenario whose recovery is timed."""

BIAS_SCENARIOS = ("bias-0.3", "bias-0.3-online")
"""Scenarios also scored over the second half of the flight."""

RECOVERY_BOUND_M = 0.15
"""After the UWB outage the error must get back under this, m, ..."""

RECOVERY_WITHIN_S = 2.0
"""... within this long after the ranges return, s."""

DEFAULT_SEEDS = 3
"""Seeds ``relnav faults`` flies unless told otherwise."""

MAX_SEEDS = 1000
"""Most seeds of one study: every seed flies every scenario (ten flights of
120 s), so 1000 seeds are hours of flights on one core."""

_COUNTS = ("late", "invalid", "gated")
_DPI = 120


@dataclass
class ScenarioResult:
    """One scenario over every seed; lists are per seed, in seed order.

    Attributes:
        name, description: the engine's.
        duration: the flight, s.
        fault_interval: (start, end) s of the fault, or None (whole flight).
        rmse_3d: 3D RMSE of p_tb_w from ``SETTLE_S`` to the end, m.
        ratio: ``rmse_3d`` over the clean flight's with the same seed.
        nees: mean NEES (3 dof), whether it is
            inside the 95% band of a consistent filter, and that band.
        nees_windows: per seed, the windows of ``NEES_WINDOW_S`` with their
            mean NEES, band and whether it is inside.
        counts: engine counters summed over sensors: late, invalid, gated.
        restarts: how often the filter restarted from multilateration.
        pl_exceeded: per seed, the share of rows from ``SETTLE_S`` whose
            error exceeds the protection level (horizontal or vertical).
        extra: scenario-specific scores (outage, second half), per seed.
    """

    name: str
    description: str
    duration: float
    fault_interval: tuple[float, float] | None
    rmse_3d: list[float] = field(default_factory=list)
    ratio: list[float] = field(default_factory=list)
    nees: list[float] = field(default_factory=list)
    nees_in_band: list[bool] = field(default_factory=list)
    nees_band: list[float] | None = None
    nees_windows: list[list[dict[str, Any]]] = field(default_factory=list)
    counts: list[dict[str, int]] = field(default_factory=list)
    restarts: list[int] = field(default_factory=list)
    pl_exceeded: list[float | None] = field(default_factory=list)
    extra: dict[str, list[Any]] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """Every number, per seed, and the summaries the table shows; a
        non-finite number (a recovery that never came) is ``null``."""
        document = {
            "description": self.description,
            "duration": self.duration,
            "fault_interval": None if self.fault_interval is None else list(self.fault_interval),
            "rmse_3d": self.rmse_3d,
            "rmse_3d_mean": _mean(self.rmse_3d),
            "rmse_3d_sd": _sd(self.rmse_3d),
            "ratio_to_clean": self.ratio,
            "ratio_to_clean_mean": _mean(self.ratio),
            "nees_mean": self.nees,
            "nees_in_band": self.nees_in_band,
            "nees_band": self.nees_band,
            "nees_windows": self.nees_windows,
            "counts": self.counts,
            "restarts": self.restarts,
            "pl_exceeded_share": self.pl_exceeded,
            **self.extra,
        }
        return _finite_or_none(document)


def _finite_or_none(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {key: _finite_or_none(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_none(item) for item in value]
    return value


@dataclass
class _Flight:
    """One run: the estimate, the truth, and the error on truth times."""

    est: np.ndarray
    truth: np.ndarray
    t: np.ndarray  # truth times, s
    error_w: np.ndarray  # truth - estimate of p_tb_w on t, m
    sigma_w: np.ndarray  # sqrt of the estimate's position variances on t, m


# --------------------------------------------------------------------------
# The study
# --------------------------------------------------------------------------


def run_study(
    seeds: Sequence[int],
    out: str | os.PathLike[str],
    *,
    progress: bool = True,
) -> tuple[list[ScenarioResult], list[Path]]:
    """Run every fault scenario over ``seeds``; write the results and figures.

    Args:
        seeds: the simulation seeds; every scenario flies each of them.
        out: folder for ``faults.md``, ``faults.json`` and ``figures/``.
        progress: show a tqdm progress bar on stderr.

    Returns:
        (one result per scenario, clean first; the figure files written).

    Raises:
        RelnavError: no native engine, an engine without the fault
            scenarios, or no seeds or more than ``MAX_SEEDS``.
    """
    from tqdm import tqdm

    if not 1 <= len(seeds) <= MAX_SEEDS:
        raise RelnavError(f"faults: expected 1 to {MAX_SEEDS} seeds, got {len(seeds)}")
    core = _fault_engine()
    columns = list(core.ESTIMATE_COLUMNS)
    scenarios = list(core.fault_scenarios())
    names = [entry["name"] for entry in scenarios]
    if CLEAN not in names:
        raise RelnavError(f"the engine has no '{CLEAN}' fault scenario (it has: {names})")
    scenarios.sort(key=lambda entry: entry["name"] != CLEAN)  # clean first, else in order

    out = Path(out)
    figures_dir = out / "figures"
    figures_dir.mkdir(parents=True, exist_ok=True)
    references: dict[int, _Reference] = {}
    results: list[ScenarioResult] = []
    figures: list[Path] = []
    bar = tqdm(
        total=len(scenarios) * len(seeds),
        desc="fault scenarios",
        unit="flight",
        disable=None if progress else True,
    )
    try:
        for entry in scenarios:
            result = ScenarioResult(
                entry["name"],
                entry["description"],
                float(entry["duration"]),
                FAULT_INTERVALS.get(entry["name"]),
            )
            # Only the first seed's flight is drawn: the others are scored and
            # dropped, so that memory does not grow with the seeds.
            first: _Flight | None = None
            for seed in seeds:
                bar.set_postfix_str(f"{result.name}, seed {seed}")
                flight = _fly(core, columns, result, seed, references)
                first = flight if first is None else first
                bar.update()
            assert first is not None  # seeds is not empty
            if result.name == CLEAN:
                clean_first = first
            results.append(result)
            path = figures_dir / f"{result.name}.png"
            figures.append(plot_fault(result, first, clean_first, path))
    finally:
        bar.close()

    table = format_table(results, seeds)
    write_text(out / "faults.md", table + "\n")
    document = {
        "seeds": [int(seed) for seed in seeds],
        "window": [SETTLE_S, results[0].duration],
        "recovery_bound_m": RECOVERY_BOUND_M,
        "scenarios": {result.name: result.to_json() for result in results},
    }
    write_text(out / "faults.json", json.dumps(document, indent=2, allow_nan=False) + "\n")
    return results, figures


def _fault_engine() -> Any:
    """The native engine with its fault scenarios, or a RelnavError saying so."""
    from relnav.native import core as native_core

    core = native_core()
    if not hasattr(core, "run_fault_scenario"):
        raise RelnavError(
            "the installed engine has no fault scenarios; rebuild it (pip install -e .)"
        )
    return core


@dataclass
class _Reference:
    """The clean flight of one seed, which the faulty flights are compared with."""

    rmse_3d: float
    second_half_rmse_3d: float


def _fly(
    core: Any,
    columns: Sequence[str],
    result: ScenarioResult,
    seed: int,
    references: dict[int, _Reference],
) -> _Flight:
    """Run one seed of a scenario and add its scores to ``result``.

    The clean scenario runs first and fills ``references`` for its seeds.
    """
    est, truth, counters, restarts = core.run_fault_scenario(result.name, int(seed))
    flight = _flight(np.asarray(est), columns, np.asarray(truth))
    scores = evaluate(flight.est, columns, flight.truth, [SETTLE_S, result.duration])
    if result.name == CLEAN:
        half = _second_half(flight, columns, result.duration)
        references[seed] = _Reference(scores["rmse_3d"], half["rmse_3d"])
    reference = references[seed]
    result.rmse_3d.append(scores["rmse_3d"])
    result.ratio.append(scores["rmse_3d"] / reference.rmse_3d)
    result.nees.append(scores["nees_mean"])
    result.nees_in_band.append(bool(scores["nees_in_band"]))
    result.nees_band = scores["nees_band"]
    result.nees_windows.append(_nees_windows(flight, columns, result.duration))
    result.counts.append(
        {key: sum(int(row.get(key, 0)) for row in counters.values()) for key in _COUNTS}
    )
    result.restarts.append(int(restarts))
    integrity = scores.get("integrity") or {}
    result.pl_exceeded.append(integrity.get("pl_exceeded_share"))
    extra = _extra_scores(result.name, flight, columns, result.duration, reference)
    for key, value in extra.items():
        result.extra.setdefault(key, []).append(value)
    return flight


def _flight(est: np.ndarray, columns: Sequence[str], truth: np.ndarray) -> _Flight:
    """The error of an estimate on the truth times it spans."""
    index = {name: i for i, name in enumerate(columns)}
    t_est = est[:, index["t"]]
    keep = (truth[:, 0] >= t_est[0]) & (truth[:, 0] <= t_est[-1])
    t = truth[keep, 0]
    p_est = np.column_stack(
        [np.interp(t, t_est, est[:, index[name]]) for name in ("px", "py", "pz")]
    )
    variances = np.column_stack(
        [np.interp(t, t_est, est[:, index[name]]) for name in ("var_px", "var_py", "var_pz")]
    )
    return _Flight(est, truth, t, truth[keep, 1:4] - p_est, np.sqrt(np.maximum(variances, 0.0)))


def _nees_windows(flight: _Flight, columns: Sequence[str], duration: float) -> list[dict[str, Any]]:
    """NEES over consecutive windows of ``NEES_WINDOW_S`` from ``SETTLE_S``,
    each with the band of the independent samples it is worth."""
    edges = [*np.arange(SETTLE_S, duration, NEES_WINDOW_S), duration]
    if len(edges) > 2 and edges[-1] - edges[-2] < 0.5 * NEES_WINDOW_S:
        del edges[-2]  # a short tail joins the last full window
    windows = []
    for start, end in zip(edges[:-1], edges[1:]):
        scores = evaluate(flight.est, columns, flight.truth, [float(start), float(end)])
        windows.append(
            {
                "from": float(start),
                "to": float(end),
                "nees": scores["nees_mean"],
                "band": scores["nees_band"],
                "in_band": bool(scores["nees_in_band"]),
            }
        )
    return windows


def _second_half(flight: _Flight, columns: Sequence[str], duration: float) -> dict[str, Any]:
    return evaluate(flight.est, columns, flight.truth, [0.5 * duration, duration])


def _extra_scores(
    name: str,
    flight: _Flight,
    columns: Sequence[str],
    duration: float,
    reference: _Reference,
) -> dict[str, Any]:
    """The scores of the outage and of the bias scenarios (empty for the others)."""
    if name == UWB_OUTAGE:
        start, end = FAULT_INTERVALS[name]
        norm = np.linalg.norm(flight.error_w, axis=1)
        during = (flight.t >= start) & (flight.t <= end)
        later = flight.t >= end + RECOVERY_WITHIN_S
        return {
            "outage_max_error": float(norm[during].max()),
            "recovery_s": _recovery_time(flight.t, norm, end),
            "max_error_after_recovery_window": float(norm[later].max()),
        }
    if name in BIAS_SCENARIOS:
        half = _second_half(flight, columns, duration)
        return {
            "second_half_rmse_3d": half["rmse_3d"],
            "second_half_ratio": half["rmse_3d"] / reference.second_half_rmse_3d,
            "second_half_nees": half["nees_mean"],
            "second_half_nees_in_band": bool(half["nees_in_band"]),
        }
    return {}


def _recovery_time(t: np.ndarray, error_norm: np.ndarray, end: float) -> float:
    """Seconds after ``end`` from which the error stays under ``RECOVERY_BOUND_M``
    to the end of the flight (0: it never left; inf: it never got back)."""
    after = t >= end
    over = np.flatnonzero(after & (error_norm >= RECOVERY_BOUND_M))
    if over.size == 0:
        return 0.0
    last = int(over[-1])
    if last + 1 >= len(t):
        return math.inf
    return float(t[last + 1] - end)


# --------------------------------------------------------------------------
# The table
# --------------------------------------------------------------------------


def _mean(values: Sequence[float]) -> float:
    return float(np.mean(values))


def _sd(values: Sequence[float]) -> float:
    return float(np.std(values, ddof=1)) if len(values) > 1 else 0.0


def _mean_sd(values: Sequence[float]) -> str:
    if len(values) == 1:
        return f"{values[0]:.4f}"
    return f"{_mean(values):.4f} ± {_sd(values):.4f}"


def format_table(results: Sequence[ScenarioResult], seeds: Sequence[int]) -> str:
    """The study as a Markdown table, with a line saying how it was scored."""
    n = len(seeds)
    low, high = results[0].nees_band or (math.nan, math.nan)
    seed_text = f"seed {seeds[0]}" if n == 1 else f"seeds {', '.join(str(s) for s in seeds)}"
    intro = (
        f"Fault scenarios: {results[0].duration:g} s simulated flights, {seed_text}. "
        f"RMSE: 3D position error from {SETTLE_S:g} s to the end, mean ± SD over seeds; "
        "ratio: to the clean flight of the same seed, mean over seeds; NEES: mean over the "
        "flight (3 dof), mean over seeds, and the seeds whose NEES lies in its 95% band "
        "(the band of the independent samples the time-correlated series is worth; "
        f"clean flight, first seed: [{low:.2f}, {high:.2f}]); NEES windows: the "
        f"{NEES_WINDOW_S:g} s windows from {SETTLE_S:g} s whose NEES lies in its own band, "
        "over all seeds, and the range of the windows' NEES; counts: per flight, mean over "
        "seeds, all sensors; restarts: "
        f"total over the {n} flight{'s' if n != 1 else ''}; error > PL: the rows whose "
        "horizontal or vertical error exceeds its protection level, over all seeds."
    )
    header = (
        "| scenario | description | RMSE [m] | ratio | NEES | NEES windows | late | invalid "
        "| gated | restarts | fault-specific | error > PL |"
    )
    lines = [intro, "", header, "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for result in results:
        counts = {key: _mean([c[key] for c in result.counts]) for key in _COUNTS}
        in_band = sum(result.nees_in_band)
        windows = [w for seed in result.nees_windows for w in seed]
        windows_in_band = sum(w["in_band"] for w in windows)
        lowest = min((w["nees"] for w in windows), default=math.nan)
        worst = max((w["nees"] for w in windows), default=math.nan)
        lines.append(
            "| "
            + " | ".join(
                [
                    f"`{result.name}`",
                    result.description,
                    _mean_sd(result.rmse_3d),
                    f"{_mean(result.ratio):.2f}",
                    f"{_mean(result.nees):.2f} ({in_band}/{n})",
                    f"{windows_in_band}/{len(windows)} ({lowest:.2f}–{worst:.2f})",
                    *(f"{counts[key]:.0f}" for key in _COUNTS),
                    f"{sum(result.restarts)}",
                    _detail(result),
                    _pl_cell(result.pl_exceeded),
                ]
            )
            + " |"
        )
    return "\n".join(lines)


def _pl_cell(shares: Sequence[float | None]) -> str:
    known = [share for share in shares if share is not None]
    return "–" if not known else f"{100.0 * _mean(known):.2f}%"


def _detail(result: ScenarioResult) -> str:
    extra = result.extra
    n = len(result.rmse_3d)
    if "outage_max_error" in extra:
        start, end = result.fault_interval or (math.nan, math.nan)
        recovery = max(extra["recovery_s"])
        if math.isinf(recovery):
            back = f"not back under {RECOVERY_BOUND_M:g} m by the end"
        elif recovery == 0.0:
            back = f"under {RECOVERY_BOUND_M:g} m when the ranges return"
        else:
            back = f"under {RECOVERY_BOUND_M:g} m for good {recovery:.2f} s after the ranges return"
        return (
            f"worst seed: max error {max(extra['outage_max_error']):.3f} m during "
            f"{start:g}–{end:g} s; {back}; max error "
            f"{max(extra['max_error_after_recovery_window']):.3f} m from "
            f"{end + RECOVERY_WITHIN_S:g} s on"
        )
    if "second_half_rmse_3d" in extra:
        in_band = sum(extra["second_half_nees_in_band"])
        return (
            f"second half ({0.5 * result.duration:g}–{result.duration:g} s): RMSE "
            f"{_mean(extra['second_half_rmse_3d']):.4f} m, "
            f"{_mean(extra['second_half_ratio']):.2f} × clean's, "
            f"NEES {_mean(extra['second_half_nees']):.2f} ({in_band}/{n})"
        )
    return ""


# --------------------------------------------------------------------------
# The figure
# --------------------------------------------------------------------------


def plot_fault(
    result: ScenarioResult, flight: _Flight, clean: _Flight, path: str | os.PathLike[str]
) -> Path:
    """One scenario's first seed: error norm against the clean flight, the fault
    interval shaded (top); the error per axis inside ±3σ of the estimate (bottom)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    path = Path(path)
    figure = Figure(figsize=(9.0, 6.0), layout="constrained")
    FigureCanvasAgg(figure)
    top, bottom = figure.subplots(2, 1, sharex=True)
    norm = np.linalg.norm(flight.error_w, axis=1)
    clean_norm = np.linalg.norm(clean.error_w, axis=1)
    three_sigma = 3.0 * np.linalg.norm(flight.sigma_w, axis=1)
    top.plot(clean.t, clean_norm, color="0.6", linewidth=0.8, label="clean flight")
    top.plot(flight.t, norm, color="tab:red", linewidth=0.9, label=result.name)
    top.plot(
        flight.t,
        three_sigma,
        color="tab:red",
        linestyle="--",
        linewidth=0.7,
        label="3σ (√trace of the position covariance)",
    )
    if result.name == UWB_OUTAGE:
        top.axhline(
            RECOVERY_BOUND_M, color="black", linestyle=":", linewidth=0.8, label="0.15 m bound"
        )
    top.set_ylabel("‖p_tb_w error‖ [m]")
    top.set_yscale("log")
    top.set_title(f"{result.name}: {result.description}", fontsize=10)

    colors = ("tab:blue", "tab:orange", "tab:green")
    for axis, (label, color) in enumerate(zip(("x", "y", "z"), colors)):
        bottom.fill_between(
            flight.t,
            -3.0 * flight.sigma_w[:, axis],
            3.0 * flight.sigma_w[:, axis],
            color=color,
            alpha=0.15,
            linewidth=0,
        )
        bottom.plot(
            flight.t,
            flight.error_w[:, axis],
            color=color,
            linewidth=0.7,
            label=f"e_{label} (band: ±3σ_{label})",
        )
    bottom.set_ylabel("truth − estimate [m]")
    bottom.set_xlabel("time [s]")
    limit = 1.2 * float(np.max(np.abs(flight.error_w[flight.t >= SETTLE_S]), initial=0.05))
    bottom.set_ylim(-limit, limit)
    for panel in (top, bottom):
        if result.fault_interval is not None:
            panel.axvspan(*result.fault_interval, color="gold", alpha=0.3, linewidth=0)
        panel.axvline(SETTLE_S, color="0.8", linewidth=0.6)
        if result.name in BIAS_SCENARIOS:  # the second half is scored on its own
            panel.axvline(0.5 * result.duration, color="0.5", linestyle="--", linewidth=0.6)
        panel.grid(True, linewidth=0.3)
        panel.legend(loc="upper right", fontsize=7)
    save_figure(figure, path, dpi=_DPI)
    return path
