"""``relnav sweep``: Monte Carlo rig studies on Dask.

A YAML spec names the parameters to vary and the seeds; every run simulates
an open-loop flight, runs the estimator and scores it in one call into the
engine (``relnav._core.simulate_and_score``), so the Python and Dask side of
a run is a few microseconds against its tens of milliseconds in Rust. Runs
are independent and deterministic: a run's result depends only on its
parameters and seed, never on the scheduler, the worker or the order.

Spec (every key but ``parameters`` optional)::

    duration: 150          # s, every flight
    seeds: 10              # n (seeds 1..n) or a list of seeds
    design: grid           # grid: every combination; one_at_a_time: each
                           # parameter alone, the others at their baseline
    bound: false           # also the posterior Cramér–Rao bound of each run
    settle: 5              # s at the start not scored
    simulation: {}         # relnav_sim::SimConfig keys for every run (but
                           # duration and the keys the parameters set),
                           # checked by a 1 s dry run
    baseline: {}           # one_at_a_time: values of the parameters held
    parameters:
      antenna_square: [0.3, 0.55, 0.8]   # m, side of the MAV's antenna square
      responder_baseline: [0.5, 1, 2]    # m, spacing of the two responders
      uwb_range: [0.01, 0.03, 0.1]       # m, range noise sigma (noise.uwb_range)
      uwb_rate: [35, 69, 138]            # Hz, ranges per second (8-pair pattern)
      flow: [true, false]                # optical flow on or off
      target_speed: [0, 0.3]             # m/s, target driving along w's x

Output in ``--out DIR``: ``results.csv`` (or ``.parquet``), one row per run
(its parameters, seed, RMSE and SD per axis, 3D RMSE, NEES, bound);
``summary.csv``, per parameter and value the mean over the runs holding it;
``figures/<parameter>.png``, accuracy against each varied parameter; and
``spec.json``, the spec as run.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from relnav.config import merge
from relnav.errors import RelnavError
from relnav.safeio import save_figure, write_text

__all__ = ["PARAMETERS", "SweepSpec", "load_spec", "points_of", "run_sweep", "runs_of"]

PARAMETERS: dict[str, tuple[str, Any]] = {
    "antenna_square": ("m, side of the square of the four MAV antennas", 0.55),
    "responder_baseline": ("m, spacing of the two responders", 1.0),
    "uwb_range": ("m, UWB range noise sigma (noise.uwb_range)", None),
    "uwb_rate": ("Hz, UWB ranges per second", None),
    "flow": ("optical flow on", True),
    "target_speed": ("m/s, target speed along w's x", 0.0),
}
"""Parameter name -> (meaning and unit, the paper's value; None: the
engine's, :func:`paper_values`)."""

_LIMITS: dict[str, tuple[float, float, str]] = {
    "antenna_square": (0.01, 100.0, "m"),
    "responder_baseline": (0.01, 100.0, "m"),
    "uwb_range": (0.0, 10.0, "m"),
    "uwb_rate": (0.0, 10_000.0, "Hz"),
    "target_speed": (0.0, 100.0, "m/s"),
}
"""Parameter name -> (least, most, unit) of a physical value: a rig's
antennas closer than a centimetre or further apart than 100 m, ranges
noisier than 10 m, a target faster than 100 m/s are not a rig study."""

_RENAMED = {"uwb_noise": "uwb_range"}
"""Former parameter names -> today's (the estimator's key names)."""


def paper_values() -> dict[str, Any]:
    """Every parameter at the paper's value; those defined in the engine
    (the noise of the paper's logs, its ranging cycle of eight ranges) read
    from it."""
    from relnav.native import core

    engine = core()
    out = {name: value for name, (_, value) in PARAMETERS.items()}
    out["uwb_range"] = json.loads(engine.PAPER_LOG_NOISE_JSON)["uwb_range"]
    out["uwb_rate"] = 8 / engine.PAPER_UWB_CYCLE
    return out


def _unknown(name: str) -> str:
    if name in _RENAMED:
        return f"renamed {_RENAMED[name]} (the estimator's key name)"
    return f"unknown (known: {', '.join(PARAMETERS)})"


RESULT_METRICS = [
    "rmse_x",
    "rmse_y",
    "rmse_z",
    "sd_x",
    "sd_y",
    "sd_z",
    "rmse_3d",
    "nees_mean",
    "bound_x",
    "bound_y",
    "bound_z",
]

_SPEC_KEYS = {
    "duration",
    "seeds",
    "design",
    "bound",
    "settle",
    "simulation",
    "baseline",
    "parameters",
}


class SweepSpec:
    """A parsed, validated spec (see the module's doc)."""

    def __init__(self, raw: Mapping[str, Any], source: str = "spec") -> None:
        def fail(key: str, problem: str) -> RelnavError:
            return RelnavError(f"{source}: {key}: {problem}")

        if not isinstance(raw, Mapping):
            raise RelnavError(f"{source}: expected a mapping of spec keys")
        unknown = sorted(set(raw) - _SPEC_KEYS)
        if unknown:
            raise fail(unknown[0], f"unknown key (known: {', '.join(sorted(_SPEC_KEYS))})")
        duration = raw.get("duration", 150.0)
        if isinstance(duration, bool) or not isinstance(duration, (int, float)):
            raise fail("duration", f"expected a number of seconds, got {duration!r}"[:200])
        self.duration = float(duration)
        if not (math.isfinite(self.duration) and 0 < self.duration <= MAX_DURATION_S):
            raise fail("duration", f"must be in (0, {MAX_DURATION_S:g}] s, got {duration!r}")
        from relnav.native import core

        # the settling time scoring skips, relnav_sim::scenarios::SETTLE
        settle = raw.get("settle", core().SETTLE_S)
        if isinstance(settle, bool) or not isinstance(settle, (int, float)):
            raise fail("settle", f"expected a number of seconds, got {settle!r}"[:200])
        self.settle = float(settle)
        if not (0 <= self.settle < self.duration):
            raise fail("settle", "must be in [0, duration)")
        seeds = raw.get("seeds", 5)
        if isinstance(seeds, bool):
            raise fail("seeds", "expected a count or a list of seeds")
        if isinstance(seeds, int):
            if not 1 <= seeds <= MAX_RUNS:
                raise fail("seeds", f"must be in [1, {MAX_RUNS}], got {seeds}"[:200])
            self.seeds = list(range(1, seeds + 1))
        elif (
            isinstance(seeds, list)
            and 0 < len(seeds) <= MAX_RUNS
            and all(
                isinstance(s, int) and not isinstance(s, bool) and 0 <= s < 2**64 for s in seeds
            )
        ):
            self.seeds = list(seeds)
        else:
            raise fail("seeds", "expected a count or a non-empty list of non-negative integers")
        self.design = raw.get("design", "grid")
        if self.design not in ("grid", "one_at_a_time"):
            raise fail("design", f"expected grid or one_at_a_time, got {self.design!r}")
        self.bound = bool(raw.get("bound", False))
        self.simulation = _check_simulation(raw.get("simulation") or {}, self.duration, fail)
        parameters = raw.get("parameters")
        if not isinstance(parameters, Mapping) or not parameters:
            raise fail("parameters", "expected a mapping of parameter -> list of values")
        self.parameters: dict[str, list[Any]] = {}
        for name, values in parameters.items():
            if name not in PARAMETERS:
                raise fail(f"parameters.{name}", _unknown(name))
            if isinstance(values, list) and not values:
                raise fail(f"parameters.{name}", "expected a non-empty list of values")
            if not isinstance(values, list):
                values = [values]
            self.parameters[name] = [_check_value(name, v, fail) for v in values]
        baseline = raw.get("baseline") or {}
        if not isinstance(baseline, Mapping):
            raise fail("baseline", "expected a mapping of parameter -> value")
        self.baseline = paper_values()
        for name, value in baseline.items():
            if name not in PARAMETERS:
                raise fail(f"baseline.{name}", _unknown(name))
            self.baseline[name] = _check_value(name, value, fail)
        rates = [*self.parameters.get("uwb_rate", []), self.baseline["uwb_rate"]]
        _check_samples("parameters.uwb_rate", max(rates), self.duration, fail)
        _dry_run(self, fail)
        points = (
            math.prod(len(values) for values in self.parameters.values())
            if self.design == "grid"
            else 1 + sum(len(values) for values in self.parameters.values())
        )
        runs = points * len(self.seeds)
        if runs > MAX_RUNS:
            raise fail(
                "parameters",
                f"{runs} runs ({points} parameter points x {len(self.seeds)} seeds) is more "
                f"than {MAX_RUNS}: split the study",
            )

    def as_dict(self) -> dict[str, Any]:
        return {
            "duration": self.duration,
            "seeds": self.seeds,
            "design": self.design,
            "bound": self.bound,
            "settle": self.settle,
            "simulation": self.simulation,
            "baseline": self.baseline,
            "parameters": self.parameters,
        }


def _check_value(name: str, value: Any, fail: Any) -> Any:
    if name == "flow":
        if not isinstance(value, bool):
            raise fail(f"parameters.{name}", f"expected true or false, got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise fail(f"parameters.{name}", f"expected a number, got {value!r}")
    value = float(value)
    positive = name != "target_speed"
    if not math.isfinite(value) or (positive and value <= 0) or (not positive and value < 0):
        raise fail(f"parameters.{name}", f"must be {'> 0' if positive else '>= 0'}, got {value}")
    least, most, unit = _LIMITS[name]
    if not least <= value <= most:
        raise fail(f"parameters.{name}", f"must be in [{least:g}, {most:g}] {unit}, got {value:g}")
    return value


MAX_SAMPLES = 10_000_000
"""Most samples of one stream in one simulated flight (rate x duration):
a flight is held in memory whole."""


def _check_samples(key: str, rate: float, duration: float, fail: Any) -> None:
    if rate * duration > MAX_SAMPLES:
        raise fail(
            key,
            f"{rate:g} Hz over {duration:g} s is {rate * duration:.3g} samples a flight, "
            f"more than {MAX_SAMPLES:g}",
        )


_SET_BY_PARAMETERS = (
    ("rig", "requesters_b", "antenna_square"),
    ("rig", "responders_t", "responder_baseline"),
    ("uwb_schedule", None, "uwb_rate"),
    ("noise", "uwb_range", "uwb_range"),
    ("sensors", "flow", "flow"),
)
"""``(section, key or None for the whole section, parameter)``: the
simulator keys :func:`simulation_of` sets from each point's parameters."""


def _check_simulation(simulation: Any, duration: float, fail: Any) -> dict[str, Any]:
    """The ``simulation`` mapping, its shape checked here; its values are
    the simulator's to check (:func:`_dry_run`)."""
    if not isinstance(simulation, Mapping):
        raise fail(
            "simulation",
            f"expected a mapping of simulator keys, got {type(simulation).__name__}",
        )
    if "duration" in simulation:
        raise fail("simulation.duration", "the flights' length is the spec's own duration key")
    # the sections the sweep merges its own keys into, whose values the
    # simulator would otherwise never see
    for section in ("noise", "rates", "rig", "sensors", "uwb_schedule"):
        value = simulation.get(section)
        if isinstance(value, list):
            raise fail(
                f"simulation.{section}", f"expected a mapping of keys, got a list of {len(value)}"
            )
        if value is not None and not isinstance(value, Mapping):
            raise fail(f"simulation.{section}", f"expected a mapping, got {type(value).__name__}")
    for section, key, parameter in _SET_BY_PARAMETERS:
        value = simulation.get(section)
        if value is not None and (key is None or key in value):
            name = f"simulation.{section}" + (f".{key}" if key else "")
            raise fail(name, f"set by the sweep's {parameter} parameter, so it would be lost")
    for name, rate in (simulation.get("rates") or {}).items():
        if isinstance(rate, (int, float)) and not isinstance(rate, bool):
            _check_samples(f"simulation.rates.{name}", float(rate), duration, fail)
    return dict(simulation)


def _dry_run(spec: SweepSpec, fail: Any) -> None:
    """Simulate one second of the baseline point: the simulator refuses an
    unknown key, a wrong type or a bad value of ``simulation`` here, named,
    rather than in every run."""
    from relnav.native import core

    sim = {**simulation_of(spec, spec.baseline), "duration": min(spec.duration, 1.0)}
    try:
        sim_json = json.dumps(sim, allow_nan=False)
    except ValueError:
        raise fail("simulation", "every number must be finite (NaN or infinity in it)") from None
    except TypeError as exc:
        raise fail(
            "simulation", f"not plain numbers, strings, lists and mappings ({exc})"
        ) from None
    try:
        core().simulate_flight(sim_json, 1)
    except ValueError as exc:
        # the simulator names the key: "simulation: noise: unknown field ..."
        raise fail("simulation", str(exc).removeprefix("simulation: ")) from None


def load_spec(path: str | os.PathLike[str]) -> SweepSpec:
    """Read and validate a YAML spec; errors name the file and key."""
    from relnav.config import load_yaml

    path = Path(path)
    return SweepSpec(load_yaml(path).data, source=str(path))


def simulation_of(spec: SweepSpec, values: Mapping[str, Any]) -> dict[str, Any]:
    """The ``SimConfig`` JSON object of one parameter point.

    The noise not varied is the paper's logs' (``relnav_sim::NoiseConfig::
    paper_logs``, the simulator's paper setup) unless ``simulation`` states
    it; the rig and the ranging schedule are the paper's, scaled.
    """
    from relnav.native import core

    engine = core()
    sim = merge({"duration": spec.duration}, spec.simulation)
    half = values["antenna_square"] / 2
    spacing = values["responder_baseline"] / 2
    cycle = 8 / values["uwb_rate"]
    step = engine.PAPER_UWB_STEP_SPACING * cycle / engine.PAPER_UWB_CYCLE
    height = engine.RESPONDER_HEIGHT
    noise = {
        **json.loads(engine.PAPER_LOG_NOISE_JSON),
        **dict(spec.simulation.get("noise") or {}),
        "uwb_range": values["uwb_range"],
    }
    pairs = [[[0, 0], [2, 1]], [[0, 1], [2, 0]], [[1, 0], [3, 1]], [[1, 1], [3, 0]]]
    derived = {
        "rig": {
            # The dataset's order: front-left, front-right, rear-right, rear-left.
            "requesters_b": [
                [half, half, 0.0],
                [half, -half, 0.0],
                [-half, -half, 0.0],
                [-half, half, 0.0],
            ],
            "responders_t": [[spacing, 0.0, height], [-spacing, 0.0, height]],
        },
        "uwb_schedule": {
            "cycle": cycle,
            "steps": [{"offset": k * step, "pairs": p} for k, p in enumerate(pairs)],
        },
        "noise": noise,
        "sensors": {"flow": values["flow"]},
    }
    return merge(sim, derived)


def points_of(spec: SweepSpec) -> list[dict[str, Any]]:
    """The parameter points of the design, each a full set of values."""
    names = list(spec.parameters)
    if spec.design == "grid":
        return [
            {**spec.baseline, **dict(zip(names, combo))}
            for combo in itertools.product(*(spec.parameters[n] for n in names))
        ]
    points = []
    seen: set[str] = set()
    for name in names:
        for value in spec.parameters[name]:
            point = {**spec.baseline, name: value}
            key = json.dumps(point, sort_keys=True)
            if key not in seen:
                seen.add(key)
                points.append(point)
    return points


def runs_of(spec: SweepSpec) -> list[dict[str, Any]]:
    """Every run: ``run`` (index), ``seed``, the parameter values and the
    simulation JSON, in a fixed order (points, then seeds)."""
    runs = []
    for point in points_of(spec):
        sim_json = json.dumps(simulation_of(spec, point), sort_keys=True)
        for seed in spec.seeds:
            runs.append({"run": len(runs), "seed": seed, **point, "sim_json": sim_json})
    return runs


def run_chunk(
    jobs: Sequence[tuple[int, str, int, float]], bound: bool, settle: float
) -> list[dict[str, Any]]:
    """Worker side: ``(run, sim_json, seed, target_speed)`` jobs, one engine
    call each. Failures are recorded in the row (``error``), not raised, so
    one bad point never loses a sweep."""
    from relnav import _core

    rows = []
    for run, sim_json, seed, target_speed in jobs:
        row: dict[str, Any] = {"run": run}
        try:
            result = _core.simulate_and_score(
                sim_json, seed, target_speed=target_speed, bound=bound, settle=settle
            )
        except ValueError as exc:
            row["error"] = str(exc)
            rows.append(row)
            continue
        for key in ("rmse", "sd"):
            for k, axis in enumerate("xyz"):
                row[f"{key}_{axis}"] = result[key][k]
        row["rmse_3d"] = result["rmse_3d"]
        row["nees_mean"] = result["nees_mean"]
        for k, axis in enumerate("xyz"):
            row[f"bound_{axis}"] = result["bound"][k] if result["bound"] else math.nan
        for key in ("n", "events", "gated", "seconds"):
            row[key] = result[key]
        row["error"] = ""
        rows.append(row)
    return rows


def _client(scheduler: str | None, workers: int | None):
    from dask.distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler), None
    cluster = LocalCluster(
        n_workers=workers or os.cpu_count() or 1,
        threads_per_worker=1,
        processes=True,
        dashboard_address=":0",
    )
    return Client(cluster), cluster


def run_sweep(
    spec: SweepSpec,
    out_dir: str | os.PathLike[str],
    *,
    scheduler: str | None = None,
    client: Any = None,
    workers: int | None = None,
    chunk: int | None = None,
    fmt: str = "csv",
    figures: bool = True,
    progress: bool = True,
) -> Any:
    """Run every run of ``spec`` on Dask and write the outputs to ``out_dir``.

    Args:
        scheduler: address of a running Dask scheduler (``tcp://host:8786``);
            None starts a local cluster of ``workers`` processes.
        client: an existing ``dask.distributed.Client`` (takes precedence).
        chunk: runs per Dask task (default: about 20 tasks per worker).
        fmt: ``csv`` or ``parquet`` (needs pyarrow) for ``results``.

    Returns:
        The results as a pandas DataFrame, one row per run, in run order.
    """
    import pandas as pd
    from dask.distributed import as_completed
    from tqdm import tqdm

    if fmt not in ("csv", "parquet"):
        raise RelnavError(f"--format: expected csv or parquet, got {fmt!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    runs = runs_of(spec)
    own = None
    cluster = None
    if client is None:
        own, cluster = _client(scheduler, workers)
        client = own
    try:
        n_workers = max(1, len(client.scheduler_info().get("workers", {})) or (workers or 1))
        size = chunk or max(1, math.ceil(len(runs) / (20 * n_workers)))
        jobs = [(r["run"], r["sim_json"], r["seed"], float(r["target_speed"])) for r in runs]
        chunks = [jobs[i : i + size] for i in range(0, len(jobs), size)]
        start = time.perf_counter()
        futures = [client.submit(run_chunk, c, spec.bound, spec.settle, pure=False) for c in chunks]
        rows: list[dict[str, Any]] = []
        with tqdm(
            total=len(runs), desc="sweep", unit="run", disable=None if progress else True
        ) as bar:
            for future in as_completed(futures):
                done = future.result()
                rows.extend(done)
                bar.update(len(done))
        wall = time.perf_counter() - start
    finally:
        if own is not None:
            own.close()
        if cluster is not None:
            cluster.close()
    by_run = {row["run"]: row for row in rows}
    records = []
    for r in runs:
        record = {k: v for k, v in r.items() if k != "sim_json"}
        record.update(by_run[r["run"]])
        records.append(record)
    frame = pd.DataFrame.from_records(records)
    for metric in RESULT_METRICS:  # absent when every run failed
        if metric not in frame:
            frame[metric] = math.nan
    if fmt == "parquet":
        try:
            frame.to_parquet(out / "results.parquet", index=False)
        except ImportError as exc:
            raise RelnavError(f"--format parquet needs pyarrow ({exc})") from None
    else:
        write_text(out / "results.csv", frame.to_csv(index=False, float_format="%.6g"))
    summary = summarize(frame, spec)
    write_text(out / "summary.csv", summary.to_csv(index=False, float_format="%.6g"))
    meta = {**spec.as_dict(), "runs": len(runs), "wall_seconds": wall}
    write_text(out / "spec.json", json.dumps(meta, indent=2) + "\n")
    if figures:
        plot_sweep(frame, spec, out / "figures")
    frame.attrs["wall_seconds"] = wall
    return frame


def _runs_for(frame: Any, spec: SweepSpec, name: str) -> Any:
    """The runs that show the effect of parameter ``name``: the successful
    ones, and in a one-at-a-time design only those with every other
    parameter at its baseline."""
    ok = frame[frame["error"] == ""] if "error" in frame else frame
    if spec.design == "one_at_a_time":
        for other in spec.parameters:
            if other != name:
                ok = ok[ok[other] == spec.baseline[other]]
    return ok


def summarize(frame: Any, spec: SweepSpec) -> Any:
    """Per varied parameter and value: runs, mean of each metric."""
    import pandas as pd

    parts = []
    for name in spec.parameters:
        ok = _runs_for(frame, spec, name)
        metrics = [m for m in RESULT_METRICS if m in ok]
        grouped = ok.groupby(name)[metrics].mean().reset_index()
        grouped.insert(0, "parameter", name)
        grouped = grouped.rename(columns={name: "value"})
        grouped.insert(2, "runs", ok.groupby(name).size().to_numpy())
        parts.append(grouped)
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()


def plot_sweep(frame: Any, spec: SweepSpec, folder: Path) -> list[Path]:
    """One figure per varied parameter: RMSE per axis and in 3D (mean ± SD
    over the runs holding each value), and the bound when computed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, values in spec.parameters.items():
        if len(set(values)) < 2:
            continue
        ok = _runs_for(frame, spec, name)
        grouped = ok.groupby(name)
        x = [float(v) for v in grouped.groups]
        fig, ax = plt.subplots(figsize=(6, 4))
        for metric, style in (
            ("rmse_x", "o-"),
            ("rmse_y", "s-"),
            ("rmse_z", "^-"),
            ("rmse_3d", "D-"),
        ):
            mean = grouped[metric].mean().to_numpy()
            sd = grouped[metric].std(ddof=0).to_numpy()
            ax.errorbar(x, mean, yerr=sd, fmt=style, capsize=3, label=metric.replace("_", " "))
        if spec.bound and ok["bound_x"].notna().any():
            bound_3d = (ok["bound_x"] ** 2 + ok["bound_y"] ** 2 + ok["bound_z"] ** 2) ** 0.5
            ax.plot(x, bound_3d.groupby(ok[name]).mean().to_numpy(), "k--", label="bound 3d")
        unit = PARAMETERS[name][0]
        ax.set_xlabel(f"{name} ({unit})")
        ax.set_ylabel("error of p_tb_w [m]")
        ax.set_title(f"accuracy against {name} ({len(ok)} runs)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        path = folder / f"{name}.png"
        save_figure(fig, path, dpi=100)
        plt.close(fig)
        paths.append(path)
    return paths


MAX_RUNS = 100_000
"""Most runs in one sweep (points x seeds)."""
MAX_DURATION_S = 86_400.0
"""Longest simulated flight of a sweep, s (a day)."""
