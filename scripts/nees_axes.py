"""The NEES of a `relnav reproduce` run split along the principal axes of
each row's position covariance: which direction the reported σ is wrong in.

    relnav reproduce --data DATA/icra2018 --no-scenarios --out OUT
    python scripts/nees_axes.py OUT DATA/icra2018/MANIFEST.yaml

For the filter and the smoother of every log under OUT/estimates, over the
manifest's evaluation window (`window`, s from the first truth row, of the
ICRA 2018 logs; `airborne_window`, absolute s, of the UTIL logs): the mean σ
along the smallest, middle and largest axis, the mean of the squared error
along each over its variance (1 for an honest covariance), and their sum,
the NEES `relnav reproduce` reports. The error is motion capture minus the
estimate, the estimate interpolated to every truth row.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import yaml

from relnav.integrity import integrity_rows
from relnav.logio import read_estimate, read_truth


def _window(entry: dict, t: np.ndarray) -> np.ndarray | None:
    if entry.get("window") is not None:
        a, b = entry["window"]
        since = t - t[0]
        return (since >= a) & (since <= b)
    if entry.get("airborne_window") is not None:
        a, b = entry["airborne_window"]
        return (t >= a) & (t <= b)
    return None


def axes(estimate: Path, truth: np.ndarray, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean σ (m) and mean normalised squared error along the principal
    axes, smallest first, over the truth rows ``keep`` selects."""
    values, columns = read_estimate(estimate)
    rows = integrity_rows(values, columns, truth[keep])
    variance, vectors = np.linalg.eigh(rows["p_w"])
    along = np.einsum("nji,nj->ni", vectors, rows["error_w"])
    return np.sqrt(variance.mean(0)), (along**2 / variance).mean(0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out", type=Path, help="a `relnav reproduce` output folder")
    parser.add_argument("manifest", type=Path, help="the data set's MANIFEST.yaml")
    args = parser.parse_args()
    logs = yaml.safe_load(args.manifest.read_text())["logs"]
    print("log, estimate: σ along the smallest / middle / largest axis [m]; NEES along each; sum")
    for name, entry in logs.items():
        folder = args.out / "estimates" / name
        if not folder.is_dir():
            continue
        truth = read_truth(args.out / "logs" / name / "truth.csv")
        keep = _window(entry, truth[:, 0])
        if keep is None:
            continue
        for kind in ("filter", "smoother"):
            sigma, nees = axes(folder / f"{kind}.csv", truth, keep)
            print(
                f"{name}, {kind}: σ {' / '.join(f'{s:.3f}' for s in sigma)}; "
                f"NEES {' / '.join(f'{n:.2f}' for n in nees)}; {nees.sum():.2f}"
            )


if __name__ == "__main__":
    main()
