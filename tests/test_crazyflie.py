"""The Crazyflie uSD-card event-log importer and the UTIL flights.

A synthetic event log (built with the importer's own encoder) checks the
units, frames and every malformed case; the real-log tests read
``RELNAV_DATA`` (default ``../shared/data`` relative to the repository root)
and skip, saying why, when the UTIL logs are missing.
"""

from __future__ import annotations

import importlib.util
import os
import re
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
import yaml

from relnav.importers import crazyflie
from relnav.logio import read_log

REPO = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("RELNAV_DATA", REPO.parent / "shared" / "data")) / "util"
HAVE_DATA = (DATA / "MANIFEST.yaml").is_file()
needs_data = pytest.mark.skipif(
    not HAVE_DATA,
    reason=f"UTIL logs not found at {DATA} (set RELNAV_DATA to the folder holding util/)",
)
MANIFEST = yaml.safe_load((DATA / "MANIFEST.yaml").read_text()) if HAVE_DATA else {"logs": {}}
LOG_NAMES = list(MANIFEST["logs"])
FLYING = [name for name, e in MANIFEST["logs"].items() if e.get("util_eskf_rmse_3d")]

ANCHORS = [
    [-3.0, -4.0, 0.2],
    [-3.2, 3.8, 2.9],
    [3.7, 3.7, 0.2],
    [4.1, -4.3, 3.2],
]

DEFINITIONS = [
    (1, "estAcceleration", [("acc.x", "f"), ("acc.y", "f"), ("acc.z", "f")]),
    (5, "estGyroscope", [("gyro.x", "f"), ("gyro.y", "f"), ("gyro.z", "f")]),
    (9, "estTDOA", [("idA", "B"), ("idB", "B"), ("distanceDiff", "f")]),
    (10, "estTOF", [("range.zrange", "H")]),
    (2, "estBarometer", [("baro.asl", "f")]),
    (
        6,
        "estPose",
        [
            ("locSrv.x", "f"),
            ("locSrv.y", "f"),
            ("locSrv.z", "f"),
            ("locSrv.qx", "f"),
            ("locSrv.qy", "f"),
            ("locSrv.qz", "f"),
            ("locSrv.qw", "f"),
        ],
    ),
]


def _table(rows: list[list[float]], fields: list[tuple[str, str]]) -> np.ndarray:
    dtype = np.dtype([(crazyflie.TIME_FIELD, "f8")] + [(f, "f8") for f, _ in fields])
    out = np.zeros(len(rows), dtype)
    for k, name in enumerate(dtype.names):
        out[name] = [r[k] for r in rows]
    return out


