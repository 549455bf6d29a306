"""`relnav live`: a log replayed over loopback UDP gives `relnav run`'s
estimate; garbage is counted, never fatal; MAVLink decodes with pymavlink
and carries the estimate in each autopilot's frames.

Every socket binds to 127.0.0.1; every loop has a count and a deadline.
"""

from __future__ import annotations

import json
import os
import selectors
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import RELNAV_ROOT

from relnav import config as _config
from relnav.logio import read_estimate, read_log, write_log

core = pytest.importorskip("relnav._core")
if not hasattr(core, "live_main"):
    pytest.skip("the installed engine has no live path; reinstall", allow_module_level=True)

from relnav.live import encode_binary, encode_json, log_events

DEADLINE_S = 60.0


@pytest.fixture(scope="module")
def flight(tmp_path_factory) -> Path:
    from relnav.scenarios import simulate

    simulated = simulate("moving-2", 2, duration=20.0, setpoints="generated")
    folder = tmp_path_factory.mktemp("live") / "log"
    write_log(folder, simulated.rig, simulated.streams, simulated.truth)
    return folder


@pytest.fixture(scope="module")
def batch(flight: Path) -> np.ndarray:
    log = read_log(flight)
    config = _config.engine_config(flight / "rig.yaml", None, has_imu="imu" in log.streams)
    rows, _ = core.run_batch(_config.to_json(config), log.streams)
    return np.asarray(rows)


def _start(*args: str | os.PathLike[str], stdin: bool = False) -> subprocess.Popen:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(RELNAV_ROOT), *filter(None, [env.get("PYTHONPATH")])])
    process = subprocess.Popen(
        [sys.executable, "-m", "relnav", "live", *map(str, args)],
        stdin=subprocess.PIPE if stdin else subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
    )
    # Wait (bounded) for the ready line: inputs and outputs are open.
    selector = selectors.DefaultSelector()
    selector.register(process.stderr, selectors.EVENT_READ)
    deadline = time.monotonic() + DEADLINE_S
    seen = b""
    while time.monotonic() < deadline and b"ready" not in seen:
        if not selector.select(timeout=1.0):
            if process.poll() is not None:
                break
            continue
        chunk = os.read(process.stderr.fileno(), 4096)
        if not chunk:
            break
        seen += chunk
    selector.close()
    if b"ready" not in seen:
        process.kill()
        raise AssertionError(f"relnav live did not start: {seen.decode(errors='replace')}")
    return process


def _finish(process: subprocess.Popen) -> str:
    if process.stdin is not None and process.stdin.closed:
        process.stdin = None
    try:
        _, err = process.communicate(timeout=DEADLINE_S)
    except subprocess.TimeoutExpired:
        process.kill()
        raise
    assert process.returncode == 0, err.decode(errors="replace")
    return err.decode(errors="replace")


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


GARBAGE = [
    b"",
    b"\x00\x01\x02",
    b"RN",  # magic only
    b"RN\x01\x04baro\x02" + b"\x00" * 7,  # truncated values
    b"RN\x01\x04baro\x05" + b"\x00" * 40,  # wrong value count
    b"RN\x09\x04baro\x02" + b"\x00" * 16,  # unknown version
    b"RN\x01\x05sonar\x02" + b"\x00" * 16,  # unknown sensor
    b'{"sensor": "baro", "t": 1.0}',  # missing field
    b'{"sensor": "baro", "t": 1.0, "altitude": "high"}',  # mistyped
    b'{"sensor": "baro", "t": 1.0, "altitude": 2.0, "extra": 1}',
    b'{"sensor": "sonar", "t": 1.0}',
    b'{"sensor": ',  # truncated JSON
    b"[1, 2, 3]",
    bytes(range(256)) * 4,
]


