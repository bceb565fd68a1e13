"""Localizers: exact recovery from noiseless epochs, invariances, causality, held epochs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from conftest import gapped_flight
from firefly_vlp.channel import parallel_distance, received_power
from firefly_vlp.flight import PaperRoute
from firefly_vlp.localize import (
    METHODS,
    Fusion,
    FusionSmoother,
    get_localizer,
    indirect_h_fix,
    is_causal,
    linear_ls_2d,
    ml_2d,
)
from firefly_vlp.localize.base import STATUS_HELD, STATUS_NONE, STATUS_OK
from firefly_vlp.localize.fusion import STATUS_DEGRADED
from firefly_vlp.localize.indirect_h import IndirectHParams
from firefly_vlp.log import Stream
from firefly_vlp.simulate.direct_readings import DirectReadings
from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight
from firefly_vlp.testbed import Testbed

#: The paper's testbed read by the direct-readings receiver (no receiver chain).
PAPER_DIRECT = SimulationParams(testbed=Testbed.paper(), receiver=DirectReadings())


def _positions(n: int, seed: int, z_grid_mm: bool = False) -> np.ndarray:
    rng = np.random.default_rng(seed)
    pos = rng.uniform([0.4, 0.4, 0.6], [1.6, 1.6, 1.8], size=(n, 3))
    if z_grid_mm:
        pos[:, 2] = np.round(pos[:, 2], 3)
    return pos


def test_linear_ls_recovers_exact_ranges() -> None:
    testbed = Testbed.paper()
    pos = _positions(30, 0)
    anchors = testbed.led_positions_m[:, :2]
    r2 = np.sum((pos[:, None, :2] - anchors) ** 2, axis=-1)
    np.testing.assert_allclose(linear_ls_2d(anchors, r2, np.ones_like(r2, bool)), pos[:, :2], atol=1e-12)
    three = np.ones_like(r2, bool)
    three[:, 1] = False
    np.testing.assert_allclose(linear_ls_2d(anchors, r2, three), pos[:, :2], atol=1e-12)
    two = three.copy()
    two[:, 2] = False
    assert np.all(np.isnan(linear_ls_2d(anchors, r2, two)))


#: Diffuse terms of the size the real flights show (channel eq. 1b): 0.1-0.4 µW.
DIFFUSE_W = (3e-7, 2e-7, 4e-7, 1e-7)


@pytest.mark.parametrize("diffuse", [False, True])
@pytest.mark.parametrize("tilted", [False, True])
def test_ml_2d_recovers_the_exact_position_from_noiseless_powers(tilted: bool, diffuse: bool) -> None:
    # Noiseless powers are those of a receiver that leaks nothing between LEDs: with the
    # firmware's crosstalk believed, the far LEDs' exact (leak-free) readings would count as
    # mostly leakage, and two LEDs alone leave the 2D fix ambiguous.
    logs = Testbed.firefly_logs()
    testbed = dataclasses.replace(logs, noise=dataclasses.replace(logs.noise, crosstalk=()))
    testbed = testbed.with_diffuse_powers(DIFFUSE_W) if diffuse else testbed
    pos = _positions(40, 1)
    att = np.radians(np.random.default_rng(2).uniform(-7, 7, size=(40, 3))) if tilted else None
    power = received_power(testbed, pos, att)
    start = pos[:, :2] + np.random.default_rng(3).normal(0, 0.05, size=(40, 2))
    sol = ml_2d(testbed, power, np.ones_like(power, bool), pos[:, 2], start, att)
    np.testing.assert_allclose(sol.xy_m, pos[:, :2], atol=1e-7)
    assert np.all(sol.evals > 1)


@pytest.mark.parametrize(("coarse", "diffuse"), [(None, False), (0.01, False), (0.01, True)])
def test_indirect_h_recovers_the_exact_position_from_noiseless_level_epochs(
    coarse: float | None, diffuse: bool
) -> None:
    testbed = Testbed.paper().with_diffuse_powers(DIFFUSE_W) if diffuse else Testbed.paper()
    pos = _positions(25, 4, z_grid_mm=True)
    power = received_power(testbed, pos)
    fix, evals = indirect_h_fix(testbed, power, IndirectHParams(coarse_step_m=coarse))
    np.testing.assert_allclose(fix, pos, atol=1e-9)
    assert np.all(evals == (2000 if coarse is None else 200 + 3 * 21))


@pytest.mark.parametrize("diffuse", [False, True])
def test_firefly_steps_two_and_three_recover_exact_xy_at_the_true_height(diffuse: bool) -> None:
    """With the height known, the parallel start plus tilt-aware ML lands on the truth (also
    with a diffuse term, eq. 1b: the inversions take it out, the solve models it)."""
    testbed = Testbed.firefly_logs().with_diffuse_powers(DIFFUSE_W) if diffuse else Testbed.firefly_logs()
    pos = _positions(30, 5)
    att = np.radians(np.random.default_rng(6).uniform(-7, 7, size=(30, 3)))
    power = received_power(testbed, pos, att)
    d = parallel_distance(testbed, power, pos[:, 2])
    start = linear_ls_2d(testbed.led_positions_m[:, :2], d**2 - pos[:, 2:3] ** 2, np.ones_like(d, bool))
    usable = np.ones_like(power, bool)
    first = ml_2d(testbed, power, usable, pos[:, 2], start)
    second = ml_2d(testbed, power, usable, pos[:, 2], first.xy_m, att)
    assert np.max(np.linalg.norm(first.xy_m - pos[:, :2], axis=-1)) > 1e-4  # tilt matters...
    np.testing.assert_allclose(second.xy_m, pos[:, :2], atol=1e-7)  # ...and is corrected


def _noiseless_flight(testbed: Testbed):
    return simulate_flight(
        SimulationParams(testbed=testbed, receiver=DirectReadings()).noiseless(),
        PaperRoute(),
        np.random.default_rng(0),
    )


def test_firefly_tracks_a_noiseless_flight_closely() -> None:
    log = _noiseless_flight(Testbed.paper())
    est = get_localizer("firefly").locate(log)
    truth = log.truth.interpolate(est.t_s)
    err = np.linalg.norm(est.position_m - truth, axis=-1)
    flying = truth[:, 2] > 0.25
    # Only the height filter's lag is left (the barometer's moving average delays it).
    assert np.mean(err[flying]) < 0.04
    assert np.all(est.status == STATUS_OK)


def _permuted_log(log, order):
    testbed = log.testbed.permuted(order)
    return dataclasses.replace(log, testbed=testbed, power=Stream(log.power.t_s, log.power.values[:, order]))


@pytest.mark.parametrize("method", list(METHODS))
def test_permuting_leds_changes_nothing(method: str) -> None:
    log = simulate_flight(PAPER_DIRECT, PaperRoute(), np.random.default_rng(7))
    est = get_localizer(method).locate(log)
    other = get_localizer(method).locate(_permuted_log(log, [3, 1, 0, 2]))
    np.testing.assert_allclose(other.position_m, est.position_m, atol=1e-9)


@pytest.mark.parametrize("method", list(METHODS))
def test_localizers_are_causal_unless_they_say_not(method: str) -> None:
    log = simulate_flight(PAPER_DIRECT, PaperRoute(), np.random.default_rng(8))
    full = get_localizer(method).locate(log)
    for cut in (6.05, 11.3):
        part = get_localizer(method).locate(log.until(cut))
        n = len(part)
        assert n == np.sum(log.power.t_s <= cut)
        np.testing.assert_array_equal(part.status, full.status[:n])
        if is_causal(get_localizer(method)):
            np.testing.assert_array_equal(part.position_m, full.position_m[:n])
        else:  # what comes after the cut moves the estimates before it
            assert np.nanmax(np.abs(part.position_m - full.position_m[:n])) > 1e-3


@pytest.mark.parametrize("method", list(METHODS))
def test_epochs_with_fewer_than_three_leds_are_held_not_crashed(method: str) -> None:
    log, gapped, t, gap = gapped_flight()
    est = get_localizer(method).locate(gapped)
    assert len(est) == len(t)
    if isinstance(get_localizer(method), Fusion | FusionSmoother):
        # it keeps estimating through the gap, from the IMU and the barometer
        assert np.all(est.status[gap] == STATUS_DEGRADED)
        assert np.all(np.isfinite(est.position_m[gap]))
        assert np.all(est.status[t < 0.35] == STATUS_NONE)
        # Back to "ok" after the gap while flying; on the pad the LEDs are seen beyond the angle
        # the filter trusts, and fewer than three count.
        flying = log.truth.latest(t)[:, 2] > 0.5
        assert np.all(est.status[(t >= 9.5) & flying] == STATUS_OK)
        return
    assert np.all(est.status[gap] == STATUS_HELD)
    assert np.all(est.n_leds[gap] == 2)
    assert np.all(est.status[t < 0.35] == STATUS_NONE)
    assert np.all(np.isnan(est.position_m[t < 0.35]))
    last_before = np.flatnonzero(t <= 8.0)[-1]
    np.testing.assert_array_equal(est.position_m[gap], np.repeat(est.position_m[[last_before]], gap.sum(), 0))
    # Fresh fixes again in the air; Firefly's are "degraded" where its screen holds the landing's
    # dip out, and on the pad after landing PSO's fixes (its box starts above the pad) explain
    # no reading: held.
    flying = log.truth.latest(t)[:, 2] > 0.25
    assert np.all(np.isin(est.status[(t >= 9.0) & flying], [STATUS_OK, STATUS_DEGRADED]))
    assert np.mean(est.status[(t >= 9.0) & flying] == STATUS_OK) > 0.9


def test_a_clipped_led_still_leaks_into_the_other_readings() -> None:
    """A clipped reading is not a measurement, but its light is there: the other LEDs' readings
    beside it are weighted as readings beside a bright LED, so they count for less than when
    the bright LED is simply missing (nearly the same fix, a smaller cost)."""
    testbed = Testbed.firefly_logs()
    position = np.array([0.6, 1.0, 1.2])
    power = received_power(testbed, position)[None] * np.exp([[0.0, 0.2, -0.2, 0.1]])  # model errors
    clipped = power.copy()
    clipped[0, 0] = 2 * testbed.noise.saturation_w[0]
    missing = power.copy()
    missing[0, 0] = np.nan
    start = np.array([[0.5, 1.1]])
    z = position[2:]
    with_leak = ml_2d(testbed, clipped, testbed.noise.usable(clipped), z, start)
    without = ml_2d(testbed, missing, testbed.noise.usable(missing), z, start)
    assert not testbed.noise.usable(clipped)[0, 0]
    np.testing.assert_allclose(with_leak.xy_m, without.xy_m, atol=0.05)
    assert with_leak.cost[0] < 0.9 * without.cost[0]


def test_readings_the_rooms_diffuse_light_explains_make_no_fix() -> None:
    # Channel eq. 1b: a reading at or below its LED's diffuse term has no line of sight in it
    # (the photodiode near the pad on the real flights): it does not count towards a fix.
    from firefly_vlp.localize.base import measured, screened_fixes

    testbed = Testbed.firefly_logs().with_diffuse_powers(DIFFUSE_W)
    pos = _positions(5, 7)
    seen = received_power(testbed, pos, np.zeros((5, 3)))
    swamped = np.broadcast_to(np.array(DIFFUSE_W), (5, 4))
    assert measured(testbed, seen).all() and not measured(testbed, swamped).any()
    assert np.isfinite(screened_fixes(testbed, seen, pos)).all()
    assert np.isnan(screened_fixes(testbed, swamped, pos)).all()
