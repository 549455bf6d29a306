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
