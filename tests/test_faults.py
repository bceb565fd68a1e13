"""Faults real flights have, injected into a real flight: estimators keep going and recover.

Each test compares the 3D error during and after the fault with the same estimator's error on
the clean flight over the same window (calibration fitted on the other flights).
"""

from __future__ import annotations

import dataclasses
import os
import warnings
from pathlib import Path

import numpy as np
import pytest

from firefly_vlp.calibrate import fit_calibration
from firefly_vlp.evaluate import Errors, score
from firefly_vlp.io import read_firefly_mat
from firefly_vlp.localize import fusion as fusion_module
from firefly_vlp.localize import get_localizer
from firefly_vlp.localize.base import STATUS_OK
from firefly_vlp.log import FlightLog, Stream

FLIGHTS = Path(
    os.environ.get("FIREFLY_FLIGHTS_DIR", Path(__file__).parents[1] / "../shared/data/firefly-flights")
)
PATHS = sorted(FLIGHTS.glob("logcurve_t*.mat")) if FLIGHTS.is_dir() else []
pytestmark = [
    pytest.mark.skipif(len(PATHS) != 8, reason=f"the eight real Firefly logs are not in {FLIGHTS}"),
    pytest.mark.slow,
]
FAULT_START_S = 10.0  # after take-off, in the loop


@pytest.fixture(scope="module")
def flight() -> FlightLog:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        logs = [read_firefly_mat(p) for p in PATHS]
    calibration = fit_calibration(logs[1:], fit_order=True)
    return logs[0].with_testbed(calibration.apply(logs[0].testbed))


def _window_mean(errors: Errors, start: float, end: float) -> float:
    inside = (errors.t_s >= start) & (errors.t_s < end)
    assert inside.sum() >= 5
    return float(errors.error_m[inside].mean())


def _check(
    method: str, clean: FlightLog, faulty: FlightLog, fault_end_s: float, during: tuple[float, float]
) -> None:
    localizer = get_localizer(method)
    e_clean, e_fault = score(localizer.locate(clean), clean), score(localizer.locate(faulty), clean)
    estimates = localizer.locate(faulty)
    assert len(estimates) == len(faulty.power)
    assert np.all(np.isfinite(estimates.position_m[estimates.t_s > clean.power.t_s[0] + 5]))
    assert _window_mean(e_fault, *during) <= 2.0 * _window_mean(e_clean, *during)
    after = (fault_end_s + 2.0, fault_end_s + 5.0)
    assert _window_mean(e_fault, *after) <= 1.1 * _window_mean(e_clean, *after)


@pytest.mark.parametrize("reading", ["missing", "zero", "saturated"])
@pytest.mark.parametrize("method", ["fusion", "firefly", "indirect-h", "pso"])
def test_one_led_dropped_for_five_seconds(flight: FlightLog, method: str, reading: str) -> None:
    """LED 2 gives no reading (occluded, off), a zero one (below the noise), or one clipped at
    the receiver's rail (its ceiling, ``Noise.saturation_w``) for 5 s."""
    t = flight.power.t_s
    t0 = t[0] + FAULT_START_S
    power = flight.power.values.copy()
    dropped = (t >= t0) & (t < t0 + 5.0)
    ceiling = flight.testbed.noise.saturation_w[1]
    power[dropped, 1] = {"missing": np.nan, "zero": 0.0, "saturated": ceiling}[reading]
    faulty = dataclasses.replace(flight, power=Stream(t, power))
    _check(method, flight, faulty, t0 + 5.0, (t0, t0 + 5.0))
    estimates = get_localizer(method).locate(faulty)
    assert np.all(estimates.n_leds[dropped] == 3)


@pytest.mark.parametrize("step_m", [1.0, -1.0])
def test_barometer_step_of_one_metre(flight: FlightLog, step_m: float) -> None:
    b = flight.barometer
    t0 = flight.power.t_s[0] + FAULT_START_S
    faulty = dataclasses.replace(
        flight, barometer=Stream(b.t_s, b.values + np.where(b.t_s >= t0, step_m, 0.0)[:, None])
    )
    # A step does not end: the fault is taken to last the 2 s the filter needs to call it a step.
    _check("fusion", flight, faulty, t0 + 2.0, (t0, t0 + 5.0))


