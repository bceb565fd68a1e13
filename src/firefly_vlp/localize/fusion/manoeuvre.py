"""How hard the drone manoeuvres sideways, measured from its own attitude, to scale fusion's
horizontal motion model to the flight (``FusionParams.manoeuvre_ref_mps2``).

A quadrotor accelerates sideways by tilting: its horizontal acceleration is g·(u_x, u_y)/u_z,
u the body's up axis in the world.  At each power epoch that acceleration is band-passed
(a first-order low-pass of :data:`SHORT_S` less one of :data:`LONG_S`: the manoeuvres, without
the attitude estimate's own slow offset or its sample noise) and its mean square is averaged over
:data:`MEAN_S`.  Its root, relative to a reference level, says how much more the drone
manoeuvres than the flights the motion model's density was chosen on.

Why (issue 17, ``benchmarks/bench_usd.py``): fusion's horizontal motion model (a Gauss-Markov
velocity of stationary spread 0.18 m/s) was chosen on the real flights, which fly at 0.22-0.26
m/s (median).  Bitcraze's uSD flight flies at 0.33 m/s (median), 0.78 m/s (90th percentile):
the filter's speed lagged (0.13 against 0.42 m/s rms on a synthetic circle), its horizontal
position ran ~18 cm behind, and since the powers of m ≈ 7 LEDs hardly change with height near
1.5 m, the powers' best height at the lagged position was 0.3 m low, which the barometer's
offset then followed.  This level is 0.14-0.18 m/s² on the real flights t1-t8 (mean in flight)
and 0.40 m/s² on the uSD flight.
"""

from __future__ import annotations

import math

import numpy as np

from firefly_vlp.attitude import sideways_acceleration

#: The band-pass's time constants (s) and the mean square's averaging time (s).
SHORT_S, LONG_S, MEAN_S = 0.5, 5.0, 10.0


class ManoeuvreLevel:
    """The running manoeuvring level (see the module docstring), relative to ``reference_mps2``;
    it starts at the reference.  Plain floats: it runs once per power epoch, beside fusion's
    compiled updates."""

    def __init__(self, reference_mps2: float) -> None:
        self._reference = reference_mps2
        self._t = math.nan
        self._fast = [0.0, 0.0]
        self._slow = [0.0, 0.0]
        self._mean_square = reference_mps2**2
        self._dt = math.nan  # the last step and its three filter coefficients
        self._gains = (0.0, 0.0, 0.0)

    def update(self, t_s: float, attitude_rad: np.ndarray) -> float:
        """Take the attitude (roll, pitch, yaw rad) at ``t_s``; the level ÷ the reference."""
        gx, gy = (float(c) for c in sideways_acceleration(*attitude_rad.tolist()))
        fast, slow = self._fast, self._slow
        if math.isnan(self._t):
            fast[0] = slow[0] = gx
            fast[1] = slow[1] = gy
        else:
            dt = max(t_s - self._t, 0.0)
            if dt != self._dt:  # the epochs' steps repeat: their coefficients once
                self._dt = dt
                self._gains = (
                    -math.expm1(-dt / SHORT_S),
                    -math.expm1(-dt / LONG_S),
                    -math.expm1(-dt / MEAN_S),
                )
            k_fast, k_slow, k_mean = self._gains
            fast[0] += (gx - fast[0]) * k_fast
            fast[1] += (gy - fast[1]) * k_fast
            slow[0] += (gx - slow[0]) * k_slow
            slow[1] += (gy - slow[1]) * k_slow
            band2 = (fast[0] - slow[0]) ** 2 + (fast[1] - slow[1]) ** 2
            self._mean_square += (band2 - self._mean_square) * k_mean
        self._t = t_s
        return math.sqrt(self._mean_square) / self._reference


__all__ = ["LONG_S", "MEAN_S", "SHORT_S", "ManoeuvreLevel"]
