"""The whole receiver chain: channel powers -> square waves -> photodiode -> ADC -> FFT readings.

Input: per LED the channel power P_i(t_n) = ``channel.received_power(testbed, position,
attitude)`` at the sample times (the slowly varying envelope; this module never evaluates the
Lambertian model itself).  Per sample n (with jitter δ_n) and window w of N samples::

    p_i(t_n) = P_i(t_n)/(γ·D) · y_i(t_n + δ_n)     y: eq. 2 of transmitters, or its one-pole
                                                    response (eqs. 4–5 of photodiode)   (eq. 1)
    p(t_n) = Σ_i p_i(t_n) + p_amb(t_n + δ_n)                                             (eq. 2)
    v_n = clip(V_dark + ℜ·R_f·p(t_n) + n_shot + n_th, 0, V_s − V_headroom)               (eq. 3)
    v̂_n = q·clip(round(v_n/q), 0, 2^b − 1)                                               (eq. 4)
    A_{w,k} = (2/N)·|Σ_n v̂_{w,n}·e^(−2πj·kn/N)|                                         (eq. 5)
    R_{w,i} = γ/(κ_D·ℜ·R_f) · max over LED i's search bins of A_{w,k}                    (eq. 6)

timestamped at the window's end, t_{w,N−1} + 1/fs.  Eq. 1 is chosen so that an ideal chain
reads R = P: the fundamental of p_i has amplitude κ_D·P_i/γ (κ_D = 2 sin(πD)/(πD)) and eq. 6
divides it out.  For ``Testbed.firefly_logs()`` (γ = 4/π, D = ½) the factor γ/κ_D is 1 and R is
the firmware's raw 2/N·|X_k|; for ``Testbed.paper()`` (γ = 1) R is the mean optical power.
A reading averages its window: for a slowly varying P it is close to P's mean over the window,
i.e. P about half a window (32 ms on board) before its timestamp.

Ideal chain (:meth:`ChainParams.ideal`: 1920 Hz, N = 96, 20 Hz bins, each LED read at its own
bin, instantaneous amplifier, no noise, ambient or quantisation).  Every frequency ID is on a
bin and each period holds an even number M = fs/f of samples, so the reading is exactly eq. 4
of demodulate, π/(M·sin(π/M)) · P: +0.16 % at 60 Hz (M = 32), +0.64 % at 120 Hz (M = 16) — the square wave's
own harmonics folded onto its bin — and +2.6 %, +11 % at 240, 480 Hz.  A harmonic of one LED
folds only onto odd multiples of that LED's own bin, never another LED's: the LEDs separate
exactly, and 100 Hz flicker (bin 5) and DC (bin 0) leave every reading untouched.  120 Hz
flicker (60 Hz mains) lands on the 120 Hz LED's bin, which no receiver can undo.

Firmware chain (:meth:`ChainParams.firmware`, the Firefly deck as in its published source):
N = 64 at 1000 Hz, bins 15.625 Hz apart; the frequency IDs fall at 3.84, 7.68, 15.36 and 30.72
bins, the firmware searches bins 1–4, 5–8, 13–16, 28–31 and keeps the maximum.  The nearest
bin is δ = 0.16, 0.32, 0.36, 0.28 bins off, and the rectangular window reads a tone there at
the Dirichlet kernel sin(πδ)/(N·sin(πδ/N)) = 0.959, 0.840, 0.800, 0.876 of its amplitude.  At
480 Hz the negative-frequency image (bin 33.28, 2.28 bins from bin 31) adds ±0.108 with the
LED's phase, and the 3rd harmonic (1440 → 440 Hz, bin 28.16, 1/3) sits inside the search but
below the fundamental.  Averaged over the phase, a lone LED reads 0.960, 0.841, 0.800, 0.880
of P (−4 %, −16 %, −20 %, −12 %; 480 Hz ranges 0.77–0.94 with the phase): the loss at 240 Hz
is scalloping.  Between LEDs the window leaks: with four equal powers a reading moves by up to
±20–24 % (rms 6.5–8 %) when the others are switched on, and 100 Hz flicker (bin 6.4) lies inside
the 120 Hz LED's search bins 5–8.

Against the real logs (median logged/model over the eight flights above 0.25 m: 0.956, 0.885,
0.758, 0.632): 60 and 240 Hz agree within 5 points; 480 Hz loses 25 points more than the window
explains.  A low-pass acting on the waveform would account for it — sampling-time jitter of
σ ≈ 0.27 ms (eq. 3 of noise: the ADC read is an RTOS task woken each tick) gives 0.957, 0.822,
0.740, 0.646, a one-pole at 500 Hz 0.952, 0.817, 0.721, 0.635 — but neither is in the firmware
source or the OPT101 data sheet, so neither is a default: set ``ReceiverNoise.sample_jitter_s``
or ``PhotodiodeAmplifier.bandwidth_hz`` to reproduce the logs.  The logs' 120 Hz reads higher
than the window predicts (0.885 vs 0.841), as 100 Hz room flicker inside its search would (also
a hypothesis).
(The published firmware also multiplies by π/4 on board, while the project reads the logs as
raw 2/N·|X_k|; only the ratios between LEDs are free of that uncertainty.)
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.receiver.adc import Adc, SamplingSchedule, digitise_v, sample_times_s, window_count
from firefly_vlp.receiver.ambient import AmbientLight, ambient_power_w
from firefly_vlp.receiver.constants import ChainConstants, chain_constants
from firefly_vlp.receiver.demodulate import (
    BinPicking,
    amplitude_spectrum,
    pick_bins,
)
from firefly_vlp.receiver.noise import ReceiverNoise, shot_noise_std_v
from firefly_vlp.receiver.photodiode import (
    PhotodiodeAmplifier,
    one_pole_square_wave,
    output_voltage_v,
)
from firefly_vlp.receiver.transmitters import (
    PHASE_GRID,
    SquareWaves,
    peak_power_w,
    phase_cycles,
)
from firefly_vlp.testbed import FloatArray, Testbed


@dataclass(frozen=True, kw_only=True)
class ChainParams:
    """Everything the receiver chain needs besides the testbed.  Defaults: the Firefly firmware.

    :meth:`firmware` is the default; :meth:`coherent` the same hardware sampled so that every
    frequency ID and 100 Hz flicker sit on bins; :meth:`ideal` that, noiseless and with an
    instantaneous amplifier; :meth:`noiseless` switches off every random source, the ambient
    light and the quantisation (the amplifier's bandwidth, saturation and clipping stay).
    """

    waves: SquareWaves = field(default_factory=SquareWaves)
    amplifier: PhotodiodeAmplifier = field(default_factory=PhotodiodeAmplifier.firefly_deck)
    ambient: AmbientLight = field(default_factory=AmbientLight)
    noise: ReceiverNoise = field(default_factory=ReceiverNoise)
    sampling: SamplingSchedule = field(default_factory=SamplingSchedule.firmware)
    adc: Adc = field(default_factory=Adc)
    bins: BinPicking = field(default_factory=BinPicking.firmware)

    @classmethod
    def firmware(cls) -> ChainParams:
        """The Firefly deck and firmware: 64 samples at 1 kHz, bins ⌊f·N/fs⌋ − 2 … + 1."""
        return cls()

    @classmethod
    def ideal(cls) -> ChainParams:
        """The coherent chain, noiseless, with an instantaneous amplifier: reads eq. 4 of demodulate."""
        coherent = cls.coherent().noiseless()
        return replace(coherent, amplifier=replace(coherent.amplifier, bandwidth_hz=math.inf))

    @classmethod
    def coherent(cls) -> ChainParams:
        """The same deck sampled at 1920 Hz in 96-sample windows, each LED read at its own bin.

        No search: every frequency ID is on a bin, and a search would let in the neighbours —
        bin 5 (100 Hz flicker) is next to the 120 Hz LED's bin 6.
        """
        return cls(sampling=SamplingSchedule.coherent(), bins=BinPicking(search=(0, 0)))

    def noiseless(self) -> ChainParams:
        """A copy with no random noise, no ambient light and no quantisation."""
        return replace(
            self,
            noise=ReceiverNoise.none(),
            ambient=AmbientLight(),
            adc=replace(self.adc, quantise=False),
        )


def _check_inputs(
    params: ChainParams, testbed: Testbed, sample_times_s: FloatArray, channel_power_w: FloatArray
) -> tuple[FloatArray, FloatArray]:
    t = np.asarray(sample_times_s, dtype=float)
    power = np.asarray(channel_power_w, dtype=float)
    n = params.sampling.samples_per_window
    if t.ndim != 1 or t.size % n:
        raise InputError(
            f"receiver sample_times_s must be flat, whole windows of {n} samples; got shape {t.shape}"
        )
    if power.shape != (t.size, testbed.n_leds):
        raise InputError(
            f"receiver channel_power_w must have shape {(t.size, testbed.n_leds)} (samples, LEDs), "
            f"got {power.shape}"
        )
    # Finite and >= 0 by their extremes (NaN fails every comparison): no (n, L) temporaries.
    if t.size and not (
        -math.inf < t.min() and t.max() < math.inf and power.min() >= 0 and power.max() < math.inf
    ):
        raise InputError("receiver sample_times_s and channel_power_w must be finite, powers >= 0")
    return t, power


def photodiode_voltage_v(
    params: ChainParams,
    testbed: Testbed,
    sample_times_s: FloatArray,
    channel_power_w: FloatArray,
    rng: np.random.Generator,
) -> FloatArray:
    """Eqs. 1–3: the amplifier output at the sample times (V), (n,) and (n, L) -> (n,)."""
    return _photodiode_voltage_v(
        params, testbed, sample_times_s, channel_power_w, rng, chain_constants(params, testbed)
    )


def _photodiode_voltage_v(
    params: ChainParams,
    testbed: Testbed,
    sample_times_s: FloatArray,
    channel_power_w: FloatArray,
    rng: np.random.Generator,
    prepared: ChainConstants,
) -> FloatArray:
    t, power = _check_inputs(params, testbed, sample_times_s, channel_power_w)
    # Always draw every stream, so that switching one source off leaves the others' draws alone
    # (the electronics' row comes last: adding it left the first three rows' draws as they were).
    return _voltage_v(params, testbed, t, power, rng.standard_normal((NOISE_ROWS, t.size)), prepared)


#: The receiver's unit normal draws per sample: jitter, shot, thermal, electronics (in this order).
NOISE_ROWS = 4


def _voltage_v(
    params: ChainParams,
    testbed: Testbed,
    t: FloatArray,
    power: FloatArray,
    draws: FloatArray,
    prepared: ChainConstants,
) -> FloatArray:
    """Eqs. 1–3 at checked sample times (n,) and powers (n, L), with the noise ``draws`` (4, n)."""
    noise, amp = params.noise, params.amplifier
    jitter_z, shot_z, thermal_z, electronics_z = draws
    from firefly_vlp.receiver.compiled import IN_ORDER_SUM_MAX, led_light_w  # compiled on first use

    t_sampled = t + noise.sample_jitter_s * jitter_z
    duty = params.waves.duty_cycle
    if testbed.n_leds <= IN_ORDER_SUM_MAX:  # eq. 1 summed over the LEDs in one compiled pass
        total_w = led_light_w(
            t_sampled,
            np.ascontiguousarray(power, dtype=float),
            prepared.frequency_hz,
            prepared.phase_cycles,
            PHASE_GRID,
            duty,
            prepared.period_over_tau,
            prepared.y0,
            prepared.y1,
            prepared.on_level_divisor,
        )
    else:  # many LEDs: per LED, then numpy's pairwise sum over them
        levels = one_pole_square_wave(
            phase_cycles(params.waves, testbed, t_sampled), duty, prepared.period_over_tau
        )
        total_w = (peak_power_w(power, testbed, duty) * levels).sum(axis=-1)  # (eq. 1)
    total_w = total_w + ambient_power_w(params.ambient, t_sampled, amp)  # (eq. 2)
    noise_v = np.zeros(t.size)
    if noise.shot:
        noise_v += shot_noise_std_v(amp, amp.responsivity_a_per_w * total_w, prepared.bandwidth_hz) * shot_z
    if noise.thermal:
        noise_v += prepared.thermal_std_v * thermal_z
    noise_v += noise.electronics_std_v * electronics_z
    return output_voltage_v(amp, total_w, noise_v)  # (eq. 3)


def demodulated_power(
    params: ChainParams,
    testbed: Testbed,
    sample_times_s: FloatArray,
    channel_power_w: FloatArray,
    rng: np.random.Generator,
) -> tuple[FloatArray, FloatArray]:
    """Run the chain over a flight: readings per window, in the channel model's units.

    ``sample_times_s`` (n_windows·N,) — normally :func:`~firefly_vlp.receiver.adc.sample_times_s`;
    ``channel_power_w`` (n_windows·N, L): P_i = ``channel.received_power(testbed, position,
    attitude)`` at those times (W).  Returns ``epoch_t_s`` (n_windows,), each window's end
    (its last sample + 1/fs: the reading exists only after its samples), and ``power_w``
    (n_windows, L), what the receiver reports (W).  ``rng`` is the only source of randomness.
    """
    prepared = chain_constants(params, testbed)
    volts = _photodiode_voltage_v(params, testbed, sample_times_s, channel_power_w, rng, prepared)
    return _readings(params, sample_times_s, volts, prepared)


def _readings(
    params: ChainParams, sample_times_s: FloatArray, volts: FloatArray, prepared: ChainConstants
) -> tuple[FloatArray, FloatArray]:
    """Eqs. 4–6: each window's end time (n_windows,) and readings (n_windows, L) from the
    amplifier's output at the sample times (whole windows)."""
    sampling = params.sampling
    n = sampling.samples_per_window
    windows = digitise_v(params.adc, volts).reshape(-1, n)  # (eq. 4)
    amplitude = amplitude_spectrum(windows)  # (eq. 5)
    power_w = prepared.scale * pick_bins(amplitude, prepared.bins)  # (eq. 6)
    epoch_t_s = np.asarray(sample_times_s, dtype=float).reshape(-1, n)[:, -1] + 1.0 / sampling.sample_rate_hz
    return epoch_t_s, power_w


#: Windows the chunked chain runs at once (:func:`demodulated_power_in_chunks`): 128 windows of
#: 64 samples hold 1 MB per LED-sized array with 16 LEDs, whatever the flight's length (256
#: gave the same readings and 10 MB more at the peak of a 1 h flight with 16 LEDs).
CHUNK_WINDOWS = 128
#: The largest noise block (bytes) the chunked chain draws at once, as the whole-flight chain
#: does: 16 MiB, the (4, n) normals of about 11 minutes at the firmware's 762 samples/s.
NOISE_BLOCK_BYTES = 1 << 24


def demodulated_power_in_chunks(
    params: ChainParams,
    testbed: Testbed,
    sample_times_s: FloatArray,
    channel_power_w: Callable[[FloatArray], FloatArray],
    rng: np.random.Generator,
    *,
    chunk_windows: int = CHUNK_WINDOWS,
) -> tuple[FloatArray, FloatArray]:
    """:func:`demodulated_power` with the same readings, to the bit, for the same ``rng``, run
    ``chunk_windows`` windows at a time: ``channel_power_w`` gives the channel powers (k, L) at
    sample times (k,) (the simulator evaluates the forward model there), so memory holds one
    chunk of ADC samples, not the flight's.

    The whole-flight chain draws its noise as one (4, n) block (:data:`NOISE_ROWS` rows, one
    per source).  Up to :data:`NOISE_BLOCK_BYTES` so does this; past it each row is read by its
    own copy of ``rng``, set at that row's start by a pass that draws and drops the rows before
    it (normals take a varying number of raw draws, so a generator cannot jump there), chunk by
    chunk: twice the draws, for memory bounded by the chunk and that block.  ``rng`` ends where
    the block would leave it.
    """
    t = np.asarray(sample_times_s, dtype=float)
    n = params.sampling.samples_per_window
    if t.ndim != 1 or t.size % n:
        raise InputError(
            f"receiver sample_times_s must be flat, whole windows of {n} samples; got shape {t.shape}"
        )
    return _in_chunks(params, testbed, t.size, lambda lo, hi: t[lo:hi], channel_power_w, rng, chunk_windows)


def demodulated_power_over(
    params: ChainParams,
    testbed: Testbed,
    duration_s: float,
    channel_power_w: Callable[[FloatArray], FloatArray],
    rng: np.random.Generator,
    *,
    start_s: float = 0.0,
    chunk_windows: int = CHUNK_WINDOWS,
) -> tuple[FloatArray, FloatArray]:
    """:func:`demodulated_power_in_chunks` at ``sample_times_s(params.sampling, duration_s,
    start_s=start_s)``, the times made a chunk at a time too: the same readings, to the bit,
    without the flight's sample times in memory (22 MB an hour at the firmware's rate)."""
    n = params.sampling.samples_per_window
    size = window_count(params.sampling, duration_s) * n

    def times(lo: int, hi: int) -> FloatArray:
        return sample_times_s(params.sampling, duration_s, start_s=start_s, windows=slice(lo // n, hi // n))

    return _in_chunks(params, testbed, size, times, channel_power_w, rng, chunk_windows)


def _in_chunks(
    params: ChainParams,
    testbed: Testbed,
    size: int,
    times: Callable[[int, int], FloatArray],
    channel_power_w: Callable[[FloatArray], FloatArray],
    rng: np.random.Generator,
    chunk_windows: int,
) -> tuple[FloatArray, FloatArray]:
    """The chunked chain over ``size`` samples (whole windows), ``times(lo, hi)`` giving samples
    lo … hi − 1's times (:func:`demodulated_power_in_chunks`)."""
    step = max(1, chunk_windows) * params.sampling.samples_per_window
    prepared = chain_constants(params, testbed)
    block = None
    rows = []
    if NOISE_ROWS * size * 8 <= NOISE_BLOCK_BYTES:  # a short flight: the whole chain's block
        block = rng.standard_normal((NOISE_ROWS, size))
    else:
        for _ in range(NOISE_ROWS):
            rows.append(copy.deepcopy(rng))
            for lo in range(0, size, step):  # past this row, to the next one's start
                rng.standard_normal(min(step, size - lo))
    n = params.sampling.samples_per_window  # the readings written in place: never held twice
    epoch_t, readings = np.zeros(size // n), np.zeros((size // n, testbed.n_leds))
    for lo in range(0, size, step):
        t_chunk = times(lo, min(lo + step, size))
        t_chunk, power = _check_inputs(params, testbed, t_chunk, channel_power_w(t_chunk))
        if block is not None:
            draws = block[:, lo : lo + step]
        else:
            draws = np.stack([row.standard_normal(t_chunk.size) for row in rows])
        volts = _voltage_v(params, testbed, t_chunk, power, draws, prepared)
        window = slice(lo // n, (lo + t_chunk.size) // n)
        epoch_t[window], readings[window] = _readings(params, t_chunk, volts, prepared)
    return epoch_t, readings


__all__ = [
    "ChainParams",
    "demodulated_power",
    "demodulated_power_in_chunks",
    "demodulated_power_over",
    "photodiode_voltage_v",
]
