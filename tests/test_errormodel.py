"""The range error model fit (relnav.errormodel, ``relnav calibrate
--error-model``) against simulated flights whose error model is known: the
simulator's white and Gauss-Markov range errors are recovered, a flight
without correlated errors fits none, and an error every pair shares is
measured apart from the pairs' own."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import paper_noise

from relnav.errormodel import fit_error_model, format_error_model
from relnav.logio import read_log, write_log

core = pytest.importorskip("relnav._core", reason="the native engine is not built")


def _flight(folder: Path, noise: dict, seed: int) -> Path:
    sim = {"duration": 120, "noise": paper_noise(**noise)}
    streams, config_json = core.simulate_flight(json.dumps(sim), seed)
    truth = streams.pop("truth")
    return write_log(folder, json.loads(config_json), streams, truth)


def test_the_simulated_error_model_is_recovered(tmp_path: Path) -> None:
    noise = {"uwb_range": 0.01, "uwb_range_correlated": 0.03, "uwb_range_correlation_time": 5.0}
    logs = [read_log(_flight(tmp_path / f"log{s}", noise, s)) for s in (1, 2, 3)]
    model = fit_error_model(logs)
    print(format_error_model(model))
    assert model.uwb_white == pytest.approx(0.01, rel=0.25)
    assert model.uwb_correlated == pytest.approx(0.03, rel=0.25)
    assert model.correlation_time == pytest.approx(5.0, rel=0.4)
    keys = model.noise_keys()
    assert set(keys) >= {"uwb_range", "uwb_range_correlated", "uwb_range_correlation_time"}


def test_white_ranges_fit_no_correlated_error(tmp_path: Path) -> None:
    log = read_log(_flight(tmp_path / "log", {"uwb_range": 0.03}, 1))
    model = fit_error_model([log])
    assert model.uwb_white == pytest.approx(0.03, rel=0.15)
    assert model.uwb_correlated < 0.01


def test_calibrate_writes_the_error_model(tmp_path: Path, run_relnav) -> None:
    noise = {"uwb_range": 0.01, "uwb_range_correlated": 0.03}
    folder = _flight(tmp_path / "log", noise, 4)
    result = run_relnav(
        "calibrate", folder, "--error-model", "--keys-only", "--out", tmp_path / "rig.yaml"
    )
    assert result.returncode == 0, result.stderr
    assert "pooled" in result.stdout
    written = yaml.safe_load((tmp_path / "rig.yaml").read_text())
    assert written["noise"]["uwb_range_correlated"] == pytest.approx(0.03, rel=0.35)


def test_an_error_every_pair_shares_is_measured_apart(tmp_path: Path) -> None:
    noise = {"uwb_range": 0.01, "uwb_range_correlated": 0.02, "uwb_range_correlation_time": 5.0}
    logs = [read_log(_flight(tmp_path / f"log{s}", noise, s)) for s in (1, 2, 3)]
    independent = fit_error_model(logs)
    # One Gauss-Markov process (σ 0.03 m, τ 5 s) added to every range of a
    # flight, whichever its pair.
    rng = np.random.default_rng(7)
    shared_logs = []
    for log in logs:
        uwb = log.streams["uwb"].copy()
        g, t_last = 0.03 * rng.standard_normal(), uwb[0, 0]
        for row in uwb:
            phi = np.exp(-(row[0] - t_last) / 5.0)
            g = phi * g + 0.03 * np.sqrt(1.0 - phi * phi) * rng.standard_normal()
            t_last = row[0]
            row[3] += g
        shared_logs.append(dataclasses.replace(log, streams={**log.streams, "uwb": uwb}))
    shared = fit_error_model(shared_logs)
    print(format_error_model(shared))
    assert independent.uwb_correlated_common < 0.3 * independent.uwb_correlated
    assert shared.uwb_correlated_common == pytest.approx(0.03, rel=0.3)
    assert shared.uwb_correlated == pytest.approx(np.hypot(0.02, 0.03), rel=0.25)


def test_a_late_truth_is_measured(tmp_path: Path) -> None:
    noise = {"uwb_range": 0.01, "uwb_range_correlated": 0.02}
    log = read_log(_flight(tmp_path / "log", noise, 5))
    assert log.truth is not None
    on_time = fit_error_model([log]).per_log[0]["truth_lag"]
    truth = log.truth.copy()
    truth[:, 0] += 0.12  # each pose stamped 0.12 s after it was true
    late = fit_error_model([dataclasses.replace(log, truth=truth)]).per_log[0]["truth_lag"]
    assert abs(on_time) <= 0.02
    assert late == pytest.approx(0.12, abs=0.03)
