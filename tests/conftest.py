"""Shared test helpers: run the command line as a user would."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import relnav


def paper_noise(**keys: float) -> dict:
    """The simulator's noise of the paper's logs (relnav::sim::NoiseConfig::
    paper_logs), with ``keys`` changed: a simulation document's absent noise
    keys take the estimator's defaults, so a flight meant to keep the
    paper's setup states its noise."""
    import json

    from relnav import _core

    return {**json.loads(_core.PAPER_LOG_NOISE_JSON), **keys}


# Subprocesses import the same relnav as the tests: the source tree under
# PYTHONPATH=python, or the installed package (with its native engine).
RELNAV_ROOT = Path(relnav.__file__).resolve().parents[1]


def _run_relnav(
    *args: str | os.PathLike[str], cwd: Path | None = None
) -> subprocess.CompletedProcess:
    """``python -m relnav ARGS`` in a fresh interpreter, output captured."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(RELNAV_ROOT), *filter(None, [env.get("PYTHONPATH")])])
    return subprocess.run(
        [sys.executable, "-m", "relnav", *map(str, args)],
        check=False,
        capture_output=True,
        text=True,
        env=env,
        cwd=cwd,
        timeout=120,
    )


@pytest.fixture
def run_relnav():
    return _run_relnav
