"""Nothing lost, nothing silently wrong: outputs that never replace an
input and never end half-written, inputs that cannot hang or flood the
command, and the warnings that catch a run that went wrong quietly."""

from __future__ import annotations

import json
import os
import signal
import struct
import subprocess
import sys
import time
import zlib
from pathlib import Path

import numpy as np
import pytest
from conftest import RELNAV_ROOT, _run_relnav, paper_noise

from relnav import cli
from relnav.errors import RelnavError
from relnav.logio import read_estimate, write_log
from relnav.safeio import _locked, atomic_file

CORPUS = Path(__file__).parent / "corpus"


@pytest.fixture(scope="module")
def flight_log(tmp_path_factory) -> Path:
    """A 20 s simulated flight with truth."""
    from relnav import _core

    streams, config_json = _core.simulate_flight(
        json.dumps({"duration": 20.0, "noise": paper_noise()}), 7
    )
    truth = streams.pop("truth")
    return write_log(
        tmp_path_factory.mktemp("safety") / "log", json.loads(config_json), streams, truth
    )


def _copy(log: Path, to: Path) -> Path:
    to.mkdir()
    for item in log.iterdir():
        if item.is_file():
            (to / item.name).write_bytes(item.read_bytes())
    return to


# --------------------------------------------------------------------------
# Outputs
# --------------------------------------------------------------------------


@pytest.mark.parametrize("target", ["uwb.csv", "truth.csv", "rig.yaml"])
def test_run_refuses_an_out_that_is_an_input(flight_log, tmp_path, target, capsys) -> None:
    log = _copy(flight_log, tmp_path / "log")
    before = (log / target).read_bytes()
    assert cli.main(["run", str(log), "--out", str(log / target)]) == 2
    err = capsys.readouterr().err
    assert "is an input of this command" in err and err.count("\n") == 1
    assert (log / target).read_bytes() == before


def _checksums(folder: Path) -> dict[str, bytes]:
    return {item.name: item.read_bytes() for item in sorted(folder.iterdir()) if item.is_file()}


def test_every_command_checks_every_output_against_every_input(
    flight_log, tmp_path, capsys
) -> None:
    """The outputs of every command, not only ``--out``: a figure, a JSON
    file, a live run's CSV, a folder that holds an input, two outputs that
    are one file. Each is refused with one line before anything is written,
    and every input is left as it was."""
    log = _copy(flight_log, tmp_path / "log")
    est = tmp_path / "est.csv"
    assert cli.main(["run", str(log), "--out", str(est)]) == 0
    spec = tmp_path / "spec"
    spec.mkdir()
    (spec / "sweep.yaml").write_text("duration: 8\nseeds: 1\n", encoding="utf-8")
    setpoints = tmp_path / "sim"
    setpoints.mkdir()
    (setpoints / "truth.csv").write_text("0,0,1\n1,0,1\n", encoding="utf-8")
    capsys.readouterr()
    before = {path: _checksums(path) for path in (log, spec, setpoints)}
    est_before = est.read_bytes()
    cases = {
        "is an input": [
            ["eval", str(est), "--truth", str(log), "--stanford", str(log / "truth.csv")],
            ["eval", str(est), "--truth", str(log), "--stanford", str(est)],
            ["live", str(log), "--write-config", str(log / "rig.yaml")],
            ["live", str(log / "rig.yaml"), "--csv", str(log / "uwb.csv")],
            ["live", str(log), "--stats", str(log / "rig.yaml")],
            ["reproduce", "--no-scenarios", "--data", str(log), "--out", str(log)],
        ],
        "holds an input": [
            ["sweep", str(spec / "sweep.yaml"), "--out", str(spec), "--workers", "1"],
            ["simulate", "static-square-0.9", "--out", str(setpoints), "--duration", "2",
             "--setpoints", str(setpoints / "truth.csv")],
        ],
        "are the same path": [
            ["run", str(log), "--out", str(tmp_path / "o.csv"), "--json", str(tmp_path / "o.csv")],
        ],
        "lies inside": [
            ["eval", str(est), "--truth", str(log), "--plot", str(tmp_path / "p"),
             "--stanford", str(tmp_path / "p" / "position.png")],
        ],
    }  # fmt: skip
    for expected, commands in cases.items():
        for argv in commands:
            assert cli.main(argv) == 2, argv
            captured = capsys.readouterr()
            assert expected in captured.err and captured.err.count("\n") == 1, (argv, captured)
            assert captured.out == "", argv
    assert {path: _checksums(path) for path in before} == before
    assert est.read_bytes() == est_before
    assert not (tmp_path / "o.csv").exists() and not (tmp_path / "p").exists()
    # Figures may go into the log folder: they are added, nothing is replaced.
    assert cli.main(["eval", str(est), "--truth", str(log), "--plot", str(log)]) == 0
    assert {k: v for k, v in _checksums(log).items() if k in before[log]} == before[log]


