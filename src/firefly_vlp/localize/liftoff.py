"""Lift-off, told from the accelerometer and the barometer alone (never from a position estimate).

A drone on its take-off pad goes through three phases, each of which the sensors show plainly
on the real logs (the eight Firefly flights t1-t8 and Bitcraze's ``flow_carpet_log01``):

1. **resting**, motors off: the accelerometer reads its own noise only (0.003-0.02 m/s² spread
   over 0.1 s on the real pads);
2. **spinning**, motors on, still on the pad: the propellers shake the frame (0.05-0.4 m/s²
   spread), and their wash lowers the barometer's pressure reading by 0.9-2.6 m (the *propwash
   dip*) within 0.1-0.3 s;
3. **airborne**: the pad no longer bounds the height.

:class:`LiftoffDetector` takes the samples one at a time, in time order, as a filter would, and
reports the phase at any time (causal: from the samples seen so far).

*Spin-up* is declared when the spread of the acceleration (all three axes, about its running
mean) over the last ``spin_window_s`` exceeds ``spin_std_mps2``.

*Lift-off* is declared, once spinning, at the first of:

* the **climb** integrated from the vertical acceleration since spin-up (its resting mean
  removed; speed kept >= 0, as the pad stops a drone moving down, and leaking over
  ``leak_time_s`` so that a drone left spinning on its pad does not integrate its vibration
  into a climb) exceeds ``climb_m``;
* the **barometer** back above its resting level (the median of the ``rest_baro_samples`` last
  readings before spin-up) by ``baro_rise_m``, after spin-up: the dip is gone once the drone is a
  few centimetres up, and a barometer above its level on the pad means the drone has climbed;
* ``max_spin_s`` after spin-up (a drone does not sit on its pad spinning for longer in the logs;
  this bounds a missed lift-off).

With no accelerometer (a log without one), spin-up cannot be seen: the phase stays "resting"
until the barometer alone rises twice ``baro_rise_m`` above its resting level for
``baro_rise_samples`` readings in a row (twice: with no spin-up to wait for, the pad's own
barometer wander, 0.08 m, must not pass for a climb).  Its recent level then holds the dip's
readings, so in practice this tells lift-off as the barometer comes back out of the dip.

A thrust or motor-command stream, where logged, would say spin-up directly; the Firefly and uSD
logs carry none, so it is not used.

Settings chosen on the real flights t1-t4 and checked on t5-t8 and the uSD flight (measured by
us): spin-up is told 0.57-1.20 s before the truth first rises 3 cm above the pad on t1-t8 and
0.58 s before on the uSD flight; lift-off (always by the climb rule there) within ±0.05 s of it on
t1-t4, −0.06 to +0.05 s on t6-t8, +0.23 s on t5 and +0.01 s on the uSD flight.  On the simulated
flights (``flight/``'s motors and propwash) spin-up comes 0.8 s before, lift-off within 0.05 s.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from firefly_vlp.errors import InputError, check_number

RESTING, SPINNING, AIRBORNE = "resting", "spinning", "airborne"


@dataclass(frozen=True, kw_only=True)
class LiftoffParams:
    """Thresholds of :class:`LiftoffDetector` (SI units; see the module docstring)."""

    spin_window_s: float = 0.2
    spin_std_mps2: float = 0.05
    climb_m: float = 0.03
    leak_time_s: float = 1.0
    baro_rise_m: float = 0.15
    baro_rise_samples: int = 3
    rest_baro_samples: int = 10
    max_spin_s: float = 3.0
    #: The accelerometer's own height (:attr:`LiftoffDetector.coast_m`) is integrated from
    #: spin-up, where the drone sits on its pad, until this long after lift-off.
    coast_s: float = 1.0

    def __post_init__(self) -> None:
        names = (
            "spin_window_s",
            "spin_std_mps2",
            "climb_m",
            "leak_time_s",
            "baro_rise_m",
            "max_spin_s",
            "coast_s",
        )
        for name in names:
            check_number(f"lift-off {name}", getattr(self, name))
        if min(self.baro_rise_samples, self.rest_baro_samples) < 1:
            raise InputError("lift-off sample counts must be >= 1")


class LiftoffDetector:
    """The phase of a take-off (resting, spinning, airborne) from acceleration and barometer."""

    def __init__(self, params: LiftoffParams | None = None, *, timeout: bool = True) -> None:
        """``timeout``: ``max_spin_s`` bounds the spin (False: lift-off only by the climb or the
        barometer, as for a drone that has landed, whose motors may spin on the ground)."""
        self.params = params or LiftoffParams()
        self._timeout = timeout
        self.phase = RESTING
        #: When the motors spun up and when the drone left the pad (NaN until then).
        self.spin_t_s = math.nan
        self.liftoff_t_s = math.nan
        self._window: deque[tuple[float, np.ndarray]] = deque()
        self._rest_sum, self._rest_count = np.zeros(3), 0
        self._v, self._climb, self._acc_t = 0.0, 0.0, math.nan
        self._rest_baro: deque[float] = deque(maxlen=self.params.rest_baro_samples)
        self._baro_level = math.nan
        self._risen = 0
        #: The climb from the pad by the accelerometer alone (m), from spin-up to ``coast_s``
        #: after lift-off, and its speed and latest sample.
        self.coast_m = 0.0
        self._coast_v, self._coast_a, self._coast_t = 0.0, 0.0, math.nan

    @property
    def coasting(self) -> bool:
        """Is :attr:`coast_m` still being integrated (spinning, or airborne for less than
        ``coast_s``)?"""
        return self.phase == SPINNING or (
            self.phase == AIRBORNE and self._coast_t < self.liftoff_t_s + self.params.coast_s
        )

    def _coast(self, t_s: float, a_z: float) -> None:
        """One vertical acceleration (its resting mean removed) into the accelerometer's height:
        constant acceleration from the previous sample, no leak and no bound."""
        if math.isfinite(self._coast_t) and t_s > self._coast_t:
            dt = t_s - self._coast_t
            self.coast_m += self._coast_v * dt + 0.5 * self._coast_a * dt * dt
            self._coast_v += self._coast_a * dt
        self._coast_a, self._coast_t = a_z, t_s

    @property
    def on_pad(self) -> bool:
        """Resting or spinning: the pad bounds the height."""
        return self.phase != AIRBORNE

    def _lift(self, t_s: float) -> None:
        self.phase, self.liftoff_t_s = AIRBORNE, t_s

    def _check_time(self, t_s: float) -> None:
        if self._timeout and self.phase == SPINNING and t_s - self.spin_t_s >= self.params.max_spin_s:
            self._lift(t_s)

    def acceleration(self, t_s: float, acceleration_mps2: np.ndarray) -> None:
        """A world-frame, gravity-removed acceleration sample (3,) m/s²."""
        self._check_time(t_s)
        a = np.asarray(acceleration_mps2, dtype=float)
        if not np.all(np.isfinite(a)):
            return
        if self.coasting:
            self._coast(
                t_s, float(a[2]) - (self._rest_sum[2] / self._rest_count if self._rest_count else 0.0)
            )
        if self.phase == AIRBORNE:
            return
        prm = self.params
        if self.phase == RESTING:
            self._window.append((t_s, a))
            while self._window and self._window[0][0] < t_s - prm.spin_window_s:
                self._window.popleft()
            values = np.array([v for _, v in self._window])
            if len(values) >= 3 and float(np.sqrt(values.var(axis=0).sum())) > prm.spin_std_mps2:
                self.phase, self.spin_t_s = SPINNING, t_s
                self._baro_level = float(np.median(self._rest_baro)) if self._rest_baro else math.nan
                self._acc_t = t_s
                bias = self._rest_sum[2] / self._rest_count if self._rest_count else 0.0
                self._coast(t_s, float(a[2]) - bias)
                return
            self._rest_sum, self._rest_count = self._rest_sum + a, self._rest_count + 1
            return
        # Spinning: integrate the climb from the resting mean (a resting accelerometer's bias).
        bias = self._rest_sum[2] / self._rest_count if self._rest_count else 0.0
        dt = t_s - self._acc_t
        self._acc_t = t_s
        if dt > 0:
            decay = math.exp(-dt / prm.leak_time_s)
            self._v = max(decay * self._v + (a[2] - bias) * dt, 0.0)
            self._climb = decay * self._climb + self._v * dt
            if self._climb > prm.climb_m:
                self._lift(t_s)

    def barometer(self, t_s: float, altitude_m: float) -> None:
        """A barometer altitude (m, any offset)."""
        self._check_time(t_s)
        if self.phase == AIRBORNE or not math.isfinite(altitude_m):
            return
        prm = self.params
        if self.phase == RESTING:
            if self._rest_baro and math.isfinite(level := float(np.median(self._rest_baro))):
                # No accelerometer to see the spin-up by: the barometer rising alone says lift-off.
                self._risen = self._risen + 1 if altitude_m > level + 2 * prm.baro_rise_m else 0
                if self._risen >= prm.baro_rise_samples and self._rest_count == 0:
                    self._lift(t_s)
                    return
            self._rest_baro.append(float(altitude_m))
            return
        if math.isfinite(self._baro_level) and altitude_m > self._baro_level + prm.baro_rise_m:
            self._lift(t_s)

    def at(self, t_s: float) -> str:
        """The phase at ``t_s`` (at or after the latest sample), ``max_spin_s`` taken into account."""
        self._check_time(t_s)
        return self.phase


__all__ = ["AIRBORNE", "RESTING", "SPINNING", "LiftoffDetector", "LiftoffParams"]