def test_udp_replay_gives_the_batch_estimate_and_counts_garbage(
    flight: Path, batch: np.ndarray, tmp_path: Path, run_relnav
) -> None:
    port = _free_port()
    csv, stats_path = tmp_path / "live.csv", tmp_path / "stats.json"
    rows_out = _JsonPeer()
    process = _start(
        flight,
        "--listen",
        f"127.0.0.1:{port}",
        "--csv",
        csv,
        "--udp-out",
        f"127.0.0.1:{rows_out.port}",
        "--stats",
        stats_path,
        "--idle-exit",
        "2",
        "--max-runtime",
        str(DEADLINE_S),
    )
    sent = garbage = 0
    log = read_log(flight)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sender:
        for k, (name, row) in enumerate(log_events(log.streams)):
            # Both record forms, and garbage between the events.
            record = encode_binary(name, row) if k % 2 else encode_json(name, row)
            sender.sendto(record, ("127.0.0.1", port))
            sent += 1
            if k % 97 == 0:
                sender.sendto(GARBAGE[garbage % len(GARBAGE)], ("127.0.0.1", port))
                garbage += 1
            if k % 50 == 49:
                time.sleep(0.002)  # paced: the kernel buffer never fills
    _finish(process)
    stats = json.loads(stats_path.read_text())
    # Empty datagrams are records too; nothing was lost on loopback.
    assert stats["overflow"] == 0
    assert stats["received"] == sent + garbage, stats
    assert stats["garbage"] == garbage
    assert stats["events"] == sent

    est, columns = read_estimate(csv)
    assert columns == list(core.ESTIMATE_COLUMNS)
    assert est.shape == batch.shape
    assert np.array_equal(est, batch), "the live estimate differs from the batch run's"
    # The UDP output carries the same rows, one JSON object each.
    sent_rows = rows_out.close()
    assert len(sent_rows) == len(est)
    names = list(core.ESTIMATE_COLUMNS)
    assert np.array_equal(np.array([[row[n] for n in names] for row in sent_rows]), est)
    # And so equals `relnav run`'s file, to the precision it is written with.
    result = run_relnav("run", flight, "--out", tmp_path / "run.csv")
    assert result.returncode == 0, result.stderr
    run, _ = read_estimate(tmp_path / "run.csv")
    np.testing.assert_allclose(est, run, rtol=1e-8, atol=1e-6)


class _JsonPeer:
    """A loopback UDP peer collecting JSON datagrams (until told to stop)."""

    def __init__(self) -> None:
        self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.socket.bind(("127.0.0.1", 0))
        self.socket.settimeout(0.05)
        self.port = self.socket.getsockname()[1]
        self.rows: list = []
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self) -> None:
        deadline = time.monotonic() + DEADLINE_S
        while not self.done.is_set() and time.monotonic() < deadline:
            try:
                data = self.socket.recv(65536)
            except socket.timeout:
                continue
            self.rows.append(json.loads(data))

    def close(self) -> list:
        time.sleep(0.2)
        self.done.set()
        self.thread.join(timeout=5)
        self.socket.close()
        return self.rows


class _MavlinkPeer:
    """A loopback UDP peer that decodes MAVLink with pymavlink (until told to stop)."""

    def __init__(self) -> None:
        from pymavlink.dialects.v20 import common

        self.common = common
        self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.socket.bind(("127.0.0.1", 0))
        self.socket.settimeout(0.05)
        self.port = self.socket.getsockname()[1]
        self.parser = common.MAVLink(None)
        self.parser.robust_parsing = True
        self.messages: list = []
        self.sender: tuple[str, int] | None = None
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self) -> None:
        deadline = time.monotonic() + DEADLINE_S
        while not self.done.is_set() and time.monotonic() < deadline:
            try:
                data, self.sender = self.socket.recvfrom(65536)
            except socket.timeout:
                continue
            for message in self.parser.parse_buffer(data) or []:
                self.messages.append(message)

    def send(self, message, address: tuple[str, int]) -> None:
        mav = self.common.MAVLink(None, srcSystem=1, srcComponent=1)
        self.socket.sendto(message.pack(mav), address)

    def close(self) -> list:
        # Give the last datagrams a moment, then stop (bounded).
        time.sleep(0.2)
        self.done.set()
        self.thread.join(timeout=5)
        self.socket.close()
        return self.messages


def _events_text(flight: Path) -> bytes:
    log = read_log(flight)
    return b"\n".join(encode_json(name, row) for name, row in log_events(log.streams)) + b"\n"


