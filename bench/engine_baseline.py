"""The engine's throughput against its stored baseline.

Run after ``cargo bench -p relnav --bench engine``: reads criterion's
median for ``engine/paper_mix_120s`` and prints it next to the figure stored
in ``tests/baselines.json`` (``bench.engine_events_per_s``). Exits 1 when
the throughput moved by more than the baselines' factor either way, so that
a change that makes the engine faster or slower updates the file on purpose
(``--update`` writes the measured figure). Wall-clock figures vary with the
machine: compare on the same machine, idle.

    cargo bench -p relnav --bench engine && python bench/engine_baseline.py
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BASELINES = REPO / "tests" / "baselines.json"
RESULT = REPO / "target" / "criterion" / "engine" / "paper_mix_120s" / "new"


def measured() -> float:
    """Events per second at criterion's median time per run."""
    benchmark = json.loads((RESULT / "benchmark.json").read_text())
    estimates = json.loads((RESULT / "estimates.json").read_text())
    events = benchmark["throughput"]["Elements"]
    return events / (estimates["median"]["point_estimate"] * 1e-9)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--update", action="store_true", help="store the measured figure")
    args = parser.parse_args()
    if not (RESULT / "estimates.json").is_file():
        print(f"no criterion result at {RESULT}: run cargo bench -p relnav --bench engine first")
        return 2
    data = json.loads(BASELINES.read_text())
    now = measured()
    if args.update:
        data.setdefault("bench", {})["engine_events_per_s"] = round(now, -3)
        BASELINES.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
        print(f"engine {now / 1e6:.2f} M events/s stored in {BASELINES.name}")
        return 0
    stored = data["bench"]["engine_events_per_s"]
    factor = float(data["factor"])
    ratio = now / stored
    print(f"engine {now / 1e6:.2f} M events/s, baseline {stored / 1e6:.2f} M ({ratio:.2f}x)")
    if not 1 / factor <= ratio <= factor:
        print(f"moved more than {factor}x: if meant, run again with --update and commit the file")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
