"""Evaluation: known errors give known RMSE/SD, the estimate is interpolated
to truth times, the window counts from the first truth row, and NEES tells
a consistent covariance from an over- or under-confident one."""

from __future__ import annotations

import numpy as np
import pytest

from relnav.errors import RelnavError
from relnav.evaluate import chi2_ppf, effective_sample_size, evaluate, format_table

TRUTH_COLUMNS = ["t", "px", "py", "pz", "vx", "vy", "vz", "qw", "qx", "qy", "qz"]
WITH_VARIANCE = [*TRUTH_COLUMNS, "var_px", "var_py", "var_pz", "var_vx", "var_vy", "var_vz"]
WITH_COVARIANCE = [*WITH_VARIANCE, "cov_pxpy", "cov_pxpz", "cov_pypz"]


def _truth(t: np.ndarray, p_tb_w: np.ndarray) -> np.ndarray:
    n = len(t)
    return np.column_stack([t, p_tb_w, np.zeros((n, 3)), np.tile([1.0, 0, 0, 0], (n, 1))])


def _estimate(t: np.ndarray, p_tb_w: np.ndarray, p_cov: np.ndarray | None = None) -> np.ndarray:
    rows = _truth(t, p_tb_w)
    if p_cov is None:
        return rows
    n = len(t)
    cov = np.broadcast_to(p_cov, (n, 3, 3))
    variances = np.column_stack([cov[:, 0, 0], cov[:, 1, 1], cov[:, 2, 2], np.full((n, 3), 0.01)])
    off_diagonal = np.column_stack([cov[:, 0, 1], cov[:, 0, 2], cov[:, 1, 2]])
    return np.column_stack([rows, variances, off_diagonal])


def test_known_errors_give_known_rmse_and_sd() -> None:
    n = 200
    t = 10.0 + 0.05 * np.arange(n)
    p_truth = np.column_stack([np.sin(t), np.cos(t), 1 + 0.1 * t])
    alternating = np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    error = np.column_stack([np.full(n, 0.1), 0.2 * alternating, 0.3 + 0.4 * alternating])
    est = _estimate(t, p_truth - error)  # error = truth - estimate

    result = evaluate(est, TRUTH_COLUMNS, _truth(t, p_truth))

    np.testing.assert_allclose(result["rmse"], [0.1, 0.2, 0.5], atol=1e-12)
    np.testing.assert_allclose(result["sd"], [0.0, 0.2, 0.4], atol=1e-12)
    np.testing.assert_allclose(result["mean"], [0.1, 0.0, 0.3], atol=1e-12)
    assert result["rmse_3d"] == pytest.approx(np.sqrt(0.01 + 0.04 + 0.25), abs=1e-12)
    assert result["n"] == n
    assert result["window"] == pytest.approx([0.0, 0.05 * (n - 1)])
    assert result["nees_mean"] is None and result["nees_band"] is None


def test_estimate_is_interpolated_to_truth_times_and_truth_outside_is_dropped() -> None:
    # estimate at 1 Hz on a straight line, truth at 10 Hz on the same line
    # over a longer span: linear interpolation is exact, rows outside dropped
    def line(t: np.ndarray) -> np.ndarray:
        return np.column_stack([2 * t, -t, 0.5 + 0 * t])

    t_est = np.arange(0.0, 11.0)
    t_truth = np.arange(-20, 130) * 0.1
    result = evaluate(_estimate(t_est, line(t_est)), TRUTH_COLUMNS, _truth(t_truth, line(t_truth)))
    assert result["n"] == 101  # t = 0.0 .. 10.0
    np.testing.assert_allclose(result["rmse"], 0, atol=1e-12)
    assert result["window"] == pytest.approx([2.0, 12.0])  # seconds from the first truth row

    # a truth point a quarter of the way between two estimate rows
    est = _estimate(np.array([0.0, 1.0]), np.array([[0.0, 0, 0], [1.0, 0, 0]]))
    result = evaluate(est, TRUTH_COLUMNS, _truth(np.array([0.25]), np.zeros((1, 3))))
    assert result["rmse"][0] == pytest.approx(0.25) and result["mean"][0] == pytest.approx(-0.25)


