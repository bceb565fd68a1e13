"""The NEES of estimates that carry σ (analysis.consistency): hand-computed values, the epochs
it counts, and the χ² law a consistent method's NEES follows."""

from __future__ import annotations

import numpy as np
import pytest

from firefly_vlp.analysis.consistency import POSITION_DOF, consistency, nees_band
from firefly_vlp.localize.base import STATUS_DEGRADED, STATUS_HELD, STATUS_OK, Estimates
from firefly_vlp.log import FlightLog, Stream
from firefly_vlp.testbed import Testbed


def _hover(t_s: np.ndarray) -> FlightLog:
    """Truth: a hover at (1, 1, 0.5) m but for a start on the floor (below the 0.25 m gate)."""
    z = np.where(t_s < 1.0, 0.0, 0.5)
    truth = np.column_stack([np.ones_like(t_s), np.ones_like(t_s), z])
    return FlightLog(name="hover", testbed=Testbed.paper(), truth=Stream(t_s, truth))


def _estimates(
    t_s: np.ndarray, position_m: np.ndarray, sigma_m: np.ndarray | None, status: list[str]
) -> Estimates:
    n = len(t_s)
    return Estimates(t_s, position_m, np.ones(n, int), np.full(n, 4), np.array(status), sigma_m)


def test_nees_by_hand_counts_only_scored_fixes_with_sigma() -> None:
    truth_t = np.arange(0.0, 10.0, 0.5)
    log = _hover(truth_t)
    t = np.array([0.5, 2.0, 3.0, 4.0, 5.0, 6.0])
    position = np.array([1.0, 1.0, 0.5]) + np.array(
        [
            [0.3, 0.0, 0.0],
            [0.1, 0.0, 0.0],
            [0.1, -0.2, 0.05],
            [0.1, 0.0, 0.0],
            [0.1, 0.0, 0.0],
            [0.0, 0.0, 0.3],
        ]
    )
    sigma = np.array(
        [
            [0.1, 0.1, 0.1],
            [0.1, 0.1, 0.1],
            [0.1, 0.1, 0.05],
            [0.1, 0.1, 0.1],
            [np.nan, 0.1, 0.1],
            [0.1, 0.1, 0.1],
        ]
    )
    status = [STATUS_OK, STATUS_OK, STATUS_DEGRADED, STATUS_HELD, STATUS_OK, STATUS_OK]
    c = consistency(_estimates(t, position, sigma, status), log)
    assert c is not None
    # t 0.5: truth on the floor, not scored; t 4: held; t 5: σx unknown.  The rest by hand:
    np.testing.assert_array_equal(c.t_s, [2.0, 3.0, 6.0])
    np.testing.assert_allclose(c.nees, [1.0, 1.0 + 4.0 + 1.0, 9.0], rtol=1e-12)
    assert c.mean == pytest.approx((1.0 + 6.0 + 9.0) / 3)


def test_estimates_without_sigma_have_no_nees() -> None:
    t = np.array([2.0, 3.0])
    est = _estimates(t, np.tile([1.0, 1.0, 0.5], (2, 1)), None, [STATUS_OK, STATUS_OK])
    assert consistency(est, _hover(np.arange(0.0, 5.0, 0.5))) is None


def test_a_consistent_method_averages_three_and_stays_in_the_band_95_percent() -> None:
    """Errors drawn with the σ the estimates claim (σ different per axis and epoch): the NEES is
    χ²₃; one with σ claimed twice too small averages four times as much."""
    rng = np.random.default_rng(12)
    n = 20_000
    t = np.linspace(1.5, 9.5, n)
    sigma = rng.uniform(0.02, 0.3, size=(n, 3))
    position = np.array([1.0, 1.0, 0.5]) + sigma * rng.standard_normal((n, 3))
    log = _hover(np.arange(0.0, 10.0, 0.5))
    c = consistency(_estimates(t, position, sigma, [STATUS_OK] * n), log)
    assert c is not None and len(c.nees) == n
    # The mean of n χ²₃ draws: 3 ± sqrt(6 / n) (1 sigma = 0.017).
    assert c.mean == pytest.approx(POSITION_DOF, abs=4 * np.sqrt(2 * POSITION_DOF / n))
    low, high = nees_band()
    inside = np.mean((c.nees >= low) & (c.nees <= high))
    assert inside == pytest.approx(0.95, abs=4 * np.sqrt(0.95 * 0.05 / n))
    overconfident = consistency(_estimates(t, position, sigma / 2, [STATUS_OK] * n), log)
    assert overconfident is not None
    assert overconfident.mean == pytest.approx(4 * c.mean, rel=1e-12)


def test_the_band_is_the_chi_square_quantiles() -> None:
    low, high = nees_band(0.95)
    # χ²₃ quantiles 2.5 % and 97.5 %, from the closed form of its CDF, P(3/2, x/2).
    from math import erf, exp, pi, sqrt

    def cdf(x: float) -> float:
        return erf(sqrt(x / 2)) - sqrt(2 * x / pi) * exp(-x / 2)

    assert cdf(low) == pytest.approx(0.025, abs=1e-9)
    assert cdf(high) == pytest.approx(0.975, abs=1e-9)
