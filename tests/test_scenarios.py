"""The paper's experiments from the command line and from Python:
``relnav simulate``, the scenario front end, and the simulation part of
``relnav reproduce`` (relnav.reproduce_sim). Flights are cut short here;
the full flights' accuracy, tracking and consistency are pinned by the cargo
tests (crates/relnav-sim/tests/scenarios.rs).

The setpoint-file tests read ``RELNAV_DATA`` (default ``../shared/data``)
and are skipped when it is missing; every scenario also flies without it.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

import relnav

pytest.importorskip("relnav._core")

from relnav.flow import camera_from_rig
from relnav.logio import read_estimate, read_log
from relnav.reproduce_sim import PAPER_TABLES, reproduce_scenarios
from relnav.scenarios import list_scenarios, simulate

REPO = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("RELNAV_DATA", REPO.parent / "shared" / "data"))
NAMES = [
    "static-square-0.6",
    "static-square-0.9",
    "static-square-1.2",
    "far-N",
    "far-T",
    "far-U",
    "far-S",
    "far-G",
    "moving-1",
    "moving-2",
    "moving-3",
    "rotating",
]


def test_the_registry_holds_every_experiment_of_the_three_tables() -> None:
    names = [entry["name"] for entry in list_scenarios()]
    assert names == NAMES
    assert sorted(name for rows in PAPER_TABLES.values() for name in rows) == sorted(NAMES)


def test_simulate_list_prints_every_scenario(run_relnav) -> None:
    result = run_relnav("simulate", "--list")
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert [line.split()[0] for line in lines] == NAMES
    assert "Table III row 4" in result.stdout


@pytest.mark.parametrize("name", NAMES)
def test_every_scenario_flies_generated_setpoints_deterministically(name: str) -> None:
    first = simulate(name, 3, setpoints="generated", duration=12.0)
    again = simulate(name, 3, setpoints="generated", duration=12.0)
    other = simulate(name, 4, setpoints="generated", duration=12.0)
    assert first.setpoints == "generated"
    for stream, values in first.streams.items():
        np.testing.assert_array_equal(values, again.streams[stream])
    np.testing.assert_array_equal(first.truth, again.truth)
    assert not np.array_equal(first.streams["uwb"], other.streams["uwb"])
    # closed loop: within 30 cm of the setpoints after the start
    settled = first.truth[:, 0] >= 5.0
    error = np.linalg.norm(first.truth[settled, 1:4] - first.reference[settled, 1:4], axis=1)
    assert error.max() < 0.3, name
    moving = name.startswith(("moving", "rotating"))
    assert ("target" in first.streams) == moving


def test_simulate_run_eval_from_the_command_line(tmp_path: Path, run_relnav) -> None:
    log = tmp_path / "rotating"
    result = run_relnav("simulate", "rotating", "--out", log, "--seed", "2", "--duration", "25")
    assert result.returncode == 0, result.stderr
    assert "closed loop" in result.stdout
    meta = json.loads((log / "scenario" / "scenario.json").read_text())
    assert meta["scenario"] == "rotating" and meta["seed"] == 2 and meta["closed_loop"]
    assert set(read_log(log).streams) >= {"uwb", "imu", "flow", "target"}

    est = tmp_path / "est.csv"
    assert run_relnav("run", log, "--out", est).returncode == 0
    evaluated = tmp_path / "eval.json"
    result = run_relnav("eval", est, "--truth", log, "--window", "5", "24", "--json", evaluated)
    assert result.returncode == 0, result.stderr
    report = json.loads(evaluated.read_text())
    assert max(report["rmse"]) < 0.1, report
    rows, _ = read_estimate(est)
    assert rows[-1, 0] > 24.0


def test_simulate_with_the_camera_then_run_and_eval(tmp_path: Path, run_relnav) -> None:
    log = tmp_path / "camera"
    result = run_relnav(
        "simulate", "static-square-0.9", "--camera", "--out", log, "--duration", "10"
    )
    assert result.returncode == 0, result.stderr
    assert "correlation flow of rendered camera frames" in result.stdout
    meta = json.loads((log / "scenario" / "scenario.json").read_text())
    assert meta["flow"] == "camera" and meta["camera"] == {}
    # the mounting, as `relnav flow` reads it from the rig file
    camera = camera_from_rig(log / "rig.yaml")
    assert camera["focal_px"] == 277.0
    np.testing.assert_allclose(camera["q_bc"], [0.0, 0.5**0.5, -(0.5**0.5), 0.0])
    # flow rows from frames at 30 Hz: PSR-valid, stamped mid-interval
    flow = read_log(log).streams["flow"]
    assert len(flow) >= 290
    assert np.all(flow[:, 3] >= 40.0) and not np.all(flow[:, 3] == flow[0, 3])
    frames = flow[:, 0] * 30.0 + 0.5
    np.testing.assert_allclose(frames, np.round(frames), atol=1e-3)

    est = tmp_path / "est.csv"
    result = run_relnav("run", log, "--out", est)
    assert result.returncode == 0, result.stderr
    evaluated = tmp_path / "eval.json"
    result = run_relnav("eval", est, "--truth", log, "--window", "5", "9.9", "--json", evaluated)
    assert result.returncode == 0, result.stderr
    report = json.loads(evaluated.read_text())
    assert report["rmse_3d"] < 0.05, report


def test_a_bad_camera_file_is_reported_at_its_line(tmp_path: Path, run_relnav) -> None:
    camera = tmp_path / "camera.yaml"
    camera.write_text("width: 160\ntexture:\n  octaves: 0\n", encoding="utf-8")
    result = run_relnav(
        "simulate", "static-square-0.9", "--camera", camera, "--out", tmp_path / "log"
    )
    assert result.returncode == 2, result.stdout
    assert result.stderr.startswith(f"relnav: {camera}:3: camera.texture.octaves: ")
    assert result.stderr.count("\n") == 1
    assert not (tmp_path / "log").exists()


def test_open_loop_differs_from_closed_loop_only_in_what_steers() -> None:
    closed = simulate("moving-3", 5, duration=15.0)
    opened = simulate("moving-3", 5, closed_loop=False, duration=15.0)
    assert not opened.closed_loop
    np.testing.assert_array_equal(closed.reference, opened.reference)
    np.testing.assert_array_equal(closed.target_path, opened.target_path)
    assert not np.array_equal(closed.truth, opened.truth)


def test_letter_scenarios_fly_the_packaged_setpoint_files() -> None:
    flight = simulate("far-G", 1, duration=10.0)
    assert flight.setpoints.startswith("pathG.csv") and "packaged" in flight.setpoints
    packaged = Path(relnav.__file__).parent / "data" / "setpoints" / "pathG.csv"
    first = np.loadtxt(packaged, delimiter=",", max_rows=1)
    # the flight starts in hover at the file's first setpoint, at 0.6 m
    np.testing.assert_allclose(flight.reference[0, 1:3], first[:2], atol=1e-9)
    assert flight.reference[0, 3] == pytest.approx(0.6)


def test_bad_input_is_one_line_and_exit_2(tmp_path: Path, run_relnav) -> None:
    for args in (
        ["simulate", "no-such", "--out", tmp_path / "x"],
        ["simulate", "far-T"],
        ["simulate", "moving-1", "--out", tmp_path / "y", "--setpoints", tmp_path / "none.csv"],
    ):
        result = run_relnav(*args)
        assert result.returncode == 2, (args, result.stdout)
        assert result.stderr.startswith("relnav: ") and result.stderr.count("\n") == 1


def test_reproduce_scenarios_tables_side_by_side(tmp_path: Path) -> None:
    names = ["static-square-0.9", "far-T", "rotating"]
    results = reproduce_scenarios(
        tmp_path, seeds=(1, 2), progress=False, names=names, duration=20.0, figures=True
    )
    assert list(results) == names
    for name, result in results.items():
        for key in ("rmse", "sd", "rmse_3d", "n", "window"):
            assert key in result, (name, key)
        assert len(result["rmse_spread"]) == 3 and result["seeds"] == [1, 2]
        assert len(result["runs"]) == 2
        assert max(result["rmse"]) < 0.1, (name, result["rmse"])
    report = (tmp_path / "scenarios.md").read_text()
    assert "Table I" in report and "Table II" in report and "Table III" in report
    assert "0.043" in report  # the paper's Table I, 0.9 m, e_x
    assert "![static-square-0.9" in report
    assert (tmp_path / "figures" / "rotating" / "path_3d.png").is_file()
    json.dumps(results, allow_nan=False)  # results.json-ready
