"""Fusion's height under barometer faults (issue 17): drift, steps at every phase, a wrong pad.

Simulated flights (the ``firefly-logs`` testbed, a barometer with steps in its zero from
:class:`~firefly_vlp.flight.Barometer`) and, where present, the real flights t1-t4 calibrated
leave-one-flight-out (where fusion's settings were chosen; ``benchmarks/bench_height.py`` prints
the same figures for t5-t8 too).  Each fault's error is against the same flight's without it.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from firefly_vlp.analysis.evaluate import LEAVE_ONE_OUT, calibrated_logs, score
from firefly_vlp.flight import Barometer, PaperRoute, SensorSuite
from firefly_vlp.localize import get_localizer
from firefly_vlp.localize.base import STATUS_OK
from firefly_vlp.localize.fusion import Fusion, FusionFilter, FusionParams, FusionStream
from firefly_vlp.localize.streaming import replay
from firefly_vlp.log import FlightLog
from firefly_vlp.simulate.direct_readings import DirectReadings
from firefly_vlp.simulate.faults import barometer_ramp, barometer_step, true_liftoff_s
from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight
from firefly_vlp.testbed import Testbed

FLIGHTS = Path(
    os.environ.get("FIREFLY_FLIGHTS_DIR", Path(__file__).parents[2] / "../shared/data/firefly-flights")
)
PATHS = sorted(FLIGHTS.glob("logcurve_t*.mat")) if FLIGHTS.is_dir() else []


def _mean_error(log: FlightLog, truth: FlightLog) -> float:
    return float(score(get_localizer("fusion").locate(log), truth).error_m.mean())


def _simulated(seed: int, steps: tuple[tuple[float, float], ...] = ()) -> FlightLog:
    params = SimulationParams(
        testbed=Testbed.firefly_logs(),
        receiver=DirectReadings(),
        sensors=SensorSuite(barometer=Barometer(steps=steps)),
    )
    return simulate_flight(params, PaperRoute(), np.random.default_rng(seed))


@pytest.mark.parametrize("when", ["on the pad", "in the climb", "mid-flight"])
@pytest.mark.parametrize("step_m", [0.5, -0.5])
def test_a_simulated_barometer_step_at_any_phase(when: str, step_m: float) -> None:
    """A step of ±0.5 m in the simulated barometer's zero, 2 s before lift-off, 0.5 s into the
    climb or 8 s into the flight: the mean error stays within 1.3 × the clean flight's, and no
    fix of the step's first 0.3 s after it is told is "ok" (in flight; in the climb the
    filter may have no horizontal fix yet, "none")."""
    clean = _simulated(4)
    lift = true_liftoff_s(clean)
    at = {"on the pad": lift - 2.0, "in the climb": lift + 0.5, "mid-flight": lift + 8.0}[when]
    faulty = _simulated(4, steps=((at, step_m),))
    assert _mean_error(faulty, clean) <= 1.3 * _mean_error(clean, clean)
    if when != "on the pad":
        estimates = get_localizer("fusion").locate(faulty)
        told = (estimates.t_s >= at + 0.1) & (estimates.t_s < at + 0.3)
        assert told.any() and np.all(estimates.status[told] != STATUS_OK)


@pytest.fixture(scope="module")
def real_t1_t4(real_logs: dict[str, FlightLog]) -> list[FlightLog]:
    logs = list(real_logs.values())
    return calibrated_logs(logs, LEAVE_ONE_OUT)[:4]


def _mid(log: FlightLog) -> float:
    lift = true_liftoff_s(log)
    assert log.truth is not None
    return lift + 0.5 * (float(log.truth.t_s[-1]) - lift)


def _stated_z0(error_m: float) -> Callable[[FlightLog], FlightLog]:
    def fault(log: FlightLog) -> FlightLog:
        assert log.takeoff_height_m is not None
        return dataclasses.replace(log, takeoff_height_m=log.takeoff_height_m + error_m)

    return fault


HEIGHT_FAULTS: dict[str, Callable[[FlightLog], FlightLog]] = {
    "drift 0.3 m in 2 s mid-flight": lambda log: barometer_ramp(log, _mid(log), 2.0, 0.3),
    "+0.6 m step 2 s before lift-off": lambda log: barometer_step(log, true_liftoff_s(log) - 2.0, 0.6),
    "+0.5 m step in the climb": lambda log: barometer_step(log, true_liftoff_s(log) + 0.5, 0.5),
    "-0.5 m step in the climb": lambda log: barometer_step(log, true_liftoff_s(log) + 0.5, -0.5),
    "z0 stated 0.1 m high": _stated_z0(0.1),
    "z0 stated 0.1 m low": _stated_z0(-0.1),
}


#: The faults within 1.5 × on each of t1-t4, not only on average (the drift and the step down
#: in the climb are not: 2.02 × on t4 and 1.84 × on t3).
PER_FLIGHT = (
    "+0.6 m step 2 s before lift-off",
    "+0.5 m step in the climb",
    "z0 stated 0.1 m high",
    "z0 stated 0.1 m low",
)


@pytest.mark.slow
@pytest.mark.skipif(len(PATHS) != 8, reason=f"the eight real Firefly logs are not in {FLIGHTS}")
@pytest.mark.parametrize("fault", HEIGHT_FAULTS)
def test_issue_17_barometer_faults_on_the_real_flights(real_t1_t4: list[FlightLog], fault: str) -> None:
    """Issue 17's faults on t1-t4: the mean error over the four flights at most 1.5 × the clean
    flights' (before: up to 1.76 × for the step before lift-off, 1.97 × for a step down in the
    climb); and for the faults of :data:`PER_FLIGHT`, on every flight (the +0.5 m step in the
    climb was 2.22 × on t3 before the step detector's memory moved with a re-anchoring and the
    powers held the height while the barometer is suspect; 1.26 × after)."""
    clean = np.array([_mean_error(log, log) for log in real_t1_t4])
    faulty = np.array([_mean_error(HEIGHT_FAULTS[fault](log), log) for log in real_t1_t4])
    assert faulty.mean() <= 1.5 * clean.mean(), (faulty, clean)
    if fault in PER_FLIGHT:
        assert np.all(faulty <= 1.5 * clean), faulty / clean


class _HeightsAtBarometer(FusionStream):
    """Fusion's streaming form, keeping the time and the filter's height after each barometer
    sample."""

    heights: list[tuple[float, float]]

    def _on_barometer(self, t_s: float, altitude_m: np.ndarray) -> None:
        super()._on_barometer(t_s, altitude_m)
        self.heights.append((t_s, float(self.filter.x[2])))


def _landing(log: FlightLog, params: FusionParams) -> tuple[np.ndarray, float]:
    """The filter's (time, height) after each barometer sample of ``log``, and when it told a
    touch-down (NaN: none)."""
    flt = FusionFilter(log.testbed, params, log.takeoff_height_m)
    stream = _HeightsAtBarometer(Fusion(params=params), log.testbed, flt)
    stream.heights = []
    replay(log, stream)
    return np.array(stream.heights), flt.touchdown_t_s


@pytest.mark.skipif(len(PATHS) != 8, reason=f"the eight real Firefly logs are not in {FLIGHTS}")
def test_a_touch_down_puts_the_drone_back_on_its_pad(real_logs: dict[str, FlightLog]) -> None:
    """t2, t6 and t7 end with a landing on the pad (the others end in the air).  With the
    touch-down detector the landing is told within 0.3 s of the truth's reaching the pad and the
    filter's height stays within 0.1 m of the pad from then on; without it, the fall and impact
    took the height to the floor and below (t6, t7: 0.2 m or more below the pad at the
    barometer samples) or left it 0.4 m above the pad (t2).  No flight
    tells a touch-down in the air."""
    for name, log in real_logs.items():
        assert log.truth is not None and log.takeoff_height_m is not None
        pad, t_true, z_true = log.takeoff_height_m, log.truth.t_s, log.truth.values[:, 2]
        landed = (t_true > true_liftoff_s(log) + 2.0) & (z_true < pad + 0.03)
        heights, told = _landing(log, FusionParams())
        if not landed.any():
            assert np.isnan(told), name
            continue
        touchdown = float(t_true[landed][0])
        assert abs(told - touchdown) <= 0.3, (name, told, touchdown)
        after = heights[heights[:, 0] >= touchdown + 0.1, 1]
        assert len(after) and np.all(np.abs(after - pad) <= 0.1), (name, after.min(), after.max())
        without, _ = _landing(log, FusionParams(use_touchdown_detector=False))
        off = np.abs(without[without[:, 0] >= touchdown + 0.1, 1] - pad)
        assert off.max() > 0.15, (name, off.max())  # the bug the detector fixes