def test_window_counts_seconds_from_the_first_truth_row() -> None:
    t = 1.5e9 + 0.1 * np.arange(100)  # Unix times, 10 s
    p_truth = np.zeros((100, 3))
    error = np.zeros((100, 3))
    inside = (t - t[0] >= 2.0) & (t - t[0] <= 4.0)
    error[~inside, 0] = 5.0  # large errors outside the window must not count
    error[inside, 2] = 0.1
    est = _estimate(t, p_truth - error)

    result = evaluate(est, TRUTH_COLUMNS, _truth(t, p_truth), window=(2.0, 4.0))
    assert result["n"] == int(inside.sum()) == 21
    np.testing.assert_allclose(result["rmse"], [0, 0, 0.1], atol=1e-9)
    assert result["window"] == [2.0, 4.0]

    with pytest.raises(RelnavError, match="no truth rows inside"):
        evaluate(est, TRUTH_COLUMNS, _truth(t, p_truth), window=(20.0, 30.0))
    with pytest.raises(RelnavError, match="the start must be before the end"):
        evaluate(est, TRUTH_COLUMNS, _truth(t, p_truth), window=(4.0, 2.0))


def test_bad_inputs() -> None:
    t = np.arange(5.0)
    est = _estimate(t, np.zeros((5, 3)))
    with pytest.raises(ValueError, match="missing columns"):
        evaluate(est[:, [0, 2, 3]], ["t", "py", "pz"], _truth(t, np.zeros((5, 3))))
    with pytest.raises(ValueError, match="strictly increase"):
        evaluate(est[::-1], TRUTH_COLUMNS, _truth(t, np.zeros((5, 3))))


# ---------------------------------------------------------------------------
# NEES
# ---------------------------------------------------------------------------

P_TRUE = np.array([[0.04, 0.012, 0.0], [0.012, 0.09, -0.006], [0.0, -0.006, 0.01]])  # m^2


def _correlated_gaussian_errors(
    rng: np.random.Generator, n: int, rate_hz: float, correlation_s: float
) -> np.ndarray:
    """Stationary AR(1) errors with marginal covariance P_TRUE, correlated
    over ``correlation_s`` like a real filter's."""
    keep = np.exp(-1.0 / (rate_hz * correlation_s))
    chol = np.linalg.cholesky(P_TRUE)
    white = rng.standard_normal((n, 3)) @ chol.T
    error = np.empty((n, 3))
    error[0] = white[0]
    for k in range(1, n):
        error[k] = keep * error[k - 1] + np.sqrt(1 - keep**2) * white[k]
    return error


def _nees_case(claimed_cov: np.ndarray, seed: int = 11, columns=WITH_COVARIANCE) -> dict:
    rng = np.random.default_rng(seed)
    rate_hz, duration_s = 35.0, 300.0
    t = np.arange(int(rate_hz * duration_s)) / rate_hz
    p_truth = np.column_stack([np.sin(0.1 * t), np.cos(0.1 * t), np.ones_like(t)])
    error = _correlated_gaussian_errors(rng, len(t), rate_hz, correlation_s=0.3)
    est = _estimate(t, p_truth - error, claimed_cov)[:, : len(columns)]
    return evaluate(est, columns, _truth(t, p_truth))


def test_nees_of_a_consistent_covariance_is_in_band() -> None:
    result = _nees_case(P_TRUE)
    assert result["nees_covariance"] == "full"
    # AR(1) errors with coefficient a give a NEES series with autocorrelation
    # a^(2k): tau = (1 + a^2) / (1 - a^2), about 10.5 samples here.
    a2 = np.exp(-2.0 / (35.0 * 0.3))
    expected_n = 35.0 * 300.0 * (1 - a2) / (1 + a2)
    assert result["nees_n"] == pytest.approx(expected_n, rel=0.3)
    low, high = result["nees_band"]
    assert low < 3.0 < high
    assert result["nees_in_band"], result
    # averaging all 35 Hz samples with a 10500-sample band would be overconfident
    assert result["nees_mean_all"] == pytest.approx(3.0, rel=0.15)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_nees_is_in_band_for_several_seeds(seed: int) -> None:
    assert _nees_case(P_TRUE, seed=seed)["nees_in_band"]


