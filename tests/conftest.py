"""Shared test helpers: run the command line as a user would."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import relnav


def paper_noise(**keys: float) -> dict:
    """The simulator's noise of the paper's logs (relnav_sim::NoiseConfig::
    paper_logs), with ``keys`` changed: a simulation document's absent noise
    keys take the estimator's defaults, so a flight meant to keep the
    paper's setup states its noise."""
    import json

    from relnav import _core

    return {**json.loads(_core.PAPER_LOG_NOISE_JSON), **keys}


def refused(capsys, *argv: object, parts: tuple[str, ...] = ()) -> str:
    """``relnav ARGV``, in this process, exits 2 with one line naming every
    one of ``parts`` and no warning on the way; returns that line."""
    import warnings

    from relnav import cli

    capsys.readouterr()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        status = cli.main([str(arg) for arg in argv])
    err = capsys.readouterr().err
    assert status == 2, (status, err)
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("relnav: "), err
    for part in parts:
        assert part in lines[0], lines[0]
    return lines[0]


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


BASELINES = Path(__file__).resolve().parent / "baselines.json"


class Baselines:
    """Stored regression baselines beside the requirement thresholds.

    ``tests/baselines.json`` holds the figures this code measures (per-log
    ratios to the onboard estimator and NEES, per-log RMSE on the UTIL
    flights, per-scenario RMSE and NEES). A figure that moves by more than
    ``factor`` either way fails its test, so that a change moving it updates
    the file on purpose, and the diff shows what moved:

        RELNAV_UPDATE_BASELINES=1 python -m pytest tests/...

    writes the figures measured by the tests that ran instead of checking
    them.
    """

    def __init__(self) -> None:
        import json

        self._json = json
        self.data = json.loads(BASELINES.read_text())
        self.factor = float(self.data["factor"])
        self.update = os.environ.get("RELNAV_UPDATE_BASELINES") == "1"

    def check(self, section: str, name: str, figure: str, value: float) -> None:
        if self.update:
            self.data.setdefault(section, {}).setdefault(name, {})[figure] = round(value, 4)
            return
        try:
            stored = self.data[section][name][figure]
        except KeyError:
            pytest.fail(f"no baseline {section}.{name}.{figure} in {BASELINES.name}")
        low, high = stored / self.factor, stored * self.factor
        assert low <= value <= high, (
            f"{section}.{name}.{figure} = {value:.4g} moved more than {self.factor}x from its "
            f"baseline {stored:.4g}: if meant, update {BASELINES.name} (RELNAV_UPDATE_BASELINES=1)"
        )

    def save(self) -> None:
        if self.update:
            BASELINES.write_text(self._json.dumps(self.data, indent=2, sort_keys=True) + "\n")


@pytest.fixture(scope="session")
def baselines():
    stored = Baselines()
    yield stored
    stored.save()
