"""The photodiode and its transimpedance amplifier (OPT101-like): optical power -> output voltage.

The photodiode of responsivity ℜ turns the total optical power p(t) into a current, the amplifier
of feedback resistance R_f (and bandwidth B_fe) into a voltage above its dark output offset,
which cannot leave the range from 0 V to the saturation level a headroom below the supply::

    i(t) = ℜ·p(t)                                                            (eq. 1)
    v(t) = V_dark + R_f·(h ∗ i)(t) + n(t)                                    (eq. 2)
    v_out(t) = min(max(v(t), 0), V_s − V_headroom)                           (eq. 3)

h is a one-pole low-pass of time constant τ = 1/(2π·B_fe), n the amplifier's noise
(:mod:`~firefly_vlp.receiver.noise`).  Because the LEDs' envelopes vary slowly against τ, each
square wave passes h as a periodic wave, whose steady-state response over one period T = 1/f,
with a = T/τ and the phase u of eq. 1 of :mod:`~firefly_vlp.receiver.transmitters`, is::

    y(u) = 1 − (1 − y₀)·exp(−a·u)          for u < D                         (eq. 4)
    y(u) = y₁·exp(−a·(u − D))              for u ≥ D
    y₁ = (1 − e^(−aD)) / (1 − e^(−a)),  y₀ = y₁·e^(−a(1−D))                  (eq. 5)

and a sinusoid of frequency f is scaled by 1/sqrt(1 + (f/B_fe)²) and delayed by atan(f/B_fe).

OPT101 figures (data sheet): ℜ ≈ 0.45 A/W near 650–850 nm, internal R_f = 1 MΩ (0.45 V/µW),
bandwidth 14 kHz at 1 MΩ, dark output ≈ 7.5 mV, output swing to about 1.3 V below the supply.
At 14 kHz the filter is invisible at the LED frequencies (|h| = 0.9994 at 480 Hz); it only
rounds the edges, which slightly tames the aliased harmonics.

The Firefly deck (:meth:`PhotodiodeAmplifier.firefly_deck`) converts with 0.045 V/µW in its
firmware, i.e. 0.45 A/W × 100 kΩ.  That is consistent with the testbed's powers: in flight the
channel gives about 1–12 µW per LED, whose square-wave peaks (2× the mean) would reach 1–10 V
at 1 MΩ, past the rail, but stay at 0.1–1 V at 100 kΩ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.testbed import FloatArray


@dataclass(frozen=True, kw_only=True)
class PhotodiodeAmplifier:
    """OPT101-like photodiode + transimpedance amplifier; defaults are the data sheet's (1 MΩ).

    ``bandwidth_hz`` may be ``math.inf`` (an ideal, instantaneous amplifier).
    """

    responsivity_a_per_w: float = 0.45
    transimpedance_ohm: float = 1.0e6
    bandwidth_hz: float = 14.0e3
    dark_offset_v: float = 7.5e-3
    supply_v: float = 3.7
    headroom_v: float = 1.3

    def __post_init__(self) -> None:
        positive = ("responsivity_a_per_w", "transimpedance_ohm", "bandwidth_hz", "supply_v")
        for name in positive:
            if not getattr(self, name) > 0:
                raise InputError(f"photodiode amplifier {name} must be positive, got {getattr(self, name)}")
        if not (self.dark_offset_v >= 0 and self.headroom_v >= 0):
            raise InputError("photodiode amplifier dark_offset_v and headroom_v must be >= 0")
        if not self.saturation_v > self.dark_offset_v:
            raise InputError(
                f"photodiode amplifier saturates at {self.saturation_v} V, not above its dark offset "
                f"{self.dark_offset_v} V"
            )

    @classmethod
    def firefly_deck(cls) -> PhotodiodeAmplifier:
        """The Firefly deck: the firmware's 0.045 V/µW (100 kΩ), a 3.7 V single-cell supply."""
        return cls(transimpedance_ohm=1.0e5)

    @property
    def volts_per_watt(self) -> float:
        """ℜ·R_f: output volts per watt of optical power (V/W)."""
        return self.responsivity_a_per_w * self.transimpedance_ohm

    @property
    def saturation_v(self) -> float:
        """V_s − V_headroom: the highest output voltage (V)."""
        return self.supply_v - self.headroom_v

    @property
    def time_constant_s(self) -> float:
        """τ = 1/(2π·B_fe) (s); 0 for an instantaneous amplifier."""
        return 1.0 / (2 * math.pi * self.bandwidth_hz)

    def sinusoid_response(self, frequency_hz: float) -> complex:
        """The one-pole's complex gain at ``frequency_hz``: 1/(1 + j·f/B_fe)."""
        return 1.0 / complex(1.0, frequency_hz / self.bandwidth_hz)


def one_pole_ends(duty_cycle: float, period_over_tau: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Eq. 5: the steady response's levels y0 (at switch-on) and y1 (at switch-off) for a = T/τ
    (any shape; a = inf gives 0 and 1)."""
    a = np.asarray(period_over_tau, dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):
        y1 = np.expm1(-a * duty_cycle) / np.expm1(-a)  # (eq. 5)
        y0 = y1 * np.exp(-a * (1.0 - duty_cycle))
    return y0, y1


def one_pole_square_wave(u_cycles: FloatArray, duty_cycle: float, period_over_tau: FloatArray) -> FloatArray:
    """Eqs. 4–5: steady-state one-pole response of a 0/1 square wave at phase ``u_cycles``.

    ``u_cycles`` (..., L), ``period_over_tau`` a = T/τ per LED (L,) or broadcastable; ``a = inf``
    gives the square wave itself.  (Compiled: :func:`firefly_vlp.receiver.compiled.one_pole_level`.)
    """
    from firefly_vlp.receiver.compiled import one_pole_levels  # compiled on first use

    u = np.asarray(u_cycles, dtype=float)
    a = np.asarray(period_over_tau, dtype=float)
    shape = np.broadcast_shapes(u.shape, a.shape)
    y0, y1 = one_pole_ends(duty_cycle, a)
    flat = [np.ascontiguousarray(np.broadcast_to(x, shape)).ravel() for x in (u, a, y0, y1)]
    return one_pole_levels(flat[0], duty_cycle, flat[1], flat[2], flat[3]).reshape(shape)


def output_voltage_v(
    amplifier: PhotodiodeAmplifier, optical_power_w: FloatArray, noise_v: FloatArray | float = 0.0
) -> FloatArray:
    """Eqs. 1–3: amplifier output (V) for the (already band-limited) total optical power (W)."""
    v = amplifier.dark_offset_v + amplifier.volts_per_watt * np.asarray(optical_power_w) + noise_v  # (eq. 2)
    return np.clip(v, 0.0, amplifier.saturation_v)  # (eq. 3)


__all__ = ["PhotodiodeAmplifier", "one_pole_ends", "one_pole_square_wave", "output_voltage_v"]
