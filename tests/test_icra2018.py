"""The ICRA 2018 flight logs: importer, calibration, filter and smoother
against the estimator that flew.

The real-log tests read ``RELNAV_DATA`` (default ``../shared/data``
relative to the repository root) and skip, saying why, when the logs are
absent. They pin, per log and over the manifest's window with the paper's
error definition: the onboard baseline equals the manifest's
``onboard_rmse``; our causal 3D RMSE and the smoother's against the
onboard one. The importer's error handling is tested on small synthetic
CSVs.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import numpy as np
import pytest
import yaml

from relnav.errors import RelnavError
from relnav.importers import icra2018

REPO = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("RELNAV_DATA", REPO.parent / "shared" / "data")) / "icra2018"
HAVE_DATA = (DATA / "MANIFEST.yaml").is_file()
needs_data = pytest.mark.skipif(
    not HAVE_DATA,
    reason=f"ICRA 2018 logs not found at {DATA} (set RELNAV_DATA to the folder holding icra2018/)",
)
LOG_NAMES = list(yaml.safe_load((DATA / "MANIFEST.yaml").read_text())["logs"]) if HAVE_DATA else []

# The bounds on the 3D RMSE ratio to the onboard estimator, for
# every log (measured: filter 0.35-0.69, smoother 0.28-0.63; the tightest
# are niv20170812_12's filter, 0.69, and niv20170811_T's and
# niv20170812_12's smoother, 0.63, with responder positions calibrated on
# the other logs).
FILTER_RATIO = 0.8
SMOOTHER_RATIO = 0.7
# The mean position NEES over each log's window (a consistent estimator's
# is 3): with the time-correlated range errors modelled, measured 3.9-6.2
# (filter) and 4.4-11.7 (smoother); taken for white noise they were 9.5-16.3
# and 34-49.
FILTER_NEES = 7.0
SMOOTHER_NEES = 13.0


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    pytest.importorskip("relnav._core", reason="the native engine is not built")
    from relnav.reproduce import reproduce

    out = tmp_path_factory.mktemp("reproduce")
    return reproduce(DATA, out, figures=False, progress=False), out


# --------------------------------------------------------------------------
# Real logs
# --------------------------------------------------------------------------


@needs_data
@pytest.mark.parametrize("name", LOG_NAMES)
def test_onboard_baseline_equals_the_manifest(reproduced, name):
    document, _ = reproduced
    entry = icra2018.load_manifest(DATA / "MANIFEST.yaml").logs[name]
    onboard = document["logs"][name]["onboard"]
    assert np.allclose(onboard["rmse"], entry.onboard_rmse, atol=1e-3), onboard["rmse"]
    assert np.allclose(onboard["sd"], entry.onboard_sd, atol=1e-3), onboard["sd"]


@needs_data
@pytest.mark.parametrize("name", LOG_NAMES)
def test_filter_and_smoother_beat_the_onboard_estimator(reproduced, name, baselines):
    document, _ = reproduced
    evals = document["logs"][name]
    onboard = evals["onboard"]["rmse_3d"]
    for key in ("filter", "smoother"):
        baselines.check("icra2018", name, f"{key}_ratio", evals[key]["rmse_3d"] / onboard)
    assert evals["filter"]["rmse_3d"] <= FILTER_RATIO * onboard, (
        evals["filter"]["rmse_3d"] / onboard
    )
    assert evals["smoother"]["rmse_3d"] <= SMOOTHER_RATIO * onboard, (
        evals["smoother"]["rmse_3d"] / onboard
    )
    assert evals["smoother"]["rmse_3d"] <= evals["filter"]["rmse_3d"] * 1.01


@needs_data
@pytest.mark.parametrize("name", LOG_NAMES)
def test_the_covariance_is_close_to_honest_on_real_flights(reproduced, name, baselines):
    document, _ = reproduced
    evals = document["logs"][name]
    for key in ("filter", "smoother"):
        baselines.check("icra2018", name, f"{key}_nees", evals[key]["nees_mean"])
    assert 1.0 < evals["filter"]["nees_mean"] < FILTER_NEES, evals["filter"]["nees_mean"]
    assert 1.0 < evals["smoother"]["nees_mean"] < SMOOTHER_NEES, evals["smoother"]["nees_mean"]


@needs_data
@pytest.mark.parametrize("name", LOG_NAMES)
def test_a_replica_with_the_other_flights_error_model_predicts_the_rmse(reproduced, name):
    """Simulated ranges along the flight's truth with the range error model
    fitted to the other flights give the flight's own filter RMSE within
    1.5x (measured 0.9-1.3x; white 3 cm noise alone gives 0.6-0.8x)."""
    document, _ = reproduced
    evals = document["logs"][name]["filter"]
    ratio = evals["replica_rmse_3d"] / evals["rmse_3d"]
    assert 1 / 1.5 < ratio < 1.5, ratio


@needs_data
def test_reproduce_reports_the_fitted_error_model(reproduced):
    _, out = reproduced
    noise = yaml.safe_load((out / "error_model.yaml").read_text())["noise"]
    # the correlated part is of the order of the white part on these flights
    assert 0.01 < noise["uwb_range"] < 0.04
    assert 0.01 < noise["uwb_range_correlated"] < 0.05
    assert 1.0 < noise["uwb_range_correlation_time"] < 60.0
    report = (out / "report.md").read_text()
    assert "Range error model" in report
    # Each flight's share of the correlated error common to every pair, and
    # the truth's latency against the ranges, are reported beside it: on
    # these flights most of the correlated error is common (1.6-2.5 cm of
    # 2.4-3.1 cm) and the motion capture is late on every one (60-200 ms).
    for name in LOG_NAMES:
        line = next(row for row in report.splitlines() if row.startswith(f"  {name}: "))
        correlated = float(line.split(" / ")[1].split(" ")[0])
        common = float(line.split("(")[1].split(" common")[0])
        assert 0.4 * correlated < common < correlated, line
        assert 0 < float(line.split("truth late by ")[1].split(" ms")[0]) < 300, line


@needs_data
def test_the_nees_split_along_the_covariance_axes_adds_up(reproduced):
    """scripts/nees_axes.py, which docs/models.md quotes, splits the NEES
    `reproduce` reports; its parts sum to it."""
    document, out = reproduced
    spec = importlib.util.spec_from_file_location("nees_axes", REPO / "scripts" / "nees_axes.py")
    assert spec is not None and spec.loader is not None
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    manifest = yaml.safe_load((DATA / "MANIFEST.yaml").read_text())["logs"]
    for name in LOG_NAMES:
        truth = np.loadtxt(out / "logs" / name / "truth.csv", delimiter=",", skiprows=1)
        since = truth[:, 0] - truth[0, 0]
        a, b = manifest[name]["window"]
        for kind in ("filter", "smoother"):
            _sigma, nees = script.axes(
                out / "estimates" / name / f"{kind}.csv", truth, (since >= a) & (since <= b)
            )
            reported = document["logs"][name][kind]["nees_mean"]
            assert nees.sum() == pytest.approx(reported, rel=0.01), (name, kind)


@needs_data
def test_calibration_never_uses_the_log_it_is_evaluated_on(reproduced):
    _, out = reproduced
    report = (out / "report.md").read_text(encoding="utf-8")
    for name in LOG_NAMES:
        (line,) = [row for row in report.splitlines() if row.startswith(f"- {name}: ")]
        sources = line.split(": ", 1)[1]
        assert name not in sources, line
        rig = yaml.safe_load((out / "calibration" / f"{name}.yaml").read_text())
        same_rig = name != "niv20170821_Tmod"  # the only log with its responder set
        assert ("responders_t" in rig) == same_rig, name
        assert "fitted jointly" in line if same_rig else "one common range offset" in line


@needs_data
def test_results_json_and_report_follow_design(reproduced):
    document, out = reproduced
    assert set(document) == {"logs", "scenarios"}
    for evals in document["logs"].values():
        assert set(evals) == {"onboard", "filter", "smoother"}
        for result in evals.values():
            assert {"rmse", "sd", "rmse_3d", "n", "window"} <= set(result)
    assert (out / "results.json").is_file()
    assert "| niv20170821_Tmod |" in (out / "report.md").read_text()


@needs_data
def test_import_decodes_the_logs_as_the_readme_says(tmp_path):
    name = "niv20170812_12"
    folder, log, entry = icra2018.import_log(DATA / f"{name}.csv", tmp_path / name)
    assert entry is not None and entry.name == name
    uwb = log.streams["uwb"]
    # one range per row (≈ 69 Hz), all 8 pairs
    rate = len(uwb) / (uwb[-1, 0] - uwb[0, 0])
    assert 65 < rate < 72
    assert {(int(i), int(j)) for _, i, j, _ in uwb} == {(i, j) for i in range(4) for j in range(2)}
    # flow in our convention: positively proportional to v_b / h from motion capture
    from relnav.calibrate import calibrate_log

    calibration = calibrate_log(folder, window=entry.window, fit_flow_scale=True)
    assert 0.8 < calibration.flow_scale < 1.1
    # the onboard attitude, converted (convention B), matches motion capture:
    # the body z axes agree; the importer applies the onboard frame's 90° yaw,
    # so of the README's offset of ≈ 1.58 rad only ≈ 0.01 rad remains
    from relnav.calibrate import rotation_matrices

    truth = log.truth
    attitude = log.streams["attitude"]
    rows = np.searchsorted(truth[:, 0], attitude[:, 0])
    r_truth = rotation_matrices(truth[rows, 7:11])
    r_onboard = rotation_matrices(attitude[:, 1:5])
    z_angle = np.arccos(np.clip(np.sum(r_truth[:, :, 2] * r_onboard[:, :, 2], axis=1), -1, 1))
    # README: roll_w ≈ px4Pi + 0.035, pitch_w ≈ px4Ro + 0.021 — offsets the
    # importer leaves in (the filter sees them as attitude noise): 0.041 rad
    assert np.median(z_angle) < 0.06
    yaw = lambda r: np.arctan2(r[:, 1, 0], r[:, 0, 0])
    yaw_offset = np.angle(np.exp(1j * (yaw(r_truth) - yaw(r_onboard))))
    assert abs(np.median(yaw_offset) - (1.58 - np.pi / 2)) < 0.1


# --------------------------------------------------------------------------
# Importer on synthetic CSVs
# --------------------------------------------------------------------------

_MANIFEST = """
rig:
  requesters_b:
    - [0.2, 0.3, 0.0]
    - [0.2, -0.3, 0.0]
    - [-0.4, -0.3, 0.0]
    - [-0.4, 0.3, 0.0]
  responder_sets:
    far_static_w:
      - [0.4, 3.5, 1.7]
      - [-0.6, 3.5, 1.8]
