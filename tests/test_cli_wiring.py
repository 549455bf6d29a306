"""The front end's wiring of ``run`` and ``demo`` to the engine, checked
with a stand-in for ``relnav._core`` that follows docs/engine-api.md: the
engine gets the merged configuration as JSON and the log's arrays, and its
output lands in the estimate file, the table, the JSON and the figures.
(The real engine's accuracy is tested where it lives, and in test_cli.py.)"""

from __future__ import annotations

import json
import sys
import types
from pathlib import Path

import numpy as np
import pytest

import relnav
from relnav import cli
from relnav.logio import (
    ESTIMATE_COVARIANCE_COLUMNS,
    ESTIMATE_VARIANCE_COLUMNS,
    STREAM_COLUMNS,
    TRUTH_COLUMNS,
    read_estimate,
)

COLUMNS = [*TRUTH_COLUMNS, *ESTIMATE_VARIANCE_COLUMNS, *ESTIMATE_COVARIANCE_COLUMNS]
RIG = {
    "requesters_b": [[0.275, 0.275, 0.0], [0.275, -0.275, 0.0], [-0.275, 0.0, 0.0]],
    "responders_t": [[0.5, 0.0, 1.75], [-0.5, 0.0, 1.75]],
}


class StandInEngine(types.ModuleType):
    """Records its calls; estimates a hover at the truth's mean position.
    What is not estimation — the configuration check and schema, the
    scoring, the shared constants — is the real engine's."""

    def __init__(self) -> None:
        super().__init__("relnav._core")
        real = pytest.importorskip("relnav._core", reason="the native engine is not built")
        for name in (
            "config_schema",
            "check_config",
            "error_stats",
            "position_nees",
            "effective_sample_size",
            "chi2_quantile",
            "mean_chi2_band",
            "nees_consistency",
            "NEES_BAND_PROBABILITY",
            "SETTLE_S",
            "PAPER_UWB_CYCLE",
            "PAPER_UWB_STEP_SPACING",
            "RESPONDER_HEIGHT",
            "PAPER_LOG_NOISE_JSON",
        ):
            setattr(self, name, getattr(real, name))
        self.ESTIMATE_COLUMNS = COLUMNS
        self.STREAMS = {name: list(columns) for name, columns in STREAM_COLUMNS.items()}
        self.Estimator = lambda config_json: StandInEstimator(self, config_json)
        self.calls: list[tuple[dict, dict]] = []

    def simulate_flight(self, sim_json: str, seed: int) -> tuple[dict, str]:
        duration = json.loads(sim_json)["duration"]
        config = {"requesters_b": RIG["requesters_b"], "responders_t": RIG["responders_t"]}
        n_req, n_resp = len(config["requesters_b"]), len(config["responders_t"])
        t = np.arange(0.0, duration, 0.01)
        p_tb_w = np.column_stack([np.cos(t), np.sin(t), 1.0 + 0 * t])
        truth = np.column_stack(
            [t, p_tb_w, np.zeros((len(t), 3)), np.tile([1.0, 0, 0, 0], (len(t), 1))]
        )
        pairs = np.arange(len(t))
        uwb = np.column_stack([t, pairs % n_req, pairs % n_resp, np.full(len(t), 3.0)])
        imu = np.column_stack([t, np.zeros((len(t), 5)), np.full(len(t), 9.81)])
        return {"uwb": uwb, "imu": imu, "truth": truth}, json.dumps(config)

    def list_scenarios(self) -> list[dict]:
        return [
            {
                "name": "static-square-0.9",
                "table": "I",
                "row": "0.9 m",
                "setpoint_file": None,
                "description": "stand-in: the circle of simulate_flight",
            }
        ]

    def simulate_scenario(
        self, name: str, seed: int, setpoints=None, closed_loop=True, duration=None
    ) -> tuple[dict, str]:
        flight, config = self.simulate_flight(json.dumps({"duration": 60.0}), seed)
        t = flight["truth"][:, 0]
        flight["reference"] = flight["truth"][:, :4]
        flight["target_path"] = np.column_stack([t, np.zeros((len(t), 4))])
        return flight, config

    def run_batch(self, config_json: str, streams: dict) -> tuple[np.ndarray, dict]:
        config = json.loads(config_json)
        self.calls.append((config, streams))
        t = np.arange(streams["uwb"][0, 0], streams["uwb"][-1, 0], 0.01)
        est = np.zeros((len(t), len(COLUMNS)))
        est[:, 0], est[:, 3], est[:, 7] = t, 1.0, 1.0
        est[:, 11:17] = 0.25
        counters = {
            name: {"fused": len(rows), "gated": 0, "late": 0, "invalid": 0}
            for name, rows in streams.items()
        }
        return est, counters


