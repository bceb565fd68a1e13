"""The receiver signal chain: square-wave LEDs, photodiode, ADC, FFT readings.

The chain turns the channel's per-LED power envelopes into what the drone reports, sample by
sample at the ADC rate, window by window at the reading rate.  One file per stage::

    transmitters.py  square waves at the frequency IDs; optical power vs the channel's P_i
    photodiode.py    OPT101-like amplifier: responsivity, transimpedance, bandwidth, saturation
    ambient.py       room light: DC and mains flicker
    noise.py         shot, thermal, sampling jitter (all switchable)
    adc.py           sampling schedule (windows + pauses) and the b-bit ADC
    demodulate.py    amplitude spectrum, the firmware's bin search, read-out in power units
    chain.py         ChainParams and demodulated_power(): the whole chain, and why it loses
                     amplitude at 240/480 Hz (the numbers are in its docstring)
    characterise.py  a chain measured on itself: its dark floor, crosstalk, saturation
    plan.py          frequency plans: N frequency IDs a chain separates, and which leak

Use: pick sample times, evaluate the one channel model there, run the chain::

    import numpy as np
    from firefly_vlp import Testbed, received_power
    from firefly_vlp.receiver import ChainParams, demodulated_power, sample_times_s

    testbed = Testbed.firefly_logs()
    params = ChainParams.firmware()                 # or .coherent(), .ideal(), .noiseless()
    t_s = sample_times_s(params.sampling, 25.0)     # (297·64,): 64 ms windows every 84 ms
    position_m = np.stack([1 + 0.02 * t_s, np.ones_like(t_s), np.full_like(t_s, 1.3)], axis=-1)
    power_w = received_power(testbed, position_m)   # (n, L), W; pass an attitude if tilted
    epoch_t_s, reading_w = demodulated_power(params, testbed, t_s, power_w, np.random.default_rng(1))

The readings are in the channel's units (an ideal chain returns P_i; see transmitters for how
the square wave is scaled and how the testbed's photodiode gain enters), timestamped at the end
of their window.  Every parameter is a frozen dataclass; ``rng`` is the only randomness.
"""

from __future__ import annotations

from firefly_vlp.receiver.adc import Adc, SamplingSchedule, adc_codes, digitise_v, sample_times_s
from firefly_vlp.receiver.ambient import AmbientLight, ambient_power_w
from firefly_vlp.receiver.chain import (
    ChainParams,
    demodulated_power,
    demodulated_power_in_chunks,
    photodiode_voltage_v,
)
from firefly_vlp.receiver.characterise import crosstalk, dark_floor_w, saturation_reading_w
from firefly_vlp.receiver.demodulate import (
    BinPicking,
    amplitude_spectrum,
    discrete_square_wave_gain,
    nominal_bins,
    pick_bins,
    readout_scale,
    search_bins,
)
from firefly_vlp.receiver.noise import (
    ReceiverNoise,
    jitter_amplitude_factor,
    shot_noise_std_v,
    thermal_noise_std_v,
)
from firefly_vlp.receiver.photodiode import PhotodiodeAmplifier, one_pole_square_wave, output_voltage_v
from firefly_vlp.receiver.plan import FrequencyPlan, frequency_plan
from firefly_vlp.receiver.transmitters import (
    SquareWaves,
    frequency_ids_hz,
    fundamental_fraction,
    optical_power_w,
    peak_power_w,
    phase_cycles,
    square_wave,
)

__all__ = [
    "Adc",
    "AmbientLight",
    "BinPicking",
    "ChainParams",
    "FrequencyPlan",
    "PhotodiodeAmplifier",
    "ReceiverNoise",
    "SamplingSchedule",
    "SquareWaves",
    "adc_codes",
    "ambient_power_w",
    "amplitude_spectrum",
    "crosstalk",
    "dark_floor_w",
    "demodulated_power",
    "demodulated_power_in_chunks",
    "digitise_v",
    "discrete_square_wave_gain",
    "frequency_ids_hz",
    "frequency_plan",
    "fundamental_fraction",
    "jitter_amplitude_factor",
    "nominal_bins",
    "one_pole_square_wave",
    "optical_power_w",
    "output_voltage_v",
    "peak_power_w",
    "phase_cycles",
    "photodiode_voltage_v",
    "pick_bins",
    "readout_scale",
    "sample_times_s",
    "saturation_reading_w",
    "search_bins",
    "shot_noise_std_v",
    "square_wave",
    "thermal_noise_std_v",
]