logs:
  tiny:
    file: tiny.csv
    kind: static-target flight, responders far_static_w
    columns: 28
    window: [0, 1]
    attitude_convention: A
"""


def _row28(
    t,
    *,
    radio=2,
    antenna=0,
    responder=0,
    range_m=3.0,
    flow=(0.0, 0.0),
    psr=0.0,
    lidar=0.5,
    rpy_px4=(0.01, 0.02, 0.03),
):
    values = [
        t,
        1.0,
        2.0,
        0.5,
        0.1,
        0.2,
        0.0,
        0.0,
        0.0,
        1.57,
        0.0,
        0.0,
        0.5,
        0.0,
        0.0,
        0.0,
        *rpy_px4,
        lidar,
        *flow,
        0.0,
        psr,
        range_m,
        antenna,
        responder,
        radio,
    ]
    return ",".join(f"{v:.6f}" for v in values)


def _write(tmp_path, rows, header=True):
    text = (", ".join(icra2018._HEADER_28) + "\n" if header else "") + "\n".join(rows) + "\n"
    (tmp_path / "tiny.csv").write_text(text)
    (tmp_path / "MANIFEST.yaml").write_text(_MANIFEST)
    return tmp_path / "tiny.csv"


def test_import_of_a_small_log(tmp_path):
    rows = [
        _row28(100.00, radio=2, antenna=0, responder=0, range_m=3.0, flow=(0.1, 0.2), psr=50),
        _row28(100.02, radio=3, antenna=17, responder=1, range_m=3.1, flow=(0.1, 0.2), psr=50),
        _row28(100.04, radio=3, antenna=16, responder=0, range_m=3.2, flow=(0.3, 0.4), psr=30),
        _row28(
            100.06, radio=2, antenna=1, responder=1, range_m=3.3, flow=(0.5, 0.6), psr=60, lidar=0.6
        ),
    ]
    csv = _write(tmp_path, rows)
    folder, log, _ = icra2018.import_log(csv, tmp_path / "log")
    uwb = log.streams["uwb"]
    assert np.allclose(uwb[:, 0], [0.0, 0.02, 0.04, 0.06])  # from the first data row
    # requester = 2 (radio - 2) + (antenna mod 16)
    assert uwb[:, 1].tolist() == [0, 3, 2, 1]
    assert uwb[:, 2].tolist() == [0, 1, 0, 1]
    # flow: valid (psr > 40) and changed; flow_x = -flowY, flow_y = -flowX
    assert np.allclose(log.streams["flow"], [[0.0, -0.2, -0.1, 50], [0.06, -0.6, -0.5, 60]])
    assert np.allclose(log.streams["rangefinder"], [[0.0, 0.5], [0.06, 0.6]])
    # convention A: roll_w = -px4Pi, pitch_w = px4Ro, yaw_w = px4Ya + pi/2 (the onboard frame)
    expected = icra2018.quat_from_euler_xyz(
        np.array([-0.02]), np.array([0.01]), np.array([0.03 + np.pi / 2])
    )
    assert np.allclose(log.streams["attitude"][0, 1:], expected[0])
    assert (folder / "onboard.csv").is_file() and (folder / "truth.csv").is_file()
    rig = yaml.safe_load((folder / "rig.yaml").read_text())
    assert rig["responders_t"][1] == [-0.6, 3.5, 1.8]
    assert rig["motion_model"] == "kinematic"


def test_quat_from_euler_xyz_is_rx_ry_rz():
    roll, pitch, yaw = 0.1, -0.2, 0.7
    q = icra2018.quat_from_euler_xyz(np.array([roll]), np.array([pitch]), np.array([yaw]))[0]
    w, x, y, z = q
    r = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    c, s = np.cos, np.sin
    rx = np.array([[1, 0, 0], [0, c(roll), -s(roll)], [0, s(roll), c(roll)]])
    ry = np.array([[c(pitch), 0, s(pitch)], [0, 1, 0], [-s(pitch), 0, c(pitch)]])
    rz = np.array([[c(yaw), -s(yaw), 0], [s(yaw), c(yaw), 0], [0, 0, 1]])
    assert np.allclose(r, rx @ ry @ rz)


@pytest.mark.parametrize(
    ("mangle", "line", "message"),
    [
        (
            lambda rows: rows[:1] + [rows[1].replace("3.100000", "abc")] + rows[2:],
            3,
            "not a number: 'abc'",
        ),
        (lambda rows: rows[:2] + [rows[2] + ",1.0"] + rows[3:], 4, "29 fields, expected 28"),
        (
            lambda rows: rows[:1] + [rows[1].replace("3.100000", "nan")] + rows[2:],
            3,
            "is not finite",
        ),
        (lambda rows: [rows[0], rows[2], rows[1]], 4, "before the previous row"),
        (lambda rows: rows[:1] + [_row28(100.02, radio=5)] + rows[2:], 3, "uwbRqstrId = 5"),
        (lambda rows: rows[:1] + [_row28(100.02, responder=2)] + rows[2:], 3, "uwbRspdrId = 2"),
        (lambda rows: rows[:1] + [_row28(100.02, range_m=-1.0)] + rows[2:], 3, "uwbD = -1"),
    ],
)
def test_malformed_rows_name_file_and_line(tmp_path, mangle, line, message):
    rows = [_row28(100.0 + 0.02 * k, range_m=3.0 + 0.1 * k) for k in range(3)]
    csv = _write(tmp_path, mangle(rows))
    with pytest.raises(RelnavError) as caught:
        icra2018.import_log(csv, tmp_path / "log")
    text = str(caught.value)
    assert text.startswith(f"{csv}:{line}: "), text
    assert message in text


def test_wrong_header_and_missing_manifest(tmp_path):
    csv = _write(tmp_path, [_row28(1.0)])
    csv.write_text("t, x, y\n1,2,3\n")
    with pytest.raises(RelnavError, match=r"tiny.csv:1: header is not"):
        icra2018.import_log(csv, tmp_path / "log")
    (tmp_path / "MANIFEST.yaml").unlink()
    with pytest.raises(RelnavError, match="no MANIFEST.yaml beside the log"):
        icra2018.import_log(csv, tmp_path / "log")


def test_cli_import_reports_a_bad_row_in_one_line(tmp_path, run_relnav):
    rows = [_row28(100.0), _row28(100.02).replace("3.000000", "x")]
    csv = _write(tmp_path, rows)
    result = run_relnav("import", "icra2018", csv, "--out", tmp_path / "log")
    assert result.returncode == 2
    assert result.stderr.strip() == f"relnav: {csv}:3: column 25: not a number: 'x'"


def test_huber_location_ignores_gross_outliers():
    from relnav.calibrate import huber_location

    rng = np.random.default_rng(1)
    samples = np.concatenate([rng.normal(-0.02, 0.03, 2000), np.full(50, 1.0)])
    location, sigma = huber_location(samples)
    assert abs(location + 0.02) < 0.003
    assert 0.025 < sigma < 0.035
    assert abs(np.mean(samples) + 0.02) > 0.02  # the plain mean would be off


def _synthetic_log(tmp_path, responders_t, offsets, seed):
    """A static-target log whose ranges come from ``responders_t`` and
    ``offsets`` (per pair) with 2 cm noise and 1% gross outliers; its rig
    says the nominal responders of the far set."""
    from relnav.logio import Log

    rng = np.random.default_rng(seed)
    requesters_b = np.array(
        [[0.17, 0.28, 0.0], [0.18, -0.28, 0.0], [-0.38, -0.29, 0.0], [-0.39, 0.26, 0.0]]
    )
    t = np.arange(0.0, 90.0, 1 / 69)
    # a lawnmower in front of the responders, yawing slowly
    p = np.column_stack(
        [2.0 * np.sin(0.11 * t), -1.5 + 1.2 * np.sin(0.047 * t + 1), 0.6 + 0.3 * np.sin(0.2 * t)]
    )
    yaw = 0.6 * np.sin(0.05 * t)
    q = np.column_stack([np.cos(yaw / 2), 0 * t, 0 * t, np.sin(yaw / 2)])
    truth = np.column_stack([t, p, np.zeros_like(p), q])
    i = rng.integers(0, 4, len(t))
    j = rng.integers(0, 2, len(t))
    c, s_ = np.cos(yaw), np.sin(yaw)
    a_w = np.column_stack(
        [
            c * requesters_b[i, 0] - s_ * requesters_b[i, 1],
            s_ * requesters_b[i, 0] + c * requesters_b[i, 1],
            requesters_b[i, 2],
        ]
    )
    d = np.linalg.norm(p + a_w - np.asarray(responders_t)[j], axis=1) + np.asarray(offsets)[i, j]
    d += rng.normal(0, 0.02, len(t))
    d[rng.random(len(t)) < 0.01] += 1.5
    uwb = np.column_stack([t, i, j, d])
    rig = {
        "requesters_b": requesters_b.tolist(),
        "responders_t": [[0.369, 3.474, 1.733], [-0.625, 3.461, 1.770]],
    }
    return Log(tmp_path, rig, {"uwb": uwb}, truth)


def test_fit_responders_recovers_displaced_antennas_and_offsets(tmp_path):
    from relnav.calibrate import fit_responders

    true_responders = [[0.40, 3.44, 1.71], [-0.60, 3.50, 1.76]]  # 3-4 cm off the nominal
    true_offsets = [[-0.03, 0.02], [0.01, -0.02], [0.0, 0.03], [-0.01, 0.0]]
    logs = [_synthetic_log(tmp_path, true_responders, true_offsets, seed) for seed in (1, 2)]
    fitted = fit_responders(logs)
    error = np.asarray(fitted.responders_t) - true_responders
    nominal_error = np.asarray(logs[0].rig["responders_t"]) - true_responders
    # Along the baseline (x), what the cross-baseline position depends on:
    # to millimetres. Along the line of sight an antenna trades with the
    # offsets and the prior holds it part way: still better than nominal.
    assert np.abs(error[:, 0]).max() < 0.005, error
    assert np.abs(error).max() < 0.02, error
    assert np.abs(error[:, :2]).max() < 0.5 * np.abs(nominal_error[:, :2]).max(), nominal_error
    assert np.abs(np.asarray(fitted.range_offsets) - true_offsets).max() < 0.02
    assert fitted.rig_keys()["responders_t"] == fitted.responders_t
    # Offsets alone cannot absorb a displaced antenna: fitted per pair, they
    # leave more scatter than the joint fit (the 2 cm noise is the floor).
    from relnav.calibrate import calibrate_log, merge_calibrations

    offsets_only = merge_calibrations([calibrate_log(log) for log in logs])
    joint_scatter = np.nanmean(fitted.range_sigma)
    assert 0.019 < joint_scatter < 0.97 * np.nanmean(offsets_only.range_sigma)


def test_cli_calibrate_fits_responders_of_several_logs(tmp_path, run_relnav):
    pytest.importorskip("relnav._core", reason="the native engine is not built")
    from relnav.logio import write_log

    folders = []
    for seed in (1, 2):
        log = _synthetic_log(
            tmp_path / f"log{seed}",
            [[0.40, 3.44, 1.71], [-0.60, 3.50, 1.76]],
            np.zeros((4, 2)),
            seed,
        )
        folders.append(write_log(tmp_path / f"log{seed}", log.rig, log.streams, truth=log.truth))
    out = tmp_path / "rig.yaml"
    result = run_relnav("calibrate", *folders, "--responders", "--keys-only", "--out", out)
    assert result.returncode == 0, result.stderr
    assert "responders_t [m]" in result.stdout
    keys = yaml.safe_load(out.read_text())
    assert np.allclose(keys["responders_t"], [[0.40, 3.44, 1.71], [-0.60, 3.50, 1.76]], atol=0.03)


@needs_data
def test_a_start_past_the_end_of_a_log_is_said_once_per_log(tmp_path, run_relnav):
    one = tmp_path / "data"
    one.mkdir()
    manifest = yaml.safe_load((DATA / "MANIFEST.yaml").read_text())
    name = LOG_NAMES[0]
    manifest["logs"] = {name: manifest["logs"][name]}
    (one / "MANIFEST.yaml").write_text(yaml.safe_dump(manifest), encoding="utf-8")
    (one / manifest["logs"][name]["file"]).symlink_to(DATA / manifest["logs"][name]["file"])
    result = run_relnav(
        "reproduce", "--data", one, "--no-scenarios", "--no-figures", "--no-calibration",
        "--starts", "0", "500", "--out", tmp_path / "out",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    expected = (
        f"relnav: warning: {name}: started at 500 s the filter leaves no row to score "
        "(the log ends first, or the filter never starts)"
    )
    assert result.stderr.splitlines() == [expected]
