"""Sampling and the ADC: when samples are taken, and how a voltage becomes a code.

Timing.  The receiver samples in windows of N samples at rate fs, then pauses (the on-board
task computes the FFT and sleeps) before the next window.  Window w starts at
t₀ + w·T_epoch and its reading exists from its end on::

    t_{w,n} = t₀ + w·T_epoch + n/fs,       n = 0 … N−1                           (eq. 1)
    T_epoch = N/fs + T_pause,             t_epoch,w = t₀ + w·T_epoch + N/fs       (eq. 2)

The Firefly firmware (``pd_adc.c`` of the paper's public code) reads the ADC once per 1 ms RTOS
tick, 64 times, then waits 20 ticks: N = 64, fs = 1000 Hz, T_pause ≈ 20 ms, so a reading every
≈ 84 ms, which the 10 Hz log then samples (:meth:`SamplingSchedule.firmware`; a 36 ms pause gives
one reading per 100 ms log period).

Conversion.  A b-bit ADC with reference V_ref has LSB q = V_ref/2^b; it rounds and clips::

    code = clip(round(v/q), 0, 2^b − 1),      v̂ = code·q                           (eq. 3)

(12 bits at 3.0 V: q = 0.73 mV; at the Firefly deck's 0.045 V/µW one LSB is 16 nW of optical
power, and the quantisation noise of one 64-sample reading is q/sqrt(12)·sqrt(2/64) ≈ 0.8 nW.)
With ``quantise=False`` the ADC only clips to [0, (2^b − 1)·q].  The sample-and-hold aperture
of the STM32 ADC (a few to ~50 µs) averages the input over sinc(f·T_a) ≥ 0.999 at 480 Hz and is
not modelled.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from firefly_vlp.errors import InputError
from firefly_vlp.limits import MAX_SAMPLE_RATE_HZ, MAX_SAMPLES_PER_WINDOW
from firefly_vlp.testbed import FloatArray


@dataclass(frozen=True, kw_only=True)
class SamplingSchedule:
    """Sample rate fs (Hz), samples per window N, pause between windows (s).  Default: the firmware."""

    sample_rate_hz: float = 1000.0
    samples_per_window: int = 64
    pause_s: float = 0.020

    def __post_init__(self) -> None:
        rate = self.sample_rate_hz
        if (
            isinstance(rate, bool)
            or not isinstance(rate, numbers.Real)
            or not (0 < rate <= MAX_SAMPLE_RATE_HZ)
        ):
            raise InputError(
                f"sampling sample_rate_hz must be positive and at most {MAX_SAMPLE_RATE_HZ:g}, got {rate}"
            )
        object.__setattr__(self, "sample_rate_hz", float(rate))
        window = self.samples_per_window
        if (
            isinstance(window, bool)
            or not isinstance(window, numbers.Integral)
            or not (4 <= window <= MAX_SAMPLES_PER_WINDOW)
        ):
            raise InputError(
                f"sampling samples_per_window must be an integer from 4 to {MAX_SAMPLES_PER_WINDOW}, "
                f"got {window}"
            )
        object.__setattr__(self, "samples_per_window", int(window))
        if not self.pause_s >= 0:
            raise InputError(f"sampling pause_s must be >= 0, got {self.pause_s}")

    @classmethod
    def firmware(cls) -> SamplingSchedule:
        """The Firefly firmware: 64 samples at 1 kHz, then a 20 ms pause."""
        return cls()

    @classmethod
    def coherent(cls) -> SamplingSchedule:
        """96 samples at 1920 Hz (20 Hz bins, 50 ms) then 50 ms: 60/120/240/480 and 100 Hz on bins."""
        return cls(sample_rate_hz=1920.0, samples_per_window=96, pause_s=0.050)

    @property
    def window_s(self) -> float:
        """N/fs: the duration of one window (s)."""
        return self.samples_per_window / self.sample_rate_hz

    @property
    def epoch_period_s(self) -> float:
        """T_epoch, eq. 2 (s)."""
        return self.window_s + self.pause_s

    @property
    def bin_spacing_hz(self) -> float:
        """fs/N: the FFT's frequency resolution (Hz)."""
        return self.sample_rate_hz / self.samples_per_window


def window_count(schedule: SamplingSchedule, duration_s: float) -> int:
    """How many windows end within ``duration_s`` of the first one's start."""
    if not (duration_s >= 0 and math.isfinite(duration_s)):
        raise InputError(f"sampling duration_s must be finite and >= 0, got {duration_s}")
    return max(0, math.floor((duration_s - schedule.window_s) / schedule.epoch_period_s + 1e-9) + 1)


def sample_times_s(
    schedule: SamplingSchedule, duration_s: float, *, start_s: float = 0.0, windows: slice | None = None
) -> FloatArray:
    """Eq. 1: the sample times (s) of every window that ends within ``duration_s`` of ``start_s``.

    Returns a flat (n_windows·N,) array, window after window, so the channel can be evaluated at
    exactly these times; 25 s at the firmware schedule gives 297 windows × 64 samples.
    ``windows`` (a slice of the window numbers) returns only those windows' times: the same
    values as that part of the whole array, without making the whole.
    """
    n_windows = window_count(schedule, duration_s)
    numbers = np.arange(n_windows) if windows is None else np.arange(n_windows)[windows]
    starts = start_s + schedule.epoch_period_s * numbers
    offsets = np.arange(schedule.samples_per_window) / schedule.sample_rate_hz
    return (starts[:, None] + offsets).reshape(-1)  # (eq. 1)


@dataclass(frozen=True, kw_only=True)
class Adc:
    """A b-bit ADC with reference ``reference_v``; ``quantise=False`` keeps only the clipping."""

    bits: int = 12
    reference_v: float = 3.0
    quantise: bool = True

    def __post_init__(self) -> None:
        if not (isinstance(self.bits, int) and 1 <= self.bits <= 32):
            raise InputError(f"ADC bits must be an integer in 1..32, got {self.bits}")
        if not self.reference_v > 0:
            raise InputError(f"ADC reference_v must be positive, got {self.reference_v}")

    @property
    def lsb_v(self) -> float:
        """q = V_ref/2^b (V)."""
        return self.reference_v / 2**self.bits

    @property
    def full_scale_v(self) -> float:
        """The highest representable voltage (2^b − 1)·q (V)."""
        return (2**self.bits - 1) * self.lsb_v


def adc_codes(adc: Adc, voltage_v: FloatArray) -> NDArray[np.int64]:
    """Eq. 3: the integer codes for input voltages (any shape)."""
    code = np.rint(np.asarray(voltage_v, dtype=float) / adc.lsb_v)
    return np.clip(code, 0, 2**adc.bits - 1).astype(np.int64)  # (eq. 3)


def digitise_v(adc: Adc, voltage_v: FloatArray) -> FloatArray:
    """Eq. 3: what the ADC reports, in volts (code·q; unquantised: the clipped input)."""
    if adc.quantise:
        return adc_codes(adc, voltage_v).astype(float) * adc.lsb_v
    return np.asarray(np.clip(np.asarray(voltage_v, dtype=float), 0.0, adc.full_scale_v), dtype=float)


__all__ = ["Adc", "SamplingSchedule", "adc_codes", "digitise_v", "sample_times_s", "window_count"]
