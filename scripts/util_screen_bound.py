"""How far a perfect link screen would take the filter on the UTIL flights:
the bound of screening lost direct paths.

    relnav reproduce --data DATA/util --no-scenarios --out OUT
    python scripts/util_screen_bound.py OUT DATA/util/MANIFEST.yaml

For every flying TDoA log imported under OUT/logs, the links that have lost
their direct path are found as the `lost paths` lines of
scripts/util_sensor_facts.py find them, with motion capture: each link's
error (tag to anchor) is fitted to every 0.1 s of differences at motion
capture's positions (a difference of anchors a, b carries link b's error
less link a's; least squares, less the median link's), and a link 0.3 m or
more longer than the median link (the Crazyflie platform's
`filter.tdoa_link_screen`) is lost for that 0.1 s. The log is copied
without the differences of lost links (and those 3 m or more off, which the
fit leaves out) and run with `relnav run`, the same defaults and platform
settings as the intact log. A screen on board cannot do as well: it has no
motion capture, only the state's own position, which a lost path has
already pulled. Per log it prints the share of differences left out, the
filter's 3D RMSE over the airborne window, intact and so screened, and
half the dataset ESKF's (relnav's aim for the filter).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml

from relnav.logio import read_log

LIMIT = 0.3
"""Excess over the median link that counts as a lost path, m."""
BIN = 0.1
"""Span of differences each link's error is fitted to, s."""
OFF = 3.0
"""Residual beyond which a difference is left out of the fit, m."""


def _residuals(log, rows: np.ndarray) -> np.ndarray:
    """Measured − true difference at motion capture's positions (the tag's
    lever arm taken in w: the Crazyflie's is under a centimetre)."""
    anchors = np.asarray(log.rig["responders_t"], dtype=float)
    tag = np.asarray(log.rig["requesters_b"][0], dtype=float)
    truth = log.truth
    t = rows[:, 0]
    p = np.stack([np.interp(t, truth[:, 0], truth[:, 1 + k]) for k in range(3)], axis=1) + tag
    a, b = rows[:, 2].astype(int), rows[:, 3].astype(int)
    model = np.linalg.norm(p - anchors[b], axis=1) - np.linalg.norm(p - anchors[a], axis=1)
    return rows[:, 4] - model


def lost_rows(log) -> np.ndarray:
    """True for each difference of the log that a lost link takes part in,
    or that is [`OFF`] or more off (module docstring)."""
    rows = log.streams["tdoa"]
    r = _residuals(log, rows)
    a, b = rows[:, 2].astype(int), rows[:, 3].astype(int)
    n = len(log.rig["responders_t"])
    bins = np.floor((rows[:, 0] - rows[0, 0]) / BIN).astype(int)
    lost = ~(np.abs(r) < OFF)
    order = np.argsort(bins, kind="stable")
    edges = np.flatnonzero(np.diff(bins[order])) + 1
    for group in np.split(order, edges):
        mine = group[np.abs(r[group]) < OFF]
        links = np.unique(np.concatenate([a[mine], b[mine]]))
        if len(mine) < 4 or len(links) < 4:
            continue
        design = np.zeros((len(mine) + 1, n))
        design[np.arange(len(mine)), b[mine]] = 1.0
        design[np.arange(len(mine)), a[mine]] = -1.0
        design[-1, links] = 1.0
        fit = np.linalg.lstsq(design, np.append(r[mine], 0.0), rcond=None)[0]
        long = np.zeros(n, dtype=bool)
        long[links] = fit[links] - np.median(fit[links]) >= LIMIT
        lost[group] |= long[a[group]] | long[b[group]]
    return lost


def _rmse(estimate: Path, truth: Path, window: tuple[float, float]) -> float:
    e = np.genfromtxt(estimate, delimiter=",", names=True)
    t = np.genfromtxt(truth, delimiter=",", names=True)
    air = (e["t"] >= window[0]) & (e["t"] <= window[1])
    err = [e[c][air] - np.interp(e["t"][air], t["t"], t[c]) for c in ("px", "py", "pz")]
    return float(np.sqrt(np.mean(np.sum(np.square(err), axis=0))))


def _run(folder: Path, out: Path) -> None:
    subprocess.run(
        [sys.executable, "-m", "relnav", "run", str(folder), "--out", str(out)],
        check=True,
        capture_output=True,
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="output folder of relnav reproduce --data DATA/util")
    parser.add_argument("manifest", type=Path, help="the UTIL MANIFEST.yaml")
    args = parser.parse_args()
    manifest = yaml.safe_load(args.manifest.read_text())["logs"]
    with tempfile.TemporaryDirectory() as tmp:
        for name, entry in manifest.items():
            folder = args.out / "logs" / name
            if not entry.get("util_eskf_rmse_3d") or not (folder / "tdoa.csv").is_file():
                continue
            window = tuple(entry["airborne_window"])
            intact = Path(tmp) / f"{name}.csv"
            _run(folder, intact)
            screened = Path(tmp) / f"{name}-screened"
            shutil.copytree(folder, screened)
            lost = lost_rows(read_log(folder))
            lines = (folder / "tdoa.csv").read_text().splitlines()
            if len(lines) - 1 != len(lost):
                print(f"{name}: tdoa.csv has rows read_log drops; skipped", file=sys.stderr)
                continue
            kept = [lines[0]] + [line for line, out in zip(lines[1:], lost) if not out]
            (screened / "tdoa.csv").write_text("\n".join(kept) + "\n")
            _run(screened, screened.with_suffix(".csv"))
            print(
                f"{name}: differences left out {lost.mean():.1%}; filter RMSE intact "
                f"{_rmse(intact, folder / 'truth.csv', window):.3f} m, perfect screen "
                f"{_rmse(screened.with_suffix('.csv'), folder / 'truth.csv', window):.3f} m; "
                f"aim (half the ESKF's) {0.5 * entry['util_eskf_rmse_3d']:.3f} m"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
