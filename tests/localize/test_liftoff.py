"""The lift-off detector tells the pad phases from the accelerometer and barometer alone."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest

from firefly_vlp.flight import Barometer, PaperRoute, SensorSuite
from firefly_vlp.localize.liftoff import AIRBORNE, RESTING, SPINNING, LiftoffDetector
from firefly_vlp.log import FlightLog
from firefly_vlp.simulate.direct_readings import DirectReadings
from firefly_vlp.simulate.faults import true_liftoff_s
from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight
from firefly_vlp.testbed import Testbed

FLIGHTS = Path(
    os.environ.get("FIREFLY_FLIGHTS_DIR", Path(__file__).parents[2] / "../shared/data/firefly-flights")
)
PATHS = sorted(FLIGHTS.glob("logcurve_t*.mat")) if FLIGHTS.is_dir() else []


def _detect(
    log: FlightLog, *, with_acceleration: bool = True
) -> tuple[LiftoffDetector, list[tuple[float, str]]]:
    """The detector fed ``log``'s accelerometer (unless not) and barometer in time order, and the
    phase after each sample."""
    detector = LiftoffDetector()
    names = ["acceleration", "barometer"] if with_acceleration else ["barometer"]
    phases = []
    for event in log.events(names):
        if event.stream == "acceleration":
            detector.acceleration(event.t_s, event.values)
        else:
            detector.barometer(event.t_s, float(event.values[0]))
        phases.append((event.t_s, detector.phase))
    return detector, phases


def _flight(seed: int, barometer: Barometer | None = None) -> FlightLog:
    params = SimulationParams(
        testbed=Testbed.firefly_logs(),
        receiver=DirectReadings(),
        sensors=SensorSuite(barometer=barometer or Barometer()),
    )
    return simulate_flight(params, PaperRoute(), np.random.default_rng(seed))


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_spin_up_and_lift_off_of_a_simulated_flight(seed: int) -> None:
    """The simulator's motors spin up before the drone leaves the pad (the accelerometer shakes,
    the barometer dips): spin-up is told before the true lift-off, lift-off within 0.1 s of the
    truth rising 3 cm, and the phases come in order, never back."""
    log = _flight(seed)
    detector, phases = _detect(log)
    lift = true_liftoff_s(log)
    assert lift - 1.5 < detector.spin_t_s < lift - 0.2
    assert abs(detector.liftoff_t_s - lift) < 0.1
    order = [RESTING, SPINNING, AIRBORNE]
    ranks = [order.index(phase) for _, phase in phases]
    assert ranks == sorted(ranks) and ranks[0] == 0 and ranks[-1] == 2


def test_a_barometer_step_on_the_pad_is_no_lift_off() -> None:
    """The barometer's zero jumps +0.6 m and −0.6 m 2 s before lift-off, motors off: the drone
    is still resting, and lift-off is told as on the clean flight."""
    clean = _flight(1)
    lift = true_liftoff_s(clean)
    clean_lift = _detect(clean)[0].liftoff_t_s
    for step in (0.6, -0.6):
        detector, phases = _detect(_flight(1, Barometer(steps=((lift - 2.0, step),))))
        assert detector.liftoff_t_s == pytest.approx(clean_lift, abs=0.05)
        assert all(phase == RESTING for t, phase in phases if t < lift - 1.5)


def test_without_an_accelerometer_the_barometer_alone_tells_lift_off() -> None:
    """With no accelerometer the spin-up cannot be seen: the drone counts as resting until its
    barometer has risen 0.3 m above its recent level, which is where it comes back out of the
    propwash dip, as the drone leaves the pad (the simulated dip fades within 1 cm of it): within
    0.3 s of the truth rising 3 cm."""
    log = _flight(2)
    detector, _ = _detect(log, with_acceleration=False)
    lift = true_liftoff_s(log)
    assert np.isnan(detector.spin_t_s)
    assert abs(detector.liftoff_t_s - lift) < 0.3


def test_a_drone_left_on_its_pad_never_lifts_off() -> None:
    """The accelerometer and barometer of the first 2.5 s only (motors off): resting throughout."""
    log = _flight(3)
    detector, phases = _detect(log.until(log.barometer.t_s[0] + 2.0))  # type: ignore[union-attr]
    assert {phase for _, phase in phases} == {RESTING}
    assert detector.at(1e6) == RESTING  # no spin-up, no time-out


def test_after_a_landing_only_a_climb_is_a_lift_off() -> None:
    """Without the time-out (a drone that has landed: its motors may spin on the ground), a
    spinning drone that does not climb stays on its pad however long it spins; with it, it is
    taken to have lifted off ``max_spin_s`` after spin-up."""
    rng = np.random.default_rng(7)
    for timeout in (True, False):
        detector = LiftoffDetector(timeout=timeout)
        for k in range(1000):  # 10 s at 100 Hz: 1 s at rest, then spinning in place
            shake = 0.003 if k < 100 else 0.1
            detector.acceleration(0.01 * k, rng.normal(0.0, shake, 3))
        assert detector.at(10.0) == (AIRBORNE if timeout else SPINNING)


@pytest.mark.skipif(len(PATHS) != 8, reason=f"the eight real Firefly logs are not in {FLIGHTS}")
def test_lift_off_of_the_real_flights(real_logs: dict[str, FlightLog]) -> None:
    """On every real flight the motors spin up 0.5-1.3 s before the truth rises 3 cm, and
    lift-off is told within 0.1 s of that on t1-t4 (where the thresholds were chosen) and within
    0.25 s on t5-t8 (checked; t5 is the latest, +0.23 s)."""
    logs = list(real_logs.values())
    for k, log in enumerate(logs):
        detector, _ = _detect(log)
        lift = true_liftoff_s(log)
        assert lift - 1.3 < detector.spin_t_s < lift - 0.5, log.name
        assert abs(detector.liftoff_t_s - lift) < (0.1 if k < 4 else 0.25), log.name


@pytest.mark.skipif(len(PATHS) != 8, reason=f"the eight real Firefly logs are not in {FLIGHTS}")
def test_the_accelerometers_own_climb_from_the_pad(real_logs: dict[str, FlightLog]) -> None:
    """The accelerometer's climb from spin-up (``coast_m``) ends ``coast_s`` after lift-off
    within 0.1 m of the truth's climb on t1-t4 and 0.2 m on t5-t8 (t5: 0.17 m): what fusion's
    climb check holds the barometer against."""
    for k, log in enumerate(real_logs.values()):
        detector, _ = _detect(log)
        assert not detector.coasting and log.truth is not None and log.takeoff_height_m is not None
        end = detector.liftoff_t_s + detector.params.coast_s
        climb = float(log.truth.interpolate(np.array([end]))[0, 2]) - log.takeoff_height_m
        assert abs(detector.coast_m - climb) < (0.1 if k < 4 else 0.2), (log.name, detector.coast_m, climb)


def test_settings_are_checked() -> None:
    from firefly_vlp.errors import InputError
    from firefly_vlp.localize.liftoff import LiftoffParams

    with pytest.raises(InputError, match="spin_std_mps2"):
        LiftoffParams(spin_std_mps2=0.0)
    with pytest.raises(InputError, match="sample counts"):
        LiftoffParams(rest_baro_samples=0)
    assert dataclasses.replace(LiftoffParams(), climb_m=0.05).climb_m == 0.05
