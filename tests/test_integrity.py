"""Integrity: started anywhere on the recorded flights, no run is ever
confidently wrong; the protection levels and their Stanford plot.

The recorded-flight test reads ``RELNAV_DATA`` (default ``../shared/data``)
and skips, saying why, without the logs.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from relnav.integrity import (
    WRONG_DISTANCE_M,
    cut_streams,
    format_start_anywhere,
    integrity_rows,
    start_anywhere,
    summarize,
)

REPO = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("RELNAV_DATA", REPO.parent / "shared" / "data")) / "icra2018"
HAVE_DATA = (DATA / "MANIFEST.yaml").is_file()
needs_data = pytest.mark.skipif(
    not HAVE_DATA,
    reason=f"ICRA 2018 logs not found at {DATA} (set RELNAV_DATA to the folder holding icra2018/)",
)
# Every 5 s into each log, as far as a start leaves 20 s to score.
STARTS = tuple(float(s) for s in range(0, 125, 5))
# The bound on the share of confidently wrong rows.
WRONG_SHARE = 1e-3

COLUMNS = ["t", "px", "py", "pz", "var_px", "var_py", "var_pz", "hpl", "vpl"]


def _estimate(t, p, var, hpl, vpl):
    n = len(t)
    return np.column_stack(
        [
            t,
            *(np.full(n, v) for v in p),
            *(np.full(n, v) for v in var),
            np.full(n, hpl),
            np.full(n, vpl),
        ]
    )


def test_a_row_is_confidently_wrong_only_far_off_and_outside_its_ellipsoid():
    t = np.arange(0.0, 10.0, 0.1)
    truth = np.column_stack([t, np.zeros((len(t), 3))])
    cases = [
        # (estimate position, variance, confidently wrong?)
        ((0.5, 0.0, 0.0), 0.01**2, True),  # 0.5 m off, σ 1 cm
        ((0.5, 0.0, 0.0), 0.3**2, False),  # 0.5 m off, σ 30 cm: honest
        ((0.2, 0.0, 0.0), 0.01**2, False),  # overconfident, but under 0.3 m
    ]
    for p, var, wrong in cases:
        est = _estimate(t, p, (var, var, var), 1.0, 1.0)
        summary = summarize(integrity_rows(est, COLUMNS, truth))
        assert summary["n"] == len(t)
        assert summary["wrong"] == (len(t) if wrong else 0), (p, var)
        assert summary["pl_exceeded"] == 0
    # The protection level: horizontal 0.5 m error against HPL 0.4 m, and
    # vertical 0.1 m against VPL 0.2 m.
    est = _estimate(t, (0.3, -0.4, 0.1), (1.0, 1.0, 1.0), 0.4, 0.2)
    summary = summarize(integrity_rows(est, COLUMNS, truth))
    assert summary["pl_exceeded"] == len(t)
    assert summary["horizontal_error_999"] == pytest.approx(0.5)
    assert summary["hpl_ratio"] == pytest.approx(0.8)
    est = _estimate(t, (0.3, -0.4, 0.1), (1.0, 1.0, 1.0), 0.6, 0.05)
    assert summarize(integrity_rows(est, COLUMNS, truth))["pl_exceeded"] == len(t)
    assert WRONG_DISTANCE_M == 0.3


def test_cut_streams_drops_the_first_seconds_of_every_stream():
    streams = {
        "uwb": np.column_stack([np.arange(100.0, 110.0, 0.5), np.ones(20)]),
        "imu": np.column_stack([np.arange(99.0, 110.0, 0.25), np.ones(44)]),
    }
    cut = cut_streams(streams, 3.0)
    assert cut["uwb"][0, 0] == 102.0
    assert cut["imu"][0, 0] == 102.0
    assert len(cut_streams(streams, 0.0)["imu"]) == 44


def test_start_anywhere_scores_from_twenty_seconds_after_the_first_estimate():
    t = np.arange(0.0, 60.0, 0.1)
    truth = np.column_stack([t, np.zeros((len(t), 3))])
    streams = {"uwb": np.column_stack([t, np.zeros((len(t), 3))])}

    def run(cut):
        # A filter that starts 1 s into its data and is 1 m off, σ 1 cm.
        times = cut["uwb"][10:, 0]
        return _estimate(times, (1.0, 0.0, 0.0), (1e-4,) * 3, 0.1, 0.1), COLUMNS

    result = start_anywhere(run, streams, truth, (0.0, 30.0))
    first, second = result["starts"]
    # From 21 s (first estimate at 1 s) to 59.9 s; from 51 s to 59.9 s.
    assert first["n"] == len(np.flatnonzero(t >= 21.0 - 1e-9))
    assert second["n"] == len(np.flatnonzero(t >= 51.0 - 1e-9))
    assert result["wrong"] == result["n"] and result["wrong_share"] == 1.0
    assert result["pl_exceeded_share"] == 1.0
    assert "| all |" in format_start_anywhere({"case": result})


@needs_data
def test_no_start_on_a_recorded_flight_converges_confidently_to_a_wrong_place(tmp_path):
    pytest.importorskip("relnav._core", reason="the native engine is not built")
    from relnav.reproduce import reproduce

    document = reproduce(DATA, tmp_path, figures=False, progress=False, starts=STARTS)
    anywhere = document["start_anywhere"]
    assert set(anywhere) == set(document["logs"])
    for name, result in anywhere.items():
        assert result["n"] > 1000, name
        scored = [s for s in result["starts"] if s["n"]]
        assert len(scored) >= 5, name
        assert result["wrong_share"] <= WRONG_SHARE, (name, format_start_anywhere({name: result}))
        # Every row carries protection levels.
        assert "pl_exceeded_share" in result
    report = (tmp_path / "report.md").read_text()
    assert "## Started anywhere" in report and "## Integrity" in report


def test_eval_reports_the_protection_level_and_draws_the_stanford_plot(tmp_path, run_relnav):
    pytest.importorskip("relnav._core", reason="the native engine is not built")
    log = tmp_path / "log"
    est = tmp_path / "est.csv"
    png = tmp_path / "stanford.png"
    assert run_relnav("simulate", "static-square-0.9", "--out", log).returncode == 0
    assert run_relnav("run", log, "--out", est).returncode == 0
    header = est.read_text().splitlines()[0].split(",")
    assert header[-2:] == ["hpl", "vpl"]
    done = run_relnav("eval", est, "--truth", log, "--window", "5", "60", "--stanford", png)
    assert done.returncode == 0, done.stderr
    assert "error > PL on" in done.stdout
    assert "confidently wrong" in done.stdout
    assert png.is_file() and png.stat().st_size > 10_000
    # On a simulated flight whose noise the filter knows, the levels hold.
    import json

    result_json = tmp_path / "eval.json"
    run_relnav("eval", est, "--truth", log, "--window", "5", "60", "--json", result_json)
    integrity = json.loads(result_json.read_text())["integrity"]
    assert integrity["pl_exceeded_share"] <= 0.01
    assert integrity["hpl_ratio"] < 3.0
