"""`relnav export --format tum`: evo reads the trajectories and agrees with `relnav eval`."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from relnav.export import to_tum
from relnav.logio import TRUTH_COLUMNS, write_log


@pytest.fixture(scope="module")
def flight(tmp_path_factory) -> Path:
    pytest.importorskip("relnav._core")
    from relnav.scenarios import simulate

    # A moving target: p_tb_w changes even where the MAV hovers.
    simulated = simulate("moving-2", 3, duration=25.0, setpoints="generated")
    folder = tmp_path_factory.mktemp("tum") / "log"
    write_log(folder, simulated.rig, simulated.streams, simulated.truth)
    return folder


def test_evo_ape_without_alignment_equals_relnav_eval(flight: Path, run_relnav) -> None:
    pytest.importorskip("evo")
    out = flight.parent
    est = out / "est.csv"
    assert run_relnav("run", flight, "--out", est).returncode == 0
    report = out / "eval.json"
    result = run_relnav("eval", est, "--truth", flight, "--json", report)
    assert result.returncode == 0, result.stderr
    rmse_3d = json.loads(report.read_text())["rmse_3d"]

    for args in (
        ("export", flight, out / "truth.tum", "--format", "tum"),
        ("export", est, out / "est.tum", "--format", "tum", "--at", flight),
    ):
        result = run_relnav(*args)
        assert result.returncode == 0, result.stderr

    evo_ape = shutil.which("evo_ape", path=str(Path(sys.executable).parent)) or shutil.which(
        "evo_ape"
    )
    assert evo_ape is not None, "evo is installed but its evo_ape command is not on PATH"
    zip_path = out / "ape.zip"
    completed = subprocess.run(
        [
            evo_ape,
            "tum",
            str(out / "truth.tum"),
            str(out / "est.tum"),
            "--pose_relation",
            "trans_part",
            "--save_results",
            str(zip_path),
            "--no_warnings",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert completed.returncode == 0, completed.stderr + completed.stdout
    from evo.tools import file_interface

    stats = file_interface.load_res_file(str(zip_path)).stats
    assert stats["rmse"] == pytest.approx(rmse_3d, abs=1e-3)
    # Not a coincidence of a tiny error: the flight's error is centimetres.
    assert rmse_3d > 5e-3


def test_tum_rows_are_w_last_and_interpolated_like_eval() -> None:
    t = np.array([0.0, 1.0, 2.0])
    rows = np.zeros((3, len(TRUTH_COLUMNS)))
    rows[:, 0] = t
    rows[:, 1:4] = [[0, 0, 0], [1, 2, 3], [2, 4, 6]]
    half = np.sqrt(0.5)
    # yaw 0, 90 deg, and the second sample stored as -q (the same rotation)
    rows[:, 7:11] = [[1, 0, 0, 0], [-half, 0, 0, -half], [0, 0, 0, 1]]
    tum = to_tum(rows, list(TRUTH_COLUMNS))
    assert tum[1].tolist() == [1.0, 1, 2, 3, 0, 0, -half, -half]
    at = to_tum(rows, list(TRUTH_COLUMNS), np.array([-1.0, 0.5, 1.5, 3.0]))
    assert at[:, 0].tolist() == [0.5, 1.5]  # outside the span: left out
    assert at[0, 1:4] == pytest.approx([0.5, 1.0, 1.5])
    # Halfway between yaw 0 and 90 deg is yaw 45 deg, not a flip through -q.
    assert at[0, 4:8] == pytest.approx([0, 0, np.sin(np.pi / 8), np.cos(np.pi / 8)])


def test_export_refuses_to_overwrite_its_input(flight: Path, run_relnav) -> None:
    truth = flight / "truth.csv"
    before = truth.read_bytes()
    result = run_relnav("export", truth, truth, "--format", "tum")
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "input" in result.stderr
    assert truth.read_bytes() == before


def test_export_to_a_folder_says_so_and_leaves_nothing(tmp_path: Path, capsys) -> None:
    from relnav import cli

    t = 100.0 + 0.1 * np.arange(5)
    truth = np.column_stack([t, np.zeros((5, 6)), np.tile([1.0, 0, 0, 0], (5, 1))])
    log = write_log(
        tmp_path / "log",
        {"requesters_b": [[0.2, 0.3, 0.0]], "responders_t": [[0.4, 3.5, 1.7]]},
        {"uwb": np.column_stack([t, np.zeros(5), np.zeros(5), np.full(5, 3.0)])},
        truth,
    )
    folder = tmp_path / "out"
    folder.mkdir()
    assert cli.main(["export", str(log), str(folder), "--format", "tum"]) == 2
    err = capsys.readouterr().err
    # the output named, not a temporary file beside it
    assert err == f"relnav: {folder}: OUT is a folder, expected a file path\n"
    assert list(folder.iterdir()) == [] and sorted(p.name for p in tmp_path.iterdir()) == [
        "log",
        "out",
    ]
