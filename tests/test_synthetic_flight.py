"""The estimator end to end on a synthetic flight with known truth.

The paper's setup: UWB sigma 3 cm, 8 antenna pairs at 69 Hz, MAV
antennas on a 0.55 m square, responders 1 m apart at 1.75 m, IMU,
rangefinder and flow. ``relnav run`` then ``relnav eval`` must give a position
RMSE under 0.10 m on each axis with the NEES inside its 95% band.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

core = pytest.importorskip("relnav._core", reason="the native engine is not built (pip install .)")

from conftest import paper_noise

from relnav.logio import write_log


def _paper_flight(tmp_path, seed=1, duration=60.0, **sensors):
    sim = {"duration": duration, "noise": paper_noise(uwb_range=0.03), "sensors": sensors}
    streams, config_json = core.simulate_flight(json.dumps(sim), seed)
    truth = streams.pop("truth")
    log_dir = tmp_path / f"flight{seed}"
    write_log(log_dir, json.loads(config_json), streams, truth)
    return log_dir, streams, truth, config_json


def _relnav(*args):
    return subprocess.run(
        [sys.executable, "-m", "relnav", *map(str, args)],
        capture_output=True,
        text=True,
        check=False,
    )


@pytest.mark.parametrize("seed", [1, 2])
def test_run_then_eval_meets_accuracy_and_consistency(tmp_path, seed):
    log_dir, streams, _, _ = _paper_flight(tmp_path, seed, baro=False, mag=False)
    assert set(streams) == {"uwb", "imu", "flow", "rangefinder"}
    uwb_rate = len(streams["uwb"]) / (streams["uwb"][-1, 0] - streams["uwb"][0, 0])
    assert 65 < uwb_rate < 72
    est = tmp_path / "est.csv"
    run = _relnav("run", log_dir, "--out", est)
    assert run.returncode == 0, run.stderr
    assert "uwb" in run.stdout and "fused" in run.stdout
    result_path = tmp_path / "eval.json"
    ev = _relnav("eval", est, "--truth", log_dir, "--window", 5, 60, "--json", result_path)
    assert ev.returncode == 0, ev.stderr
    result = json.loads(result_path.read_text())
    assert all(e < 0.10 for e in result["rmse"]), result["rmse"]
    lo, hi = result["nees_band"]
    assert lo < result["nees_mean"] < hi, (result["nees_mean"], result["nees_band"])
    assert result["rmse_3d"] == pytest.approx(np.sqrt(np.sum(np.square(result["rmse"]))))


def test_wrong_antenna_frame_is_caught_by_eval(tmp_path):
    """Antennas given mirrored through the body origin (a frame mistake) make
    the estimate inconsistent: the same pipeline that passes above fails."""
    log_dir, *_ = _paper_flight(tmp_path, 3, baro=False, mag=False)

    rig = yaml.safe_load((log_dir / "rig.yaml").read_text())
    rig["requesters_b"] = [[-x, -y, z] for x, y, z in rig["requesters_b"]]
    (log_dir / "rig.yaml").write_text(yaml.safe_dump(rig))
    est = tmp_path / "est.csv"
    assert _relnav("run", log_dir, "--out", est).returncode == 0
    result_path = tmp_path / "eval.json"
    assert _relnav("eval", est, "--truth", log_dir, "--json", result_path).returncode == 0
    result = json.loads(result_path.read_text())
    assert not result["nees_in_band"] or max(result["rmse"]) > 0.10


def test_streaming_matches_batch(tmp_path):
    """One event at a time through the streaming API gives the batch rows,
    on the same regular grid, exactly."""
    _, streams, _, config_json = _paper_flight(tmp_path, 4, duration=15.0)
    rows, counters = core.run_batch(config_json, streams)
    estimator = core.Estimator(config_json)
    events = [(row[0], name, row) for name, values in streams.items() for row in values.tolist()]
    events.sort(key=lambda e: e[0])
    taken = []
    for k, (_, name, row) in enumerate(events):
        estimator.push(name, row)
        if k % 997 == 0:
            taken.append(estimator.take_rows())
    estimator.flush()
    taken.append(estimator.take_rows())
    assert estimator.initialized
    assert estimator.counters() == counters
    np.testing.assert_array_equal(np.vstack(taken), rows)
    period = 1.0 / json.loads(config_json).get("filter", {}).get("output_rate", 100.0)
    np.testing.assert_allclose(np.diff(rows[:, 0]), period, rtol=0, atol=1e-9)


def test_bad_configuration_names_the_key():
    with pytest.raises(ValueError, match=r"noise\.uwb_range"):
        core.Estimator(
            json.dumps(
                {
                    "requesters_b": [[0, 0, 0]],
                    "responders_t": [[1, 0, 0]],
                    "noise": {"uwb_range": "three"},
                }
            )
        )
    with pytest.raises(ValueError, match="unknown stream"):
        core.Estimator(json.dumps({"requesters_b": [[0, 0, 0]], "responders_t": [[1, 0, 0]]})).push(
            "sonar", [0.0, 1.0]
        )


def test_bad_samples_in_a_good_stream_are_counted(tmp_path):
    _, streams, _, config_json = _paper_flight(tmp_path, 5, duration=20.0)
    uwb = streams["uwb"].copy()
    uwb[100::50, 3] = np.nan
    uwb[101::50, 1] = 9  # no such requester
    streams["uwb"] = uwb
    rows, counters = core.run_batch(config_json, streams)
    expected = len(uwb[100::50]) + len(uwb[101::50])
    assert counters["uwb"]["invalid"] == expected
    assert np.isfinite(rows).all()