def _synthetic_log() -> bytes:
    """Two seconds at rest, level, at (1, 2, 0.5), yawed 90° (q = (0, 0, s, s)
    in x, y, z, w order), 100 Hz IMU, a TDoA pair, ToF and a barometer that
    repeats its readings."""
    n = 200
    t = 1.0 + np.arange(n) * 0.01
    s = np.sqrt(0.5)
    rows = {
        "estAcceleration": [[ti, 0.0, 0.0, 1.0] for ti in t],
        "estGyroscope": [[ti + 1e-5, 0.0, 0.0, 57.29577951308232] for ti in t],
        "estTDOA": [[ti + 2e-5, 0, 1, 0.25] for ti in t[::2]],
        "estTOF": [[ti + 3e-5, 500] for ti in t[::4]],
        "estBarometer": [[ti + 4e-5, 100.0 + 0.1 * (k // 10)] for k, ti in enumerate(t)],
        "estPose": [[ti + 5e-5, 1.0, 2.0, 0.5, 0.0, 0.0, s, s] for ti in t[::3]],
    }
    events = {name: _table(rows[name], fields) for _, name, fields in DEFINITIONS}
    # Records in time order, as the firmware writes them.
    head = 5 + sum(
        2 + len(name) + 1 + 2 + sum(len(f) + 4 for f, _ in fields)
        for _, name, fields in DEFINITIONS
    )
    sizes = {
        name: 10 + struct.calcsize("<" + "".join(c for _, c in fields))
        for _, name, fields in DEFINITIONS
    }
    order = sorted(
        (float(events[name][crazyflie.TIME_FIELD][k]), name, k)
        for _, name, _ in DEFINITIONS
        for k in range(len(events[name]))
    )
    offsets = {name: np.zeros(len(events[name]), np.int64) for _, name, _ in DEFINITIONS}
    position = head
    for _, name, k in order:
        offsets[name][k] = position
        position += sizes[name]
    log = crazyflie.CrazyflieLog(Path("synthetic"), events, DEFINITIONS, offsets)
    return crazyflie.encode(log)


def _write(tmp_path: Path, data: bytes, name: str = "log00") -> Path:
    path = tmp_path / name
    path.write_bytes(data)
    return path


def _anchors_file(tmp_path: Path) -> Path:
    path = tmp_path / "anchors.yaml"
    path.write_text(yaml.safe_dump({"anchors_w": ANCHORS, "tag_b": [0.0, 0.0, 0.1]}))
    return path


def test_synthetic_log_imports_with_units_and_frames(tmp_path: Path, run_relnav) -> None:
    source = _write(tmp_path, _synthetic_log())
    out = tmp_path / "log"
    result = run_relnav(
        "import", "crazyflie", source, "--out", out, "--anchors", _anchors_file(tmp_path)
    )
    assert result.returncode == 0, result.stderr
    log = read_log(out)
    imu = log.streams["imu"]
    np.testing.assert_allclose(imu[:, 6], 9.81, rtol=1e-6)  # g -> m/s^2
    np.testing.assert_allclose(imu[:, 3], 1.0, rtol=1e-6)  # 57.3 deg/s -> 1 rad/s
    np.testing.assert_allclose(log.streams["rangefinder"][:, 1], 0.5)  # mm -> m
    baro = log.streams["baro"]
    assert len(baro) == 20  # a reading repeated at the IMU rate is one sample
    np.testing.assert_allclose(np.diff(baro[:, 1]), 0.1, rtol=1e-3)  # float32 in the log
    tdoa = log.streams["tdoa"]
    np.testing.assert_allclose(tdoa[0, 1:], [0, 0, 1, 0.25])
    # Pose x, y, z, w -> w-first; identical poses are one motion-capture sample.
    assert log.truth is not None and len(log.truth) == 1
    np.testing.assert_allclose(log.truth[0, 7:11], [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-7)
    assert log.rig["responders_t"] == ANCHORS
    assert log.rig["requesters_b"] == [[0.0, 0.0, 0.1]]


def _tampered(case: str) -> bytes:
    data = bytearray(_synthetic_log())
    if case == "magic":
        data[0] = 0xBD
    elif case == "version":
        data[1:3] = struct.pack("<H", 3)
    elif case == "crc":
        data[-5] ^= 0xFF
    elif case == "truncated":
        # Cut into the last record, with a CRC that matches what is left.
        content = bytes(data[:-4])[:-3]
        return content + struct.pack("<I", zlib.crc32(content))
    elif case == "unknown_event":
        content = bytes(data[:-4]) + struct.pack("<HQ", 77, 5)
        return content + struct.pack("<I", zlib.crc32(content))
    return bytes(data)


@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("magic", "not the event log's magic 0xBC"),
        ("version", "event log version 3"),
        ("crc", "does not match the stored"),
        ("truncated", "truncated record at byte"),
        ("unknown_event", "unknown event id 77"),
    ],
)
def test_a_malformed_log_is_one_line_and_exit_2(
    tmp_path: Path, run_relnav, case: str, message: str
) -> None:
    source = _write(tmp_path, _tampered(case))
    out = tmp_path / "log"
    result = run_relnav(
        "import", "crazyflie", source, "--out", out, "--anchors", _anchors_file(tmp_path)
    )
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and str(source) in lines[0], result.stderr
    assert not out.exists()


def test_import_needs_exactly_one_rig_source(tmp_path: Path, run_relnav) -> None:
    source = _write(tmp_path, _synthetic_log())
    result = run_relnav("import", "crazyflie", source, "--out", tmp_path / "log")
    assert result.returncode == 2
    assert "exactly one of --manifest" in result.stderr


def _changed(tmp_path: Path, change) -> bytes:
    """The synthetic log with ``change(events, offsets)`` applied to its
    decoded records, encoded again."""
    log = crazyflie.decode(_write(tmp_path, _synthetic_log(), "original"))
    events = {name: table.copy() for name, table in log.events.items()}
    change(events, log.offsets)
    return crazyflie.encode(crazyflie.CrazyflieLog(log.path, events, log.definitions, log.offsets))


def _one_line_refusal(result, *parts: str) -> None:
    """Exit status 2 and one line on stderr (no warning before it) naming ``parts``."""
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("relnav: "), result.stderr
    for part in parts:
        assert part in lines[0], lines[0]


@pytest.mark.parametrize(
    ("microseconds", "side"),
    [(2**64 - 1, "beyond the physical bound"), (1000 * 10**6, "after"), (0, "before")],
)
def test_a_corrupt_timestamp_is_refused_naming_its_record(
    tmp_path: Path, run_relnav, microseconds: int, side: str
) -> None:
    """One IMU record stamped far from its neighbours (the largest uint64
    µs, 1000 s, 0 s) would cut every later IMU row silently."""
    data = bytearray(_synthetic_log())
    at = int(
        crazyflie.decode(_write(tmp_path, bytes(data), "original")).offsets["estAcceleration"][100]
    )
    data[at + 2 : at + 10] = struct.pack("<Q", microseconds)
    content = bytes(data[:-4])
    source = _write(tmp_path, content + struct.pack("<I", zlib.crc32(content)))
    out = tmp_path / "log"
    result = run_relnav(
        "import", "crazyflie", source, "--out", out, "--anchors", _anchors_file(tmp_path)
    )
    _one_line_refusal(
        result, str(source), f"record at byte {at} (estAcceleration)", side, "(a corrupt timestamp)"
    )
    assert not out.exists()


def test_a_log_ranging_to_an_anchor_the_rig_lacks_is_refused(tmp_path: Path, run_relnav) -> None:
    def to_anchor_3(events, offsets) -> None:
        events["estTDOA"]["idB"][::2] = 3

    source = _write(tmp_path, _changed(tmp_path, to_anchor_3))
    anchors = tmp_path / "two.yaml"
    anchors.write_text(yaml.safe_dump({"anchors_w": ANCHORS[:2]}))
    out = tmp_path / "log"
    result = run_relnav("import", "crazyflie", source, "--out", out, "--anchors", anchors)
    _one_line_refusal(
        result,
        f"{anchors}: anchors_w places 2 anchors (ids 0-1)",
        "ranges to anchor id 3 too (50 of its 100 estTDOA records)",
    )
    manifest = tmp_path / "MANIFEST.yaml"
    manifest.write_text(
        yaml.safe_dump(
            {
                "rig": {"anchor_sets": {"pair": {"anchors_w": ANCHORS[:2]}}},
                "logs": {"log00": {"file": "log00", "anchor_set": "pair"}},
            }
        )
    )
    result = run_relnav("import", "crazyflie", source, "--out", out, "--manifest", manifest)
    _one_line_refusal(
        result, f"{manifest}: rig.anchor_sets.pair.anchors_w places 2 anchors", "anchor id 3"
    )
    assert not out.exists()
    # every anchor placed: imported, every row kept
    result = run_relnav(
        "import", "crazyflie", source, "--out", out, "--anchors", _anchors_file(tmp_path)
    )
    assert result.returncode == 0, result.stderr
    assert len(read_log(out).streams["tdoa"]) == 100


@pytest.mark.parametrize(
    ("event", "field", "value", "stream", "problem"),
    [
        ("estAcceleration", "acc.x", 1e30, "imu", "'acc_x': 9.81e+30"),
        ("estAcceleration", "acc.z", np.nan, "imu", "'acc_z': nan"),
        ("estGyroscope", "gyro.y", 1e30, "imu", "'gyro_y'"),
        ("estTDOA", "distanceDiff", 5e3, "tdoa", "difference 5000 m"),
        ("estBarometer", "baro.asl", 1e30, "baro", "'altitude'"),
        ("estPose", "locSrv.x", 1e30, "truth", "position (1e+30, 2, 0.5) m is beyond"),
    ],
)
def test_a_bad_value_is_refused_naming_the_event_log_and_its_record(
    tmp_path: Path, run_relnav, event: str, field: str, value: float, stream: str, problem: str
) -> None:
    """The log format's row checks refuse the value; the line names the
    SD-card log and the record, not the log folder being written."""
    offset = {}

    def corrupt(events, offsets) -> None:
        # a pose that moves, so that the samples kept (where it changed) are many
        events["estPose"]["locSrv.x"] += 1e-3 * np.arange(len(events["estPose"]))
        events[event][field][10] = value
        offset["at"] = int(offsets[event][10])

    source = _write(tmp_path, _changed(tmp_path, corrupt))
    out = tmp_path / "imported"
    result = run_relnav(
        "import", "crazyflie", source, "--out", out, "--anchors", _anchors_file(tmp_path)
    )
    _one_line_refusal(
        result,
        f"relnav: {source}: record at byte {offset['at']} ({event})",
        problem,
    )
    assert f"{out}/" not in result.stderr
    assert event == "estPose" or f"as {stream}.csv: " in result.stderr
    assert not out.exists()


def test_a_tdoa_record_that_is_not_a_number_is_left_out_with_a_warning(
    tmp_path: Path, run_relnav
) -> None:
    offset = {}

    def nan(events, offsets) -> None:
        events["estTDOA"]["distanceDiff"][[5, 6, 40]] = np.nan
        offset["at"] = int(offsets["estTDOA"][5])

    source = _write(tmp_path, _changed(tmp_path, nan))
    out = tmp_path / "log"
    result = run_relnav(
        "import", "crazyflie", source, "--out", out, "--anchors", _anchors_file(tmp_path)
    )
    assert result.returncode == 0, result.stderr
    warning = (
        f"relnav: warning: {source}: 3 of 100 estTDOA records have a distanceDiff that is not "
        f"a number (first at byte {offset['at']}): left out"
    )
    assert result.stderr.splitlines() == [warning]
    assert len(read_log(out).streams["tdoa"]) == 97


def test_a_zero_pose_quaternion_is_one_line_naming_its_record(tmp_path: Path, run_relnav) -> None:
    offset = {}

    def zero(events, offsets) -> None:
        for name in ("locSrv.qx", "locSrv.qy", "locSrv.qz", "locSrv.qw"):
            events["estPose"][name] = 0.0
        offset["at"] = int(offsets["estPose"][0])

    source = _write(tmp_path, _changed(tmp_path, zero))
    result = run_relnav(
        "import",
        "crazyflie",
        source,
        "--out",
        tmp_path / "log",
        "--anchors",
        _anchors_file(tmp_path),
    )
    _one_line_refusal(
        result, f"record at byte {offset['at']} (estPose): quaternion (qw, qx, qy, qz) is zero"
    )


@needs_data
def test_a_util_log_with_an_anchor_left_out_is_refused(tmp_path: Path, run_relnav) -> None:
    entry = MANIFEST["logs"]["0426-traj1"]
    anchors_w = MANIFEST["rig"]["anchor_sets"][entry["anchor_set"]]["anchors_w"]
    anchors = tmp_path / "seven.yaml"
    anchors.write_text(yaml.safe_dump({"anchors_w": anchors_w[:7]}))
    result = run_relnav(
        "import", "crazyflie", DATA / "0426-traj1", "--out", tmp_path / "log", "--anchors", anchors
    )
    _one_line_refusal(result, str(anchors), "ids 0-6", "anchor id 7 too")
    assert not (tmp_path / "log").exists()


def _imported(name: str, tmp_path: Path):
    """The manifest's log ``name`` imported with its anchors into
    ``tmp_path``: the log read back and its engine configuration (the
    defaults and the Crazyflie platform's settings) as JSON."""
    from relnav import config as _config

    entry = MANIFEST["logs"][name]
    folder, _, _, _ = crazyflie.import_log(
        DATA / entry["file"], tmp_path / "log", manifest=DATA / "MANIFEST.yaml"
    )
    log = read_log(folder)
    assert log.truth is not None
    config = _config.engine_config(folder / "rig.yaml", None, has_imu=True)
    return log, _config.to_json(config)


@needs_data
@pytest.mark.parametrize("name", LOG_NAMES)
def test_every_util_log_decodes_and_encodes_back_byte_for_byte(name: str) -> None:
    source = DATA / MANIFEST["logs"][name]["file"]
    log = crazyflie.decode(source)
    assert crazyflie.encode(log) == source.read_bytes()
    for event in MANIFEST["logs"][name]["events"]:
        assert log.has(event), event


@needs_data
def test_flow_sign_and_scale_against_motion_capture(tmp_path: Path) -> None:
    # De-rotated flow ≈ body velocity over ground / height (docs/log-format.md);
    # a flipped axis, a missing resolution factor (×10) or the gyro term
    # with the wrong sign would each fail.
    folder, _, _, _ = crazyflie.import_log(
        DATA / "0425-traj17", tmp_path / "log", manifest=DATA / "MANIFEST.yaml"
    )
    log = read_log(folder)
    truth, flow = log.truth, log.streams["flow"]
    assert truth is not None
    t = flow[:, 0]
    keep = (t > truth[0, 0]) & (t < truth[-1, 0])
    t, flow = t[keep], flow[keep]

    def at(k: int) -> np.ndarray:
        return np.interp(t, truth[:, 0], truth[:, k])

    qw, qx, qy, qz = (at(k) for k in (7, 8, 9, 10))
    v_w = np.stack([at(4), at(5), at(6)], axis=1)
    # R_wb^T v_w, rows of R_wb as columns
    r = np.array(
        [
            [1 - 2 * (qy**2 + qz**2), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)],
            [2 * (qx * qy + qw * qz), 1 - 2 * (qx**2 + qz**2), 2 * (qy * qz - qw * qx)],
            [2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx**2 + qy**2)],
        ]
    )
    v_b = np.einsum("jin,nj->ni", r, v_w)
    height = at(3)
    air = height > 0.4
    for axis in range(2):
        predicted = v_b[air, axis] / height[air]
        measured = flow[air, 1 + axis]
        scale = predicted @ measured / (predicted @ predicted)
        correlation = np.corrcoef(predicted, measured)[0, 1]
        assert 0.8 < scale < 1.1 and correlation > 0.45, (axis, scale, correlation)