def test_symbolic_and_hard_links_to_an_input_are_refused_too(flight_log, tmp_path) -> None:
    log = _copy(flight_log, tmp_path / "log")
    (tmp_path / "via-symlink.csv").symlink_to(log / "uwb.csv")
    os.link(log / "truth.csv", tmp_path / "via-hardlink.csv")
    for out in ("via-symlink.csv", "via-hardlink.csv"):
        assert cli.main(["run", str(log), "--out", str(tmp_path / out)]) == 2
    est = tmp_path / "est.csv"
    assert cli.main(["run", str(log), "--out", str(est)]) == 0
    for args in (
        ["eval", str(est), "--truth", str(log), "--json", str(log / "truth.csv")],
        ["eval", str(est), "--truth", str(log), "--json", str(est)],
        ["calibrate", str(log), "--out", str(log / "rig.yaml")],
    ):
        assert cli.main(args) == 2, args
    assert (log / "truth.csv").read_bytes() == (flight_log / "truth.csv").read_bytes()


def test_an_interrupted_write_keeps_the_old_file_and_leaves_no_temporary(
    flight_log, tmp_path, monkeypatch, capsys
) -> None:
    est = tmp_path / "est.csv"
    assert cli.main(["run", str(flight_log), "--out", str(est)]) == 0
    good = est.read_bytes()
    from relnav import logio

    calls = {"n": 0}
    real = logio.CsvReader._chunks

    def interrupted(self):
        for block in real(self):
            calls["n"] += 1
            if calls["n"] == 3:
                raise KeyboardInterrupt
            yield block

    monkeypatch.setattr(logio.CsvReader, "_chunks", interrupted)
    assert cli.main(["run", str(flight_log), "--out", str(est)]) == 130
    assert capsys.readouterr().err.endswith("relnav: interrupted\n")
    assert est.read_bytes() == good
    assert [path.name for path in tmp_path.iterdir()] == ["est.csv"]


def test_a_second_writer_of_the_same_output_fails_at_once(flight_log, tmp_path, capsys) -> None:
    est = tmp_path / "est.csv"
    with _locked(est):
        assert cli.main(["run", str(flight_log), "--out", str(est)]) == 2
    err = capsys.readouterr().err
    assert "another relnav command is writing this output now" in err
    assert not est.exists()
    assert cli.main(["run", str(flight_log), "--out", str(est)]) == 0  # the lock is gone
    assert [p.name for p in tmp_path.iterdir()] == ["est.csv"]


def test_atomic_file_removes_its_temporary_on_error(tmp_path) -> None:
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(ValueError), atomic_file(target) as stream:
        stream.write("new, half")
        raise ValueError("stop")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


