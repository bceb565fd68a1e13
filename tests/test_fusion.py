"""The fusion filter's covariance means what it says: consistency on simulated flights."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from firefly_vlp.evaluate import LEAVE_ONE_OUT, calibrated_logs
from firefly_vlp.localize.fusion import Fusion
from firefly_vlp.scenario import Scenario


@pytest.mark.slow
def test_fusion_is_consistent_on_the_simulated_real_testbed() -> None:
    """ANEES within a factor of 2 of the 3 position dimensions (issue 5), on the ``firefly-logs``
    scenario calibrated leave-one-flight-out as the real flights are: its LEDs radiate as the real
    ones do, the regime the filter's noise levels were set for."""
    logs = calibrated_logs(Scenario.firefly_logs().simulate(), LEAVE_ONE_OUT)
    nees = np.concatenate([Fusion().run(log).nees(log) for log in logs])
    assert len(nees) > 1000
    assert 1.5 <= nees.mean() <= 6.0
    # Not a few wild epochs behind a good mean: the median is of the same size.
    assert 1.0 <= np.median(nees) <= 6.0


def test_nees_of_a_perfect_estimate_is_zero_and_scales_with_the_covariance() -> None:
    log = Scenario.paper().simulate(flights=1)[0]
    result = Fusion().run(log)
    estimated = np.all(np.isfinite(result.estimates.position_m), axis=-1)[:, None]
    truth = np.where(estimated, log.truth.interpolate(result.estimates.t_s), np.nan)
    perfect = dataclasses.replace(result, estimates=dataclasses.replace(result.estimates, position_m=truth))
    assert len(perfect.nees(log)) > 100
    np.testing.assert_allclose(perfect.nees(log), 0.0, atol=1e-20)
    doubled = dataclasses.replace(result, position_cov_m2=2 * result.position_cov_m2)
    np.testing.assert_allclose(doubled.nees(log), result.nees(log) / 2)