def _expected(est: np.ndarray, columns: list[str]) -> dict[float, np.ndarray]:
    return {round(row[0] * 1e6): row for row in est}


def _rotation_wb(qw: float, qx: float, qy: float, qz: float) -> np.ndarray:
    return np.array(
        [
            [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)],
            [2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx)],
            [2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)],
        ]
    )


NED_FROM_ENU = np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, -1]])
FRD_FROM_FLU = np.diag([1.0, -1, -1])


def test_mavlink_for_ardupilot_decodes_and_matches_the_estimate(
    flight: Path, tmp_path: Path
) -> None:
    peer = _MavlinkPeer()
    csv = tmp_path / "live.csv"
    process = _start(
        flight,
        "--stdin",
        "--rate",
        "10",
        "--csv",
        csv,
        "--mavlink",
        f"udpout:127.0.0.1:{peer.port}",
        "--autopilot",
        "ardupilot",
        "--max-runtime",
        str(DEADLINE_S),
        stdin=True,
    )
    process.stdin.write(_events_text(flight))
    process.stdin.close()
    _finish(process)
    messages = peer.close()
    est, columns = read_estimate(csv)
    col = {name: k for k, name in enumerate(columns)}
    rows = _expected(est, columns)
    landing = [m for m in messages if m.get_type() == "LANDING_TARGET"]
    odometry = [m for m in messages if m.get_type() == "ODOMETRY"]
    assert len(odometry) == len(est)
    assert 0.5 * len(est) < len(landing) <= len(est)  # withheld only while uncertain
    c = peer.common
    for message in landing:
        row = rows[message.time_usec]
        p_tb_w = row[[col["px"], col["py"], col["pz"]]]
        r_wb = _rotation_wb(*row[[col["qw"], col["qx"], col["qy"], col["qz"]]])
        target_frd = FRD_FROM_FLU @ r_wb.T @ (-p_tb_w)
        assert message.frame == c.MAV_FRAME_BODY_FRD
        assert message.position_valid == 1
        assert message.type == c.LANDING_TARGET_TYPE_RADIO_BEACON
        assert list(message.q) == [0.0, 0.0, 0.0, 0.0]  # no target orientation claimed
        np.testing.assert_allclose([message.x, message.y, message.z], target_frd, atol=1e-5)
        assert message.distance == pytest.approx(np.linalg.norm(p_tb_w), abs=1e-5)
        assert message.angle_x == pytest.approx(np.arctan2(target_frd[1], target_frd[2]), abs=1e-5)
        assert message.angle_y == pytest.approx(np.arctan2(-target_frd[0], target_frd[2]), abs=1e-5)
        cov_xy = np.array(
            [[row[col["var_px"]], row[col["cov_pxpy"]]], [row[col["cov_pxpy"]], row[col["var_py"]]]]
        )
        sigma = np.sqrt(np.linalg.eigvalsh(cov_xy).max())
        assert sigma <= 0.5
        assert message.size_x == pytest.approx(
            2 * np.arctan(sigma / np.linalg.norm(p_tb_w)), rel=1e-4
        )
    for message in odometry:
        row = rows[message.time_usec]
        p_tb_w = row[[col["px"], col["py"], col["pz"]]]
        v_tb_w = row[[col["vx"], col["vy"], col["vz"]]]
        r_wb = _rotation_wb(*row[[col["qw"], col["qx"], col["qy"], col["qz"]]])
        assert message.frame_id == c.MAV_FRAME_LOCAL_NED
        assert message.child_frame_id == c.MAV_FRAME_BODY_FRD
        np.testing.assert_allclose(
            [message.x, message.y, message.z], NED_FROM_ENU @ p_tb_w, atol=1e-5
        )
        np.testing.assert_allclose(
            [message.vx, message.vy, message.vz], FRD_FROM_FLU @ r_wb.T @ v_tb_w, atol=1e-5
        )
        r_ned_frd = _rotation_wb(*message.q)
        np.testing.assert_allclose(r_ned_frd, NED_FROM_ENU @ r_wb @ FRD_FROM_FLU, atol=1e-5)
        # Position covariance, upper triangle of the 6x6 pose covariance: NED x is ENU y.
        cov_w = np.array(
            [
                [row[col["var_px"]], row[col["cov_pxpy"]], row[col["cov_pxpz"]]],
                [row[col["cov_pxpy"]], row[col["var_py"]], row[col["cov_pypz"]]],
                [row[col["cov_pxpz"]], row[col["cov_pypz"]], row[col["var_pz"]]],
            ]
        )
        cov_ned = NED_FROM_ENU @ cov_w @ NED_FROM_ENU.T
        pose = message.pose_covariance
        upper = [pose[0], pose[1], pose[2], pose[6], pose[7], pose[11]]
        expected = [cov_ned[0, 0], cov_ned[0, 1], cov_ned[0, 2], cov_ned[1, 1], cov_ned[1, 2]]
        np.testing.assert_allclose(upper[:5], expected, rtol=1e-4, atol=1e-12)
        assert upper[5] == pytest.approx(cov_ned[2, 2], rel=1e-4)
        # Velocity variances: body-frame, so their sum is the trace in w.
        velocity = message.velocity_covariance
        trace_w = row[col["var_vx"]] + row[col["var_vy"]] + row[col["var_vz"]]
        assert velocity[0] + velocity[6] + velocity[11] == pytest.approx(trace_w, rel=1e-3)
        assert 1 <= message.quality <= 100


