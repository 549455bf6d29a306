"""Log and estimate files: what is written is read back, and every way a
file can break the log format is reported at its file and line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from relnav.errors import RelnavError
from relnav.logio import (
    ESTIMATE_COVARIANCE_COLUMNS,
    ESTIMATE_PROTECTION_COLUMNS,
    ESTIMATE_VARIANCE_COLUMNS,
    STREAM_COLUMNS,
    STREAM_ORDER,
    TRUTH_COLUMNS,
    read_estimate,
    read_log,
    read_truth,
    write_estimate,
    write_log,
)

RIG = {
    "requesters_b": [[0.2, 0.3, 0.0], [0.2, -0.3, 0.0]],
    "responders_t": [[0.4, 3.5, 1.7], [-0.6, 3.5, 1.8]],
    "noise": {"uwb_range": 0.05},
}
T_UNIX = 1.5e9  # logs may use Unix time; a microsecond must survive


def _streams(n: int = 50, t0: float = T_UNIX) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(7)
    t = t0 + 0.01 * np.arange(n)
    unit_q = rng.normal(size=(n, 4))
    unit_q /= np.linalg.norm(unit_q, axis=1, keepdims=True)
    uwb_t = np.repeat(t[: n // 2], 2)  # two pairs in the same instant: allowed
    return {
        "uwb": np.column_stack(
            [uwb_t, np.tile([0, 1], n // 2), np.tile([1, 0], n // 2), rng.uniform(0, 9, n)]
        ),
        "imu": np.column_stack([t, rng.normal(size=(n, 6))]),
        "flow": np.column_stack([t, rng.normal(size=(n, 2)), rng.uniform(0, 100, n)]),
        "rangefinder": np.column_stack([t, rng.uniform(0.1, 3, n)]),
        "baro": np.column_stack([t, rng.normal(100, 1, n)]),
        "mag": np.column_stack([t, rng.normal(size=(n, 3))]),
        "attitude": np.column_stack([t, unit_q]),
        "target": np.column_stack([t, unit_q[::-1]]),
    }


def _truth(n: int = 50, t0: float = T_UNIX) -> np.ndarray:
    rng = np.random.default_rng(8)
    t = t0 + 0.02 * np.arange(n)
    return np.column_stack([t, rng.normal(size=(n, 6)), np.tile([1.0, 0, 0, 0], (n, 1))])


def _assert_table_equal(read: np.ndarray, written: np.ndarray) -> None:
    assert read.shape == written.shape
    # time written with %.6f, everything else with %.9g
    np.testing.assert_allclose(read[:, 0], written[:, 0], rtol=0, atol=6e-7)
    np.testing.assert_allclose(read[:, 1:], written[:, 1:], rtol=1e-8, atol=1e-12)


def test_round_trip_keeps_every_stream_truth_and_rig(tmp_path: Path) -> None:
    streams, truth = _streams(), _truth()
    uwb = streams["uwb"]
    # time differences: requester, responder_a, responder_b, diff
    streams["tdoa"] = np.column_stack([uwb[:, 0], uwb[:, 2], uwb[:, 1], uwb[:, 2], uwb[:, 3] - 4])
    write_log(tmp_path / "log", RIG, streams, truth)
    log = read_log(tmp_path / "log")

    assert set(log.streams) == set(STREAM_COLUMNS)
    for name, values in streams.items():
        _assert_table_equal(log.streams[name], values)
        assert log.streams[name].dtype == np.float64
        assert log.streams[name].flags.c_contiguous
    _assert_table_equal(log.truth, truth)
    assert log.rig["requesters_b"] == RIG["requesters_b"]
    assert log.rig["noise"] == {"uwb_range": 0.05}
    # antenna indices are written as integers
    second_line = (tmp_path / "log" / "uwb.csv").read_text().splitlines()[1]
    assert second_line.split(",")[1:3] == ["0", "1"]


def test_round_trip_of_numpy_rig_and_only_uwb(tmp_path: Path) -> None:
    rig = {key: np.asarray(value) for key, value in RIG.items() if key != "noise"}
    uwb = _streams()["uwb"]
    write_log(tmp_path, rig, {"uwb": uwb})
    log = read_log(tmp_path)
    assert list(log.streams) == ["uwb"] and log.truth is None
    _assert_table_equal(log.streams["uwb"], uwb)


def test_extra_columns_and_blank_lines_are_ignored(tmp_path: Path) -> None:
    write_log(tmp_path, RIG, {"uwb": _streams()["uwb"][:2]})
    (tmp_path / "baro.csv").write_text("t,altitude,temperature\n1.0,100.5,20\n\n2.0,100.7,21\n")
    log = read_log(tmp_path)
    np.testing.assert_array_equal(log.streams["baro"], [[1.0, 100.5], [2.0, 100.7]])


def test_write_log_replaces_a_previous_log_whole(tmp_path: Path) -> None:
    streams = _streams()
    write_log(tmp_path / "log", RIG, streams)
    del streams["imu"]
    write_log(tmp_path / "log", RIG, streams)
    assert not (tmp_path / "log" / "imu.csv").exists()
    (tmp_path / "log" / "notes.txt").write_text("mine")
    with pytest.raises(RelnavError, match=r"already holds notes\.txt"):
        write_log(tmp_path / "log", RIG, streams)
    assert (tmp_path / "log" / "notes.txt").read_text() == "mine"


def test_write_log_rejects_bad_arrays(tmp_path: Path) -> None:
    streams = _streams()
    with pytest.raises(ValueError, match="unknown streams"):
        write_log(tmp_path, RIG, {**streams, "lidar": streams["baro"]})
    with pytest.raises(ValueError, match=r"imu: expected an \(n, 7\) array"):
        write_log(tmp_path, RIG, {**streams, "imu": streams["imu"][:, :6]})
    with pytest.raises(ValueError, match="needs a 'uwb' or a 'tdoa' stream"):
        write_log(tmp_path, RIG, {"imu": streams["imu"]})
    baro = streams["baro"].copy()
    baro[3, 1] = np.nan
    with pytest.raises(RelnavError, match=r"baro\.csv:5: column 'altitude': nan is not finite"):
        write_log(tmp_path, RIG, {**streams, "baro": baro})
    uwb = streams["uwb"].copy()
    uwb[2, 1] = 5
    with pytest.raises(RelnavError, match=r"uwb\.csv:4: unknown requester 5"):
        write_log(tmp_path, RIG, {**streams, "uwb": uwb})
    assert not (tmp_path / "uwb.csv").exists()  # nothing written on failure


# ---------------------------------------------------------------------------
# Malformed logs: (file, its text or None to delete it, line, message part)
# ---------------------------------------------------------------------------

UWB_HEADER = "t,requester,responder,range\n"
MALFORMED = {
    "missing uwb.csv": ("uwb.csv", None, None, "file not found"),
    "missing rig.yaml": ("rig.yaml", None, None, "file not found"),
    "missing column": (
        "imu.csv",
        "t,gyro_x,gyro_y,gyro_z,acc_x,acc_y\n1,0,0,0,0,0\n",
        1,
        "missing column 'acc_z'",
    ),
    "wrong column order": (
        "uwb.csv",
        "t,responder,requester,range\n1,0,0,2.5\n",
        1,
        "column 'requester' is column 3, expected column 2",
    ),
    "text in a number": (
        "uwb.csv",
        UWB_HEADER + "1,0,0,2.5\n2,0,1,2.5\n3,1,abc,2.5\n",
        4,
        "column 'responder': not a number: 'abc'",
    ),
    "NaN": ("baro.csv", "t,altitude\n1,100\n2,nan\n", 3, "column 'altitude': 'nan' is not finite"),
    "Inf": ("flow.csv", "t,flow_x,flow_y,quality\n1,0.1,inf,50\n", 2, "'inf' is not finite"),
    "missing value": (
        "mag.csv",
        "t,mag_x,mag_y,mag_z\n1,0.1,,0.3\n",
        2,
        "column 'mag_y': missing value",
    ),
    "short row": (
        "mag.csv",
        "t,mag_x,mag_y,mag_z\n1,0.1,0.2,0.3\n2,0.1\n",
        3,
        "column 'mag_y': missing value",
    ),
    "empty file": ("rangefinder.csv", "", 1, "empty file"),
    "no data rows": ("rangefinder.csv", "t,range\n", 2, "no data rows"),
    "time repeated": (
        "imu.csv",
        "t,gyro_x,gyro_y,gyro_z,acc_x,acc_y,acc_z\n1,0,0,0,0,0,0\n2,0,0,0,0,0,0\n2,0,0,0,0,0,0\n",
        4,
        "is not after the previous row's t = 2.0 s",
    ),
    "time backwards": (
        "attitude.csv",
        "t,qw,qx,qy,qz\n1,1,0,0,0\n3,1,0,0,0\n2,1,0,0,0\n",
        4,
        "t = 2.0 s is not after",
    ),
    "uwb time backwards": (
        "uwb.csv",
        UWB_HEADER + "1,0,0,2.5\n1,1,1,2.5\n0.5,0,0,2.5\n",
        4,
        "t = 0.5 s is before the previous row's t = 1.0 s",
    ),
    "truth time repeated": (
        "truth.csv",
        "t,px,py,pz,vx,vy,vz,qw,qx,qy,qz\n1,0,0,0,0,0,0,1,0,0,0\n1,0,0,0,0,0,0,1,0,0,0\n",
        3,
        "time must strictly increase",
    ),
    "unknown requester": (
        "uwb.csv",
        UWB_HEADER + "1,0,0,2.5\n2,2,0,2.5\n",
        3,
        "unknown requester 2: rig.yaml has 2 requesters_b (indices 0..1)",
    ),
    "unknown responder": (
        "uwb.csv",
        UWB_HEADER + "1,0,0,2.5\n2,1,1,2.5\n3,1,7,2.5\n",
        4,
        "unknown responder 7: rig.yaml has 2 responders_t",
    ),
    "negative antenna index": ("uwb.csv", UWB_HEADER + "1,-1,0,2.5\n", 2, "unknown requester -1"),
    "fractional antenna index": (
        "uwb.csv",
        UWB_HEADER + "1,0,0,2.5\n2,0.5,0,2.5\n",
        3,
        "requester 0.5 is not an antenna index (an integer)",
    ),
    "negative range": (
        "uwb.csv",
        UWB_HEADER + "1,0,0,2.5\n2,0,1,-0.1\n",
        3,
        "negative range -0.1 m",
    ),
    "zero quaternion": ("target.csv", "t,qw,qx,qy,qz\n1,1,0,0,0\n2,0,0,0,0\n", 3, "quaternion"),
    "blank lines count in line numbers": (
        "uwb.csv",
        UWB_HEADER + "1,0,0,2.5\n\n   \n2,0,0,-3\n",
        5,
        "negative range",
    ),
}


@pytest.mark.parametrize("case", list(MALFORMED), ids=list(MALFORMED))
def test_malformed_log_is_reported_at_file_and_line(tmp_path: Path, case: str) -> None:
    file_name, text, line, problem = MALFORMED[case]
    write_log(tmp_path, RIG, _streams(), _truth())
    path = tmp_path / file_name
    if text is None:
        path.unlink()
    else:
        path.write_text(text)

    with pytest.raises(RelnavError) as caught:
        read_log(tmp_path)

    message = str(caught.value)
    where = f"{path}:{line}: " if line is not None else f"{path}: "
    assert message.startswith(where), message
    assert problem in message, message
    assert "\n" not in message
    assert caught.value.path == str(path) and caught.value.line == line


def test_uwb_may_repeat_a_time(tmp_path: Path) -> None:
    write_log(tmp_path, RIG, {"uwb": _streams()["uwb"][:1]})
    (tmp_path / "uwb.csv").write_text(UWB_HEADER + "1,0,0,2.5\n1,1,1,2.5\n1,0,1,2.6\n")
    assert read_log(tmp_path).streams["uwb"].shape == (3, 4)


def test_not_a_log_folder(tmp_path: Path) -> None:
    with pytest.raises(RelnavError, match="log folder not found"):
        read_log(tmp_path / "nothing")
    (tmp_path / "file").write_text("x")
    with pytest.raises(RelnavError, match="not a folder"):
        read_log(tmp_path / "file")


def test_bad_rig_is_reported_in_the_rig_file(tmp_path: Path) -> None:
    write_log(tmp_path, RIG, {"uwb": _streams()["uwb"]})
    (tmp_path / "rig.yaml").write_text("requesters_b: [[0, 0, 0]]\nresponders_t: [[0, 0]]\n")
    with pytest.raises(RelnavError) as caught:
        read_log(tmp_path)
    assert str(caught.value).startswith(f"{tmp_path / 'rig.yaml'}:2: responders_t[0]:")


# ---------------------------------------------------------------------------
# Estimate files and truth
# ---------------------------------------------------------------------------

ESTIMATE_COLUMNS = [
    *TRUTH_COLUMNS,
    *ESTIMATE_VARIANCE_COLUMNS,
    *ESTIMATE_COVARIANCE_COLUMNS,
    *ESTIMATE_PROTECTION_COLUMNS,
]


def _estimate(n: int = 30) -> np.ndarray:
    rng = np.random.default_rng(3)
    t = T_UNIX + 0.01 * np.arange(n)
    return np.column_stack(
        [
            t,
            rng.normal(size=(n, 6)),
            np.tile([0.0, 0.0, 0.6, 0.8], (n, 1)),
            rng.uniform(1e-4, 1e-2, size=(n, 6)),
            rng.uniform(-1e-5, 1e-5, size=(n, 3)),
            rng.uniform(0.01, 0.5, size=(n, 2)),
        ]
    )


def test_estimate_round_trip(tmp_path: Path) -> None:
    est = _estimate()
    path = write_estimate(tmp_path / "sub" / "est.csv", est, ESTIMATE_COLUMNS)
    read, columns = read_estimate(path)
    assert columns == ESTIMATE_COLUMNS
    _assert_table_equal(read, est)


def test_estimate_without_covariance_columns_is_accepted(tmp_path: Path) -> None:
    path = tmp_path / "est.csv"
    path.write_text(",".join(TRUTH_COLUMNS) + "\n1,0,0,0,0,0,0,1,0,0,0\n2,1,0,0,0,0,0,1,0,0,0\n")
    read, columns = read_estimate(path)
    assert columns == list(TRUTH_COLUMNS) and read.shape == (2, 11)


def test_estimate_with_a_wrong_header_or_non_finite_value(tmp_path: Path) -> None:
    path = tmp_path / "est.csv"
    path.write_text("t,px,py,pz,vy,vx,vz,qw,qx,qy,qz\n1,0,0,0,0,0,0,1,0,0,0\n")
    with pytest.raises(
        RelnavError, match=r"est\.csv:1: column 'vx' is column 6, expected column 5"
    ):
        read_estimate(path)
    est = _estimate()
    est[4, 12] = np.inf
    with pytest.raises(
        RelnavError, match=r"var_py = inf \(the engine produced a non-finite value\)"
    ):
        write_estimate(path, est, ESTIMATE_COLUMNS)
    with pytest.raises(ValueError, match="must start with"):
        write_estimate(path, est[:, 1:], ESTIMATE_COLUMNS[1:])


@pytest.mark.parametrize(
    ("row", "column", "value", "message"),
    [
        (4, "hpl", -0.047, r"est\.csv:6: column 'hpl': -0\.047 m is negative"),
        (2, "vpl", -1e-9, r"est\.csv:4: column 'vpl': -1e-09 m is negative"),
        (7, "vpl", np.nan, r"est\.csv:9: column 'vpl': 'nan' is not finite"),
        (3, "hpl", np.inf, r"est\.csv:5: column 'hpl': 'inf' is not finite"),
        (5, "hpl", 1e300, r"est\.csv:7: column 'hpl': 1e\+300 is beyond the physical bound"),
    ],
)
def test_estimate_protection_levels_must_be_distances(
    tmp_path: Path, capsys, row: int, column: str, value: float, message: str
) -> None:
    from relnav import cli

    est = _estimate()
    est[row, ESTIMATE_COLUMNS.index(column)] = 0.25
    path = write_estimate(tmp_path / "est.csv", est, ESTIMATE_COLUMNS)
    lines = path.read_text().splitlines()
    fields = lines[row + 1].split(",")
    fields[ESTIMATE_COLUMNS.index(column)] = repr(value) if np.isfinite(value) else str(value)
    lines[row + 1] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(RelnavError, match=message):
        read_estimate(path)
    # relnav eval reports it as its one line, before reading the truth
    assert cli.main(["eval", str(path), "--truth", str(tmp_path / "no-log")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(f"relnav: {path}:{row + 2}: column '{column}'")


def test_read_truth_from_a_log_or_a_file(tmp_path: Path) -> None:
    truth = _truth()
    write_log(tmp_path, RIG, {"uwb": _streams()["uwb"]}, truth)
    _assert_table_equal(read_truth(tmp_path), truth)
    _assert_table_equal(read_truth(tmp_path / "truth.csv"), truth)
    (tmp_path / "truth.csv").unlink()
    with pytest.raises(RelnavError, match=r"truth\.csv: file not found"):
        read_truth(tmp_path)


def test_columns_match_the_native_engine() -> None:
    core = pytest.importorskip("relnav._core")
    # The columns are the engine's; the front end only orders the streams,
    # and lists every one of them once.
    assert sorted(STREAM_ORDER) == sorted(core.STREAMS)
    assert list(core.ESTIMATE_COLUMNS) == ESTIMATE_COLUMNS
