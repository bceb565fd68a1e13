"""Run time of the receiver chain for one 25 s flight, per chain preset, in one run on this machine.

Run: python benchmarks/bench_receiver.py
Prints windows × samples × LEDs, the best of 20 runs of demodulated_power (channel evaluation
excluded, then included), and the ratio of each preset to the firmware chain; then the
noiseless read-out of a lone LED per frequency ID (reading / channel power, the mean over 32
phases) for the ideal and the firmware chains: the loss the firmware's window makes.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from _timing import best_of  # benchmarks/ is on sys.path when a script runs
from firefly_vlp.channel import received_power
from firefly_vlp.receiver import AmbientLight, ChainParams, ReceiverNoise, demodulated_power, sample_times_s
from firefly_vlp.testbed import Testbed

DURATION_S = 25.0


def _loop_position_m(t_s: np.ndarray) -> np.ndarray:
    angle = 2 * np.pi * t_s / 12.0
    x_m, y_m = 1 + 0.5 * np.cos(angle), 1 + 0.5 * np.sin(angle)
    return np.stack([x_m, y_m, 1.3 + 0.25 * np.sin(2 * angle)], axis=-1)


def main() -> None:
    testbed = Testbed.firefly_logs()
    presets = {
        "firmware": ChainParams.firmware(),
        "firmware + jitter + lamps": ChainParams(
            noise=ReceiverNoise(sample_jitter_s=2.7e-4), ambient=AmbientLight.mains(dc_w=2e-6, depth=0.1)
        ),
        "coherent": ChainParams.coherent(),
    }
    times = {}
    for name, params in presets.items():
        t_s = sample_times_s(params.sampling, DURATION_S)
        n_windows = t_s.size // params.sampling.samples_per_window
        power = received_power(testbed, _loop_position_m(t_s))
        chain_s = best_of(
            20, lambda p=params, t=t_s, w=power: demodulated_power(p, testbed, t, w, np.random.default_rng(0))
        )
        total_s = best_of(
            20,
            lambda p=params, t=t_s: demodulated_power(
                p, testbed, t, received_power(testbed, _loop_position_m(t)), np.random.default_rng(0)
            ),
        )
        times[name] = chain_s
        print(
            f"{name:28s} {n_windows} windows × {params.sampling.samples_per_window} samples × "
            f"{testbed.n_leds} LEDs: chain {chain_s * 1e3:6.1f} ms, with channel {total_s * 1e3:6.1f} ms"
        )
    for name, seconds in times.items():
        print(f"{name:28s} {seconds / times['firmware']:.2f} × firmware")
    _readout(testbed)


def _readout(testbed: Testbed, phases: int = 32) -> None:
    """Reading / channel power of each LED lit alone, noiseless, mean over its phase."""
    frequencies = "/".join(f"{led.frequency_hz:g}" for led in testbed.leds)
    print(f"lone-LED read-out, noiseless, mean over {phases} phases ({frequencies} Hz):")
    for name, params in (("ideal", ChainParams.ideal()), ("firmware", ChainParams.firmware().noiseless())):
        t_s = sample_times_s(params.sampling, params.sampling.window_s)
        ratios = []
        for j in range(testbed.n_leds):
            lit = np.zeros((t_s.size, testbed.n_leds))
            lit[:, j] = 1e-6
            readings = []
            for phase in 2 * math.pi * np.arange(phases) / phases:
                waves = dataclasses.replace(
                    params.waves, phase_rad=tuple(phase if k == j else 0.0 for k in range(testbed.n_leds))
                )
                run = dataclasses.replace(params, waves=waves)
                readings.append(demodulated_power(run, testbed, t_s, lit, np.random.default_rng(0))[1][0, j])
            ratios.append(float(np.mean(readings)) / 1e-6)
        print(f"{name:28s} " + "  ".join(f"{r:.4f}" for r in ratios))


if __name__ == "__main__":
    main()
