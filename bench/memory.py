"""Peak memory of ``relnav run`` on long logs: it must not grow with the
length of the log (the run reads the log a block at a time).

Simulates flights of the paper's sensor mix (IMU 100 Hz, UWB 69 Hz, flow
30 Hz, rangefinder 40 Hz, barometer 20 Hz, magnetometer 50 Hz), 30 and 60
minutes long, writes them as logs, and runs the command a user would type
under ``/usr/bin/time -v`` (GNU time; ``apt-get install -y time``),
reporting its "Maximum resident set size". For scale, also the same for the
interpreter with relnav's imports only (the floor any ``relnav`` command
pays).

    python bench/memory.py [--minutes 30 60]
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from relnav import _core
from relnav.logio import write_log

TIME = "/usr/bin/time"


def peak_rss_mb(command: list[str]) -> tuple[float, float]:
    """(peak RSS in MB, wall seconds) of ``command`` under GNU time."""
    done = subprocess.run([TIME, "-v", *command], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        sys.exit(f"failed: {' '.join(command)}\n{done.stderr[-2000:]}")
    rss = re.search(r"Maximum resident set size \(kbytes\): (\d+)", done.stderr)
    wall = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): ([\d:.]+)", done.stderr)
    seconds = 0.0
    for part in wall.group(1).split(":"):
        seconds = seconds * 60 + float(part)
    return int(rss.group(1)) / 1024, seconds


def write_flight(folder: Path, minutes: float) -> tuple[int, float]:
    """A simulated log of ``minutes``; returns (events, MB of CSV)."""
    sim = {"duration": minutes * 60.0, "noise": json.loads(_core.PAPER_LOG_NOISE_JSON)}
    streams, config_json = _core.simulate_flight(json.dumps(sim), 1)
    truth = streams.pop("truth")
    write_log(folder, json.loads(config_json), streams, truth)
    events = sum(len(v) for v in streams.values())
    size = sum(f.stat().st_size for f in folder.iterdir() if f.is_file()) / 1e6
    return events, size


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, nargs="+", default=[30.0, 60.0])
    args = parser.parse_args()
    if shutil.which(TIME) is None:
        sys.exit(f"{TIME} not found: apt-get install -y time")
    relnav = [sys.executable, "-m", "relnav"]
    floor, _ = peak_rss_mb([sys.executable, "-c", "import relnav.cli, relnav._core"])
    print(f"python + relnav imports (no work): {floor:.1f} MB peak RSS")
    with tempfile.TemporaryDirectory() as tmp:
        for minutes in args.minutes:
            log = Path(tmp) / f"log_{minutes:g}"
            events, size = write_flight(log, minutes)
            est = Path(tmp) / f"est_{minutes:g}.csv"
            rss, wall = peak_rss_mb([*relnav, "run", str(log), "--out", str(est)])
            print(
                f"relnav run, {minutes:g} min log ({events} events, {size:.0f} MB CSV): "
                f"{rss:.1f} MB peak RSS ({rss - floor:+.1f} MB over the imports), {wall:.1f} s"
            )


if __name__ == "__main__":
    main()