class StandInEstimator:
    """The streaming estimator of the stand-in: collects the blocks pushed,
    and on flush runs them through the stand-in's run_batch."""

    def __init__(self, engine: StandInEngine, config_json: str) -> None:
        self.engine, self.config_json = engine, config_json
        self.blocks: dict[str, list[np.ndarray]] = {}
        self.rows = np.zeros((0, len(COLUMNS)))
        self.counts: dict = {}

    def push_block(self, codes: np.ndarray, rows: np.ndarray) -> None:
        names = list(self.engine.STREAMS)
        for code in np.unique(codes):
            name = names[int(code)]
            width = len(self.engine.STREAMS[name])
            self.blocks.setdefault(name, []).append(rows[codes == code][:, :width])

    def take_rows(self) -> np.ndarray:
        rows, self.rows = self.rows, np.zeros((0, len(COLUMNS)))
        return rows

    def flush(self) -> None:
        streams = {name: np.vstack(blocks) for name, blocks in self.blocks.items()}
        self.rows, self.counts = self.engine.run_batch(self.config_json, streams)

    def counters(self) -> dict:
        return self.counts

    def learned(self) -> dict:
        return {
            "range_bias": "calibrated",
            "range_biases": [],
            "noise_estimated": False,
            "noise": {},
            "target_velocity": False,
        }


@pytest.fixture
def engine(monkeypatch: pytest.MonkeyPatch):
    stand_in = StandInEngine()
    monkeypatch.setitem(sys.modules, "relnav._core", stand_in)
    monkeypatch.setattr(relnav, "_core", stand_in, raising=False)
    cached = {name: vars(relnav)[name] for name in relnav._CORE_NAMES if name in vars(relnav)}
    yield stand_in
    for name in relnav._CORE_NAMES:  # _load_core caches the names; undo that
        vars(relnav).pop(name, None)
    vars(relnav).update(cached)


def test_demo_then_run_and_eval_by_hand(tmp_path: Path, engine, capsys) -> None:
    out = tmp_path / "demo"
    assert cli.main(["demo", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "e_x" in printed and str(out / "estimate.csv") in printed

    config, streams = engine.calls[0]
    assert config["requesters_b"] == RIG["requesters_b"]
    assert config["motion_model"] == "inertial"  # the log has imu.csv
    assert set(streams) == {"uwb", "imu"} and streams["uwb"].dtype == np.float64

    est, columns = read_estimate(out / "estimate.csv")
    assert columns == COLUMNS and len(est) == 5999  # 0.01 s rows over the 60 s flight
    report = json.loads((out / "eval.json").read_text())
    # a hover at (0, 0, 1) against a unit circle at height 1
    assert report["rmse"] == pytest.approx([np.sqrt(0.5)] * 2 + [0.0], abs=0.02)
    assert sorted(path.name for path in (out / "figures").iterdir()) == [
        "euler.png",
        "path_3d.png",
        "position.png",
        "velocity.png",
    ]

    # the same log by hand, with an override and without the IMU
    (out / "log" / "imu.csv").unlink()
    override = tmp_path / "override.yaml"
    override.write_text("noise:\n  uwb_range: 0.1\n")
    assert (
        cli.main(
            ["run", str(out / "log"), "--out", str(tmp_path / "est.csv"), "--config", str(override)]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "fused" in printed and "uwb" in printed
    config, streams = engine.calls[-1]
    assert config["motion_model"] == "kinematic" and config["noise"] == {"uwb_range": 0.1}
    assert set(streams) == {"uwb"}
    assert cli.main(["eval", str(tmp_path / "est.csv"), "--truth", str(out / "log")]) == 0


def test_engine_value_errors_are_one_line(tmp_path: Path, engine, monkeypatch, capsys) -> None:
    assert cli.main(["demo", "--out", str(tmp_path)]) == 0
    capsys.readouterr()

    def refuse(config_json: str, streams: dict) -> None:
        raise ValueError("config: noise.uwb_range: must be positive\n(detail)")

    monkeypatch.setattr(engine, "run_batch", refuse)
    assert cli.main(["run", str(tmp_path / "log"), "--out", str(tmp_path / "e.csv")]) == 2
    assert capsys.readouterr().err == "relnav: config: noise.uwb_range: must be positive (detail)\n"
