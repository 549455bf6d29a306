"""``relnav faults``: the robustness study through the command line.

One real run (one seed, every scenario) checks what the command writes and
that its table meets the engine's robustness requirements: 10% NLOS costs at most
20% RMSE, online biases come within 20% of the bias-free flight over the
second half, the UWB outage is back under 0.15 m within 2 s, and the NEES
of the clean flight is in its band. The numbers come from the command, as
the table in docs/robustness.md does.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from relnav import faults
from relnav.faults import FAULT_INTERVALS, RECOVERY_BOUND_M, _recovery_time

core = pytest.importorskip("relnav._core", reason="the native engine is not built")
if not hasattr(core, "run_fault_scenario"):  # an engine built without the fault scenarios
    pytest.skip("the engine has no fault scenarios; pip install -e .", allow_module_level=True)

SCENARIOS = [entry["name"] for entry in core.fault_scenarios()]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def study(tmp_path_factory: pytest.TempPathFactory):
    from conftest import _run_relnav

    out = tmp_path_factory.mktemp("faults")
    result = _run_relnav("faults", "--out", out, "--seeds", "1")
    return result, out


def _rows(table: str) -> dict[str, list[str]]:
    """Scenario name -> the cells of its table row."""
    rows = {}
    for line in table.splitlines():
        match = re.match(r"^\| `([^`]+)` \|", line)
        if match:
            rows[match.group(1)] = [cell.strip() for cell in line.strip("|").split("|")]
    return rows


def test_the_command_prints_the_table_and_writes_it(study) -> None:
    result, out = study
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr
    table = (out / "faults.md").read_text(encoding="utf-8").strip()
    assert table in result.stdout, "the printed table differs from faults.md"
    assert "| scenario | description | RMSE [m] | ratio | NEES |" in table
    assert set(_rows(table)) == set(SCENARIOS)
    # stderr is a pipe here, not a terminal: no progress bar (docs/cli.md).
    assert "fault scenarios" not in result.stderr, "a progress bar on a pipe"


def test_every_scenario_has_its_figure(study) -> None:
    _, out = study
    for name in SCENARIOS:
        figure = out / "figures" / f"{name}.png"
        assert figure.read_bytes()[:8] == PNG_MAGIC, figure
        assert figure.stat().st_size > 20_000, f"{figure} looks empty"


def test_the_json_holds_every_number_the_table_shows(study) -> None:
    _, out = study
    document = json.loads((out / "faults.json").read_text(encoding="utf-8"))
    assert document["seeds"] == [0]
    rows = _rows((out / "faults.md").read_text(encoding="utf-8"))
    for name, entry in document["scenarios"].items():
        cells = rows[name]
        assert cells[2] == f"{entry['rmse_3d_mean']:.4f}", name
        assert cells[3] == f"{entry['ratio_to_clean_mean']:.2f}", name
        assert cells[4].startswith(f"{entry['nees_mean'][0]:.2f} "), name
        windows = entry["nees_windows"][0]
        in_band = sum(w["in_band"] for w in windows)
        assert cells[5].startswith(f"{in_band}/{len(windows)} "), name
        assert cells[6:9] == [str(entry["counts"][0][key]) for key in ("late", "invalid", "gated")]
        assert cells[9] == str(sum(entry["restarts"])), name
    assert document["scenarios"]["clean"]["ratio_to_clean"] == [1.0]


def test_the_table_meets_issue_6(study) -> None:
    _, out = study
    scenarios = json.loads((out / "faults.json").read_text(encoding="utf-8"))["scenarios"]
    assert scenarios["clean"]["nees_in_band"] == [True]
    assert scenarios["nlos-10"]["ratio_to_clean_mean"] <= 1.2
    assert scenarios["bias-0.3-online"]["second_half_ratio"][0] <= 1.2
    assert scenarios["bias-0.3"]["second_half_ratio"][0] > 2.0, "ignoring biases should cost"
    outage = scenarios["uwb-outage-5s"]
    assert outage["recovery_s"][0] <= 2.0
    assert outage["max_error_after_recovery_window"][0] < RECOVERY_BOUND_M
    assert outage["outage_max_error"][0] < 0.5, "the outage is bounded by the other sensors"
    assert scenarios["late-beyond-window"]["counts"][0]["late"] > 0
    # NEES throughout: no window of the fault flights is more overconfident
    # than the clean flight's worst by more than a quarter (the bias flight
    # used to reach 15-47 while its biases were learned).
    worst_clean = max(w["nees"] for w in scenarios["clean"]["nees_windows"][0])
    for name in ("nlos-10", "blocked-responder", "bias-0.3-online", "uwb-outage-5s"):
        windows = scenarios[name]["nees_windows"][0]
        assert windows[0]["from"] == faults.SETTLE_S and windows[-1]["to"] == 120.0
        worst = max(w["nees"] for w in windows)
        assert worst <= 1.25 * worst_clean, f"{name}: a window's NEES {worst:.2f}"
        assert scenarios[name]["nees_in_band"] == [True], name
    assert scenarios["late-bursts"]["counts"][0]["late"] == 0


def test_the_fault_intervals_match_the_engine_scenarios() -> None:
    descriptions = {entry["name"]: entry["description"] for entry in core.fault_scenarios()}
    assert "clean" in descriptions
    for name, (start, end) in FAULT_INTERVALS.items():
        assert name in descriptions, f"{name} is not an engine scenario"
        assert f"{end - start:g} s" in descriptions[name], (name, descriptions[name])


def test_recovery_time() -> None:
    t = np.arange(0.0, 60.0, 0.5)
    assert _recovery_time(t, np.full(t.size, 0.01), 35.0) == 0.0
    error = np.where(t < 36.5, 0.3, 0.01)
    assert _recovery_time(t, error, 35.0) == pytest.approx(1.5)
    # back under, then out again: the last excursion counts
    error[t == 40.0] = 0.2
    assert _recovery_time(t, error, 35.0) == pytest.approx(5.5)
    error[-1] = 0.2
    assert _recovery_time(t, error, 35.0) == float("inf")


@pytest.mark.parametrize("seeds", ["0", "-2", "1001", "100000000"])
def test_a_bad_seed_count_is_one_line(tmp_path: Path, run_relnav, seeds: str) -> None:
    # a count past faults.MAX_SEEDS is refused before anything runs, not
    # flown until memory runs out
    result = run_relnav("faults", "--out", tmp_path / "out", "--seeds", seeds)
    assert result.returncode == 2
    assert result.stderr.splitlines() == [
        f"relnav: faults: --seeds must be in [1, {faults.MAX_SEEDS}], got {seeds}"
    ]
    assert not (tmp_path / "out").exists()


def test_the_study_refuses_too_many_seeds(tmp_path: Path) -> None:
    from relnav.errors import RelnavError

    with pytest.raises(RelnavError, match="expected 1 to 1000 seeds, got 1001"):
        faults.run_study(range(1001), tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists()


def test_help(run_relnav) -> None:
    result = run_relnav("faults", "--help")
    assert result.returncode == 0
    assert "--seeds N" in result.stdout and faults.DEFAULT_SEEDS == 3
