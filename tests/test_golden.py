"""Change indication: every estimate stays what it was, unless changed on purpose.

Each case simulates or imports a log, runs the estimator through the command
line (filter and, for most cases, the RTS smoother) and compares the estimate
file with ``tests/golden/CASE.json``: the row count, the exact sum of every
column over all rows, and every 200th row in full. A refactoring must leave
all of them identical, or within 1e-12 where the order of floating-point
operations had to change. A change that is meant to move an estimate updates
the files on purpose:

    RELNAV_UPDATE_GOLDEN=1 python -m pytest tests/test_golden.py

and the diff of ``tests/golden/`` shows what moved. The simulated cases run
everywhere; the recorded-log cases read ``RELNAV_DATA`` (default
``../shared/data``) and skip when it is missing.
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
GOLDEN = Path(__file__).resolve().parent / "golden"
DATA = Path(os.environ.get("RELNAV_DATA", REPO.parent / "shared" / "data"))
UPDATE = os.environ.get("RELNAV_UPDATE_GOLDEN") == "1"
EVERY = 200
TOLERANCE = 1e-12

# (case, how the log is made, smooth too)
SIMULATED = [
    ("sim-static-square-0.9", ("static-square-0.9", "1"), True),
    ("sim-moving-2", ("moving-2", "2"), True),
    ("sim-far-T", ("far-T", "3"), False),
]
ICRA = ["niv20170811_T", "niv20170812_2", "niv20170812_5", "niv20170812_12", "niv20170821_Tmod"]
UTIL = ["0426-traj5", "0425-traj17", "0607-log00"]


def _digest(path: Path) -> dict:
    with path.open(newline="") as handle:
        reader = csv.reader(handle)
        header = next(reader)
        rows = [[float(v) for v in row] for row in reader]
    columns = list(zip(*rows)) if rows else [[] for _ in header]
    return {
        "columns": header,
        "rows": len(rows),
        "sums": [math.fsum(c) for c in columns],
        "sampled": {str(i): rows[i] for i in range(0, len(rows), EVERY)},
    }


def _close(a: float, b: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= TOLERANCE * max(1.0, abs(a), abs(b))


def _check(case: str, digest: dict) -> None:
    path = GOLDEN / f"{case}.json"
    if UPDATE:
        GOLDEN.mkdir(exist_ok=True)
        path.write_text(json.dumps(digest, indent=0) + "\n")
        return
    assert path.exists(), f"no stored estimate for {case}: run with RELNAV_UPDATE_GOLDEN=1"
    stored = json.loads(path.read_text())
    assert digest["columns"] == stored["columns"], f"{case}: the estimate's columns changed"
    assert digest["rows"] == stored["rows"], f"{case}: {digest['rows']} rows, was {stored['rows']}"
    for name, now, was in zip(digest["columns"], digest["sums"], stored["sums"]):
        assert _close(now, was), f"{case}: column {name} sums to {now!r}, was {was!r}"
    for index, row in stored["sampled"].items():
        for name, now, was in zip(digest["columns"], digest["sampled"][index], row):
            assert _close(now, was), f"{case}: row {index} {name} is {now!r}, was {was!r}"


def _estimate(run_relnav, log: Path, out: Path, *extra: str) -> Path:
    done = run_relnav("run", log, "--out", out, *extra)
    assert done.returncode == 0, done.stderr
    return out


@pytest.mark.parametrize(("case", "scenario", "smooth"), SIMULATED, ids=[c[0] for c in SIMULATED])
def test_simulated_estimates_are_unchanged(run_relnav, tmp_path, case, scenario, smooth):
    name, seed = scenario
    log = tmp_path / "log"
    done = run_relnav("simulate", name, "--seed", seed, "--duration", "30", "--out", log)
    assert done.returncode == 0, done.stderr
    _check(case, _digest(_estimate(run_relnav, log, tmp_path / "f.csv")))
    if smooth:
        digest = _digest(_estimate(run_relnav, log, tmp_path / "s.csv", "--smooth"))
        _check(f"{case}-smoother", digest)


@pytest.mark.skipif(
    not (DATA / "icra2018").is_dir(),
    reason=f"ICRA 2018 logs not found at {DATA / 'icra2018'} (set RELNAV_DATA)",
)
@pytest.mark.parametrize("name", ICRA)
def test_recorded_icra2018_estimates_are_unchanged(run_relnav, tmp_path, name):
    log = tmp_path / "log"
    done = run_relnav("import", "icra2018", DATA / "icra2018" / f"{name}.csv", "--out", log)
    assert done.returncode == 0, done.stderr
    _check(f"icra2018-{name}", _digest(_estimate(run_relnav, log, tmp_path / "f.csv")))
    digest = _digest(_estimate(run_relnav, log, tmp_path / "s.csv", "--smooth"))
    _check(f"icra2018-{name}-smoother", digest)


@pytest.mark.skipif(
    not (DATA / "util").is_dir(), reason=f"UTIL logs not found at {DATA / 'util'} (set RELNAV_DATA)"
)
@pytest.mark.parametrize("name", UTIL)
def test_recorded_util_estimates_are_unchanged(run_relnav, tmp_path, name):
    log = tmp_path / "log"
    manifest = DATA / "util" / "MANIFEST.yaml"
    done = run_relnav(
        "import", "crazyflie", DATA / "util" / name, "--manifest", manifest, "--out", log
    )
    assert done.returncode == 0, done.stderr
    _check(f"util-{name}", _digest(_estimate(run_relnav, log, tmp_path / "f.csv")))
    digest = _digest(_estimate(run_relnav, log, tmp_path / "s.csv", "--smooth"))
    _check(f"util-{name}-smoother", digest)