def test_ctrl_c_during_simulate_is_exit_130_and_leaves_no_folder(tmp_path) -> None:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(RELNAV_ROOT), *filter(None, [env.get("PYTHONPATH")])])
    out = tmp_path / "sim"
    # A terminal delivers Ctrl-C to a foreground command whose SIGINT has
    # its default disposition. The test process may be ignoring SIGINT, and
    # an ignored signal stays ignored in the child; a handled one is reset
    # to the default at exec.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        process = subprocess.Popen(
            [
                *(sys.executable, "-m", "relnav", "simulate", "far-T", "--out", str(out)),
                *("--camera", "--duration", "60"),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    time.sleep(2.0)
    process.send_signal(signal.SIGINT)
    started = time.monotonic()
    stdout, stderr = process.communicate(timeout=120)
    # Stopped at once, not when the engine's long call would have returned.
    assert time.monotonic() - started < 10.0, (process.returncode, stderr[-300:])
    if process.returncode == 0:
        pytest.skip("the simulation finished before the interrupt")
    assert process.returncode == 130, (stdout, stderr)
    assert stderr.strip().splitlines() == ["relnav: interrupted"]
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == []


def test_a_closed_stdout_ends_quietly(monkeypatch, capsys) -> None:
    class Closed:
        def write(self, text: str) -> int:
            raise BrokenPipeError(32, "Broken pipe")

        def flush(self) -> None:
            raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr(sys, "stdout", Closed())
    assert cli.main(["simulate", "--list"]) == cli.EXIT_BROKEN_PIPE
    assert capsys.readouterr().err == ""


def test_simulate_writes_a_whole_folder_or_none(tmp_path) -> None:
    out = tmp_path / "sim"
    result = _run_relnav("simulate", "far-T", "--out", out, "--duration", "8")
    assert result.returncode == 0, result.stderr
    assert (out / "rig.yaml").is_file() and (out / "uwb.csv").is_file()
    # a folder holding a user's file is not replaced
    (out / "notes.txt").write_text("mine")
    again = _run_relnav("simulate", "far-T", "--out", out, "--duration", "8")
    assert again.returncode == 2 and "notes.txt" in again.stderr
    assert (out / "notes.txt").read_text() == "mine"


# --------------------------------------------------------------------------
# Hostile input
# --------------------------------------------------------------------------


def test_a_fifo_or_device_as_a_stream_is_refused_not_read(flight_log, tmp_path) -> None:
    for kind in ("fifo", "device"):
        log = _copy(flight_log, tmp_path / kind)
        (log / "imu.csv").unlink()
        if kind == "fifo":
            os.mkfifo(log / "imu.csv")
        else:
            (log / "imu.csv").symlink_to("/dev/zero")
        result = _run_relnav("run", log, "--out", tmp_path / f"{kind}.csv")
        assert result.returncode == 2, result.stderr
        expected = "is a FIFO" if kind == "fifo" else "is a device"
        assert expected in result.stderr and result.stderr.count("\n") == 1


def test_a_dangling_symlink_is_reported_as_such(flight_log, tmp_path) -> None:
    log = _copy(flight_log, tmp_path / "log")
    (log / "imu.csv").unlink()
    (log / "imu.csv").symlink_to(tmp_path / "gone.csv")
    result = _run_relnav("run", log, "--out", tmp_path / "est.csv")
    assert result.returncode == 2
    assert "imu.csv: dangling symbolic link" in result.stderr


def test_a_huge_yaml_file_is_refused_before_it_is_parsed(flight_log, tmp_path) -> None:
    config = tmp_path / "big.yaml"
    config.write_text("noise: {uwb_range: 0.03}\n" + ("#" * 1023 + "\n") * 1100)
    result = _run_relnav("run", flight_log, "--config", config, "--out", tmp_path / "e.csv")
    assert result.returncode == 2 and "larger than 1024 kB" in result.stderr


def test_every_message_is_one_short_line(tmp_path) -> None:
    # a 60 kB field and 20 kB of NULs: the message quotes at most 200 characters
    for case in ("uwb-long-digits", "uwb-nul-padding"):
        log = _copy(CORPUS / "base", tmp_path / case)
        (log / "uwb.csv").write_bytes((CORPUS / "log" / f"{case}.csv").read_bytes())
        result = _run_relnav("run", log, "--out", tmp_path / "e.csv")
        assert result.returncode == 2
        assert result.stderr.count("\n") == 1 and len(result.stderr) < 500, result.stderr


def test_seeds_counts_and_sizes_are_range_checked(tmp_path) -> None:
    for args, needle in (
        (["simulate", "far-T", "--out", tmp_path / "s", "--seed", "9" * 23], "--seed must be in"),
        (["simulate", "far-T", "--out", tmp_path / "s", "--duration", "1e9"], "--duration must be"),
        (
            ["sweep", CORPUS / "base" / "rig.yaml", "--out", tmp_path / "w", "--workers", "0"],
            "--workers",
        ),
    ):
        result = _run_relnav(*args)
        assert result.returncode == 2, (args, result.stderr)
        assert needle in result.stderr and "Traceback" not in result.stderr
    spec = tmp_path / "spec.yaml"
    spec.write_text(
        "seeds: 2000\nparameters: {uwb_range: [0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07,"
        " 0.08, 0.09, 0.1], uwb_rate: [10, 20, 30, 40, 50, 60]}\n"
    )
    result = _run_relnav("sweep", spec, "--out", tmp_path / "w")
    assert result.returncode == 2 and "120000 runs" in result.stderr
    spec.write_text("duration: 1.0e+9\nparameters: {flow: [true]}\n")
    result = _run_relnav("sweep", spec, "--out", tmp_path / "w")
    assert result.returncode == 2 and "duration: must be in" in result.stderr


def _png_header(width: int, height: int) -> bytes:
    """A PNG whose header claims width x height (its pixels are never read)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data))
            + kind
            + data
            + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
        )

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    idat = zlib.compress(b"\0" * 16)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat) + chunk(b"IEND", b"")


def test_flow_refuses_a_decompression_bomb_and_its_own_input(tmp_path) -> None:
    frames = tmp_path / "frames"
    frames.mkdir()
    for k in range(2):
        (frames / f"f{k}.png").write_bytes(_png_header(20000, 20000))
    (frames / "frames.csv").write_text("t,file\n0.0,f0.png\n0.1,f1.png\n")
    result = _run_relnav("flow", frames, "--out", tmp_path / "flow.csv", "--focal", "300")
    assert result.returncode == 2, result.stderr
    assert "larger than a camera frame" in result.stderr and "Traceback" not in result.stderr
    result = _run_relnav("flow", frames, "--out", frames / "frames.csv", "--focal", "300")
    assert result.returncode == 2 and "is an input of this command" in result.stderr


# --------------------------------------------------------------------------
# Warnings
# --------------------------------------------------------------------------


def test_run_warns_when_ranges_no_geometry_explains_are_fused(flight_log, tmp_path) -> None:
    log = _copy(flight_log, tmp_path / "log")
    uwb = np.loadtxt(log / "uwb.csv", delimiter=",", skiprows=1)
    uwb[:, 3] = 999.9
    np.savetxt(
        log / "uwb.csv",
        uwb,
        delimiter=",",
        header="t,requester,responder,range",
        comments="",
        fmt=["%.6f", "%d", "%d", "%.4f"],
    )
    out_json = tmp_path / "run.json"
    result = _run_relnav("run", log, "--out", tmp_path / "e.csv", "--json", out_json)
    assert result.returncode == 0, result.stderr
    needle = "repeat the previous range of their antenna pair exactly"
    assert needle in result.stderr
    assert any(needle in line for line in json.loads(out_json.read_text())["warnings"])


def test_run_warns_per_sensor_when_many_are_gated(flight_log, tmp_path) -> None:
    log = _copy(flight_log, tmp_path / "log")
    rows = (log / "rangefinder.csv").read_text().splitlines()
    fixed = [rows[0]] + [
        f"{line.split(',')[0]},{float(line.split(',')[1]) + (5.0 if k % 3 == 0 else 0.0)}"
        for k, line in enumerate(rows[1:])
    ]
    (log / "rangefinder.csv").write_text("\n".join(fixed) + "\n")
    result = _run_relnav("run", log, "--out", tmp_path / "e.csv")
    assert result.returncode == 0, result.stderr
    assert "relnav: warning: rangefinder:" in result.stderr and "gated" in result.stderr


def test_eval_warns_on_short_coverage_and_gaps(flight_log, tmp_path) -> None:
    est_path = tmp_path / "est.csv"
    assert _run_relnav("run", flight_log, "--out", est_path).returncode == 0
    est, columns = read_estimate(est_path)
    t = est[:, 0]
    cut = est[(t < t[0] + 5.0) | (t > t[0] + 14.0)]  # a 9 s gap
    header = ",".join(columns)
    np.savetxt(tmp_path / "gap.csv", cut, delimiter=",", header=header, comments="", fmt="%.9g")
    short = est[[0, -1]]
    np.savetxt(tmp_path / "ends.csv", short, delimiter=",", header=header, comments="", fmt="%.9g")
    result = _run_relnav(
        "eval", tmp_path / "gap.csv", "--truth", flight_log, "--json", tmp_path / "gap.json"
    )
    assert result.returncode == 0
    assert "relnav: warning: the estimate has 1 gap(s) longer than 0.5 s" in result.stderr
    assert "longest 9.0" in result.stderr
    assert json.loads((tmp_path / "gap.json").read_text())["warnings"]
    half = est[t < t[0] + 8.0]
    np.savetxt(tmp_path / "half.csv", half, delimiter=",", header=header, comments="", fmt="%.9g")
    result = _run_relnav("eval", tmp_path / "half.csv", "--truth", flight_log)
    assert "relnav: warning: the estimate covers" in result.stderr and "scored" in result.stderr


# --------------------------------------------------------------------------
# The Python API
# --------------------------------------------------------------------------


def test_the_api_takes_a_dict_and_gives_the_cli_errors(flight_log) -> None:
    import relnav
    from relnav.logio import read_log

    log = read_log(flight_log)
    config = dict(log.rig)
    rows, counters = relnav.run_batch(config, log.streams)
    assert len(rows) > 1000 and counters["uwb"]["fused"] > 0
    same, _ = relnav.run_batch(json.dumps(config), log.streams)
    np.testing.assert_array_equal(rows, same)
    bad = dict(log.streams)
    bad["uwb"] = log.streams["uwb"].copy()
    bad["uwb"][10, 2] = 7
    with pytest.raises(RelnavError, match=r"streams\['uwb'\]:10: unknown responder 7"):
        relnav.run_batch(config, bad)
    with pytest.raises(RelnavError, match="noise.uwb_range: must be > 0"):
        relnav.Estimator({**config, "noise": {"uwb_range": -1.0}})
    names = {name for name in dir(relnav) if not name.startswith("_")}
    assert not names & {"annotations", "importlib", "Any"}


def test_configuration_errors_come_before_the_log_is_read(flight_log, tmp_path) -> None:
    log = _copy(flight_log, tmp_path / "log")
    (log / "uwb.csv").write_text("t,requester,responder,range\n0,0,0,nonsense\n")
    config = tmp_path / "bad.yaml"
    config.write_text("noise:\n  uwb_range: -1\n")
    result = _run_relnav("run", log, "--config", config, "--out", tmp_path / "e.csv")
    assert result.returncode == 2
    assert "bad.yaml:2: noise.uwb_range: must be > 0" in result.stderr
    assert "uwb.csv" not in result.stderr


def test_run_and_eval_draw_their_figures(flight_log, tmp_path, capsys) -> None:
    est = tmp_path / "est.csv"
    assert cli.main(["run", str(flight_log), "--out", str(est), "--plot", str(tmp_path / "r")]) == 0
    assert (
        cli.main(["eval", str(est), "--truth", str(flight_log), "--plot", str(tmp_path / "e")]) == 0
    )
    for folder in ("r", "e"):
        names = sorted(path.name for path in (tmp_path / folder).iterdir())
        assert names == ["euler.png", "path_3d.png", "position.png", "velocity.png"]
    assert "figures:" in capsys.readouterr().out