def test_mavlink_for_px4_puts_the_target_in_the_local_frame(flight: Path, tmp_path: Path) -> None:
    peer = _MavlinkPeer()
    port = _free_port()
    csv = tmp_path / "live.csv"
    process = _start(
        flight,
        "--stdin",
        "--rate",
        "10",
        "--csv",
        csv,
        "--mavlink",
        f"udpin:127.0.0.1:{port}",
        "--autopilot",
        "px4",
        "--messages",
        "landing_target",
        "--max-runtime",
        str(DEADLINE_S),
        stdin=True,
    )
    # The autopilot's local position, before any estimate (bounded repeats).
    local = peer.common.MAVLink_local_position_ned_message(1000, 10.0, -4.0, -2.5, 0.0, 0.0, 0.0)
    for _ in range(10):
        peer.send(local, ("127.0.0.1", port))
        time.sleep(0.03)
    process.stdin.write(_events_text(flight))
    process.stdin.close()
    _finish(process)
    messages = peer.close()
    est, columns = read_estimate(csv)
    col = {name: k for k, name in enumerate(columns)}
    rows = _expected(est, columns)
    landing = [m for m in messages if m.get_type() == "LANDING_TARGET"]
    assert 0.5 * len(est) < len(landing) <= len(est)
    assert not [m for m in messages if m.get_type() == "ODOMETRY"]
    for message in landing:
        row = rows[message.time_usec]
        p_tb_w = row[[col["px"], col["py"], col["pz"]]]
        assert message.frame == peer.common.MAV_FRAME_LOCAL_NED
        assert message.position_valid == 1
        target_local = np.array([10.0, -4.0, -2.5]) - NED_FROM_ENU @ p_tb_w
        np.testing.assert_allclose([message.x, message.y, message.z], target_local, atol=1e-4)


def test_bad_arguments_and_config_are_one_line(flight: Path, tmp_path: Path, run_relnav) -> None:
    for args in (
        (flight, "--listen", "127.0.0.1:0"),  # no output
        (flight, "--stdin", "--csv", tmp_path / "x.csv", "--autopilot", "inav"),
        (flight, "--stdin", "--csv", tmp_path / "x.csv", "--rate", "-1"),
        (flight, "--bogus"),
        (tmp_path / "missing.yaml", "--stdin", "--csv", tmp_path / "x.csv"),
    ):
        result = run_relnav("live", *args)
        assert result.returncode == 2, (args, result.stderr)
        assert result.stderr.count("\n") == 1, result.stderr
        assert "Traceback" not in result.stderr


def test_write_config_gives_the_binary_its_json(flight: Path, tmp_path: Path, run_relnav) -> None:
    out = tmp_path / "engine.json"
    result = run_relnav("live", flight, "--write-config", out)
    assert result.returncode == 0, result.stderr
    config = json.loads(out.read_text())
    assert config["requesters_b"] and config["responders_t"]
