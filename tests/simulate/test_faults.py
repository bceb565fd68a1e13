"""Faults real flights have, injected into a real flight: estimators keep going and recover.

Each test compares the 3D error during and after the fault with the same estimator's error on
the clean flight over the same window (calibration fitted on the other flights).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest

from firefly_vlp.analysis.calibrate import fit_calibration
from firefly_vlp.analysis.evaluate import Errors, score
from firefly_vlp.localize import get_localizer
from firefly_vlp.localize.base import STATUS_DEGRADED, STATUS_OK, Estimates
from firefly_vlp.log import FlightLog, Stream
from firefly_vlp.simulate.faults import FAULTS, fault_end, inject, recovery

FLIGHTS = Path(
    os.environ.get("FIREFLY_FLIGHTS_DIR", Path(__file__).parents[2] / "../shared/data/firefly-flights")
)
PATHS = sorted(FLIGHTS.glob("logcurve_t*.mat")) if FLIGHTS.is_dir() else []
pytestmark = [
    pytest.mark.skipif(len(PATHS) != 8, reason=f"the eight real Firefly logs are not in {FLIGHTS}"),
    pytest.mark.slow,
]
FAULT_START_S = 10.0  # after take-off, in the loop


@pytest.fixture(scope="module")
def flight(real_logs: dict[str, FlightLog]) -> FlightLog:
    logs = list(real_logs.values())
    calibration = fit_calibration(logs[1:], fit_order=True)
    return logs[0].with_testbed(calibration.apply(logs[0].testbed))


def _window_mean(errors: Errors, start: float, end: float) -> float:
    inside = (errors.t_s >= start) & (errors.t_s < end)
    assert inside.sum() >= 5
    return float(errors.error_m[inside].mean())


#: Each method's errors on the clean, calibrated flight (the same for every reading's test).
_clean_errors: dict[str, Errors] = {}


def _check(
    method: str, clean: FlightLog, faulty: FlightLog, fault_end_s: float, during: tuple[float, float]
) -> Estimates:
    """Check ``method`` on ``faulty`` against ``clean``; its estimates on ``faulty``."""
    localizer = get_localizer(method)
    if method not in _clean_errors:
        _clean_errors[method] = score(localizer.locate(clean), clean)
    estimates = localizer.locate(faulty)
    e_clean, e_fault = _clean_errors[method], score(estimates, clean)
    assert len(estimates) == len(faulty.power)
    assert np.all(np.isfinite(estimates.position_m[estimates.t_s > clean.power.t_s[0] + 5]))
    assert _window_mean(e_fault, *during) <= 2.0 * _window_mean(e_clean, *during)
    after = (fault_end_s + 2.0, fault_end_s + 5.0)
    assert _window_mean(e_fault, *after) <= 1.1 * _window_mean(e_clean, *after)
    return estimates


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
    estimates = _check(method, flight, faulty, t0 + 5.0, (t0, t0 + 5.0))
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


def test_a_knock_that_runs_fusions_height_off_is_caught_by_the_leds(flight: FlightLog) -> None:
    """+10 m/s² upward for 0.2 s (below the 3 g a sample must pass to be refused): the height
    runs off and gates the barometer out.  The LEDs pull it back, and the barometer's suspect
    spell ends once its readings are nearer the filter's height than the spell's own level (a
    reset to the barometer's height, which the LEDs arbitrated before that rule, is not needed
    any more); the error comes back to the clean flight's."""
    a = flight.acceleration
    t0 = flight.power.t_s[0] + FAULT_START_S
    values = a.values.copy()
    values[(a.t_s >= t0) & (a.t_s < t0 + 0.2), 2] += 10.0
    faulty = dataclasses.replace(flight, acceleration=Stream(a.t_s, values))
    localizer = get_localizer("fusion")
    e_clean, e_fault = score(localizer.locate(flight), flight), score(localizer.locate(faulty), flight)
    assert _window_mean(e_fault, t0 + 7.0, t0 + 11.0) <= 1.1 * _window_mean(e_clean, t0 + 7.0, t0 + 11.0)


# --- issue 11's acceptance: t1 and t3, uncalibrated and leave-one-flight-out calibrated -------
#
# A ±1 m barometer step and a 0.5 s burst of +50 g vertical acceleration 10 s into the flight.
# For firefly and fusion: the fixes are "degraded" while the fault is being handled, and the 3D
# error over the 3 s after it is within 1.5 x the clean flight's over the same window, back
# within that in under 3 s.  (Before: fusion pinned the height at the ceiling until landing
# after the +1 m step and the burst, uncalibrated; firefly followed the step, 0.45-0.56 m off;
# every fix "ok".)  ``python benchmarks/bench_faults.py`` prints the same figures as a table.


