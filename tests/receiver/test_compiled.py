"""The receiver's compiled light (phases, one-pole levels, their sum over the LEDs) gives the bits
of the numpy arithmetic it replaced."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firefly_vlp.receiver import PhotodiodeAmplifier, SquareWaves, one_pole_square_wave, phase_cycles
from firefly_vlp.receiver.compiled import led_light_w, pairwise_sum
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


@pytest.mark.parametrize("n_leds", [1, 4, 16, 200])
def test_the_leds_light_is_numpys_on_levels_times_levels_summed_as_numpy_sums(n_leds: int) -> None:
    rng = np.random.default_rng(n_leds)
    t = np.sort(rng.uniform(0.0, 600.0, 500))
    power = rng.uniform(0.0, 1e-5, (t.size, n_leds)) * 10.0 ** rng.integers(-3, 1, (t.size, n_leds))
    frequency = rng.uniform(10.0, 490.0, n_leds)
    phase = rng.uniform(0.0, 2 * math.pi, n_leds)
    amplifier = PhotodiodeAmplifier.firefly_deck()
    a = 1.0 / (frequency * amplifier.time_constant_s)
    a[::3] = np.inf
    duty, divisor = 0.5, 4 / math.pi * 0.5
    y0, y1 = one_pole_ends(duty, a)
    light = led_light_w(t, power, frequency, phase / (2 * math.pi), PHASE_GRID, duty, a, y0, y1, divisor)
    levels = _numpy_levels(_numpy_phase(frequency, phase, t), duty, a)
    assert light.tobytes() == (power / divisor * levels).sum(axis=-1).tobytes()


def test_the_pairwise_sum_is_numpys_at_every_length() -> None:
    rng = np.random.default_rng(1)
    for n in (0, 1, 7, 8, 9, 127, 128, 129, 200, 1000, 4099):
        x = rng.uniform(0.0, 1.0, n) * 10.0 ** rng.integers(-9, 0, n)
        padded = np.concatenate([[3.0], x, [5.0]])
        assert pairwise_sum(padded, 1, n) == x.sum()