FLOW_DECK = [name for name in FLYING if "estFlow" in MANIFEST["logs"][name]["events"]]


@needs_data
def test_learning_the_flow_decks_scale_makes_the_smoother_better_and_more_honest(
    tmp_path: Path,
) -> None:
    # The deck reads 0.78-0.91 of motion capture's flow (the test above);
    # the platform's settings learn a factor on it. Against the factor held
    # at 1, the smoother is more accurate and its NEES lower on four of the
    # five flow-deck logs (0425-traj2's smoother, 0.049 m held against
    # 0.057 m learned, is the fifth), and the factor lies below 1 with a σ
    # of a few percent (docs/models.md, "Flow scale").
    import json

    from relnav.evaluate import evaluate
    from relnav.reproduce import _core

    core = _core()
    better, more_honest = [], []
    for name in FLOW_DECK:
        entry = MANIFEST["logs"][name]
        log, config_json = _imported(name, tmp_path / name)
        assert log.truth is not None
        learning = json.loads(config_json)
        assert learning["filter"]["estimate_flow_scale"] is True
        held = json.loads(json.dumps(learning))
        held["filter"]["estimate_flow_scale"] = False
        t0 = log.truth[0, 0]
        a, b = entry["airborne_window"]
        scores = {}
        for label, config in (("learning", learning), ("held", held)):
            _, smoothed, counters = core.run_batch_smoothed(json.dumps(config), log.streams)
            scores[label] = evaluate(
                np.asarray(smoothed), list(core.ESTIMATE_COLUMNS), log.truth, [a - t0, b - t0]
            )
            scale = counters["learned"].get("flow_scale")
            if label == "held":
                assert scale is None
            else:
                assert scale is not None and 0.6 < scale["factor"] < 0.95, (name, scale)
                assert scale["sigma"] < 0.05, (name, scale)
        learned, fixed = scores["learning"], scores["held"]
        better.append(learned["rmse_3d"] < fixed["rmse_3d"])
        more_honest.append(learned["nees_mean"] < fixed["nees_mean"])
        # Where it is not more accurate, it is not far off.
        assert learned["rmse_3d"] < 1.25 * fixed["rmse_3d"], (name, learned, fixed)
    assert sum(better) >= len(FLOW_DECK) - 1, dict(zip(FLOW_DECK, better))
    assert sum(more_honest) >= len(FLOW_DECK) - 1, dict(zip(FLOW_DECK, more_honest))


