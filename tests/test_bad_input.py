"""Bad input the audit found slipping through: each is refused up front with
one line ``relnav: <what and where>`` and exit status 2, never a traceback,
a run away or a result fitted on nothing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import refused

from relnav import cli
from relnav.logio import write_log

RIG = {
    "requesters_b": [[0.2, 0.3, 0.0], [0.2, -0.3, 0.0]],
    "responders_t": [[0.4, 3.5, 1.7], [-0.6, 3.5, 1.8]],
}


def _log(folder: Path, *, tdoa: bool = False, seconds: float = 10.0) -> Path:
    """A still drone 1 m below the target's responders, ranging (or, with
    ``tdoa``, measuring time differences) at 40 Hz, with truth."""
    n = int(seconds * 40)
    t = 100.0 + 0.025 * np.arange(n)
    truth = np.column_stack([t, np.zeros((n, 6)), np.tile([1.0, 0, 0, 0], (n, 1))])
    requester, responder = np.arange(n) % 2, np.arange(n) // 2 % 2
    if tdoa:
        streams = {
            "tdoa": np.column_stack([t, requester, np.zeros(n), np.ones(n), np.full(n, 0.1)])
        }
    else:
        streams = {"uwb": np.column_stack([t, requester, responder, np.full(n, 3.8)])}
    return write_log(folder, RIG, streams, truth)


# --------------------------------------------------------------------------
# calibrate
# --------------------------------------------------------------------------


@pytest.mark.parametrize("extra", [[], ["--target-height"], ["--responders"]])
def test_calibrate_refuses_a_tdoa_log(tmp_path: Path, capsys, extra: list[str]) -> None:
    log = _log(tmp_path / "log", tdoa=True)
    refused(
        capsys,
        "calibrate",
        log,
        "--out",
        tmp_path / "rig.yaml",
        *extra,
        parts=(str(log), "uwb.csv", "tdoa.csv"),
    )
    assert not (tmp_path / "rig.yaml").exists()


@pytest.mark.parametrize(
    ("window", "part"),
    [
        (["10", "5"], "window [10, 5]: the start must be before the end"),
        (["nan", "5"], "window [nan, 5]: the start must be before the end"),
        (["5", "nan"], "window [5, nan]: the start must be before the end"),
        (["100", "500"], "0 UWB ranges inside the truth's span and the window [100, 500] s"),
        (["5", "5.2"], "fewer than 20 for every antenna pair: nothing to fit"),
    ],
)
def test_calibrate_refuses_a_window_with_nothing_to_fit(
    tmp_path: Path, capsys, window: list[str], part: str
) -> None:
    log = _log(tmp_path / "log")
    out = tmp_path / "rig.yaml"
    refused(capsys, "calibrate", log, "--out", out, "--window", *window, parts=(part,))
    refused(capsys, "calibrate", log, "--out", out, "--window", *window, "--responders")
    assert not out.exists()
    assert cli.main(["calibrate", str(log), "--out", str(out), "--window", "0", "8"]) == 0
    assert out.exists()


def test_calibrate_refuses_a_log_given_twice(tmp_path: Path, capsys) -> None:
    """Pooled with itself a log counts every measurement twice."""
    log = _log(tmp_path / "log")
    other = _log(tmp_path / "other")
    link = tmp_path / "link"
    link.symlink_to(log)
    out = tmp_path / "rig.yaml"
    refused(capsys, "calibrate", log, log, "--out", out, parts=(f"{log}: given twice",))
    refused(
        capsys,
        "calibrate",
        log,
        other,
        link,
        "--out",
        out,
        parts=(f"{link}: given twice (as {log})",),
    )
    assert not out.exists()
    assert cli.main(["calibrate", str(log), str(other), "--out", str(out)]) == 0


# --------------------------------------------------------------------------
# reproduce: counts and offsets checked before anything runs
# --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("extra", "part"),
    [
        (["--seeds", "100000000"], "reproduce: --seeds must be in [1, 1000], got 100000000"),
        (["--seeds", "0"], "reproduce: --seeds must be in [1, 1000], got 0"),
        (["--starts", "nan"], "reproduce: --starts: each offset must be in [0, 1e+06) s, got nan"),
        (["--starts", "0", "-10"], "each offset must be in [0, 1e+06) s, got -10"),
        (["--starts", "1e308"], "each offset must be in [0, 1e+06) s, got 1e+308"),
        (["--starts", "inf"], "got inf"),
        (["--starts", *map(str, range(101))], "reproduce: --starts: at most 100 offsets, got 101"),
    ],
)
def test_reproduce_refuses_bad_counts_up_front(
    tmp_path: Path, capsys, extra: list[str], part: str
) -> None:
    out = tmp_path / "out"
    refused(capsys, "reproduce", "--out", out, "--no-figures", *extra, parts=(part,))
    assert not out.exists()
