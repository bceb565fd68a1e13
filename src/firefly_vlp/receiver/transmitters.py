"""Transmitters: each LED a square wave at its frequency ID, and the optical power it delivers.

LED i switches on and off at its frequency ID f_i (the testbed's ``Led.frequency_hz``: 2^n
multiples of a base, 60/120/240/480 Hz in the paper) plus an optional error δf_i, with duty
cycle D and phase φ_i.  Its phase in cycles and its switching state are::

    u_i(t) = frac((f_i + δf_i)·t + φ_i/(2π))                                 (eq. 1)
    s_i(t) = 1 if u_i(t) < D else 0                                          (eq. 2)

Frequency IDs: with f_i = 2^i·f_b, the harmonics of LED i are h·2^i·f_b with h odd at D = 1/2,
and none equals another LED's fundamental 2^j·f_b (j ≠ i) — the FDMA plan.

Optical power, and how it relates to the number the receiver reports.  The testbed's ``pt_w``
is the duty-averaged transmitted power (1.35 W = 2.7 W drive × 0.5 duty for the logs' testbed)
and the channel power P_i = :func:`firefly_vlp.channel.received_power` (the *envelope*, evaluated
at the sample times) already contains the photodiode read-out gain γ = ``testbed.photodiode.gain``.
So the mean optical power from LED i at the photodiode is P_i/γ, and the square wave is::

    p_i(t) = P_i(t) / (γ·D) · s_i(t)       (peak P_i/(γD), mean P_i/γ)            (eq. 3)

The Fourier series of s is D + Σ_h (2/(πh))·sin(πhD)·cos(2πh(u − D/2)), so the fundamental of
p_i has amplitude (2/π)·sin(πD)·P_i/(γD) = κ_D·P_i/γ, with the *fundamental fraction*::

    κ_D = 2·sin(πD) / (πD)                     (= 4/π at D = 1/2)               (eq. 4)

A demodulator that reports the fundamental's amplitude (the firmware's 2/N·|X_k|) reads P_i
exactly once it multiplies by γ/κ_D (:func:`firefly_vlp.receiver.demodulate.readout_scale`):

* ``Testbed.firefly_logs()`` (γ = 4/π) at D = 1/2: γ/κ_D = 1.  The reported number *is* the raw
  2/N·|X_k| of a square wave whose mean optical power is Pt·H and whose peak is 2·Pt·H —
  which is the project's reading of the logs (the logged Pr times π/4 is the mean, "the
  amplitude of the square wave" about its mean).
* ``Testbed.paper()`` (γ = 1): γ/κ_D = π/4; the chain reports the mean optical power Pt·H.

Both presets describe the same light (eq. 3 with their own Pt); only the read-out convention
differs, and the chain honours it so that an ideal receiver returns P_i for either.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.testbed import FloatArray, Testbed

_PHASE_GRID = 2.0**24


@dataclass(frozen=True, kw_only=True)
class SquareWaves:
    """How the LEDs switch: duty cycle D, and optional per-LED phase (rad) and frequency error (Hz).

    ``phase_rad`` and ``frequency_error_hz`` are ``None`` (all zero) or one value per LED of
    the testbed they are used with.  Real lamps are not synchronised: draw phases with
    :meth:`with_random_phases`.
    """

    duty_cycle: float = 0.5
    phase_rad: tuple[float, ...] | None = None
    frequency_error_hz: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if not 0 < self.duty_cycle < 1:
            raise InputError(f"square-wave duty_cycle must be in (0, 1), got {self.duty_cycle}")
        for name in ("phase_rad", "frequency_error_hz"):
            values = getattr(self, name)
            if values is not None:
                values = tuple(float(v) for v in values)
                if not all(math.isfinite(v) for v in values):
                    raise InputError(f"square-wave {name} must be finite, got {values}")
                object.__setattr__(self, name, values)

    def with_random_phases(self, rng: np.random.Generator, n_leds: int) -> SquareWaves:
        """A copy with each LED's phase drawn uniformly in [0, 2π) from ``rng``."""
        return replace(self, phase_rad=tuple(rng.uniform(0.0, 2 * math.pi, n_leds)))

    def _per_led(self, values: tuple[float, ...] | None, n_leds: int, name: str) -> FloatArray:
        if values is None:
            return np.zeros(n_leds)
        if len(values) != n_leds:
            raise InputError(f"square-wave {name} has {len(values)} values for {n_leds} LEDs")
        return np.asarray(values, dtype=float)

    def frequencies_hz(self, testbed: Testbed) -> FloatArray:
        """(L,) actual switching frequencies f_i + δf_i."""
        nominal = np.array([led.frequency_hz for led in testbed.leds], dtype=float)
        return nominal + self._per_led(self.frequency_error_hz, testbed.n_leds, "frequency_error_hz")

    def phases_rad(self, testbed: Testbed) -> FloatArray:
        """(L,) phases φ_i."""
        return self._per_led(self.phase_rad, testbed.n_leds, "phase_rad")


