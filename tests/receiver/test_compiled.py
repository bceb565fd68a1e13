"""The receiver's compiled light (phases, one-pole levels, their sum over the LEDs) gives the bits
of the numpy arithmetic it replaced."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from firefly_vlp.receiver import (
    ChainParams,
    PhotodiodeAmplifier,
    SquareWaves,
    one_pole_square_wave,
    output_voltage_v,
    phase_cycles,
    photodiode_voltage_v,
    sample_times_s,
)
from firefly_vlp.receiver.compiled import IN_ORDER_SUM_MAX, led_light_w
from firefly_vlp.receiver.photodiode import one_pole_ends
from firefly_vlp.receiver.transmitters import PHASE_GRID
from firefly_vlp.testbed import Testbed


def _numpy_phase(frequency: np.ndarray, phase_rad: np.ndarray, t: np.ndarray) -> np.ndarray:
    cycles = frequency * t[:, None] + phase_rad / (2 * math.pi)
    cycles = np.round(cycles * PHASE_GRID) / PHASE_GRID
    return cycles - np.floor(cycles)


def _numpy_levels(u: np.ndarray, duty: float, a: np.ndarray) -> np.ndarray:
    on = u < duty
    with np.errstate(over="ignore", invalid="ignore"):
        y1 = np.expm1(-a * duty) / np.expm1(-a)
        y0 = y1 * np.exp(-a * (1.0 - duty))
        decay = np.exp(np.where(on, -a * u, -a * (u - duty)))
        level = np.where(on, 1.0 - (1.0 - y0) * decay, y1 * decay)
    return np.where(np.isinf(a), on.astype(float), level)


def test_phases_and_one_pole_levels_are_the_numpy_formulas_to_the_bit() -> None:
    testbed = Testbed.paper()
    rng = np.random.default_rng(0)
    waves = SquareWaves(duty_cycle=0.4, frequency_error_hz=(0.1, -0.2, 0.0, 0.3)).with_random_phases(rng, 4)
    t = np.sort(rng.uniform(0.0, 3600.0, 3000))
    t[:4] = [0.0, 1 / 60, 0.5 / 120, 1.0]  # on the edges too
    u = phase_cycles(waves, testbed, t)
    expected = _numpy_phase(waves.frequencies_hz(testbed), waves.phases_rad(testbed), t)
    assert u.tobytes() == expected.tobytes()
    # Finite and infinite T/tau side by side, and a plain square wave.
    a = np.array([1e3, 50.0, np.inf, 3.0])
    assert one_pole_square_wave(u, 0.4, a).tobytes() == _numpy_levels(u, 0.4, a).tobytes()
    square = one_pole_square_wave(u, 0.4, np.full(4, np.inf))
    assert square.tobytes() == (u < 0.4).astype(float).tobytes()


@pytest.mark.parametrize("n_leds", [1, 4, 7])
def test_the_leds_light_is_numpys_on_levels_times_levels_summed_as_numpy_sums(n_leds: int) -> None:
    rng = np.random.default_rng(n_leds)
    t = np.sort(rng.uniform(0.0, 600.0, 500))
    power = rng.uniform(0.0, 1e-5, (t.size, n_leds)) * 10.0 ** rng.integers(-3, 1, (t.size, n_leds))
    frequency = rng.uniform(10.0, 490.0, n_leds)
    phase = rng.uniform(0.0, 2 * math.pi, n_leds)
    a = 1.0 / (frequency * PhotodiodeAmplifier.firefly_deck().time_constant_s)
    a[::3] = np.inf
    duty, divisor = 0.5, 4 / math.pi * 0.5
    y0, y1 = one_pole_ends(duty, a)
    total = led_light_w(t, power, frequency, phase / (2 * math.pi), PHASE_GRID, duty, a, y0, y1, divisor)
    light = power / divisor * _numpy_levels(_numpy_phase(frequency, phase, t), duty, a)
    assert total.tobytes() == light.sum(axis=-1).tobytes()


@pytest.mark.parametrize("n_leds", [4, IN_ORDER_SUM_MAX + 1, 16])
def test_the_chains_voltage_is_the_numpy_formulas_with_few_leds_and_many(n_leds: int) -> None:
    """Up to 7 LEDs the compiled pass, beyond it per LED and numpy's sum: the same bits."""
    paper = Testbed.paper()
    leds = tuple(
        replace(paper.leds[0], frequency_hz=20.0 + 28.0 * k, position_m=(0.1 * k, 0.5, 0.0))
        for k in range(n_leds)
    )
    testbed = replace(paper, leds=leds)
    rng = np.random.default_rng(n_leds)
    params = ChainParams.firmware().noiseless()
    params = replace(params, waves=params.waves.with_random_phases(rng, n_leds))
    t = sample_times_s(params.sampling, 1.0)
    power = rng.uniform(1e-7, 1e-5, (t.size, n_leds))
    volts = photodiode_voltage_v(params, testbed, t, power, rng)
    amp, duty = params.amplifier, params.waves.duty_cycle
    frequency = params.waves.frequencies_hz(testbed)
    levels = _numpy_levels(
        _numpy_phase(frequency, params.waves.phases_rad(testbed), t),
        duty,
        1.0 / (frequency * amp.time_constant_s),
    )
    total = (power / (testbed.photodiode.gain * duty) * levels).sum(axis=-1)
    assert volts.tobytes() == output_voltage_v(amp, total + 0.0, np.zeros(t.size)).tobytes()
