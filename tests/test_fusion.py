"""The fusion filter's covariance means what it says: consistency on simulated flights."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from firefly_vlp.channel import received_power
from firefly_vlp.evaluate import LEAVE_ONE_OUT, calibrated_logs
from firefly_vlp.localize.fusion import Fusion, _fix_over_height, _fix_xy
from firefly_vlp.scenario import Scenario
from firefly_vlp.testbed import Testbed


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


def _fix_over_height_at(position_m: np.ndarray, std_z_m: float, height_error_m: float) -> tuple:
    """The initialising fix of noiseless powers at ``position_m`` (level receiver), taken with the
    filter's height off by ``height_error_m`` and uncertain by ``std_z_m``."""
    testbed = Testbed.firefly_logs()
    power = received_power(testbed, position_m, np.zeros(3))
    usable = np.ones(testbed.n_leds, dtype=bool)
    x = np.zeros(7)
    x[:3] = [*position_m[:2], position_m[2] + height_error_m]
    cov = np.diag([1.0, 1.0, std_z_m**2, 0.1, 0.1, 0.1, 0.01])
    fix, _ = _fix_xy(testbed, x, power, usable, np.zeros(3))
    return _fix_over_height(testbed, x, cov, power, usable, np.zeros(3), fix), fix


def test_the_fix_over_a_certain_height_is_the_fix_itself() -> None:
    (mean, spread, _), fix = _fix_over_height_at(np.array([1.1, 0.9, 1.0]), 0.0, 0.0)
    np.testing.assert_allclose(mean, fix, atol=1e-9)
    np.testing.assert_allclose(spread, 0.0, atol=1e-12)
    np.testing.assert_allclose(fix, [1.1, 0.9], atol=1e-4)


def test_a_grazing_fix_is_uncertain_and_a_high_one_is_not() -> None:
    """Near the pad every LED is seen at a grazing angle, so the height's uncertainty spreads the
    fix by decimetres; at 1 m the same uncertainty moves it by centimetres."""
    (_, low_spread, _), _ = _fix_over_height_at(np.array([1.05, 1.0, 0.25]), 0.1, 0.0)
    (_, high_spread, _), _ = _fix_over_height_at(np.array([1.05, 1.0, 1.2]), 0.1, 0.0)
    assert np.sqrt(np.trace(high_spread)) < 0.06
    assert np.sqrt(np.trace(low_spread)) > 3 * np.sqrt(np.trace(high_spread))


def test_averaging_over_the_height_brings_a_low_grazing_fix_closer() -> None:
    """The filter's height 10 cm low at take-off (the spin-up dip): the average over its
    uncertainty is nearer the truth than the fix at the low height."""
    truth = np.array([1.05, 1.0, 0.3])
    (mean, spread, _), fix = _fix_over_height_at(truth, 0.12, -0.1)
    assert np.hypot(*(mean - truth[:2])) < np.hypot(*(fix - truth[:2]))
    assert np.sqrt(np.trace(spread)) > np.hypot(*(mean - truth[:2]))
