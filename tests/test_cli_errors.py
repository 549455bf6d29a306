"""Bad input on the command line: exit status 2, exactly one line on stderr
starting ``relnav:`` that names the file and line, and never a traceback."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from conftest import paper_noise

from relnav.logio import write_log

RIG = {
    "requesters_b": [[0.2, 0.3, 0.0], [0.2, -0.3, 0.0]],
    "responders_t": [[0.4, 3.5, 1.7], [-0.6, 3.5, 1.8]],
}
UWB_HEADER = "t,requester,responder,range\n"


def _good_log(folder: Path) -> Path:
    t = 100.0 + 0.1 * np.arange(20)
    uwb = np.column_stack([t, np.arange(20) % 2, np.arange(20) // 2 % 2, np.full(20, 3.0)])
    truth = np.column_stack([t, np.zeros((20, 6)), np.tile([1.0, 0, 0, 0], (20, 1))])
    return write_log(folder, RIG, {"uwb": uwb}, truth)


def _assert_one_line_error(result, *parts: str) -> str:
    assert result.returncode == 2, (result.returncode, result.stdout, result.stderr)
    assert "Traceback" not in result.stderr and "Traceback" not in result.stdout
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("relnav: "), lines[0]
    for part in parts:
        assert part in lines[0], lines[0]
    return lines[0]


BAD_LOGS = {
    "no such folder": (None, None, "log folder not found"),
    "no uwb.csv": ("uwb.csv", None, "uwb.csv: file not found"),
    "bad header": (
        "uwb.csv",
        "t,responder,requester,range\n1,0,0,1\n",
        "uwb.csv:1: column 'requester'",
    ),
    "text in a number": (
        "uwb.csv",
        UWB_HEADER + "1,0,0,1\n2,0,0,x\n",
        "uwb.csv:3: column 'range': not a number",
    ),
    "unknown antenna": ("uwb.csv", UWB_HEADER + "1,0,5,1\n", "uwb.csv:2: unknown responder 5"),
    "time backwards": ("baro.csv", "t,altitude\n2,1\n1,1\n", "baro.csv:3: t = 1.0 s is not after"),
    "empty file": ("imu.csv", "", "imu.csv:1: empty file"),
    "bad rig": (
        "rig.yaml",
        "requesters_b: [[0, 0, 0]]\nresponders_t: 7\n",
        "rig.yaml:2: responders_t:",
    ),
    "bad YAML": ("rig.yaml", "requesters_b: [[0, 0, 0]\n", "rig.yaml:2: invalid YAML"),
}


@pytest.mark.parametrize("case", list(BAD_LOGS), ids=list(BAD_LOGS))
def test_run_on_a_bad_log(tmp_path: Path, run_relnav, case: str) -> None:
    file_name, text, part = BAD_LOGS[case]
    log = tmp_path / "log"
    if file_name is not None:
        _good_log(log)
        if text is None:
            (log / file_name).unlink()
        else:
            (log / file_name).write_text(text)
    result = run_relnav("run", log, "--out", tmp_path / "est.csv")
    _assert_one_line_error(result, part)
    assert not (tmp_path / "est.csv").exists()


def test_run_with_a_bad_config_override(tmp_path: Path, run_relnav) -> None:
    log = _good_log(tmp_path / "log")
    override = tmp_path / "override.yaml"
    override.write_text("noise:\n  uwb_rnage: 0.1\n")
    result = run_relnav("run", log, "--out", tmp_path / "est.csv", "--config", override)
    _assert_one_line_error(result, f"{override}:2: noise.uwb_rnage: unknown key")


def test_run_without_the_native_engine_says_how_to_build_it(tmp_path: Path, run_relnav) -> None:
    if importlib.util.find_spec("relnav._core") is not None:
        pytest.skip("the native engine is installed")
    log = _good_log(tmp_path / "log")
    result = run_relnav("run", log, "--out", tmp_path / "est.csv")
    _assert_one_line_error(result, "relnav._core", "pip install .")


def test_eval_errors(tmp_path: Path, run_relnav) -> None:
    log = _good_log(tmp_path / "log")
    estimate = tmp_path / "est.csv"
    result = run_relnav("eval", estimate, "--truth", log)
    _assert_one_line_error(result, f"{estimate}: file not found")

    estimate.write_text("t,px,py,pz\n1,0,0,0\n")
    result = run_relnav("eval", estimate, "--truth", log)
    _assert_one_line_error(result, f"{estimate}:1: missing column 'vx'")

    columns = "t,px,py,pz,vx,vy,vz,qw,qx,qy,qz\n"
    estimate.write_text(columns + "100,0,0,0,0,0,0,1,0,0,0\n101,0,0,0,0,0,0,1,0,0,0\n")
    result = run_relnav("eval", estimate, "--truth", log, "--window", "5", "1")
    _assert_one_line_error(result, "window [5, 1]")
    result = run_relnav("eval", estimate, "--truth", log, "--window", "50", "60")
    _assert_one_line_error(result, "no truth rows inside")
    (log / "truth.csv").unlink()
    result = run_relnav("eval", estimate, "--truth", log)
    _assert_one_line_error(result, "truth.csv: file not found")


@pytest.mark.parametrize(
    "args",
    [
        [],
        ["fly"],
        ["run", "LOG"],
        ["eval", "EST.csv"],
        ["eval", "EST.csv", "--truth", "LOG", "--window", "1"],
        ["eval", "EST.csv", "--truth", "LOG", "--window", "a", "b"],
    ],
    ids=[
        "no command",
        "unknown command",
        "run without --out",
        "eval without --truth",
        "window of one number",
        "window of text",
    ],
)
def test_usage_errors_are_one_line(run_relnav, args: list[str]) -> None:
    _assert_one_line_error(run_relnav(*args), "--help")


@pytest.mark.parametrize("command", [[], ["run"], ["eval"], ["demo"]])
def test_every_command_has_help(run_relnav, command: list[str]) -> None:
    result = run_relnav(*command, "--help")
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage: relnav")


def test_a_filter_that_never_starts_is_one_clear_line(tmp_path: Path, run_relnav) -> None:
    """Ranges no antenna geometry can explain: the command says the filter
    never started, naming the log, instead of writing an empty estimate."""
    import json

    core = pytest.importorskip("relnav._core", reason="the native engine is not built")
    streams, config_json = core.simulate_flight(
        json.dumps({"duration": 5, "noise": paper_noise()}), 1
    )
    truth = streams.pop("truth")
    rig = json.loads(config_json)
    rig["responders_t"] = [[50.0, 0.0, 1.75], [-50.0, 0.0, 1.75]]
    write_log(tmp_path / "log", rig, streams, truth)
    result = run_relnav("run", tmp_path / "log", "--out", tmp_path / "e.csv")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("relnav: ") and "never started" in lines[0]
    assert str(tmp_path / "log") in lines[0]
    assert not (tmp_path / "e.csv").exists()


def test_progress_bars_stay_off_stderr_when_it_is_not_a_terminal(
    tmp_path: Path, run_relnav
) -> None:
    """A failing reproduce piped into a file says one line, no bar before it."""
    data = tmp_path / "data"
    data.mkdir()
    (data / "MANIFEST.yaml").write_text(
        "rig:\n  requesters_b: [[0.17, 0.28, 0.0], [0.18, -0.28, 0.0]]\n"
        "  responder_sets:\n    static_w: [[0.4, 3.5, 1.7], [-0.6, 3.5, 1.8]]\n"
        "logs:\n  flight:\n    file: flight.csv\n    kind: static target, responders static_w\n"
        "    columns: 28\n    window: [5, 100]\n    flow: false\n"
        "    attitude_convention: A\n    onboard_rmse: [0.2, 0.1, 0.04]\n",
        encoding="utf-8",
    )
    result = run_relnav(
        "reproduce", "--no-scenarios", "--no-figures", "--data", data, "--out", tmp_path / "out"
    )
    _assert_one_line_error(result, "flight.csv", "file not found")
