"""Wall time and peak memory of ``relnav run`` on a one-hour log, reading and
writing included.

Simulates a one-hour flight with the paper's sensor mix (IMU 100 Hz, UWB
69 Hz, flow 30 Hz, rangefinder 40 Hz, target attitude 10 Hz), writes it in the
log format, then times the command a user would type and reads its peak
resident set size (GNU time's "Maximum resident set size", ``apt-get
install -y time``: the whole command, interpreter and imports included). Targets: at most 3.5 s and 60 MB on the
project's 2-core build machine.

    python bench/one_hour_run.py [--duration 3600]
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from relnav import _core
from relnav.logio import write_log

TIME = "/usr/bin/time"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3600.0, help="flight length, s")
    args = parser.parse_args()
    sim = {
        "duration": args.duration,
        "sensors": {"baro": False, "mag": False, "target": True},
        "noise": json.loads(_core.PAPER_LOG_NOISE_JSON),  # the paper's setup
    }
    streams, config_json = _core.simulate_flight(json.dumps(sim), 1)
    truth = streams.pop("truth")
    events = sum(len(v) for v in streams.values())
    with tempfile.TemporaryDirectory() as tmp:
        log_dir = Path(tmp) / "log"
        write_log(log_dir, json.loads(config_json), streams, truth)
        size_mb = sum(f.stat().st_size for f in log_dir.iterdir()) / 1e6
        command = [
            sys.executable,
            *("-m", "relnav", "run", str(log_dir), "--out", str(Path(tmp) / "est.csv")),
        ]
        if shutil.which(TIME) is None:
            sys.exit(f"{TIME} not found: apt-get install -y time")
        start = time.perf_counter()
        done = subprocess.run(
            [TIME, "-v", *command], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
        )
        seconds = time.perf_counter() - start
        rss = re.search(r"Maximum resident set size \(kbytes\): (\d+)", done.stderr.decode())
        peak_mb = int(rss.group(1)) / 1024
    print(
        f"relnav run on a {args.duration:.0f} s log ({events} events, {size_mb:.0f} MB of CSV): "
        f"{seconds:.2f} s wall, {peak_mb:.1f} MB peak RSS, reading and writing included"
    )


if __name__ == "__main__":
    main()
