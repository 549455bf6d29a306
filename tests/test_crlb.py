"""The Cramér–Rao bound from Python (``relnav.crlb``): on the simulated
scenarios the engine's RMSE over seeds sits at the bound, never far below
it; the comparison table is what ``reproduce`` shows."""

from __future__ import annotations

from relnav import crlb


def test_static_scenario_is_at_the_bound():
    comparison = crlb.scenario_comparison(
        names=["static-square-0.9"], seeds=(1, 2, 3), duration=30.0, progress=False
    )
    row = comparison["static-square-0.9"]
    for ratio in row["ratio"]:
        assert 0.8 < ratio < crlb.RATIO_TARGET, row
    table = crlb.format_table(comparison)
    assert "`static-square-0.9`" in table and "ratio" in table


def test_a_driven_target_is_at_the_bound_of_its_process():
    # The moving target's acceleration is white noise of the density the
    # engine is configured with; against that process's bound (the default
    # for a moving target) the RMSE over seeds is at the bound, like a
    # static target's. Against a genie told the target's path it is not.
    comparison = crlb.scenario_comparison(
        names=["moving-3"], seeds=(1, 2, 3), duration=40.0, progress=False
    )
    row = comparison["moving-3"]
    for ratio in row["ratio"]:
        assert 0.8 < ratio < crlb.RATIO_TARGET, row
    genie = crlb.scenario_comparison(
        names=["moving-3"],
        seeds=(1, 2, 3),
        duration=40.0,
        progress=False,
        target_prior="known_path",
    )["moving-3"]
    assert max(genie["ratio"][:2]) > 1.3, genie


def test_position_bound_is_positive_and_per_axis():
    bound = crlb.position_bound("far-N", 1, duration=20.0)
    assert len(bound) == 3 and all(0 < b < 0.1 for b in bound)


def test_a_genie_bound_is_below_the_model_bound():
    # Knowing the target's path can only help: the known-path bound of a
    # moving scenario is below the one with the target's motion unknown.
    from relnav.scenarios import simulate

    flight = simulate("moving-1", 1, duration=20.0)
    genie = crlb.flight_bound(flight, "known_path")
    model = crlb.flight_bound(flight, "ground_vehicle")
    assert all(g <= m * (1 + 1e-9) for g, m in zip(genie, model))