def frequency_ids_hz(base_hz: float, n_leds: int) -> FloatArray:
    """(L,) the FDMA plan f_i = 2^i·f_b (i = 0 … L−1): no odd harmonic hits another fundamental."""
    return base_hz * 2.0 ** np.arange(n_leds, dtype=float)


def fundamental_fraction(duty_cycle: float) -> float:
    """κ_D, eq. 4: the fundamental's amplitude over the mean of a 0/1 square wave of duty D."""
    return 2.0 * math.sin(math.pi * duty_cycle) / (math.pi * duty_cycle)


#: Phases are snapped to 1/PHASE_GRID cycles (2^-24: 1 ns at 60 Hz) so that a sample falling
#: exactly on an edge — coherent sampling at zero phase — is on or off the same way in every
#: window, whatever the rounding of t.
PHASE_GRID = _PHASE_GRID


def phase_offsets_cycles(waves: SquareWaves, testbed: Testbed) -> FloatArray:
    """(L,) each LED's phase φ_i/(2π) in cycles (eq. 1)."""
    return waves.phases_rad(testbed) / (2 * math.pi)


def phase_cycles(waves: SquareWaves, testbed: Testbed, t_s: FloatArray) -> FloatArray:
    """Eq. 1: each LED's phase u in [0, 1) cycles at times ``t_s`` (n,) -> (n, L), snapped to
    1/:data:`PHASE_GRID` cycles.  (Compiled: :func:`firefly_vlp.receiver.compiled.wrapped_phase`.)"""
    from firefly_vlp.receiver.compiled import phases  # compiled on first use

    t = np.asarray(t_s, dtype=float)
    frequency = np.ascontiguousarray(waves.frequencies_hz(testbed), dtype=float)
    u = phases(frequency, phase_offsets_cycles(waves, testbed), np.ascontiguousarray(t.ravel()), PHASE_GRID)
    return u.reshape(*t.shape, frequency.size)


def square_wave(u_cycles: FloatArray, duty_cycle: float) -> FloatArray:
    """Eq. 2: the 0/1 switching state at phase ``u_cycles`` (any shape)."""
    return (np.asarray(u_cycles) < duty_cycle).astype(float)  # (eq. 2)


def on_level_divisor(testbed: Testbed, duty_cycle: float) -> float:
    """Eq. 3's γ·D: a channel power P_i over it is the square wave's on-level."""
    return testbed.photodiode.gain * duty_cycle


def peak_power_w(channel_power_w: FloatArray, testbed: Testbed, duty_cycle: float) -> FloatArray:
    """Eq. 3: the square wave's on-level P_i/(γD) (W) for channel powers P_i (..., L)."""
    return np.asarray(channel_power_w, dtype=float) / on_level_divisor(testbed, duty_cycle)  # (eq. 3)


def optical_power_w(
    waves: SquareWaves, testbed: Testbed, t_s: FloatArray, channel_power_w: FloatArray
) -> FloatArray:
    """Instantaneous optical power of each LED at the photodiode (W), eq. 3: (n,), (n, L) -> (n, L)."""
    levels = square_wave(phase_cycles(waves, testbed, t_s), waves.duty_cycle)
    return peak_power_w(channel_power_w, testbed, waves.duty_cycle) * levels


__all__ = [
    "PHASE_GRID",
    "SquareWaves",
    "frequency_ids_hz",
    "fundamental_fraction",
    "on_level_divisor",
    "optical_power_w",
    "peak_power_w",
    "phase_cycles",
    "phase_offsets_cycles",
    "square_wave",
]