@pytest.fixture(scope="module")
def t1_t3(real_logs: dict[str, FlightLog]) -> dict[tuple[str, str], FlightLog]:
    """t1 and t3, as they are and calibrated on the other seven flights (each fit once)."""
    logs = real_logs
    out = {}
    for name in ("t1", "t3"):
        others = [log for other, log in logs.items() if other != name]
        out[name, "none"] = logs[name]
        out[name, "loo"] = logs[name].with_testbed(fit_calibration(others).apply(logs[name].testbed))
    return out


_clean: dict[tuple[str, str, str], tuple[Estimates, Errors]] = {}
#: The runs with a fault, by (method, flight, calibration, fault): both tests below judge each.
_faulty: dict[tuple[str, str, str, str], Estimates] = {}


def _clean_run(
    t1_t3: dict[tuple[str, str], FlightLog], key: tuple[str, str], method: str
) -> tuple[Estimates, Errors]:
    if (*key, method) not in _clean:
        log = t1_t3[key]
        estimates = get_localizer(method).locate(log)
        _clean[(*key, method)] = estimates, score(estimates, log)
    return _clean[(*key, method)]


def _faulty_run(
    t1_t3: dict[tuple[str, str], FlightLog], method: str, flight: str, calibration: str, fault: str
) -> tuple[Estimates, float, float, Errors, FlightLog]:
    """The fault injected 10 s in: the estimates, its time, its handling's end, and the clean
    flight's errors and log."""
    clean_log = t1_t3[flight, calibration]
    t0 = float(clean_log.power.t_s[0]) + FAULT_START_S
    _, clean_errors = _clean_run(t1_t3, (flight, calibration), method)
    key = (method, flight, calibration, fault)
    if key not in _faulty:
        _faulty[key] = get_localizer(method).locate(inject(clean_log, fault, t0))
    estimates = _faulty[key]
    return estimates, t0, fault_end(estimates, fault, t0), clean_errors, clean_log


@pytest.mark.parametrize("fault", FAULTS)
@pytest.mark.parametrize("calibration", ["none", "loo"])
@pytest.mark.parametrize("flight", ["t1", "t3"])
@pytest.mark.parametrize("method", ["firefly", "fusion"])
def test_a_sensor_fault_is_flagged_and_recovered(
    t1_t3: dict[tuple[str, str], FlightLog], method: str, flight: str, calibration: str, fault: str
) -> None:
    """The issue's words: status degraded during the fault, and the error back within 1.5 x the
    clean flight's within 3 s after it."""
    estimates, t0, end, clean_errors, clean_log = _faulty_run(t1_t3, method, flight, calibration, fault)
    t = estimates.t_s
    # Flagged: every fix from the fault's second barometer sample (a step) or its second
    # accelerometer sample (a burst) through its first 0.5 s is "degraded" ...
    flagged = (t >= t0 + (0.15 if "barometer" in fault else 0.05)) & (t < t0 + 0.5)
    assert np.all(estimates.status[flagged] == STATUS_DEGRADED)
    assert end <= t0 + 2.6  # ... and a step is re-anchored within the 2 s of fusion's spell
    assert np.all(estimates.status[(t >= t0 + 0.15) & (t < end - 0.05)] == STATUS_DEGRADED)
    # Recovered: back within 1.5 x the clean flight's error (1 s sliding mean) in under 3 s,
    # and within it from then to the end of the 3 s.
    figures = recovery(clean_errors, score(estimates, clean_log), end)
    assert figures.recovery_s < 3.0, figures


@pytest.mark.parametrize("fault", FAULTS)
@pytest.mark.parametrize("calibration", ["none", "loo"])
@pytest.mark.parametrize("flight", ["t1", "t3"])
@pytest.mark.parametrize("method", ["firefly", "fusion"])
def test_the_three_seconds_after_a_fault_are_within_one_and_a_half_times_the_clean_error(
    t1_t3: dict[tuple[str, str], FlightLog],
    method: str,
    flight: str,
    calibration: str,
    fault: str,
    request: pytest.FixtureRequest,
) -> None:
    """Stricter than the issue's words: the mean error over the whole 3 s after the fault."""
    if (method, flight, calibration) == ("firefly", "t1", "loo") and "barometer" in fault:
        # Known gap: 2.09 x.  Firefly re-anchors the step against its accelerometer-carried
        # height, and replays the spell so re-anchored; with the exact step it would be 1.27 x.
        # But t1's barometer itself reads 0.19 m lower than the drone moved in the 50 ms of the
        # step (t1 starts its descent there), so every estimate from the barometer and the
        # accelerometer puts the step 0.2 m short; Indirect-H (off by -0.35 m +- 0.22 here) is
        # too coarse to tell, and the drift correction (eq. 9) takes 17 s to pull it out.
        request.applymarker(pytest.mark.xfail(strict=True, reason="step 0.2 m short, 2.09 x"))
    estimates, _, end, clean_errors, clean_log = _faulty_run(t1_t3, method, flight, calibration, fault)
    figures = recovery(clean_errors, score(estimates, clean_log), end)
    assert figures.fault_window_m <= 1.5 * figures.clean_window_m, figures
