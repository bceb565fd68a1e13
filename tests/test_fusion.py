"""The fusion filter's covariance means what it says: consistency on simulated flights."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from firefly_vlp.evaluate import LEAVE_ONE_OUT, calibrated_logs
from firefly_vlp.localize.fusion import Fusion, FusionFilter, FusionParams
from firefly_vlp.localize.height import ACCELERATION, ATTITUDE, BAROMETER, event_order
from firefly_vlp.log import FlightLog
from firefly_vlp.scenario import Scenario
from firefly_vlp.synthetic import synthetic_flight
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


def _heights_at_the_barometer(log: FlightLog, params: FusionParams) -> tuple[np.ndarray, np.ndarray]:
    """The filter's height after each barometer sample (and the sample times)."""
    flt = FusionFilter(log.testbed, params, log.takeoff_height_m)
    acc, att, baro, power = log.acceleration, log.attitude, log.barometer, log.power
    heights = []
    for kind, i, _ in zip(*event_order(acc.t_s, att.t_s, baro.t_s, power.t_s), strict=True):
        if kind == ACCELERATION:
            flt.acceleration(float(acc.t_s[i]), acc.values[i])
        elif kind == ATTITUDE:
            flt.attitude(float(att.t_s[i]), att.values[i])
        elif kind == BAROMETER:
            flt.barometer(float(baro.t_s[i]), float(baro.values[i, 0]))
            heights.append(flt.x[2])
        else:
            flt.power(float(power.t_s[i]), power.values[i])
    return baro.t_s, np.array(heights)


def test_the_spin_up_dip_does_not_pull_the_height_below_the_pad() -> None:
    """The simulated barometer dips 2 m as the propellers spin up on the pad.  The pad is a
    floor for the height until the drone has left it: the estimate stays on the pad to 2 cm
    before lift-off; without the floor the dip pulls it 5 cm or more below in some flight."""
    worst_with, worst_without = [], []
    for seed in (1, 2, 3):
        log = synthetic_flight(Testbed.firefly_logs(), np.random.default_rng(seed))
        z0 = log.takeoff_height_m
        assert z0 is not None
        for margin, worst in ((FusionParams().pad_margin_m, worst_with), (0.0, worst_without)):
            t, z = _heights_at_the_barometer(log, FusionParams(pad_margin_m=margin))
            truth = log.truth.interpolate(t)[:, 2]
            on_pad = t < t[np.argmax(truth > z0 + 0.02)]
            assert on_pad.sum() > 20
            worst.append(np.abs(z - truth)[on_pad].max())
            if margin > 0:
                assert z[on_pad].min() >= z0 - 0.001
    assert max(worst_with) < 0.02
    assert max(worst_without) > 0.05
