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
import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml
from util_anchor_loss import run_filter
from util_sensor_facts import LINK_FIT_OFF_M, link_excess, tdoa_residuals

from relnav.logio import read_log

LIMIT = 0.3
"""Excess over the median link that counts as a lost path, m."""


def lost_rows(log) -> np.ndarray:
    """True for each difference of the log that a lost link takes part in,
    or that is too far off for the links' fit (module docstring)."""
    rows = log.streams["tdoa"]
    r = tdoa_residuals(log, rows[:, 0], rows)
    a, b = rows[:, 2].astype(int), rows[:, 3].astype(int)
    bins, excess = link_excess(rows, r, len(log.rig["responders_t"]))
    long = np.where(np.isnan(excess), 0.0, excess) >= LIMIT
    return ~(np.abs(r) < LINK_FIT_OFF_M) | long[bins, a] | long[bins, b]


def _rmse(estimate: Path, truth: Path, window: tuple[float, float]) -> float:
    e = np.genfromtxt(estimate, delimiter=",", names=True)
    t = np.genfromtxt(truth, delimiter=",", names=True)
    air = (e["t"] >= window[0]) & (e["t"] <= window[1])
    err = [e[c][air] - np.interp(e["t"][air], t["t"], t[c]) for c in ("px", "py", "pz")]
    return float(np.sqrt(np.mean(np.sum(np.square(err), axis=0))))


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
            run_filter(folder, intact)
            screened = Path(tmp) / f"{name}-screened"
            shutil.copytree(folder, screened)
            lost = lost_rows(read_log(folder))
            lines = (folder / "tdoa.csv").read_text().splitlines()
            if len(lines) - 1 != len(lost):
                print(f"{name}: tdoa.csv has rows read_log drops; skipped", file=sys.stderr)
                continue
            kept = [lines[0]] + [line for line, out in zip(lines[1:], lost) if not out]
            (screened / "tdoa.csv").write_text("\n".join(kept) + "\n")
            run_filter(screened, screened.with_suffix(".csv"))
            print(
                f"{name}: differences left out {lost.mean():.1%}; filter RMSE intact "
                f"{_rmse(intact, folder / 'truth.csv', window):.3f} m, perfect screen "
                f"{_rmse(screened.with_suffix('.csv'), folder / 'truth.csv', window):.3f} m; "
                f"aim (half the ESKF's) {0.5 * entry['util_eskf_rmse_3d']:.3f} m"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
