"""How close to the limit: the posterior Cramér–Rao lower bound (PCRLB) of
the simulated scenarios, next to relnav's RMSE over seeds.

The bound is computed in Rust (``relnav_sim::crlb``, docs/benchmarks.md):
Tichavský et al.'s recursion for nonlinear filtering along the trajectory
actually flown, with the engine's measurement and motion models, their
Jacobians at the true states, and the simulation's own noise. No unbiased
estimator can have a smaller mean squared error; an RMSE/bound ratio near 1
means the estimator is as good as the sensors allow.

- :func:`flight_bound` — the bound of one :class:`~relnav.scenarios.SimulatedFlight`
  over its scored window (no new simulation: the very flight that was scored);
- :func:`position_bound` — the same for ``(scenario, seed)``, flying it first;
- :func:`compare` / :func:`format_table` — per scenario and axis, RMSE over
  seeds next to the bound and their ratio, from ``reproduce``'s results;
- :func:`scenario_comparison` — all of it in one call (fly, run, score, bound).

A moving target is driven at random in the simulation: its horizontal
acceleration is white noise of the density the engine is configured with
(``noise.target_accel``), drawn per seed. ``target_prior="ground_vehicle"``
(the default for a moving target) is the bound of that very process: exact
for these scenarios, and the one an estimator that does not know the
target's motion can reach. ``"known_path"`` gives the estimator the target's
true velocity (a "genie"): lower still, and out of reach; the gap between
the two is what not knowing the target's motion costs. A static target has
neither question: its bound is exact.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from relnav.errors import RelnavError
from relnav.native import core as _core

__all__ = [
    "RATIO_TARGET",
    "TARGET_PRIORS",
    "compare",
    "flight_bound",
    "format_table",
    "position_bound",
    "scenario_comparison",
]

RATIO_TARGET = 1.2
"""The largest RMSE / bound relnav accepts on any scenario and axis."""

AXES = ("x", "y", "z")


TARGET_PRIORS = ("known_path", "ground_vehicle")
"""Priors on a moving target's motion (see the module's doc)."""


def flight_bound(flight: Any, target_prior: str = "ground_vehicle") -> list[float]:
    """The bound ``[bx, by, bz]`` (m) of a simulated flight over its scored
    window: ``sqrt(mean P_k)`` per axis of ``p_tb_w`` over the truth rows the
    evaluation scores (``flight.window``, s from the first truth row).

    Args:
        flight: a :class:`relnav.scenarios.SimulatedFlight` (its ``rig`` is
            the estimator configuration with the simulation's noise).
        target_prior: for a moving target, one of :data:`TARGET_PRIORS`.
    """
    moving = "target" in flight.streams
    times, variances = _core().flight_position_bound(
        json.dumps(flight.rig),
        flight.streams,
        np.ascontiguousarray(flight.truth, dtype=np.float64),
        np.ascontiguousarray(flight.target_path, dtype=np.float64) if moving else None,
        target_prior,
    )
    times = np.asarray(times)
    variances = np.asarray(variances)
    since = times - times[0]
    start, end = flight.window
    keep = (since >= start) & (since <= end) & np.all(np.isfinite(variances), axis=1)
    if not np.any(keep):
        raise RelnavError(f"no truth rows in the scored window {flight.window} of {flight.name}")
    return [float(v) for v in np.sqrt(variances[keep].mean(axis=0))]


def position_bound(
    scenario: str,
    seed: int = 1,
    *,
    closed_loop: bool = True,
    setpoints: str | None = None,
    duration: float | None = None,
    target_prior: str = "ground_vehicle",
) -> list[float]:
    """The bound ``[bx, by, bz]`` (m) of scenario ``scenario`` flown with
    ``seed``, exactly as :func:`relnav.scenarios.simulate` flies it (same
    setpoint file, same closed loop), over the scored window."""
    from relnav.scenarios import simulate

    flight = simulate(
        scenario, seed, closed_loop=closed_loop, setpoints=setpoints, duration=duration
    )
    return flight_bound(flight, target_prior)


def compare(
    results: Mapping[str, Mapping[str, Any]],
    bounds: Mapping[str, Sequence[Sequence[float]]] | None = None,
) -> dict[str, dict[str, Any]]:
    """Per scenario and axis: RMSE over seeds, the bound, and their ratio.

    Over seeds, both are root-mean-squares: ``rmse = sqrt(mean_s rmse_s²)``
    and ``bound = sqrt(mean_s bound_s²)``, since the bound limits the mean
    squared error.

    Args:
        results: ``reproduce``'s ``"scenarios"`` (``{name: EVAL}``, each with
            ``runs``, one EVAL per seed).
        bounds: ``{name: [[bx, by, bz] per seed]}`` in the order of ``runs``;
            when None, each run's EVAL must carry ``"bound"`` (as
            ``reproduce`` stores it after calling :func:`flight_bound`).

    Returns:
        ``{name: {"rmse": [x, y, z], "bound": [x, y, z], "ratio": [x, y, z],
        "seeds": n, "within_target": bool}}``.
    """
    out: dict[str, dict[str, Any]] = {}
    for name, result in results.items():
        runs = result["runs"]
        per_seed = [run["bound"] for run in runs] if bounds is None else list(bounds[name])
        if len(per_seed) != len(runs):
            raise ValueError(f"{name}: {len(per_seed)} bounds for {len(runs)} runs")
        rmse = np.sqrt(np.mean(np.square([run["rmse"] for run in runs]), axis=0))
        bound = np.sqrt(np.mean(np.square(per_seed), axis=0))
        ratio = rmse / bound
        out[name] = {
            "rmse": rmse.tolist(),
            "bound": bound.tolist(),
            "ratio": ratio.tolist(),
            "seeds": len(runs),
            "within_target": bool(np.all(ratio <= RATIO_TARGET)),
        }
    return out


def format_table(comparison: Mapping[str, Mapping[str, Any]]) -> str:
    """The comparison as a Markdown table (m; ratio = RMSE / bound)."""
    lines = [
        "| scenario | seeds | RMSE x | y | z | bound x | y | z | ratio x | y | z |",
        "|" + "---|" * 11,
    ]
    for name, row in comparison.items():
        cells = [f"{v:.4f}" for v in (*row["rmse"], *row["bound"])]
        cells += [f"{v:.2f}" for v in row["ratio"]]
        lines.append(f"| `{name}` | {row['seeds']} | " + " | ".join(cells) + " |")
    worst = max(
        (max(row["ratio"]) for row in comparison.values() if row["ratio"]), default=math.nan
    )
    lines.append("")
    lines.append(
        f"Largest ratio {worst:.2f} (target ≤ {RATIO_TARGET}). RMSE and bound are "
        "root-mean-squares over seeds of each seed's value over the scored window."
    )
    return "\n".join(lines) + "\n"


def scenario_comparison(
    names: Sequence[str] | None = None,
    seeds: Sequence[int] = (1, 2, 3, 4, 5),
    *,
    duration: float | None = None,
    progress: bool = True,
    target_prior: str = "ground_vehicle",
) -> dict[str, dict[str, Any]]:
    """Fly every scenario (closed loop) over ``seeds``, run and score it as
    ``reproduce`` does, bound it, and :func:`compare`."""
    from tqdm import tqdm

    from relnav.evaluate import evaluate
    from relnav.scenarios import list_scenarios, simulate

    core = _core()
    chosen = list(names) if names is not None else [e["name"] for e in list_scenarios()]
    results: dict[str, dict[str, Any]] = {name: {"runs": []} for name in chosen}
    jobs = [(name, seed) for name in chosen for seed in seeds]
    for name, seed in tqdm(jobs, desc="bound", unit="flight", disable=None if progress else True):
        flight = simulate(name, seed, closed_loop=True, duration=duration)
        est, _ = core.run_batch(json.dumps(flight.rig), flight.streams)
        run = evaluate(np.asarray(est), list(core.ESTIMATE_COLUMNS), flight.truth, flight.window)
        run["bound"] = flight_bound(flight, target_prior)
        results[name]["runs"].append(run)
    return compare(results)