def test_nees_of_an_over_confident_covariance_is_out_of_band() -> None:
    result = _nees_case(P_TRUE / 4.0)
    assert not result["nees_in_band"]
    assert result["nees_mean"] > result["nees_band"][1]
    assert result["nees_mean"] == pytest.approx(12.0, rel=0.2)


def test_nees_of_an_under_confident_covariance_is_out_of_band() -> None:
    result = _nees_case(P_TRUE * 4.0)
    assert not result["nees_in_band"]
    assert result["nees_mean"] < result["nees_band"][0]


def test_nees_with_only_variances_uses_the_diagonal() -> None:
    diagonal = np.diag(np.diag(P_TRUE))
    result = _nees_case(diagonal, columns=WITH_VARIANCE)
    assert result["nees_covariance"] == "diagonal"
    assert result["nees_in_band"]


def test_nees_with_a_singular_covariance_is_not_computed() -> None:
    singular = np.diag([0.04, 0.0, 0.01])
    result = _nees_case(singular)
    assert result["nees_mean"] is None
    assert "not positive definite" in result["nees_note"]
    assert "not positive definite" in format_table(result)


# ---------------------------------------------------------------------------
# Chi-square quantiles (reference values: mpmath, 30 digits)
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("probability", "dof", "expected", "rel"),
    [
        (0.975, 3, 9.348403604, 1e-9),
        (0.025, 3, 0.2157952826, 1e-9),
        (0.95, 1, 3.841458821, 1e-9),
        (0.99, 10, 23.20925116, 1e-9),
        (0.975, 30, 46.97924224, 1e-3),  # Wilson-Hilferty from here on
        (0.025, 30, 16.79077227, 1e-3),
        (0.975, 100, 129.5611972, 1e-4),
        (0.025, 100, 74.22192747, 1e-4),
        (0.975, 300, 349.8744688, 1e-4),
        (0.025, 300, 253.9123226, 1e-4),
    ],
)
def test_chi2_ppf_matches_reference_values(
    probability: float, dof: int, expected: float, rel: float
) -> None:
    assert chi2_ppf(probability, dof) == pytest.approx(expected, rel=rel)


def test_chi2_ppf_refuses_values_outside_its_domain() -> None:
    for probability, dof in [(0.0, 3), (1.0, 3), (0.5, 0), (0.5, -1)]:
        with pytest.raises(ValueError, match="chi2_quantile"):
            chi2_ppf(probability, dof)


def test_effective_sample_size_counts_what_a_correlated_series_is_worth() -> None:
    rng = np.random.default_rng(4)
    white = rng.standard_normal(2000)
    assert effective_sample_size(white) > 1500
    slow = np.copy(white)
    for k in range(1, len(slow)):  # AR(1), phi = 0.9: tau = (1 + phi) / (1 - phi) = 19
        slow[k] = 0.9 * slow[k - 1] + white[k]
    assert 2000 / 40 < effective_sample_size(slow) < 2000 / 10
    assert effective_sample_size(np.array([1.0, 2.0])) == 2


def test_format_table_is_the_papers_row() -> None:
    result = {
        "rmse": [0.117, 0.05, 0.0449],
        "sd": [0.036, 0.045, 0.026],
        "rmse_3d": 0.137,
        "n": 2871,
        "window": [60.0, 142.0],
        "nees_mean": 3.1,
        "nees_band": [2.5, 3.6],
        "nees_in_band": True,
        "nees_n": 82,
        "nees_covariance": "full",
    }
    text = format_table(result)
    lines = text.splitlines()
    assert lines[1].split()[:7] == ["e_x", "e_y", "e_z", "sigma_x", "sigma_y", "sigma_z", "rmse_3d"]
    assert lines[2].split()[:8] == [
        "0.117",
        "0.050",
        "0.045",
        "0.036",
        "0.045",
        "0.026",
        "0.137",
        "2871",
    ]
    assert "60.00 .. 142.00" in lines[2]
    assert "3.10" in lines[3] and "[2.50, 3.60]" in lines[3] and "in band" in lines[3]
