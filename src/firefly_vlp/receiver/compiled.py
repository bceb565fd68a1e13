"""The receiver's compiled kernels: the LEDs' light at the photodiode, one pass over the samples.

The chain asks, at every ADC sample and for every LED, for the square wave's phase (eq. 1 of
:mod:`~firefly_vlp.receiver.transmitters`), the one-pole amplifier's response to it (eqs. 4–5 of
:mod:`~firefly_vlp.receiver.photodiode`) and the LED's on-level (eq. 3 of transmitters), then for
their sum over the LEDs (eq. 2 of :mod:`~firefly_vlp.receiver.chain`).  numpy spent most of that
on a dozen (n, L) temporaries.  The scalar functions here are the one definition of that
arithmetic: :func:`~firefly_vlp.receiver.transmitters.phase_cycles` and
:func:`~firefly_vlp.receiver.photodiode.one_pole_square_wave` run them over arrays, and
:func:`led_light_w` over a chunk of samples at once, doing the numpy code's operations in its
order (the sum over LEDs in numpy's pairwise order), so the same bits.

Compiled on first use and cached on disk with the other kernels.
"""

from __future__ import annotations

import math

import numpy as np

from firefly_vlp.localize.compiled.model import jit

#: numpy's pairwise summation sums blocks of up to this many values with eight accumulators.
_PAIRWISE_BLOCK = 128


@jit
def wrapped_phase(frequency_hz: float, phase_cycles: float, t: float, grid: float) -> float:
    """Eq. 1 of transmitters at one time: frac(f·t + φ/(2π)), the cycles snapped to 1/``grid``
    (a power of 2, so that multiplying by 1/grid is dividing by it, to the bit)."""
    cycles = frequency_hz * t + phase_cycles  # (eq. 1)
    cycles = np.round(cycles * grid) * (1.0 / grid)
    return cycles - np.floor(cycles)


@jit
def one_pole_level(u: float, duty_cycle: float, a: float, y0: float, y1: float) -> float:
    """Eqs. 4–5 of photodiode at phase ``u``: the one-pole's steady response to the 0/1 square
    wave, for a = T/τ and the levels y0, y1 of eq. 5 (:func:`.photodiode.one_pole_ends`);
    a = inf gives the square wave itself.  One exponential per sample: the rising edge's while
    on, the falling edge's while off."""
    on = u < duty_cycle
    if math.isinf(a):
        return 1.0 if on else 0.0
    if on:
        return 1.0 - (1.0 - y0) * math.exp(-a * u)  # (eq. 4)
    return y1 * math.exp(-a * (u - duty_cycle))


@jit
def phases(frequency_hz: np.ndarray, phase_cycles: np.ndarray, t: np.ndarray, grid: float) -> np.ndarray:
    """:func:`wrapped_phase` (n, L) at times ``t`` (n,) for each LED's f, φ/(2π) (L,)."""
    out = np.empty((t.size, frequency_hz.size))
    for i in range(t.size):
        for k in range(frequency_hz.size):
            out[i, k] = wrapped_phase(frequency_hz[k], phase_cycles[k], t[i], grid)
    return out


@jit
def one_pole_levels(
    u: np.ndarray, duty_cycle: float, a: np.ndarray, y0: np.ndarray, y1: np.ndarray
) -> np.ndarray:
    """:func:`one_pole_level` elementwise over flat arrays of one length."""
    out = np.empty(u.size)
    for i in range(u.size):
        out[i] = one_pole_level(u[i], duty_cycle, a[i], y0[i], y1[i])
    return out


@jit
def _pairwise_block(values: np.ndarray, start: int, n: int) -> float:
    """numpy's pairwise sum of n <= 128 values: in order below 8, else eight running sums."""
    if n < 8:
        total = 0.0
        for i in range(start, start + n):
            total += values[i]
        return total
    r = values[start : start + 8].copy()
    i = 8
    while i < n - n % 8:
        for j in range(8):
            r[j] += values[start + i + j]
        i += 8
    total = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        total += values[start + i]
        i += 1
    return total


@jit
def pairwise_sum(values: np.ndarray, start: int, n: int) -> float:
    """Σ values[start : start + n] in numpy's pairwise order (its ``add.reduce`` of a
    contiguous row: blocks of up to 128 values, halved at multiples of 8 above that), so the
    same bits as ``values.sum()``.  (The halving runs on an explicit stack: numba's cache does
    not load recursive functions.)"""
    if n <= _PAIRWISE_BLOCK:
        return _pairwise_block(values, start, n)
    depth = 64  # halving n > 128 down to a block takes fewer than 64 levels
    first = np.empty(depth, dtype=np.int64)
    count = np.empty(depth, dtype=np.int64)
    stage = np.zeros(depth, dtype=np.int64)
    left = np.empty(depth)
    top, result = 0, 0.0
    first[0], count[0], stage[0] = start, n, 0
    while top >= 0:
        m = count[top]
        half = m // 2 - (m // 2) % 8
        if m <= _PAIRWISE_BLOCK:
            result = _pairwise_block(values, first[top], m)
            top -= 1
        elif stage[top] == 0:
            stage[top] = 1
            first[top + 1], count[top + 1], stage[top + 1] = first[top], half, 0
            top += 1
        elif stage[top] == 1:
            left[top], stage[top] = result, 2
            first[top + 1], count[top + 1], stage[top + 1] = first[top] + half, m - half, 0
            top += 1
        else:
            result = left[top] + result
            top -= 1
    return result


@jit
def led_light_w(
    t: np.ndarray,
    power: np.ndarray,
    frequency_hz: np.ndarray,
    phase_cycles: np.ndarray,
    grid: float,
    duty_cycle: float,
    a: np.ndarray,
    y0: np.ndarray,
    y1: np.ndarray,
    on_level_divisor: float,
) -> np.ndarray:
    """Σ_i P_i/(γD)·y_i(t) (n,): the LEDs' light through the amplifier's pole at the sampled
    times ``t`` (n,) for channel powers ``power`` (n, L), eqs. 1 and 2 of chain (without the
    ambient light); ``on_level_divisor`` is γ·D (:func:`.transmitters.on_level_divisor`)."""
    n, n_leds = power.shape
    out = np.empty(n)
    light = np.empty(n_leds)
    for i in range(n):
        for k in range(n_leds):
            u = wrapped_phase(frequency_hz[k], phase_cycles[k], t[i], grid)
            level = one_pole_level(u, duty_cycle, a[k], y0[k], y1[k])
            light[k] = (power[i, k] / on_level_divisor) * level  # (eq. 3 of transmitters)
        out[i] = pairwise_sum(light, 0, n_leds)
    return out
