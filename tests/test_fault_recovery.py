"""Issue 11's fault tests on the real flights t1 and t3, uncalibrated and leave-one-flight-out
calibrated (fitted on the other seven): a ±1 m barometer step and a 0.5 s burst of +50 g
vertical acceleration 10 s into the flight.  For ``firefly`` and ``fusion``: the fixes are
"degraded" while the fault is being handled, and the 3D error over the 3 s after it is within
1.5 × the clean flight's over the same window, back within that in under 3 s.

(Before: fusion pinned the height at the ceiling until landing after the +1 m step and the
burst, uncalibrated; firefly followed the step, 0.45-0.56 m off; every fix "ok".)
``python benchmarks/bench_faults.py`` prints the same figures as a table.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import pytest

from firefly_vlp.calibrate import fit_calibration
from firefly_vlp.evaluate import Errors, score
from firefly_vlp.fault_injection import FAULTS, fault_end, inject, recovery
from firefly_vlp.io import read_firefly_mat
from firefly_vlp.localize import get_localizer
from firefly_vlp.localize.base import STATUS_DEGRADED, Estimates
from firefly_vlp.log import FlightLog

FLIGHTS = Path(
    os.environ.get("FIREFLY_FLIGHTS_DIR", Path(__file__).parents[1] / "../shared/data/firefly-flights")
)
PATHS = sorted(FLIGHTS.glob("logcurve_t*.mat")) if FLIGHTS.is_dir() else []
pytestmark = [
    pytest.mark.skipif(len(PATHS) != 8, reason=f"the eight real Firefly logs are not in {FLIGHTS}"),
    pytest.mark.slow,
]
FAULT_START_S = 10.0  # after the first power epoch: in the air, in the loop


@pytest.fixture(scope="module")
def flights() -> dict[tuple[str, str], FlightLog]:
    """t1 and t3, as they are and calibrated on the other seven flights (each fit once)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        logs = {p.stem.removeprefix("logcurve_"): read_firefly_mat(p) for p in PATHS}
    out = {}
    for name in ("t1", "t3"):
        others = [log for other, log in logs.items() if other != name]
        out[name, "none"] = logs[name]
        out[name, "loo"] = logs[name].with_testbed(fit_calibration(others).apply(logs[name].testbed))
    return out


_clean: dict[tuple[str, str, str], tuple[Estimates, Errors]] = {}


def _clean_run(
    flights: dict[tuple[str, str], FlightLog], key: tuple[str, str], method: str
) -> tuple[Estimates, Errors]:
    if (*key, method) not in _clean:
        log = flights[key]
        estimates = get_localizer(method).locate(log)
        _clean[(*key, method)] = estimates, score(estimates, log)
    return _clean[(*key, method)]


@pytest.mark.parametrize("fault", FAULTS)
@pytest.mark.parametrize("calibration", ["none", "loo"])
@pytest.mark.parametrize("flight", ["t1", "t3"])
@pytest.mark.parametrize("method", ["firefly", "fusion"])
def test_a_sensor_fault_is_flagged_and_recovered(
    flights: dict[tuple[str, str], FlightLog], method: str, flight: str, calibration: str, fault: str
) -> None:
    clean_log = flights[flight, calibration]
    t0 = float(clean_log.power.t_s[0]) + FAULT_START_S
    faulty = inject(clean_log, fault, t0)
    _, clean_errors = _clean_run(flights, (flight, calibration), method)
    estimates = get_localizer(method).locate(faulty)
    t = estimates.t_s
    # Flagged: every fix from the fault's second barometer sample (a step) or its second
    # accelerometer sample (a burst) through its first 0.5 s is "degraded" ...
    flagged = (t >= t0 + (0.15 if "barometer" in fault else 0.05)) & (t < t0 + 0.5)
    assert np.all(estimates.status[flagged] == STATUS_DEGRADED)
    end = fault_end(estimates, fault, t0)
    assert end <= t0 + 2.6  # ... and a step is re-anchored within the 2 s of fusion's spell
    assert np.all(estimates.status[(t >= t0 + 0.15) & (t < end - 0.05)] == STATUS_DEGRADED)
    # Recovered: the 3 s after the fault within 1.5 x the clean flight's error, and back
    # within that (1 s sliding mean) in under 3 s.
    figures = recovery(clean_errors, score(estimates, clean_log), end)
    assert figures.fault_window_m <= 1.5 * figures.clean_window_m, figures
    assert figures.recovery_s < 3.0, figures
