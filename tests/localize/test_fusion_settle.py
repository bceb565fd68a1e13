"""Fusion's barometer offset once the barometer's zero has settled in flight (fusion.settle)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from firefly_vlp.analysis.evaluate import score
from firefly_vlp.errors import InputError
from firefly_vlp.flight import Quadrotor, SensorSuite
from firefly_vlp.flight.waypoints import WaypointTrajectory
from firefly_vlp.localize import get_localizer
from firefly_vlp.localize.fusion import FusionParams
from firefly_vlp.localize.fusion.settle import offset_walk_density
from firefly_vlp.log import FlightLog
from firefly_vlp.simulate.direct_readings import DirectReadings
from firefly_vlp.simulate.scenario import Scenario
from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight

#: Lift-off (s) of the flight below.
LIFTOFF_S = 3.0


@pytest.fixture(scope="module")
def climbing_uncalibrated() -> FlightLog:
    """70 s of loops (0.4 m radius) over the firefly-logs LEDs, climbing in 0.3 m steps every
    12 s from 0.5 to 1.7 m, as Bitcraze's uSD flight does, with an exact barometer (the
    accelerometer as simulated: its noise and the motors' vibration, by which the lift-off
    detector tells spin-up).  The estimators believe the testbed's nominal LEDs (Lambertian
    order 14, gain 1) while the LEDs radiate as the real ones (orders 6.5-7.7, gains 0.32-0.62):
    an uncalibrated testbed, whose powers' height is biased by an amount that changes with
    height."""
    lit = Scenario.firefly_logs().params
    centre = lit.testbed.led_positions_m[:, :2].mean(axis=0)
    t = np.arange(6.0, 70.0, 0.5)
    phase = 2 * np.pi * (t - 6.0) / 16.0
    height = np.clip(0.5 + 0.3 * np.floor((t - 8.0) / 12.0 + 1), 0.5, 1.7)
    loop = np.column_stack([centre[0] + 0.4 * np.cos(phase), centre[1] + 0.4 * np.sin(phase), height])
    pad = [centre[0] + 0.4, centre[1], 0.2]
    track = WaypointTrajectory(
        t_s=np.concatenate([[0.0, LIFTOFF_S], t]), position_m=np.vstack([pad, pad, loop])
    )
    params = SimulationParams(
        testbed=lit.testbed,
        true_testbed=lit.true_testbed,
        receiver=DirectReadings(log_std=0.05),
        quadrotor=Quadrotor.ideal(),
        sensors=dataclasses.replace(SensorSuite.noiseless(), accelerometer=SensorSuite().accelerometer),
    )
    return simulate_flight(params, track, np.random.default_rng(3), name="climbing-uncalibrated")


def test_the_density_is_the_early_one_until_the_zero_has_settled() -> None:
    prm = FusionParams()
    assert offset_walk_density(prm, math.nan) == prm.baro_drift_std_m_per_sqrt_s  # not airborne
    assert offset_walk_density(prm, prm.baro_settle_s - 0.1) == prm.baro_drift_std_m_per_sqrt_s
    assert offset_walk_density(prm, prm.baro_settle_s) == prm.baro_settled_drift_std_m_per_sqrt_s
    never = FusionParams(baro_settle_s=math.inf)
    assert offset_walk_density(never, 1e6) == never.baro_drift_std_m_per_sqrt_s
    with pytest.raises(InputError, match="baro_settle_s"):
        FusionParams(baro_settle_s=-1.0)


def test_a_settled_barometer_holds_the_height_a_wrong_led_model_misreads(
    climbing_uncalibrated: FlightLog,
) -> None:
    log = climbing_uncalibrated
    settled = score(get_localizer("fusion").locate(log), log)
    walking = score(get_localizer("fusion", baro_settle_s=math.inf).locate(log), log)
    # The same filter until the zero settles (lift-off is told within 0.5 s): the same estimates.
    early = settled.t_s < LIFTOFF_S + FusionParams().baro_settle_s
    np.testing.assert_array_equal(settled.error_xyz_m[early], walking.error_xyz_m[early])
    # Later, higher up, the walking offset takes the LED model's growing height error in; the
    # settled one keeps more of the barometer's height (measured: 35 against 55 cm after 40 s).
    late = settled.t_s > 40.0
    walked = np.abs(walking.height_error_m[late]).mean()
    held = np.abs(settled.height_error_m[late]).mean()
    assert walked > 0.3
    assert held < 0.8 * walked


def test_without_a_take_off_height_the_offset_keeps_walking(climbing_uncalibrated: FlightLog) -> None:
    # No lift-off to start the clock from, and the offset must be learnt from the powers alone.
    log = dataclasses.replace(climbing_uncalibrated, takeoff_height_m=None)
    default = get_localizer("fusion").locate(log)
    walking = get_localizer("fusion", baro_settle_s=math.inf).locate(log)
    np.testing.assert_array_equal(default.position_m, walking.position_m)
