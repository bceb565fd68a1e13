"""The fusion filter's covariance means what it says: consistency on simulated flights."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from firefly_vlp.analysis.consistency import consistency
from firefly_vlp.analysis.evaluate import LEAVE_ONE_OUT, calibrated_logs
from firefly_vlp.flight import PaperRoute
from firefly_vlp.io.estimates import read_estimates, write_estimates
from firefly_vlp.localize.fusion import Fusion, FusionFilter, FusionParams, FusionStream
from firefly_vlp.localize.streaming import replay
from firefly_vlp.log import FlightLog, Stream
from firefly_vlp.simulate.direct_readings import DirectReadings
from firefly_vlp.simulate.scenario import Scenario
from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight
from firefly_vlp.testbed import Testbed

#: The paper's testbed read by the direct-readings receiver (no receiver chain).
PAPER_DIRECT = SimulationParams(testbed=Testbed.paper(), receiver=DirectReadings())
#: The logs' testbed read by the direct-readings receiver (no receiver chain).
LOGS_DIRECT = SimulationParams(testbed=Testbed.firefly_logs(), receiver=DirectReadings())


class _HeightsAtBarometer(FusionStream):
    """Fusion's streaming form, keeping the filter's height after each barometer sample."""

    heights: list[float]

    def _on_barometer(self, t_s: float, altitude_m: np.ndarray) -> None:
        super()._on_barometer(t_s, altitude_m)
        self.heights.append(float(self.filter.x[2]))


def _heights_at_barometer(flt: FusionFilter, log: FlightLog) -> list[float]:
    """The filter's height after each of ``log``'s barometer samples, the log replayed through it."""
    stream = _HeightsAtBarometer(Fusion(), log.testbed, flt)
    stream.heights = []
    replay(log, stream)
    return stream.heights


@pytest.mark.slow
def test_fusion_is_consistent_on_the_simulated_real_testbed() -> None:
    """ANEES within a factor of 2 of the 3 position dimensions (issue 5), on the ``firefly-logs``
    scenario calibrated leave-one-flight-out as the real flights are: its LEDs radiate as the real
    ones do, the regime the filter's noise levels were set for.  The NEES is the package's one
    (:func:`~firefly_vlp.analysis.consistency.consistency`, from the σ the estimates carry)."""
    logs = calibrated_logs(Scenario.firefly_logs().simulate(), LEAVE_ONE_OUT)
    per_flight = [consistency(Fusion().locate(log), log) for log in logs]
    nees = np.concatenate([c.nees for c in per_flight if c is not None])
    assert len(per_flight) == 8 and all(c is not None for c in per_flight)
    assert len(nees) > 1000
    assert 1.5 <= nees.mean() <= 6.0
    # Not a few wild epochs behind a good mean: the median is of the same size.
    assert 1.0 <= np.median(nees) <= 6.0


def test_fusions_sigma_is_its_covariance_and_its_nees_what_the_estimates_file_gives(tmp_path: Path) -> None:
    """The σ fusion's estimates carry is the square root of its covariance's diagonal, so the
    NEES from them is zero for a perfect estimate and a quarter for σ doubled; and read back
    from the estimates file it is the same NEES, bit for bit."""
    log = Scenario.paper().simulate(flights=1)[0]
    result = Fusion().run(log)
    est = result.estimates
    assert est.sigma_m is not None
    np.testing.assert_array_equal(est.sigma_m, np.sqrt(np.diagonal(result.position_cov_m2, axis1=1, axis2=2)))
    c = consistency(est, log)
    assert c is not None and len(c.nees) > 100
    fixed = np.all(np.isfinite(est.position_m), axis=-1)[:, None]
    truth = np.where(fixed, log.truth.interpolate(est.t_s), np.nan)
    perfect = consistency(dataclasses.replace(est, position_m=truth), log)
    assert perfect is not None
    np.testing.assert_array_equal(perfect.t_s, c.t_s)
    np.testing.assert_allclose(perfect.nees, 0.0, atol=1e-20)
    doubled = consistency(dataclasses.replace(est, sigma_m=2 * est.sigma_m), log)
    assert doubled is not None
    np.testing.assert_allclose(doubled.nees, c.nees / 4, rtol=1e-12)
    back = consistency(read_estimates(write_estimates(est, tmp_path / "fusion.csv")), log)
    assert back is not None
    np.testing.assert_array_equal(back.nees, c.nees)


def test_the_spin_up_dip_does_not_pull_the_height_below_the_pad() -> None:
    """The simulated barometer dips 2 m as the propellers spin up on the pad.  The pad bounds the
    height until the drone has left it (told by the lift-off detector): the estimate stays on
    the pad within the stated take-off height's uncertainty (``initial_z_std_m``, 0.1 m; 3.8-6.3
    cm here, the barometer's wander moving the height within its prior, as the pad's speed is
    held but not its height), where without the pad the dip pulls it 7-18 cm off; the dip does
    not come back after lift-off through the barometer's offset (the first 2 s of the climb are
    no worse than without the pad, and within 20 cm: 6-15 cm here, where holding the height on
    the pad, and the estimate's old rule, gave 4-5 cm on these flights but 15.74 and 15.25 cm
    against 15.09 cm mean on the real t1-t4), and the bound lets go once the drone has climbed."""
    on_pad_error = {True: [], False: []}
    for seed in (1, 2, 3):
        log = simulate_flight(LOGS_DIRECT, PaperRoute(), np.random.default_rng(seed))
        z0 = log.takeoff_height_m
        assert z0 is not None
        climb_error = {}
        for with_pad in (True, False):
            # Without: neither the lift-off detector's pad nor the estimate's (margin 0).
            params = (
                FusionParams() if with_pad else FusionParams(use_liftoff_detector=False, pad_margin_m=0.0)
            )
            flt = FusionFilter(log.testbed, params, z0)
            heights = _heights_at_barometer(flt, log)
            t = log.barometer.t_s
            error = np.abs(np.array(heights) - log.truth.interpolate(t)[:, 2])
            lift_off = t[np.argmax(log.truth.interpolate(t)[:, 2] > z0 + 0.02)]
            on_pad, climb = t < lift_off, (t >= lift_off) & (t < lift_off + 2.0)
            assert on_pad.sum() > 20
            on_pad_error[with_pad].append(error[on_pad].max())
            climb_error[with_pad] = error[climb].max()
            assert not flt.on_pad
        assert climb_error[True] <= climb_error[False] and climb_error[True] < 0.2
        assert on_pad_error[True][-1] < on_pad_error[False][-1]
    assert max(on_pad_error[True]) < 0.1
    assert max(on_pad_error[False]) > 0.1


@pytest.mark.parametrize("step_m", [1.0, -1.0])
def test_a_barometer_step_on_the_pad_is_a_step_not_an_outage(step_m: float) -> None:
    """The barometer's zero steps by 1 m 2 s before lift-off.  A step down puts every sample
    below the pad, where the dip's samples are dropped: after a suspect spell's length of them
    the filter takes them for a step in its zero, as it does in flight, and the height stays
    within 25 cm through the climb and the rest of the flight (a barometer left out until
    lift-off let it run 0.6 m off)."""
    for seed in (1, 2, 3):
        log = simulate_flight(LOGS_DIRECT, PaperRoute(), np.random.default_rng(seed))
        b = log.barometer
        stepped = Stream(b.t_s, b.values + np.where(b.t_s >= 1.0, step_m, 0.0)[:, None])
        faulty = dataclasses.replace(log, barometer=stepped)
        flt = FusionFilter(faulty.testbed, FusionParams(), faulty.takeoff_height_m)
        heights = np.array(_heights_at_barometer(flt, faulty))
        error = np.abs(heights - log.truth.interpolate(b.t_s)[:, 2])
        assert error[b.t_s > 3.0].max() < 0.25


@pytest.mark.parametrize("every_epoch", [False, True])
def test_a_filter_knocked_off_horizontally_finds_its_way_back(every_epoch: bool) -> None:
    """Its own 2D fix runs only where needed (``fix_every_epoch=False``: a fraction of the
    evaluations), yet a filter whose horizontal state is knocked 1.5 m off mid-flight is caught
    (the LEDs it mispredicts are gated out, its own fix lies apart) and re-initialised: within
    a second it is back within 0.3 m of the truth, as when the fix runs at every epoch."""
    log = simulate_flight(PAPER_DIRECT, PaperRoute(), np.random.default_rng(21))
    prm = FusionParams(fix_every_epoch=every_epoch)
    stream = Fusion(params=prm).streaming(log.testbed, log.takeoff_height_m)
    assert log.power is not None and log.truth is not None
    knock_t = float(log.power.t_s[len(log.power) // 2])
    errors, evals, knocked = [], [], False
    for event in log.events(stream.reads):
        fix = stream.take(event.stream, event.t_s, event.values)
        if fix is None:
            continue
        t = fix.t_s
        if not knocked and t >= knock_t:
            x = stream.filter.x
            x[0] += 1.5 if x[0] < 1.0 else -1.5
            knocked = True
        evals.append(fix.evals)
        if t > knock_t:
            errors.append(
                (t - knock_t, float(np.linalg.norm(fix.position_m[:2] - log.truth.interpolate([t])[0, :2])))
            )
    assert max(e for dt, e in errors if dt < 0.3) > 0.5  # it was knocked off
    assert max(e for dt, e in errors if 1.0 <= dt <= 2.0) < 0.3  # and is back
    if not every_epoch:
        full = Fusion(params=FusionParams(fix_every_epoch=True)).locate(log).evals_per_fix
        assert np.mean(evals) < 0.5 * full


def test_the_barometer_error_states_are_sized_by_the_parameters_and_reduce_to_the_nine(
    synthetic_log: FlightLog,
) -> None:
    """Off (the default) the filter has nine states; on, eleven (the offset's drift rate and
    the barometer's wander).  With both spreads negligible the eleven-state filter is the
    nine-state one: the same estimates to well below a millimetre."""
    off = FusionParams()
    negligible = FusionParams(baro_rate_std_mps=1e-9, baro_wander_std_m=1e-9, baro_states_need_diffuse=False)
    assert FusionFilter(synthetic_log.testbed, off, 0.2).x.shape == (9,)
    assert FusionFilter(synthetic_log.testbed, negligible, 0.2).cov.shape == (11, 11)
    nine = Fusion(params=off).locate(synthetic_log)
    eleven = Fusion(params=negligible).locate(synthetic_log)
    assert np.array_equal(nine.status, eleven.status)
    np.testing.assert_allclose(eleven.position_m, nine.position_m, atol=1e-6)


def test_the_barometer_error_states_need_a_diffuse_term_in_the_leds_model() -> None:
    """The states are taken only on a testbed whose LEDs carry a diffuse term (a channel
    calibrated beyond the bare Lambertian, whose height bias the drift rate would integrate),
    unless ``baro_states_need_diffuse`` is False."""
    bare = Testbed.firefly_logs()
    diffuse = bare.with_diffuse_powers(np.full(bare.n_leds, 1e-7))
    on = FusionParams(baro_rate_std_mps=0.018, baro_wander_std_m=0.107)
    assert FusionFilter(bare, on, 0.2).x.shape == (9,)
    assert FusionFilter(diffuse, on, 0.2).x.shape == (11,)
    assert FusionFilter(bare, dataclasses.replace(on, baro_states_need_diffuse=False), 0.2).x.shape == (11,)
