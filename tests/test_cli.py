"""The command line doing its job: eval prints the paper's table and writes
the JSON of the contract; run and demo drive the native engine."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from relnav.logio import TRUTH_COLUMNS, read_estimate, write_estimate, write_log

RIG = {"requesters_b": [[0.0, 0.0, 0.0]], "responders_t": [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]}


def test_eval_prints_the_table_and_writes_the_json(tmp_path: Path, run_relnav) -> None:
    t = 1.5e9 + 0.1 * np.arange(200)
    truth = np.column_stack([t, np.zeros((200, 6)), np.tile([1.0, 0, 0, 0], (200, 1))])
    write_log(tmp_path / "log", RIG, {"uwb": np.column_stack([t, 0 * t, 0 * t, 1 + 0 * t])}, truth)
    est = truth.copy()
    est[:, 1] -= 0.1  # error x = +0.1 m everywhere
    columns = [*TRUTH_COLUMNS, "var_px", "var_py", "var_pz", "var_vx", "var_vy", "var_vz"]
    est = np.column_stack([est, np.full((200, 6), 0.01)])
    write_estimate(tmp_path / "est.csv", est, columns)

    result = run_relnav(
        "eval",
        tmp_path / "est.csv",
        "--truth",
        tmp_path / "log",
        "--window",
        "2",
        "12",
        "--json",
        tmp_path / "out" / "eval.json",
    )
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    row = result.stdout.splitlines()[2].split()
    assert row[:7] == ["0.100", "0.000", "0.000", "0.000", "0.000", "0.000", "0.100"]

    report = json.loads((tmp_path / "out" / "eval.json").read_text())
    for key in (
        "rmse",
        "sd",
        "rmse_3d",
        "n",
        "window",
        "nees_mean",
        "nees_band",
        "nees_in_band",
        "nees_n",
    ):
        assert key in report
    assert report["rmse"] == pytest.approx([0.1, 0, 0], abs=1e-6)
    assert report["window"] == [2.0, 12.0]
    assert report["n"] == 101
    assert report["nees_mean"] == pytest.approx(1.0, rel=1e-3)  # 0.1^2 / 0.01


def test_run_writes_an_estimate_of_the_contracts_columns(tmp_path: Path, run_relnav) -> None:
    core = pytest.importorskip("relnav._core")
    from relnav.scenarios import demo_flight

    flight = demo_flight()
    write_log(tmp_path / "log", flight.rig, flight.streams, flight.truth)
    result = run_relnav("run", tmp_path / "log", "--out", tmp_path / "est.csv")
    assert result.returncode == 0, result.stderr
    assert "fused" in result.stdout and "uwb" in result.stdout
    est, columns = read_estimate(tmp_path / "est.csv")
    assert columns == list(core.ESTIMATE_COLUMNS)
    assert columns[: len(TRUTH_COLUMNS)] == list(TRUTH_COLUMNS)
    assert est[-1, 0] - est[0, 0] > 50.0  # the whole 60 s flight


def test_run_prints_and_writes_what_it_learned(tmp_path: Path, run_relnav) -> None:
    # A rig that gives only its antennas: the range biases are learned
    # online and the noise scales too, and run says so, with the values,
    # on stdout and in --json; with the rig's calibrated offsets it says
    # it used those.
    pytest.importorskip("relnav._core")
    from relnav.scenarios import demo_flight

    flight = demo_flight()
    rig, streams, truth = flight.rig, flight.streams, flight.truth
    geometry = {key: rig[key] for key in ("requesters_b", "responders_t", "target_height")}
    write_log(tmp_path / "bare", geometry, streams, truth)
    result = run_relnav(
        "run", tmp_path / "bare", "--out", tmp_path / "bare.csv", "--json", tmp_path / "b.json"
    )
    assert result.returncode == 0, result.stderr
    assert "range biases: estimated online (used)" in result.stdout
    assert "noise (σ learned online" in result.stdout and "uwb ×" in result.stdout
    learned = json.loads((tmp_path / "b.json").read_text())["learned"]
    pairs = len(rig["requesters_b"]) * len(rig["responders_t"])
    assert learned["range_bias"] == "learned"
    assert len(learned["range_biases"]) == pairs
    # The simulated rig has no offsets: each learned bias is near zero and
    # within three of its σ, which is well below the 0.3 m prior.
    for pair in learned["range_biases"]:
        assert 0.0 < pair["sigma"] < 0.1, pair
        assert abs(pair["bias"]) < 3.0 * pair["sigma"], pair
    assert learned["noise_estimated"] is True
    assert learned["noise"]["uwb"]["measurements"] > 1000
    assert learned["target_velocity"] is True

    calibrated = dict(geometry, range_offsets=rig["range_offsets"])
    write_log(tmp_path / "calibrated", calibrated, streams, truth)
    result = run_relnav("run", tmp_path / "calibrated", "--out", tmp_path / "cal.csv")
    assert result.returncode == 0, result.stderr
    assert "range biases: not estimated: the rig's range_offsets are used" in result.stdout
    # The smoothed run's forward pass says the same.
    result = run_relnav("run", tmp_path / "bare", "--out", tmp_path / "sm.csv", "--smooth")
    assert result.returncode == 0, result.stderr
    assert "range biases: estimated online (used)" in result.stdout
    assert "uwb ×" in result.stdout


def test_demo_writes_log_estimate_results_and_figures(tmp_path: Path, run_relnav) -> None:
    pytest.importorskip("relnav._core")
    result = run_relnav("demo", "--out", tmp_path / "demo")
    assert result.returncode == 0, result.stderr
    assert "e_x" in result.stdout
    report = json.loads((tmp_path / "demo" / "eval.json").read_text())
    # the paper's rig and rates give about a decimetre or better per axis
    assert max(report["rmse"]) < 0.2, report
    for name in (
        "log/rig.yaml",
        "log/uwb.csv",
        "log/truth.csv",
        "estimate.csv",
        "eval.json",
        "figures/path_3d.png",
        "figures/position.png",
        "figures/velocity.png",
        "figures/euler.png",
    ):
        assert (tmp_path / "demo" / name).is_file(), name
