"""The fusion filter's take-off pad (a part of :class:`~firefly_vlp.localize.fusion.filter.FusionFilter`):
the pad's bound on the height until lift-off, and the climb check after it.

With the lift-off detector (:mod:`~firefly_vlp.localize.liftoff`, from the accelerometer and the
barometer, never the estimate), the vertical speed is held at zero at rest and the height kept
above the pad while the motors spin; without it, a height below the pad is projected back onto
it until the estimate has left it.  ``liftoff.coast_s`` after lift-off the barometer is checked
against the accelerometer's own climb from the pad (``FusionParams.climb_check``).
"""

from __future__ import annotations

import math
from collections import deque
from types import ModuleType

import numpy as np

from firefly_vlp.localize.fusion.guards import (
    BarometerGuard,
    StepDetector,
    climb_step,
    explains_better,
    reanchor,
)
from firefly_vlp.localize.fusion.models import B, barometer_measurement, bound_measurement
from firefly_vlp.localize.fusion.params import FusionParams
from firefly_vlp.localize.liftoff import RESTING, SPINNING, LiftoffDetector
from firefly_vlp.testbed import Testbed


class TakeoffPad:
    """The pad's bound and the climb check, on the filter's own state (set by its ``__init__``)."""

    params: FusionParams
    x: np.ndarray
    cov: np.ndarray
    resets: int
    _kernels: ModuleType
    _events: ModuleType
    _s: np.ndarray
    _z0: float
    _pad_m: float | None
    _liftoff: LiftoffDetector | None
    _impact_seen: float
    _landing: bool
    touchdown_t_s: float
    testbed: Testbed
    _last_epoch: tuple[np.ndarray, np.ndarray, np.ndarray] | None
    _last_power_t: float
    _guard: BarometerGuard
    _steps: StepDetector
    _climb_readings: deque[float]
    _climb_checked: bool
    _pad_offset: float
    _told_offset: float
    _step_t: float

    @property
    def _t(self) -> float:
        """The state's time (NaN before the first sample)."""
        return float(self._s[self._events.S_T])

    def _check_the_climb(self, t_s: float, reading: float) -> None:
        """The barometer ``liftoff.coast_s`` after lift-off against the accelerometer's own
        climb from the pad (``FusionParams.climb_check``): a step in its zero hidden in the
        propwash dip's tail is re-anchored, and the height measured as the accelerometer's."""
        assert self._liftoff is not None
        self._climb_readings.append(reading)
        if self._liftoff.coasting:
            return
        self._climb_checked = True
        coast_z = self._z0 + self._liftoff.coast_m
        if not math.isfinite(self._pad_offset) or self._guard.spell_open or self._steps.watching:
            return  # no barometer sample while the motors spun; or a spell, which arbitrates itself
        step = climb_step(self._climb_readings, self._pad_offset + self._told_offset, coast_z, self.params)
        if not step:
            return
        before = barometer_measurement(self.x)[0]  # z + b (+ w)
        self.x, self.cov = reanchor(self.x, self.cov, [step, step], self.params)  # its spread
        self.x[B] = self._pad_offset + self._told_offset + step  # measured from the pad's offset
        value, h = bound_measurement(self.x, 2)
        s = self.cov[2, 2] + self.params.climb_coast_std_m**2
        self._kernels.scalar_update(self.x, self.cov, h, coast_z - value, s)  # in place
        self._steps.shift(barometer_measurement(self.x)[0] - before)
        self._step_t = t_s
        self.resets += 1

    def _check_touchdown(self, t_s: float) -> None:
        """An impact or a shake past the touch-down level since the last look
        (``FusionParams.use_touchdown_detector``): a touch-down if the drone is near its pad
        (the filter's height within ``touchdown_margin_m`` of it, or the latest epoch's powers
        explained better at the pad's height); then it is on the pad again."""
        assert self._liftoff is not None
        if self._pad_m is not None or not self._s[self._events.S_IMPACT_T] > self._impact_seen:
            return  # on the pad already, or no impact since the last look
        prm = self.params
        self._impact_seen = float(self._s[self._events.S_IMPACT_T])
        if not t_s >= self._liftoff.liftoff_t_s + prm.liftoff.coast_s:
            return  # the climb's own shake
        near = abs(self.x[2] - self._z0) <= prm.touchdown_margin_m
        epoch = self._last_epoch if t_s - self._last_power_t <= prm.max_coast_s else None
        pad_fits = epoch is not None and explains_better(self.testbed, self._z0, self.x[2], *epoch)
        if not (near or pad_fits):
            return
        self.x, self.cov = on_the_pad(self.x, self.cov, self._z0, prm.initial_z_std_m, prm.pad_std_m)
        self._pad_m = self._z0
        # The pad's phases, afresh: lift-off only by a climb or the barometer (no time bound).
        self._liftoff = LiftoffDetector(prm.liftoff, timeout=False)
        self._landing = True
        self.touchdown_t_s = t_s
        self.resets += 1

    def _feed_liftoff(self, t_s: float, acceleration_mps2: np.ndarray) -> None:
        """An acceleration into the lift-off detector, unless it is the landing's own shake
        (``touchdown_settle_s`` from its latest sample past the touch-down level): its bounces
        would pass for a climb."""
        assert self._liftoff is not None
        if self._landing:
            if t_s - self._s[self._events.S_IMPACT_T] < self.params.touchdown_settle_s:
                return
            self._landing = False
        self._liftoff.acceleration(t_s, acceleration_mps2)

    def _project(self, axis: int, bound: float) -> None:
        """The state updated with the measurement "coordinate ``axis`` is ``bound``" of spread
        ``pad_std_m``, moving the correlated states along."""
        value, h = bound_measurement(self.x, axis)
        s = self.cov[axis, axis] + self.params.pad_std_m**2
        self._kernels.scalar_update(self.x, self.cov, h, bound - value, s)  # in place

    @property
    def on_pad(self) -> bool:
        """Whether the take-off pad still bounds the height (see ``FusionParams.pad_margin_m``)."""
        return self._pad_m is not None

    def _keep_above_pad(self) -> None:
        """The take-off pad's bound: with the lift-off detector, the speed held at zero at rest
        and the height kept above the pad while the motors spin, until lift-off; without, a
        height below the pad projected back onto it until the estimate has left it."""
        if self._pad_m is None:
            return
        if self._liftoff is not None:
            phase = self._liftoff.at(self._t)
            if phase == RESTING:
                if self.x[5] != 0.0:
                    self._project(5, 0.0)  # at rest; the height keeps its prior (initial_z_std_m) ...
                if not math.isnan(self.touchdown_t_s) and self.x[2] != self._pad_m:
                    self._project(2, self._pad_m)  # ... but landed, that of the pad it came back to
            elif phase == SPINNING:
                if self.x[2] < self._pad_m:
                    self._project(2, self._pad_m)
                    self.x[5] = max(self.x[5], 0.0)
            else:
                self._pad_m = None  # lifted off
            return
        if self.x[2] > self._pad_m + self.params.pad_margin_m:
            self._pad_m = None  # left the pad
        elif self.x[2] < self._pad_m:
            self._project(2, self._pad_m)


def on_the_pad(
    x: np.ndarray, cov: np.ndarray, pad_m: float, z_std_m: float, v_std_mps: float
) -> tuple[np.ndarray, np.ndarray]:
    """The state of a drone that has touched down on its pad: the height the pad's (spread
    ``z_std_m``), the vertical speed zero (spread ``v_std_mps``), their correlations gone (a
    decision, not a measurement: what the fall and impact integrated is dropped)."""
    x, cov = x.copy(), cov.copy()
    x[2], x[5] = pad_m, 0.0
    cov[[2, 5], :] = 0.0
    cov[:, [2, 5]] = 0.0
    cov[2, 2], cov[5, 5] = z_std_m**2, v_std_mps**2
    return x, cov


__all__ = ["TakeoffPad", "on_the_pad"]
