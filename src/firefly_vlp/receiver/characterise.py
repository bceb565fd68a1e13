"""What a receiver chain is, measured on the chain itself: its noise floor in the dark, the
leakage between LEDs' readings (crosstalk) and each LED's clipped ceiling (saturation), each
through :func:`~firefly_vlp.receiver.chain.demodulated_power` and remembered per receiver chain
and LED frequencies (:func:`receiver_view`), so a scenario's estimators can believe the noise,
leakage and ceiling its receiver has; remembered on disk too, across runs
(:mod:`~firefly_vlp.receiver.remembered`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import replace

import numpy as np

from firefly_vlp.optics import Led
from firefly_vlp.receiver.adc import sample_times_s
from firefly_vlp.receiver.chain import ChainParams, demodulated_power
from firefly_vlp.receiver.remembered import remembered
from firefly_vlp.testbed import FloatArray, Testbed


def dark_floor_w(params: ChainParams, testbed: Testbed, *, duration_s: float = 30.0, seed: int = 0) -> float:
    """The chain's noise floor (W): the RMS reading with no LED light, ambient and noise only.

    What :attr:`~firefly_vlp.testbed.Noise.floor_w` means (the real logs' floor is this RMS on
    the take-off pad); measured here by running the chain in the dark for ``duration_s`` with
    its own seeded generator, so a scenario's estimators can believe the floor its receiver has.

    Measured once per receiver chain and LED frequencies (:func:`receiver_view`), then remembered.
    """
    return _dark_floor_w(params, receiver_view(testbed), duration_s, seed)


@functools.lru_cache(maxsize=64)
def _dark_floor_w(params: ChainParams, testbed: Testbed, duration_s: float, seed: int) -> float:
    """The measurement behind :func:`dark_floor_w`, on the receiver's view of the testbed."""

    def measure() -> float:
        t = sample_times_s(params.sampling, duration_s)
        _, readings = demodulated_power(
            params, testbed, t, np.zeros((t.size, testbed.n_leds)), np.random.default_rng(seed)
        )
        return float(np.sqrt(np.mean(readings**2)))

    return remembered("dark_floor_w", (params, testbed, duration_s, seed), measure, float)


def receiver_view(testbed: Testbed) -> Testbed:
    """The testbed as the receiver chain sees it: its LEDs' frequencies and its photodiode (the
    chain never reads the LEDs' places, axes, patterns or powers, nor the noise the estimators
    believe), so that the measurements above are made once per receiver and LED frequencies,
    not again for every layout of the same LEDs (they took 0.2-4 s for 4-64 LEDs).  Its LEDs
    face the photodiode (down at one facing up), as a testbed's must."""
    side = (0.0, 0.0, -1.0 if testbed.photodiode.facing == "up" else 1.0)
    leds = tuple(
        Led(
            position_m=(0.0, 0.0, 0.0),
            frequency_hz=led.frequency_hz,
            pt_w=1.0,
            lambertian_order=1.0,
            normal=side,
        )
        for led in testbed.leds
    )
    return Testbed(name="receiver", leds=leds, photodiode=testbed.photodiode)


def _lone_led_readings(
    params: ChainParams, testbed: Testbed, led: int, power_w: float, phases: int
) -> FloatArray:
    """Readings (phases, L) of one window with LED ``led`` alone lit at ``power_w``, at ``phases``
    evenly spaced phases of its square wave, through the noiseless chain."""
    quiet = params.noiseless()
    t = sample_times_s(quiet.sampling, quiet.sampling.window_s)
    n = testbed.n_leds
    lit = np.zeros((t.size, n))
    lit[:, led] = power_w
    out = []
    for phase in 2 * math.pi * np.arange(phases) / phases:
        waves = replace(quiet.waves, phase_rad=tuple(phase if k == led else 0.0 for k in range(n)))
        chain = replace(quiet, waves=waves)
        _, readings = demodulated_power(chain, testbed, t, lit, np.random.default_rng(0))
        out.append(readings[0])
    return np.array(out)


def crosstalk(params: ChainParams, testbed: Testbed, *, phases: int = 64) -> tuple[tuple[float, ...], ...]:
    """The chain's leakage between LEDs (L × L, diagonal 0): RMS reading of LED i per watt of LED j.

    Measured as :attr:`~firefly_vlp.testbed.Noise.crosstalk` defines it: each LED lit alone at a
    constant power through the noiseless chain for one window, at ``phases`` evenly spaced
    phases of its square wave (the leakage depends on the phase, and a flight meets them all).

    Measured once per receiver chain and LED frequencies (:func:`receiver_view`), then remembered.
    """
    return _crosstalk(params, receiver_view(testbed), phases)


@functools.lru_cache(maxsize=64)
def _crosstalk(params: ChainParams, testbed: Testbed, phases: int) -> tuple[tuple[float, ...], ...]:
    """The measurement behind :func:`crosstalk`, on the receiver's view of the testbed."""

    def measure() -> tuple[tuple[float, ...], ...]:
        n = testbed.n_leds
        table = np.zeros((n, n))
        for j in range(n):
            readings = _lone_led_readings(params, testbed, j, 1e-6, phases) / 1e-6
            table[:, j] = np.sqrt(np.mean(readings**2, axis=0))
        np.fill_diagonal(table, 0.0)
        return tuple(tuple(float(f"{v:.3g}") for v in row) for row in table)

    return remembered("crosstalk", (params, testbed, phases), measure, _table)


def saturation_reading_w(params: ChainParams, testbed: Testbed, *, phases: int = 64) -> tuple[float, ...]:
    """Each LED's ceiling (W), as :attr:`~firefly_vlp.testbed.Noise.saturation_w` defines it.

    Each LED is lit alone far past the rail (at 100 × (V_rail − V_dark)/(V/W) of channel power;
    the rail is the amplifier's or the ADC's, the lower), through the noiseless chain for one
    window, at ``phases`` evenly spaced phases of its square wave.  A clipped square wave reads
    about the same whatever the power above the rail, but not whatever the phase in the window;
    the ceiling is the smallest clipped reading over the phases, less 1 % for the read-out noise.
    So a reading at or above it may be clipped and one clipped alone reads at or above it; the
    price is a few unclipped readings just below the rail, also given up.  The LEDs differ by
    their bins' read-out gains.

    Measured once per receiver chain and LED frequencies (:func:`receiver_view`), then remembered.
    """
    return _saturation_reading_w(params, receiver_view(testbed), phases)


@functools.lru_cache(maxsize=64)
def _saturation_reading_w(params: ChainParams, testbed: Testbed, phases: int) -> tuple[float, ...]:
    """The measurement behind :func:`saturation_reading_w`, on the receiver's view of the testbed."""
    quiet = params.noiseless()
    amp = quiet.amplifier
    drive_w = 100.0 * (min(amp.saturation_v, quiet.adc.full_scale_v) - amp.dark_offset_v) / amp.volts_per_watt

    def measure() -> tuple[float, ...]:
        return tuple(
            float(f"{0.99 * _lone_led_readings(params, testbed, j, drive_w, phases)[:, j].min():.3g}")
            for j in range(testbed.n_leds)
        )

    return remembered("saturation_reading_w", (params, testbed, phases), measure, _row)


def _row(stored: list[float]) -> tuple[float, ...]:
    """A row of floats as JSON stored it (a list)."""
    return tuple(float(v) for v in stored)


def _table(stored: list[list[float]]) -> tuple[tuple[float, ...], ...]:
    return tuple(_row(row) for row in stored)


__all__ = ["crosstalk", "dark_floor_w", "receiver_view", "saturation_reading_w"]