@needs_data
@pytest.mark.parametrize("name", FLYING)
def test_util_flight_filter_and_smoother_bounds(tmp_path: Path, name: str, baselines) -> None:
    # Each figure within 1.3x of its stored baseline (tests/baselines.json), never worse than
    # the dataset's ESKF for the smoother, and the filter's NEES near 3. Not diverged: the error stays
    # under 0.75 m over the airborne window from one second after take-off
    # to one second before the landing. Near the floor the differences are
    # mostly outliers: on 0426-traj5 a start on the ground is 3 m off until
    # the vehicle leaves it, and on 0426-traj1 the smoother carries the
    # touchdown's outliers back to 2.0 m in the last second of the window
    # (docs/models.md, "Started anywhere on the UTIL flights").
    from relnav.evaluate import evaluate
    from relnav.reproduce import _core

    entry = MANIFEST["logs"][name]
    log, config_json = _imported(name, tmp_path)
    assert log.truth is not None
    core = _core()
    filtered, smoothed, _ = core.run_batch_smoothed(config_json, log.streams)
    t0 = log.truth[0, 0]
    a, b = entry["airborne_window"]
    columns = list(core.ESTIMATE_COLUMNS)
    eskf = entry["util_eskf_rmse_3d"]
    for key, rows in (("filter", filtered), ("smoother", smoothed)):
        rows = np.asarray(rows)
        result = evaluate(rows, columns, log.truth, [a - t0, b - t0])
        baselines.check("util", name, f"{key}_rmse_3d", result["rmse_3d"])
        if key == "smoother":
            assert result["rmse_3d"] < eskf, (key, result["rmse_3d"], eskf)
            # Not too confident: NEES 0.4-2.5 with the links' errors and
            # their constant offsets modelled and the lost paths screened;
            # 6.2 on 0425-traj17 with the offsets left out, 9.2-34 with the
            # differences taken as white (docs/models.md).
            assert result["nees_mean"] < 5.0, (key, result["nees_mean"])
        else:
            # The filter's σ holds in flight: NEES 0.6-1.9 (too cautious,
            # never too small: the links' σ was measured with the lost
            # paths the screen now skips, docs/models.md, "The link
            # screen"), 4.6-14.8 when the differences are taken as white
            # noise.
            assert 0.5 < result["nees_mean"] < 5.0, (key, result["nees_mean"])
        in_air = (log.truth[:, 0] >= a + 1.0) & (log.truth[:, 0] <= b - 1.0)
        error = np.stack(
            [
                log.truth[in_air, k] - np.interp(log.truth[in_air, 0], rows[:, 0], rows[:, k])
                for k in (1, 2, 3)
            ],
            axis=1,
        )
        assert np.linalg.norm(error, axis=1).max() < 0.75, key


