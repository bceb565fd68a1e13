"""Ambient light at the photodiode: a DC level and mains flicker.

Room light reaches the photodiode as a constant part and a ripple at twice the mains frequency
(100 Hz on 50 Hz mains, 120 Hz on 60 Hz mains), modelled as one sinusoid::

    p_amb(t) = P_dc + P_fl·cos(2π·f_fl·t + φ_fl)           with P_fl ≤ P_dc     (eq. 1)

Where it lands in the spectrum (see :mod:`~firefly_vlp.receiver.demodulate`): DC is bin 0,
which the demodulator discards, so its only effects are shot noise and head-room.  The flicker
is a tone like an LED's: it falls between the LED bins only if the window makes it coherent on
a bin no LED uses.  On 60 Hz mains the 120 Hz ripple sits *on* the 120 Hz LED's frequency ID —
no receiver can separate the two; that is a property of the paper's frequency plan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.receiver.photodiode import PhotodiodeAmplifier
from firefly_vlp.testbed import FloatArray


@dataclass(frozen=True, kw_only=True)
class AmbientLight:
    """Ambient optical power at the photodiode (W): DC, flicker amplitude, its frequency and phase.

    The default is a dark room.  :meth:`mains` builds a lamp-lit room from a DC level and a
    modulation depth.
    """

    dc_w: float = 0.0
    flicker_w: float = 0.0
    flicker_hz: float = 100.0
    flicker_phase_rad: float = 0.0

    def __post_init__(self) -> None:
        if not (self.dc_w >= 0 and self.flicker_w >= 0 and self.flicker_hz > 0):
            raise InputError(
                "ambient dc_w and flicker_w must be >= 0 and flicker_hz > 0, got "
                f"{self.dc_w}, {self.flicker_w}, {self.flicker_hz}"
            )
        if self.flicker_w > self.dc_w:
            raise InputError(
                f"ambient flicker_w ({self.flicker_w} W) exceeds dc_w ({self.dc_w} W); light is never < 0"
            )

    @classmethod
    def mains(
        cls, *, dc_w: float, depth: float, mains_hz: float = 50.0, phase_rad: float = 0.0
    ) -> AmbientLight:
        """Lamps on ``mains_hz`` mains: ripple at 2·mains_hz of amplitude ``depth``·``dc_w``."""
        return cls(dc_w=dc_w, flicker_w=depth * dc_w, flicker_hz=2.0 * mains_hz, flicker_phase_rad=phase_rad)


def ambient_power_w(
    ambient: AmbientLight, t_s: FloatArray, amplifier: PhotodiodeAmplifier | None = None
) -> FloatArray:
    """Eq. 1 at times ``t_s`` (n,) -> (n,) W; with ``amplifier``, as seen through its bandwidth."""
    t = np.asarray(t_s, dtype=float)
    finite = t.size == 0 or (-math.inf < t.min() and t.max() < math.inf)  # NaN fails both
    if ambient.flicker_w == 0 and math.copysign(1.0, ambient.dc_w) > 0 and finite:
        # No flicker: eq. 1 is P_dc + (±0), which is P_dc to the bit, without the cosines
        # (the default dark room).
        return np.full(t.shape, ambient.dc_w)
    gain = 1.0 + 0.0j if amplifier is None else amplifier.sinusoid_response(ambient.flicker_hz)
    phase = 2 * math.pi * ambient.flicker_hz * t + ambient.flicker_phase_rad
    return ambient.dc_w + ambient.flicker_w * abs(gain) * np.cos(phase + np.angle(gain))  # (eq. 1)


__all__ = ["AmbientLight", "ambient_power_w"]
