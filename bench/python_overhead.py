"""Python overhead of the batch API: ``relnav.run_batch`` from Python against
``relnav::batch::run`` in pure Rust, on the very same log.

The log is the paper's default flight (every sensor) of ``--duration``
seconds with noise ``--seed``: Python gets it from
``relnav._core.simulate_flight``, the Rust example
``crates/relnav-sim/examples/batch_throughput.rs`` simulates it itself (the
simulation is deterministic per seed, so the two logs are identical; the
event and row counts printed by both confirm it). Both time the best of
``--repeats`` runs. Python's time includes everything a caller pays: the
numpy arrays turned into events, the run, the estimate array and the
counters dict handed back.

    python bench/python_overhead.py [--duration 600] [--seed 1] [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import time
from pathlib import Path

import numpy as np

from relnav import _core

REPO = Path(__file__).resolve().parents[1]
"""The workspace the pure-Rust side is built and run in."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=600.0, help="flight length, s")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    rust = json.loads(
        subprocess.run(
            ["cargo", "run", "--release", "-q", "-p", "relnav-sim", "--example", "batch_throughput",
             "--", f"{args.duration:g}", str(args.seed), str(args.repeats)],
            check=True, capture_output=True, text=True, cwd=REPO,
        ).stdout.strip().splitlines()[-1]
    )  # fmt: skip

    streams, config_json = _core.simulate_flight(
        json.dumps({"duration": args.duration, "noise": json.loads(_core.PAPER_LOG_NOISE_JSON)}),
        args.seed,
    )
    streams.pop("truth")
    events = sum(len(v) for v in streams.values())
    best = float("inf")
    rows = 0
    for _ in range(args.repeats):
        start = time.perf_counter()
        est, _counters = _core.run_batch(config_json, streams)
        best = min(best, time.perf_counter() - start)
        rows = len(np.asarray(est))
    if (events, rows) != (rust["events"], rust["rows"]):
        raise SystemExit(
            f"not the same log: Python {events} events / {rows} rows, "
            f"Rust {rust['events']} events / {rust['rows']} rows"
        )
    share = rust["seconds"] / best
    print(
        f"{args.duration:g} s flight, {events} events, {rows} estimate rows (best of {args.repeats})"
    )
    print(
        f"pure Rust  batch::run      {rust['seconds']:.4f} s  {rust['events_per_second']:,.0f} events/s"
    )
    print(f"Python     run_batch       {best:.4f} s  {events / best:,.0f} events/s")
    print(
        f"Python reaches {100 * share:.1f}% of the pure Rust throughput (overhead {100 * (1 - share):.1f}%)"
    )


if __name__ == "__main__":
    main()
