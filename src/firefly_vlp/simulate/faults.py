"""Sensor faults injected into a flight, and how an estimator recovers from them.

The faults of issue 11's acceptance tests, on any :class:`~firefly_vlp.log.FlightLog`:

* :func:`barometer_step`: the barometer's zero steps by ``step_m`` at ``t_s`` and stays there;
* :func:`barometer_ramp`: the barometer's zero drifts by ``drift_m`` over ``duration_s`` from
  ``t_s`` (a linear ramp) and stays there (issue 17: a real flight's barometer drifted 0.3 m in
  2 s while the drone held its height);
* :func:`acceleration_burst`: for ``duration_s`` from ``t_s`` the vertical acceleration reads
  ``g_multiple`` g more (a knock, a clipped or failing sensor).

:func:`recovery` compares an estimator's errors on the faulty flight with its errors on the
clean one: the mean error over the ``window_s`` after the fault, against the clean flight's over
the same window, and the recovery time (how long after the fault ends the error, averaged over
a sliding second, comes back within ``ratio`` × the clean flight's and stays there).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from firefly_vlp.analysis.evaluate import Errors
from firefly_vlp.localize.base import STATUS_DEGRADED, Estimates
from firefly_vlp.log import FlightLog, Stream

G_MPS2 = 9.80665


def barometer_step(log: FlightLog, t_s: float, step_m: float) -> FlightLog:
    """``log`` with every barometer reading from ``t_s`` on ``step_m`` higher."""
    (b,) = log.require("barometer", by="a barometer step")
    return dataclasses.replace(
        log, barometer=Stream(b.t_s, b.values + np.where(b.t_s >= t_s, step_m, 0.0)[:, None])
    )


def barometer_ramp(log: FlightLog, t_s: float, duration_s: float, drift_m: float) -> FlightLog:
    """``log`` with the barometer's readings drifting up by ``drift_m`` over [t_s, t_s + duration_s),
    linearly, and kept ``drift_m`` higher after."""
    (b,) = log.require("barometer", by="a barometer drift")
    ramp = drift_m * np.clip((b.t_s - t_s) / duration_s, 0.0, 1.0)
    return dataclasses.replace(log, barometer=Stream(b.t_s, b.values + ramp[:, None]))


def true_liftoff_s(log: FlightLog, rise_m: float = 0.03) -> float:
    """When the true height first exceeds the stated take-off height by ``rise_m`` (placing a
    fault relative to lift-off: a test's knowledge, not an estimator's)."""
    (truth,) = log.require("truth", by="placing a fault at lift-off")
    z0 = log.takeoff_height_m if log.takeoff_height_m is not None else float(truth.values[0, 2])
    above = np.flatnonzero(truth.values[:, 2] > z0 + rise_m)
    if not len(above):
        raise ValueError(f"flight {log.name}: the truth never rises {rise_m} m above its take-off height")
    return float(truth.t_s[above[0]])


def acceleration_burst(log: FlightLog, t_s: float, duration_s: float, g_multiple: float) -> FlightLog:
    """``log`` with ``g_multiple`` g added to the vertical acceleration in [t_s, t_s + duration_s)."""
    (a,) = log.require("acceleration", by="an acceleration burst")
    values = a.values.copy()
    values[(a.t_s >= t_s) & (a.t_s < t_s + duration_s), 2] += g_multiple * G_MPS2
    return dataclasses.replace(log, acceleration=Stream(a.t_s, values))


#: The faults of issue 11's acceptance tests, by name (see :func:`inject`).
FAULTS = ("barometer +1 m", "barometer -1 m", "50 g burst")


def inject(log: FlightLog, fault: str, t_s: float) -> FlightLog:
    """``log`` with one of :data:`FAULTS` from ``t_s``: a barometer step of ±1 m, or 0.5 s of
    +50 g on the vertical acceleration."""
    if fault == "50 g burst":
        return acceleration_burst(log, t_s, 0.5, 50.0)
    if fault in ("barometer +1 m", "barometer -1 m"):
        return barometer_step(log, t_s, 1.0 if "+" in fault else -1.0)
    raise ValueError(f"unknown fault {fault!r}; known: {', '.join(FAULTS)}")


def fault_end(estimates: Estimates, fault: str, t_s: float) -> float:
    """When the handling of a fault injected at ``t_s`` ends: the burst's end; for a step (which
    does not end) the first fresh fix after ``t_s`` + 0.2 s that is not "degraded" (the
    re-anchoring), or the flight's end."""
    if fault == "50 g burst":
        return t_s + 0.5
    t = estimates.t_s
    after = np.flatnonzero((t >= t_s + 0.2) & (estimates.status != STATUS_DEGRADED))
    return float(t[after[0]]) if len(after) else float(t[-1])


@dataclass(frozen=True)
class Recovery:
    """How the errors after a fault compare with the clean flight's (m, s)."""

    #: Mean error of the clean flight over the whole scored flight, and over the window.
    clean_mean_m: float
    clean_window_m: float
    #: Mean error of the faulty flight over the window after the fault.
    fault_window_m: float
    #: Time after the fault's end from which the 1 s sliding mean error stays within ``ratio``
    #: × the clean flight's through the window (inf if it is not at the window's end).
    recovery_s: float

    @property
    def window_ratio(self) -> float:
        return self.fault_window_m / self.clean_window_m


def _mean(errors: Errors, start_s: float, end_s: float) -> float:
    inside = (errors.t_s >= start_s) & (errors.t_s < end_s)
    return float(errors.error_m[inside].mean()) if inside.any() else math.nan


def recovery(
    clean: Errors, faulty: Errors, fault_end_s: float, window_s: float = 3.0, ratio: float = 1.5
) -> Recovery:
    """The figures of :class:`Recovery` for errors scored on the clean and the faulty flight."""
    end = fault_end_s + window_s
    starts = clean.t_s[(clean.t_s >= fault_end_s) & (clean.t_s < end)]
    within = [_mean(faulty, t, t + 1.0) <= ratio * _mean(clean, t, t + 1.0) for t in starts]
    # The first start from which every 1 s window of the 3 s is within (inf if the last is not).
    recovered = math.inf
    for k in range(len(starts) - 1, -1, -1):
        if not within[k]:
            break
        recovered = float(starts[k] - fault_end_s)
    return Recovery(
        clean_mean_m=float(clean.error_m.mean()),
        clean_window_m=_mean(clean, fault_end_s, end),
        fault_window_m=_mean(faulty, fault_end_s, end),
        recovery_s=recovered,
    )
