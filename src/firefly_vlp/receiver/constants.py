"""The receiver chain's per-flight constants: what it takes from its parameters and testbed alone.

:func:`chain_constants` checks the LEDs' frequencies against the sampling and computes, once per
flight rather than once per chunk of samples, what every chunk of :mod:`~firefly_vlp.receiver.chain`
uses: eq. 1's frequencies, phases and one-pole constants, the noise's bandwidth and thermal level,
eq. 6's search bins and read-out scale (the same functions, so the same bits).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from firefly_vlp.errors import InputError
from firefly_vlp.receiver.demodulate import nominal_bins, readout_scale, search_bins
from firefly_vlp.receiver.noise import thermal_noise_std_v
from firefly_vlp.receiver.photodiode import one_pole_ends
from firefly_vlp.receiver.transmitters import on_level_divisor, phase_offsets_cycles
from firefly_vlp.testbed import FloatArray, Testbed

if TYPE_CHECKING:
    from firefly_vlp.receiver.chain import ChainParams


@dataclass(frozen=True, eq=False)
class ChainConstants:
    """What the chain takes from its parameters and testbed alone, checked and computed once
    per flight (not per chunk): the LEDs' frequencies, eq. 1's one-pole constants, the noise's
    bandwidth and thermal level, eq. 6's search bins and read-out scale."""

    frequency_hz: FloatArray
    period_over_tau: FloatArray
    y0: FloatArray
    y1: FloatArray
    phase_cycles: FloatArray
    on_level_divisor: float
    bandwidth_hz: float
    thermal_std_v: float
    bins: NDArray[np.int64]
    scale: float


def chain_constants(params: ChainParams, testbed: Testbed) -> ChainConstants:
    """Check ``params``' frequencies against its sampling and take the per-flight constants."""
    nyquist = params.sampling.sample_rate_hz / 2
    frequencies = params.waves.frequencies_hz(testbed)
    if np.any(frequencies >= nyquist):
        raise InputError(
            f"receiver: LED frequencies {frequencies.tolist()} Hz must be below the Nyquist {nyquist} Hz"
        )
    spacing = params.sampling.bin_spacing_hz
    if np.any(frequencies < spacing):
        raise InputError(
            f"receiver: LED frequencies {frequencies.tolist()} Hz must be at least the FFT's bin "
            f"spacing, sampling sample_rate_hz / samples_per_window = {spacing:g} Hz"
        )
    noise, amp, sampling = params.noise, params.amplifier, params.sampling
    frequency = np.ascontiguousarray(frequencies, dtype=float)
    duty = params.waves.duty_cycle
    with np.errstate(divide="ignore"):  # an instantaneous amplifier (tau = 0) has T/tau = inf
        period_over_tau = 1.0 / (frequency * amp.time_constant_s)
    y0, y1 = one_pole_ends(duty, period_over_tau)
    bandwidth = noise.bandwidth_for(sampling.sample_rate_hz)
    n = sampling.samples_per_window
    nominal_hz = np.array([led.frequency_hz for led in testbed.leds], dtype=float)
    return ChainConstants(
        frequency_hz=frequency,
        period_over_tau=period_over_tau,
        y0=y0,
        y1=y1,
        phase_cycles=phase_offsets_cycles(params.waves, testbed),
        on_level_divisor=on_level_divisor(testbed, duty),
        bandwidth_hz=bandwidth,
        thermal_std_v=thermal_noise_std_v(amp, bandwidth, noise.temperature_k),
        bins=search_bins(
            params.bins, nominal_bins(nominal_hz, sampling.sample_rate_hz, n, params.bins.nominal), n
        ),
        scale=readout_scale(testbed, amp, duty),
    )


__all__ = ["ChainConstants", "chain_constants"]