@needs_data
def test_reproduce_util_scores_integrity_and_every_start(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # One log, cut to begin 0 and 10 s in: each start is scored from 20 s
    # after its first estimate, into results and the report.
    from relnav.reproduce_util import reproduce_util

    name = "0425-traj16"
    entry = MANIFEST["logs"][name]
    data = tmp_path / "data"
    data.mkdir()
    (data / entry["file"]).symlink_to(DATA / entry["file"])
    manifest = {**MANIFEST, "logs": {name: entry}}
    (data / "MANIFEST.yaml").write_text(yaml.safe_dump(manifest))
    out = tmp_path / "out"
    document = reproduce_util(data, out, progress=False, starts=(0.0, 10.0))
    result = document["start_anywhere"][name]
    first, second = result["starts"]
    assert (first["start"], second["start"]) == (0.0, 10.0)
    assert first["n"] > second["n"] >= 0 and result["n"] == first["n"] + second["n"]
    assert 0 <= result["wrong"] <= result["n"] and "pl_exceeded" in result
    # The rows inside the airborne window, counted apart: most of the
    # scored rows, and (the links' errors modelled) none of them
    # confidently wrong on this log.
    assert 0.5 * result["n"] < result["n_airborne"] <= result["n"]
    assert result["wrong_airborne"] == 0
    assert sum(s["n_airborne"] for s in result["starts"]) == result["n_airborne"]
    report = (out / "report.md").read_text()
    assert "## Started anywhere" in report and "--starts 0 10" in report
    assert f"| {result['n_airborne']} | {result['wrong_airborne']} |" in report
    # The integrity table (NEES, error > PL, protection levels) and the
    # filter's Stanford plot, as for the ICRA 2018 logs.
    integrity = document["logs"][name]["filter"]["integrity"]
    assert 0.0 <= integrity["pl_exceeded_share"] <= 1.0 and integrity["hpl_median"] > 0.0
    assert "## Integrity" in report and f"{100.0 * integrity['pl_exceeded_share']:.2f}%" in report
    assert (out / "figures" / f"{name}_stanford.png").stat().st_size > 0
    # The sensor facts the docs quote, from the same output.
    spec = importlib.util.spec_from_file_location(
        "util_sensor_facts", REPO / "scripts" / "util_sensor_facts.py"
    )
    assert spec is not None and spec.loader is not None
    facts = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(facts)
    assert facts.main([str(out), str(data / "MANIFEST.yaml")]) == 0
    printed = capsys.readouterr().out.splitlines()
    tdoa = next(line for line in printed if "tdoa:" in line)
    spread = float(tdoa.split("spread ")[1].split(" m")[0])
    assert 0.1 < spread < 0.4, tdoa
    flow = next(line for line in printed if "flow:" in line)
    scales = flow.split("scale x / y ")[1].split(",")[0].split(" / ")
    assert all(0.7 < float(v) < 1.1 for v in scales), flow
    # The flow's error varies slowly: its 0.1 s means stay correlated after
    # 1 s (0.12-0.37 on the UTIL flow logs; white noise would give ~0).
    lagged = flow.split("autocorrelation at 1 s ")[1].split(" / ")
    assert all(0.05 < float(v) < 0.6 for v in lagged), flow
    # The flow deck's rangefinder reads a few centimetres short of the body
    # origin's height in flight (0.033-0.040 m on the UTIL flights with a
    # ToF; docs/models.md, "Terrain height").
    tof = next(line for line in printed if "tof:" in line)
    missed = float(tof.split("in the air ")[1].split(" ")[0])
    assert 0.02 < missed < 0.06, tof
    # Links lose their direct path now and then: 0.3 m or more long 5-13%
    # of the time on the UTIL flights (13.3% on this one), 0.6 m or more
    # less often (docs/models.md, "The link screen").
    lost = next(line for line in printed if "lost paths:" in line)
    long3 = float(lost.split("long ")[1].split("%")[0])
    long6 = float(lost.split("(0.6 m or more ")[1].split("%")[0])
    assert 5.0 < long3 < 20.0 and 0.5 < long6 < long3, lost
    # A TDoA start's support: most of a burst in the air, a minority on the
    # April platform's floor before the take-off (the 75% a start needs).
    support = next(line for line in printed if "start support:" in line)
    air = float(support.split("in the air median ")[1].split(" ")[0])
    ground = float(support.split("before the take-off median ")[1])
    assert ground < 0.75 < air, support
    # What the filter learned, in results and the report: the deck's scale.
    scale = document["learned"][name]["flow_scale"]
    assert 0.6 < scale["factor"] < 0.95, scale
    assert f"`{name}` ×{scale['factor']:.3f} ± {scale['sigma']:.3f}" in report
    # The estimates' position spans and speeds against motion capture's,
    # x and y, filter and smoother: within a quarter of 1.
    spans = next(line for line in printed if "scale:" in line)
    values = [float(v) for v in re.findall(r"\d+\.\d+", spans)]
    assert len(values) == 8 and all(0.8 < v < 1.25 for v in values), spans


@needs_data
@pytest.mark.parametrize("name", FLYING)
def test_no_row_before_the_take_off_is_confidently_wrong(tmp_path: Path, name: str) -> None:
    # On the April platform most time differences on the floor come by
    # reflection and agree with one another: a start from them explained
    # 62-64% of its burst from 0.5-4 m off (the true position 21-47%), and
    # 0426-traj3 and 0426-traj5 sat there until the take-off, 317-451 rows
    # confidently wrong. A TDoA start needs three quarters of its burst
    # explained: the filter begins in the air, or on a clean floor.
    from relnav.integrity import integrity_rows
    from relnav.reproduce import _core

    entry = MANIFEST["logs"][name]
    log, config_json = _imported(name, tmp_path)
    assert log.truth is not None
    core = _core()
    rows, _ = core.run_batch(config_json, log.streams)
    scored = integrity_rows(np.asarray(rows), list(core.ESTIMATE_COLUMNS), log.truth, -np.inf)
    before = scored["t"] < entry["airborne_window"][0]
    off = np.linalg.norm(scored["error_w"], axis=1) > 0.3
    outside = scored["nees"] > 16.266  # the 99.9% point of chi2 with 3 dof
    assert not (before & off & outside).any(), int((before & off & outside).sum())


@needs_data
def test_no_start_on_a_util_flight_is_confidently_wrong(tmp_path: Path) -> None:
    # Every UTIL log cut to begin 0, 10, 20, 30, 40 and 60 s in, scored to
    # its end, landings included: at most 0.1% of a log's rows more than
    # 0.3 m off and outside their own 99.9% ellipsoid. The landings are the
    # hard part: the floor anchors' differences jump (the split), the
    # accelerometer's offset goes with the motors (its noise measured:
    # without, 18% of 0425-traj2's rows), and the first jumped differences
    # pull (Geman-McClure's loss: with Huber's, 0.12% of 0426-traj1's).
    from relnav.integrity import format_start_anywhere
    from relnav.reproduce_util import reproduce_util

    document = reproduce_util(
        DATA, tmp_path, figures=False, progress=False, starts=(0.0, 10.0, 20.0, 30.0, 40.0, 60.0)
    )
    anywhere = document["start_anywhere"]
    assert set(anywhere) == set(MANIFEST["logs"])
    for name, result in anywhere.items():
        assert result["n"] > 1000, name
        assert result["wrong"] <= 1e-3 * result["n"], format_start_anywhere({name: result})


@needs_data
def test_a_start_that_settles_far_away_keeps_the_range_biases_held(tmp_path: Path) -> None:
    # 0607-log00 never leaves the ground. Cut to begin 20 s in, its start is
    # metres uncertain and settles more than 1 m from where it began: that
    # is convergence, not travel, so the range biases stay held (learned,
    # they split with the position overconfidently: NEES 26-45 in the
    # estimate's first minute, against 0.8-1.1 held).
    import json

    from relnav.integrity import cut_streams, integrity_rows
    from relnav.reproduce import _core

    log, config = _imported("0607-log00", tmp_path)
    core = _core()
    est, info = core.run_batch(config, cut_streams(log.streams, 20.0))
    info = json.loads(info) if isinstance(info, str) else info
    assert info["learned"]["range_bias"] == "held", info["learned"]["range_bias"]
    est = np.asarray(est)
    rows = integrity_rows(est, list(core.ESTIMATE_COLUMNS), log.truth, float(est[0, 0]))
    assert np.median(rows["nees"]) < 5.0, np.median(rows["nees"])


@needs_data
def test_a_grounded_tag_learns_its_ranges_common_offset(tmp_path: Path, baselines) -> None:
    # 0607-log00's ranges over-read by -0.29 m in common (the tag's antenna
    # delay) and by 0.05 m RMS more per anchor; the vehicle never moves, so
    # the anchors' own parts stay held. The common part is learned from the
    # start (initial.range_bias_common_sigma): the filter is 0.076 m off,
    # 0.182 m with the biases all held as independent, and its σ holds.
    from relnav.evaluate import evaluate
    from relnav.reproduce import _core

    log, config_json = _imported("0607-log00", tmp_path)
    assert log.truth is not None
    core = _core()
    filtered, smoothed, counters = core.run_batch_smoothed(config_json, log.streams)
    assert counters["learned"]["range_bias"] == "held"
    biases = [b["bias"] for b in counters["learned"]["range_biases"]]
    assert max(biases) - min(biases) < 1e-9 and -0.35 < biases[0] < -0.22, biases
    columns = list(core.ESTIMATE_COLUMNS)
    for key, rows in (("filter", filtered), ("smoother", smoothed)):
        result = evaluate(np.asarray(rows), columns, log.truth, None)
        baselines.check("util", "0607-log00", f"{key}_rmse_3d", result["rmse_3d"])
        assert result["rmse_3d"] < 0.13, (key, result["rmse_3d"])
        assert 1.0 < result["nees_mean"] < 5.0, (key, result["nees_mean"])
