"""One anchor falls silent in the middle of each UTIL flight: how the filter
takes it.

    relnav reproduce --data DATA/util --no-scenarios --out OUT
    python scripts/util_anchor_loss.py OUT DATA/util/MANIFEST.yaml [--anchors 0 3]

For every flying log imported under OUT/logs and every anchor (or those
given), the log is copied with that anchor's time differences dropped from
the middle of the airborne window on, and run with `relnav run` (the same
defaults and platform settings as the intact log). Per run it prints the
filter's 3D RMSE over the airborne window as a ratio to the intact log's,
and the rows that are confidently wrong (more than 0.3 m off and outside
their own 99.9% ellipsoid) in the air and after the landing.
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

CHI2_3DOF_999 = 16.266


def _errors(estimate: Path, truth: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times, position errors and their NEES of an estimate file."""
    e = np.genfromtxt(estimate, delimiter=",", names=True)
    t = np.genfromtxt(truth, delimiter=",", names=True)
    true = np.stack([np.interp(e["t"], t["t"], t[c]) for c in ("px", "py", "pz")], 1)
    err = np.stack([e["px"], e["py"], e["pz"]], 1) - true
    p = np.zeros((len(e), 3, 3))
    for i, c in enumerate(("var_px", "var_py", "var_pz")):
        p[:, i, i] = e[c]
    for (i, j), c in {(0, 1): "cov_pxpy", (0, 2): "cov_pxpz", (1, 2): "cov_pypz"}.items():
        p[:, i, j] = p[:, j, i] = e[c]
    nees = np.einsum("ni,ni->n", err, np.linalg.solve(p, err[:, :, None])[:, :, 0])
    return e["t"], err, nees


def run_filter(folder: Path, out: Path) -> None:
    subprocess.run(
        [sys.executable, "-m", "relnav", "run", str(folder), "--out", str(out)],
        check=True,
        capture_output=True,
    )


def _silence(src: Path, dst: Path, anchor: int, after: float) -> None:
    """Copies log `src` to `dst` without anchor `anchor`'s time
    differences after time `after`."""
    shutil.copytree(src, dst)
    lines = (src / "tdoa.csv").read_text().splitlines()
    kept = [lines[0]]
    for line in lines[1:]:
        t, _, a, b, _ = line.split(",")
        if float(t) > after and anchor in (int(a), int(b)):
            continue
        kept.append(line)
    (dst / "tdoa.csv").write_text("\n".join(kept) + "\n")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="output folder of relnav reproduce --data DATA/util")
    parser.add_argument("manifest", type=Path, help="the UTIL MANIFEST.yaml")
    parser.add_argument("--anchors", type=int, nargs="*", default=list(range(8)))
    args = parser.parse_args()
    manifest = yaml.safe_load(args.manifest.read_text())["logs"]
    with tempfile.TemporaryDirectory() as tmp:
        for name, entry in manifest.items():
            folder = args.out / "logs" / name
            if not entry.get("util_eskf_rmse_3d") or not (folder / "tdoa.csv").is_file():
                continue
            start, end = entry["airborne_window"]
            intact = Path(tmp) / f"{name}.csv"
            run_filter(folder, intact)
            t, err, _ = _errors(intact, folder / "truth.csv")
            air = (t >= start) & (t <= end)
            reference = np.sqrt(np.mean(np.sum(err[air] ** 2, 1)))
            cells = []
            for anchor in args.anchors:
                silenced = Path(tmp) / f"{name}-{anchor}"
                _silence(folder, silenced, anchor, 0.5 * (start + end))
                run_filter(silenced, silenced.with_suffix(".csv"))
                t, err, nees = _errors(silenced.with_suffix(".csv"), folder / "truth.csv")
                wrong = (nees > CHI2_3DOF_999) & (np.linalg.norm(err, axis=1) > 0.3)
                air = (t >= start) & (t <= end)
                rmse = np.sqrt(np.mean(np.sum(err[air] ** 2, 1)))
                cells.append(
                    f"{anchor}: {rmse / reference:.2f}x, wrong {int((wrong & air).sum())}"
                    f"/{int((wrong & (t > end)).sum())}"
                )
            print(f"{name}: intact {reference:.3f} m; anchor silenced: " + "; ".join(cells))
    print("(ratio of the airborne RMSE; rows confidently wrong in the air / after the landing)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