@pytest.mark.parametrize("method", ["fusion", "firefly", "indirect-h", "pso"])
def test_two_second_gap_in_the_power_stream(flight: FlightLog, method: str) -> None:
    t = flight.power.t_s
    t0 = t[0] + FAULT_START_S
    keep = ~((t >= t0) & (t < t0 + 2.0))
    faulty = dataclasses.replace(flight, power=Stream(t[keep], flight.power.values[keep]))
    # No readings, no estimates in the gap: "during" is the first second after it.
    _check(method, flight, faulty, t0 + 2.0, (t0 + 2.0, t0 + 3.0))
    estimates = get_localizer(method).locate(faulty)
    assert estimates.status[np.searchsorted(estimates.t_s, t0 + 2.0)] in (STATUS_OK, "degraded")


@pytest.mark.parametrize("kind", ["one-sided", "burst"])
@pytest.mark.parametrize("method", ["fusion", "firefly"])
def test_accelerometer_spike(flight: FlightLog, method: str, kind: str) -> None:
    """A knock: +30 m/s² upward for two samples (40 ms), or a 0.2 s burst of ±30 m/s² on every
    axis (a rattling frame, a clipped sensor)."""
    a = flight.acceleration
    t0 = flight.power.t_s[0] + FAULT_START_S
    length = 0.2 if kind == "burst" else 0.03
    spike = (a.t_s >= t0) & (a.t_s < t0 + length)
    values = a.values.copy()
    if kind == "burst":
        values[spike] += np.where(np.arange(spike.sum()) % 2 == 0, 30.0, -30.0)[:, None]
    else:
        values[spike, 2] += 30.0
    faulty = dataclasses.replace(flight, acceleration=Stream(a.t_s, values))
    _check(method, flight, faulty, t0 + length, (t0, t0 + 2.2))


@pytest.mark.parametrize("stream", ["acceleration", "barometer"])
@pytest.mark.parametrize("method", ["fusion", "firefly"])
def test_two_second_gap_in_a_sensor_stream(flight: FlightLog, method: str, stream: str) -> None:
    s = getattr(flight, stream)
    t0 = flight.power.t_s[0] + FAULT_START_S
    keep = ~((s.t_s >= t0) & (s.t_s < t0 + 2.0))
    faulty = dataclasses.replace(flight, **{stream: Stream(s.t_s[keep], s.values[keep])})
    _check(method, flight, faulty, t0 + 2.0, (t0, t0 + 2.0))


def test_a_knock_that_runs_fusions_height_off_is_caught_by_the_leds(
    flight: FlightLog, monkeypatch: pytest.MonkeyPatch
) -> None:
    """+10 m/s² upward for 0.2 s: the height runs off and gates the barometer out.  After 2 s of
    disagreement the LEDs side with the barometer, the height is reset to it (not the barometer
    re-anchored to the runaway height), and the error comes back to the clean flight's."""
    resets = []
    original = fusion_module._height_reset
    monkeypatch.setattr(fusion_module, "_height_reset", lambda *a: resets.append(1) or original(*a))
    a = flight.acceleration
    t0 = flight.power.t_s[0] + FAULT_START_S
    values = a.values.copy()
    values[(a.t_s >= t0) & (a.t_s < t0 + 0.2), 2] += 10.0
    faulty = dataclasses.replace(flight, acceleration=Stream(a.t_s, values))
    localizer = get_localizer("fusion")
    e_clean, e_fault = score(localizer.locate(flight), flight), score(localizer.locate(faulty), flight)
    assert resets  # the LEDs arbitrated for the barometer
    assert _window_mean(e_fault, t0 + 7.0, t0 + 11.0) <= 1.1 * _window_mean(e_clean, t0 + 7.0, t0 + 11.0)
