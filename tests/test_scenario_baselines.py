"""Every simulated scenario of the paper, five seeds each, as ``relnav
reproduce`` flies them: the requirement (RMSE at the posterior Cramér–Rao
bound, NEES near 3) and the stored per-scenario baselines
(``tests/baselines.json``) that a change moving a figure by more than 1.3x
must update on purpose."""

from __future__ import annotations

import pytest

pytest.importorskip("relnav._core")

from relnav.reproduce_sim import reproduce_scenarios


@pytest.fixture(scope="module")
def scenarios(tmp_path_factory):
    return reproduce_scenarios(tmp_path_factory.mktemp("scenarios"), progress=False, figures=False)


def test_every_scenario_sits_at_the_bound_with_an_honest_covariance(scenarios, baselines):
    assert len(scenarios) == 12
    for name, result in scenarios.items():
        # Mean over 5 seeds of ~100 independent NEES samples each: the 95%
        # band of a consistent estimator's is about 2.6-3.4 (3 degrees of
        # freedom); measured 2.8-3.3.
        assert 2.6 < result["nees_mean"] < 3.5, (name, result["nees_mean"])
        # RMSE per axis over the bound: measured 0.96-1.13.
        assert max(result["bound_ratio"]) < 1.2, (name, result["bound_ratio"])
        baselines.check("scenarios", name, "rmse_3d", result["rmse_3d"])
        baselines.check("scenarios", name, "nees", result["nees_mean"])
        baselines.check("scenarios", name, "bound_ratio_max", max(result["bound_ratio"]))
