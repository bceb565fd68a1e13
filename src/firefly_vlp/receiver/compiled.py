"""The receiver's compiled kernels: the LEDs' light at the photodiode, one pass over the samples.

The chain asks, at every ADC sample and for every LED, for the square wave's phase (eq. 1 of
:mod:`~firefly_vlp.receiver.transmitters`), the one-pole amplifier's response to it (eqs. 4–5 of
:mod:`~firefly_vlp.receiver.photodiode`) and the LED's on-level (eq. 3 of transmitters), then for
their sum over the LEDs (eq. 2 of :mod:`~firefly_vlp.receiver.chain`).  numpy spent most of that
on a dozen (n, L) temporaries.  The scalar functions here are the one definition of that
arithmetic: :func:`~firefly_vlp.receiver.transmitters.phase_cycles` and
:func:`~firefly_vlp.receiver.photodiode.one_pole_square_wave` run them over arrays, and
:func:`led_light_w` over a chunk of samples at once, doing the numpy code's operations in its
order (the sum over up to 7 LEDs in numpy's order; more are summed by numpy), so the same bits.

Compiled on first use and cached on disk with the other kernels.
"""

from __future__ import annotations

import math

import numpy as np

from firefly_vlp.localize.compiled.model import jit, jitable

#: numpy sums fewer values than this in order (``add.reduce`` of a row); more, pairwise.
IN_ORDER_SUM_MAX = 7


@jitable
def wrapped_phase(frequency_hz: float, phase_cycles: float, t: float, grid: float) -> float:
    """Eq. 1 of transmitters at one time: frac(f·t + φ/(2π)), the cycles snapped to 1/``grid``
    (a power of 2, so that multiplying by 1/grid is dividing by it, to the bit)."""
    cycles = frequency_hz * t + phase_cycles  # (eq. 1)
    cycles = np.rint(cycles * grid) * (1.0 / grid)  # np.round's half-to-even
    return cycles - np.floor(cycles)


@jitable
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
    times ``t`` (n,) for channel powers ``power`` (n, L), eqs. 1 and 2 of chain without the
    ambient light; ``on_level_divisor`` is γ·D (:func:`.transmitters.on_level_divisor`).  Summed
    in order, as numpy sums up to :data:`IN_ORDER_SUM_MAX` values (more LEDs: the chain sums
    them with numpy)."""
    n, n_leds = power.shape
    out = np.empty(n)
    for i in range(n):
        light = 0.0
        for k in range(n_leds):
            u = wrapped_phase(frequency_hz[k], phase_cycles[k], t[i], grid)
            level = one_pole_level(u, duty_cycle, a[k], y0[k], y1[k])
            light += (power[i, k] / on_level_divisor) * level  # (eq. 3 of transmitters)
        out[i] = light
    return out
