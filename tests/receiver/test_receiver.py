"""Physics of the receiver chain: ideal read-out, window losses, FDMA, ambient, limits, noise."""

from __future__ import annotations

import math
import os
import textwrap
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import ArrayLike

from firefly_vlp.channel import received_power
from firefly_vlp.errors import InputError
from firefly_vlp.io import read_firefly_mat
from firefly_vlp.receiver import (
    Adc,
    AmbientLight,
    ChainParams,
    PhotodiodeAmplifier,
    ReceiverNoise,
    SamplingSchedule,
    SquareWaves,
    adc_codes,
    crosstalk,
    demodulated_power,
    demodulated_power_in_chunks,
    discrete_square_wave_gain,
    frequency_ids_hz,
    jitter_amplitude_factor,
    optical_power_w,
    photodiode_voltage_v,
    readout_scale,
    sample_times_s,
    saturation_reading_w,
    thermal_noise_std_v,
)
from firefly_vlp.receiver.noise import shot_noise_std_v
from firefly_vlp.testbed import Testbed

LOGS = Testbed.firefly_logs()
#: A hover point near the middle of the room: the four LEDs give 0.3–1.3 µW.
HOVER_M = np.array([0.9, 1.1, 1.3])


def _channel(testbed: Testbed = LOGS) -> np.ndarray:
    return received_power(testbed, HOVER_M)


def _run(
    params: ChainParams,
    power_w: ArrayLike,
    *,
    duration_s: float = 0.3,
    phases: np.ndarray | None = None,
    testbed: Testbed = LOGS,
    seed: int = 0,
) -> np.ndarray:
    """Readings (n_windows, L) for constant channel powers ``power_w`` (L,)."""
    if phases is not None:
        params = replace(params, waves=replace(params.waves, phase_rad=tuple(phases)))
    t_s = sample_times_s(params.sampling, duration_s)
    power = np.broadcast_to(np.asarray(power_w, dtype=float), (t_s.size, testbed.n_leds))
    return demodulated_power(params, testbed, t_s, power, np.random.default_rng(seed))[1]


def _phase_sets(n: int, seed: int = 7) -> np.ndarray:
    return np.random.default_rng(seed).uniform(0, 2 * np.pi, (n, LOGS.n_leds))


# --- the ideal read-out ---------------------------------------------------------------------------


@pytest.mark.parametrize("testbed", [Testbed.firefly_logs(), Testbed.paper()], ids=["logs", "paper"])
def test_ideal_chain_reads_the_channel_power_within_1_percent_at_60_and_120_hz(testbed: Testbed) -> None:
    power = _channel(testbed)
    for phases in _phase_sets(20):
        ratio = _run(ChainParams.ideal(), power, phases=phases, testbed=testbed) / power
        np.testing.assert_allclose(ratio[:, :2], 1.0, atol=0.01)
        # Measured: +0.16 % and +0.64 % (the harmonics folded onto the bin, eq. 4 of demodulate).
        assert 0.001 < ratio[0, 0] - 1 < 0.002
        assert 0.006 < ratio[0, 1] - 1 < 0.007


def test_coherent_samples_read_the_discrete_square_wave_fundamental_exactly() -> None:
    params = ChainParams.ideal()
    samples_per_period = params.sampling.sample_rate_hz / frequency_ids_hz(60.0, 4)  # 32, 16, 8, 4
    expected = discrete_square_wave_gain(samples_per_period)
    assert expected == pytest.approx([1.00161, 1.00645, 1.02617, 1.11072], abs=1e-5)
    power = _channel()
    for phases in _phase_sets(10):
        ratio = _run(params, power, phases=phases) / power
        np.testing.assert_allclose(ratio, np.broadcast_to(expected, ratio.shape), rtol=1e-12)


def test_realistic_amplifier_bandwidth_costs_little_in_the_coherent_chain() -> None:
    """The 14 kHz one-pole of the OPT101 rounds the edges: within 1.5 % at 60/120 Hz, any phase."""
    noiseless = ChainParams.coherent().noiseless()
    power = _channel()
    ratios = np.concatenate([_run(noiseless, power, phases=ph) / power for ph in _phase_sets(50)])
    assert np.all(np.abs(ratios[:, :2] - 1) < 0.015)
    assert np.median(np.abs(ratios[:, :2] - 1)) < 0.007


def test_mean_optical_power_is_the_testbeds_pt_whatever_the_read_out_gain() -> None:
    unit_gain = replace(LOGS, photodiode=replace(LOGS.photodiode, gain=1.0))
    t_s = sample_times_s(SamplingSchedule.coherent(), 0.1)
    waves = SquareWaves()
    light_logs = optical_power_w(waves, LOGS, t_s, np.broadcast_to(_channel(LOGS), (t_s.size, 4)))
    light_unit = optical_power_w(waves, unit_gain, t_s, np.broadcast_to(_channel(unit_gain), (t_s.size, 4)))
    np.testing.assert_allclose(light_logs, light_unit, rtol=1e-12)
    # Mean = Pt·H (the channel with gain 1), peak = 2·Pt·H at 50 % duty.
    np.testing.assert_allclose(light_logs.mean(axis=0), _channel(unit_gain), rtol=1e-12)
    np.testing.assert_allclose(light_logs.max(axis=0), 2 * _channel(unit_gain), rtol=1e-12)
    # For the logs' convention (γ = 4/π) the read-out is the raw 2/N·|X_k| (factor 1 in W/V·V/W).
    amp = PhotodiodeAmplifier.firefly_deck()
    assert readout_scale(LOGS, amp, 0.5) * amp.volts_per_watt == pytest.approx(1.0, rel=1e-12)
    assert readout_scale(Testbed.paper(), amp, 0.5) * amp.volts_per_watt == pytest.approx(math.pi / 4)


# --- the firmware's 64-point window ---------------------------------------------------------------


def _lone_led_readings(params: ChainParams, n_phases: int = 72) -> np.ndarray:
    """(n_phases, L): each LED's reading over P with the others off, on a grid of phases."""
    out = np.empty((n_phases, LOGS.n_leds))
    for k, phase in enumerate(np.linspace(0, 2 * np.pi, n_phases, endpoint=False)):
        for i in range(LOGS.n_leds):
            power = np.zeros(LOGS.n_leds)
            power[i] = 1e-6
            out[k, i] = _run(params, power, duration_s=0.07, phases=np.full(4, phase))[0, i] / 1e-6
    return out


def _dirichlet(offset_bins: np.ndarray, n: int) -> np.ndarray:
    return np.abs(np.sin(np.pi * offset_bins) / (n * np.sin(np.pi * offset_bins / n)))


def test_firmware_chain_loses_amplitude_at_240_and_480_hz_by_scalloping() -> None:
    """The numbers of chain.py's docstring: 64 samples at 1 kHz read 0.960/0.841/0.800/0.880."""
    readings = _lone_led_readings(ChainParams.firmware().noiseless())
    mean = readings.mean(axis=0)
    np.testing.assert_allclose(mean, [0.960, 0.841, 0.800, 0.880], atol=0.005)
    # 60/120/240 Hz: the nearest bin is 0.16/0.32/0.36 bins off; the window's kernel there.
    np.testing.assert_allclose(mean[:3], _dirichlet(np.array([0.16, 0.32, 0.36]), 64), atol=0.003)
    # 480 Hz: its image, 2.28 bins away, adds ±0.108 with the phase around 0.876.
    assert _dirichlet(np.array([0.28]), 64)[0] == pytest.approx(0.876, abs=1e-3)
    assert 0.75 < readings[:, 3].min() < 0.80 and 0.92 < readings[:, 3].max() < 0.99
    # Loss at 240 and 480 Hz, which the coherent chain does not have.
    assert 1 - mean[2] == pytest.approx(0.20, abs=0.01)
    assert 1 - mean[3] == pytest.approx(0.12, abs=0.01)


FLIGHTS = Path(
    os.environ.get("FIREFLY_FLIGHTS_DIR", Path(__file__).parents[2] / "../shared/data/firefly-flights")
)
FLIGHT_PATHS = sorted(FLIGHTS.glob("logcurve_t*.mat")) if FLIGHTS.is_dir() else []


@pytest.mark.skipif(len(FLIGHT_PATHS) != 8, reason=f"the eight real Firefly logs are not in {FLIGHTS}")
def test_real_logs_lose_at_240_hz_as_the_window_does_and_more_at_480_hz() -> None:
    ratios = []
    for path in FLIGHT_PATHS:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # known trailing rows; tested in test_io
            log = read_firefly_mat(path)
        assert log.truth is not None
        t_s = log.power.t_s
        position_m = log.truth.interpolate(t_s)
        model = received_power(log.testbed, position_m, log.attitude.interpolate(t_s))
        flying = position_m[:, 2] > 0.25
        with np.errstate(divide="ignore", invalid="ignore"):
            ratios.append(log.power.values[flying] / model[flying])
    real = np.nanmedian(np.concatenate(ratios), axis=0)  # 0.956, 0.885, 0.758, 0.632
    chain = _lone_led_readings(ChainParams.firmware().noiseless()).mean(axis=0)  # 0.960 … 0.880
    assert 0.25 <= 1 - real[3] <= 0.40 and 0.20 <= 1 - real[2] <= 0.30  # "25-40 % below the model"
    assert abs(chain[0] - real[0]) < 0.02 and abs(chain[2] - real[2]) < 0.05
    assert 0.20 < chain[3] - real[3] < 0.30  # the window explains 12 of the 37 points at 480 Hz
    # The hypothesis of chain.py: sampling jitter of 0.27 ms closes the gap at 480 Hz.
    jittered = replace(
        ChainParams.firmware().noiseless(), noise=replace(ReceiverNoise.none(), sample_jitter_s=2.7e-4)
    )
    mean_480 = np.mean(
        [
            _run(jittered, [0, 0, 0, 1e-6], duration_s=2.0, phases=np.full(4, ph), seed=s)[:, 3].mean() / 1e-6
            for s, ph in enumerate(np.linspace(0, 2 * np.pi, 6, endpoint=False))
        ]
    )
    assert abs(mean_480 - real[3]) < 0.04


# --- FDMA -----------------------------------------------------------------------------------------


def test_coherent_chain_separates_the_leds_exactly() -> None:
    power = np.array([1.0, 10.0, 0.1, 3.0]) * 1e-6  # 100:1 between LEDs
    for params in (ChainParams.ideal(), ChainParams.coherent().noiseless()):
        for phases in _phase_sets(10):
            together = _run(params, power, phases=phases)
            for i in range(4):
                alone = _run(params, np.where(np.arange(4) == i, power, 0.0), phases=phases)
                np.testing.assert_allclose(together[:, i], alone[:, i], rtol=1e-9)


def test_firmware_chain_leaks_between_leds_by_its_window() -> None:
    """Equal powers: a reading moves by rms 5–10 % (max < 25 %) when the other LEDs switch on."""
    params = ChainParams.firmware().noiseless()
    power = np.full(4, 1e-6)
    changes = []
    for phases in _phase_sets(100):
        together = _run(params, power, duration_s=0.07, phases=phases)[0]
        alone = [_run(params, np.eye(4)[i] * 1e-6, duration_s=0.07, phases=phases)[0, i] for i in range(4)]
        changes.append((together - np.array(alone)) / 1e-6)
    rms = np.sqrt(np.mean(np.square(changes), axis=0))
    assert np.all((rms > 0.05) & (rms < 0.10)), rms
    assert np.max(np.abs(changes)) < 0.25


def test_crosstalk_is_zero_for_the_coherent_chain_and_the_firmwares_is_the_logs_testbeds() -> None:
    """The measured leakage: none where the LEDs separate exactly; the firmware's 4-14 % is what
    ``Testbed.firefly_logs()`` carries (its table is this function's output, rounded)."""
    testbed = Testbed.firefly_logs()
    assert np.max(np.abs(crosstalk(ChainParams.coherent(), testbed))) < 1e-9
    firmware = np.array(crosstalk(ChainParams.firmware(), testbed))
    np.testing.assert_allclose(firmware, np.array(testbed.noise.crosstalk), atol=0.002)
    off = firmware[~np.eye(4, dtype=bool)]
    assert off.min() > 0.03 and off.max() < 0.16
    # The 60 Hz LED leaks most into its neighbour's bins (120 Hz, 1.2-4.2 bins away).
    assert firmware[1, 0] == firmware.max()


def test_every_clipped_reading_is_at_the_ceiling_and_no_half_power_one_is() -> None:
    """The ceilings are what ``Testbed.firefly_logs()`` carries.  A lone LED driven past the
    rail reads at or above its ceiling in every window, whatever the phase of its square wave;
    at half the power that reads the ceiling it reads below it in every window."""
    testbed = Testbed.firefly_logs()
    params = ChainParams.firmware()
    ceilings = saturation_reading_w(params, testbed)
    assert ceilings == testbed.noise.saturation_w
    quiet = params.noiseless()
    rng = np.random.default_rng(3)
    for i, ceiling in enumerate(ceilings):
        light = np.eye(4)[i]
        per_watt = _run(quiet, 1e-6 * light)[:, i].max() / 1e-6  # below the rail: linear
        for phases in rng.uniform(0, 2 * np.pi, (6, 4)):
            for drive in (3.0, 1000.0):
                clipped = _run(quiet, drive * ceiling / per_watt * light, phases=phases)[:, i]
                assert np.all(clipped >= ceiling)
            below = _run(quiet, 0.5 * ceiling / per_watt * light, phases=phases)[:, i]
            assert np.all(below < ceiling)
    assert max(ceilings) < 1e-4 and min(ceilings) > 4 * 5.7e-6  # far above the logs' largest reading


def test_clipped_zero_and_missing_readings_are_not_usable() -> None:
    noise = Testbed.firefly_logs().noise
    ceiling = np.array(noise.saturation_w)
    readings = np.array([[1e-6, 0.99 * ceiling[1], np.nan, 1e-6], [0.0, 1e-6, 2 * ceiling[2], ceiling[3]]])
    np.testing.assert_array_equal(
        noise.usable(readings), [[True, True, False, True], [False, True, False, False]]
    )
    assert Testbed.paper().noise.usable(np.array([1.0, 1e3, -1.0, np.inf])).tolist() == [
        True,
        True,
        False,
        False,
    ]


def test_a_reading_beside_a_strong_led_has_the_leakage_as_its_floor() -> None:
    noise = Testbed.firefly_logs().noise
    readings = np.array([[10e-6, 0.01e-6, np.nan, 0.0]])  # one strong LED, one weak, two unusable
    floor = noise.reading_floor_w(readings)[0]
    kappa = np.array(noise.crosstalk)
    np.testing.assert_allclose(floor[1], math.hypot(noise.floor_w, kappa[1, 0] * 10e-6))
    np.testing.assert_allclose(floor[0], math.hypot(noise.floor_w, kappa[0, 1] * 0.01e-6))
    # The weak reading is mostly leakage: its log spread is large; the strong one's is log_std.
    spread = noise.reading_log_std(readings)[0]
    assert spread[1] > 50 and abs(spread[0] - noise.log_std) < 1e-4


def test_frequency_ids_are_the_fdma_plan() -> None:
    ids = frequency_ids_hz(60.0, 4)
    np.testing.assert_array_equal(ids, [led.frequency_hz for led in LOGS.leds])
    odd_harmonics = ids[:, None] * np.arange(1, 200, 2)
    for i in range(4):
        others = np.delete(ids, i)
        assert not np.any(np.isclose(odd_harmonics[i][:, None], others))


# --- ambient light --------------------------------------------------------------------------------


def test_ambient_dc_falls_outside_every_bin() -> None:
    power = _channel()
    lit = AmbientLight(dc_w=20e-6)  # 15-60 × the LEDs, still within the amplifier's range
    for base in (ChainParams.firmware().noiseless(), ChainParams.coherent().noiseless()):
        for phases in _phase_sets(5):
            dark = _run(base, power, phases=phases)
            np.testing.assert_allclose(
                _run(replace(base, ambient=lit), power, phases=phases), dark, rtol=1e-9
            )


def test_coherent_chain_rejects_100_hz_flicker_and_only_the_120_hz_led_sees_120_hz_flicker() -> None:
    power = _channel()
    base = ChainParams.coherent().noiseless()
    rng = np.random.default_rng(3)
    for phases in _phase_sets(5):
        dark = _run(base, power, phases=phases)
        flicker = AmbientLight.mains(dc_w=20e-6, depth=0.3, mains_hz=50.0, phase_rad=rng.uniform(0, 6.3))
        np.testing.assert_allclose(
            _run(replace(base, ambient=flicker), power, phases=phases), dark, rtol=1e-9
        )
        us_mains = replace(flicker, flicker_hz=120.0)
        lit = _run(replace(base, ambient=us_mains), power, phases=phases)
        np.testing.assert_allclose(lit[:, [0, 2, 3]], dark[:, [0, 2, 3]], rtol=1e-9)
        # On LED 2's own frequency ID: the 6 µW ripple swamps its 1 µW reading.
        assert np.all(np.abs(lit[:, 1] - dark[:, 1]) > 0.5 * power[1])


def test_firmware_chain_lets_100_hz_flicker_into_the_120_hz_leds_search() -> None:
    """Bin 6.4 lies in the search bins 5–8 of 120 Hz; 240/480 Hz move by < 6 % of the ripple."""
    power = np.full(4, 1e-6)
    base = ChainParams.firmware().noiseless()
    ripple_w = 0.1e-6
    changes = []
    for k, phases in enumerate(_phase_sets(100)):
        flicker = AmbientLight(dc_w=2e-6, flicker_w=ripple_w, flicker_hz=100.0, flicker_phase_rad=0.3 * k)
        dark = _run(base, power, duration_s=0.07, phases=phases)[0]
        changes.append(_run(replace(base, ambient=flicker), power, duration_s=0.07, phases=phases)[0] - dark)
    worst = np.max(np.abs(changes), axis=0) / ripple_w
    assert np.all(worst[2:] < 0.06) and worst[1] > 0.15, worst
    # A ripple as strong as the LED takes over the 120 Hz reading (bin 6, 0.4 bins away).
    strong = AmbientLight(dc_w=5e-6, flicker_w=3e-6, flicker_hz=100.0)
    reading = _run(replace(base, ambient=strong), np.array([1, 0, 1, 1]) * 1e-6, duration_s=0.07)[0, 1]
    assert reading > 1e-6


# --- limits: saturation, ADC clipping, quantisation -----------------------------------------------


def _clipped_reading_w(testbed: Testbed, ceiling_v: float, params: ChainParams) -> float:
    """A lone LED's reading when its square wave is clipped at ``ceiling_v`` (coherent, M even)."""
    amp = params.amplifier
    swing_v = ceiling_v - amp.dark_offset_v
    gain = discrete_square_wave_gain(params.sampling.sample_rate_hz / testbed.leds[0].frequency_hz)
    return float(testbed.photodiode.gain * params.waves.duty_cycle * swing_v * gain / amp.volts_per_watt)


def test_amplifier_saturation_caps_the_reading_at_the_rail() -> None:
    params = ChainParams.ideal()
    amp = params.amplifier
    rail_w = (amp.saturation_v - amp.dark_offset_v) * LOGS.photodiode.gain * 0.5 / amp.volts_per_watt
    capped = _clipped_reading_w(LOGS, amp.saturation_v, params)
    gain = discrete_square_wave_gain(32.0)
    for p in (0.5 * rail_w, 0.99 * rail_w):
        assert _run(params, [p, 0, 0, 0])[0, 0] == pytest.approx(p * gain, rel=1e-12)
    for p in (1.01 * rail_w, 3 * rail_w, 100 * rail_w):
        assert _run(params, [p, 0, 0, 0])[0, 0] == pytest.approx(capped, rel=1e-12)
    t_s = sample_times_s(params.sampling, 0.05)
    volts = photodiode_voltage_v(
        params, LOGS, t_s, np.tile([100 * rail_w, 0, 0, 0], (t_s.size, 1)), np.random.default_rng(0)
    )
    assert volts.max() == amp.saturation_v and volts.min() == pytest.approx(amp.dark_offset_v)


def test_ambient_dc_costs_head_room() -> None:
    """DC is outside the bins, but lifts the LED's square wave into the rail: its swing is cut."""
    params = ChainParams.ideal()
    amp = params.amplifier
    peak_v = 1.0  # the LED's square wave: V_dark … V_dark + 1 V
    p = peak_v * LOGS.photodiode.gain * 0.5 / amp.volts_per_watt
    room_v = amp.saturation_v - amp.dark_offset_v - 0.5  # leaves 0.5 V of head-room above the DC
    lit = replace(params, ambient=AmbientLight(dc_w=room_v / amp.volts_per_watt))
    dark_reading = _run(params, [p, 0, 0, 0])[0, 0]
    assert _run(lit, [p, 0, 0, 0])[0, 0] == pytest.approx(0.5 * dark_reading, rel=1e-9)


def test_adc_clips_at_full_scale_and_zero() -> None:
    adc = Adc(bits=12, reference_v=3.0)
    np.testing.assert_array_equal(
        adc_codes(adc, np.array([-0.2, 0.0, 1.5, 2.9999, 5.0])), [0, 0, 2048, 4095, 4095]
    )
    # An ADC reference below the amplifier's rail: the ADC clips first.
    params = replace(ChainParams.ideal(), adc=Adc(reference_v=0.5, quantise=False))
    capped = _clipped_reading_w(LOGS, params.adc.full_scale_v, params)
    assert _run(params, [1e-4, 0, 0, 0])[0, 0] == pytest.approx(capped, rel=1e-12)
    assert params.adc.full_scale_v < params.amplifier.saturation_v


def test_quantisation_error_is_below_an_lsb_of_reading() -> None:
    """12 bits at 3 V: one LSB is 16 nW here; a reading moves by less than that from rounding."""
    power = _channel()
    exact = _run(ChainParams.ideal(), power)
    quantised = _run(replace(ChainParams.ideal(), adc=Adc()), power)
    lsb_w = readout_scale(LOGS, PhotodiodeAmplifier.firefly_deck(), 0.5) * Adc().lsb_v
    assert lsb_w == pytest.approx(16.3e-9, rel=0.01)
    assert np.max(np.abs(quantised - exact)) < lsb_w
    assert np.max(np.abs(quantised - exact)) > 0  # it does quantise


# --- randomness and noise -------------------------------------------------------------------------


def _noisy_params() -> ChainParams:
    return ChainParams(
        noise=ReceiverNoise(sample_jitter_s=1e-4), ambient=AmbientLight.mains(dc_w=5e-6, depth=0.1)
    )


def test_same_seed_same_bytes_different_seed_different_readings() -> None:
    power = _channel()
    a = _run(_noisy_params(), power, seed=11)
    b = _run(_noisy_params(), power, seed=11)
    c = _run(_noisy_params(), power, seed=12)
    assert a.tobytes() == b.tobytes()
    assert not np.array_equal(a, c)
    # With every source off, the seed is irrelevant.
    quiet = ChainParams.firmware().noiseless()
    assert _run(quiet, power, seed=1).tobytes() == _run(quiet, power, seed=2).tobytes()


def test_noiseless_switches_every_source_off() -> None:
    quiet = _noisy_params().noiseless()
    assert not (quiet.noise.shot or quiet.noise.thermal or quiet.noise.sample_jitter_s)
    assert quiet.ambient.dc_w == quiet.ambient.flicker_w == 0 and not quiet.adc.quantise


def _reading_std_w(params: ChainParams, power_w: ArrayLike, duration_s: float = 30.0) -> np.ndarray:
    phases = np.array([0.3, 1.1, 2.5, 4.0])
    return _run(params, power_w, duration_s=duration_s, phases=phases, seed=5).std(axis=0, ddof=1)


def test_thermal_noise_of_a_reading_is_sigma_sqrt_2_over_n_and_falls_as_one_over_sqrt_r() -> None:
    power = _channel()
    thermal = replace(ChainParams.ideal(), noise=ReceiverNoise(shot=False, thermal=True))
    n, fs = thermal.sampling.samples_per_window, thermal.sampling.sample_rate_hz
    sigma_v = thermal_noise_std_v(thermal.amplifier, fs / 2, 300.0)
    expected_w = readout_scale(LOGS, thermal.amplifier, 0.5) * sigma_v * math.sqrt(2 / n)
    std = _reading_std_w(thermal, power)  # 300 windows
    np.testing.assert_allclose(std, expected_w, rtol=0.15)
    # 4× the window: half the noise.
    long = replace(thermal, sampling=replace(thermal.sampling, samples_per_window=4 * n))
    assert np.mean(_reading_std_w(long, power) / std) == pytest.approx(0.5, rel=0.1)
    # 4× the transimpedance: the thermal floor in optical power halves.
    high_r = replace(thermal, amplifier=replace(thermal.amplifier, transimpedance_ohm=4e5))
    assert np.mean(_reading_std_w(high_r, power) / std) == pytest.approx(0.5, rel=0.1)


def test_shot_noise_grows_as_the_square_root_of_the_ambient_light() -> None:
    power = 0.1 * _channel()  # 0.26 µW of mean LED light: the ambient DC dominates the current
    shot = replace(ChainParams.ideal(), noise=ReceiverNoise(shot=True, thermal=False))
    stds = []
    for dc_w in (5e-6, 20e-6):
        params = replace(shot, ambient=AmbientLight(dc_w=dc_w))
        stds.append(_reading_std_w(params, power))
        current_a = params.amplifier.responsivity_a_per_w * (dc_w + power.sum() * math.pi / 4)
        sigma_v = shot_noise_std_v(params.amplifier, current_a, params.sampling.sample_rate_hz / 2)
        expected_w = readout_scale(LOGS, params.amplifier, 0.5) * sigma_v * math.sqrt(2 / 96)
        np.testing.assert_allclose(stds[-1], expected_w, rtol=0.15)
    assert np.mean(stds[1] / stds[0]) == pytest.approx(2.0, rel=0.1)  # 4× the light, 2× the noise


def test_sampling_jitter_shrinks_a_tone_as_exp_minus_half_omega_sigma_squared() -> None:
    sigma_s = 5e-4
    jitter = replace(ChainParams.ideal(), noise=replace(ReceiverNoise.none(), sample_jitter_s=sigma_s))
    power = np.array([0.0, 1e-6, 0.0, 0.0])
    mean = _run(jitter, power, duration_s=30.0)[:, 1].mean() / 1e-6
    assert mean == pytest.approx(jitter_amplitude_factor(120.0, sigma_s), abs=0.015)  # 0.931
    assert jitter_amplitude_factor(120.0, sigma_s) == pytest.approx(0.931, abs=1e-3)


# --- timing, causality, invariance ----------------------------------------------------------------


def test_sample_times_come_in_windows_with_pauses_and_epochs_at_window_ends() -> None:
    firmware = SamplingSchedule.firmware()
    t_s = sample_times_s(firmware, 25.0)
    windows = t_s.reshape(-1, 64)
    assert windows.shape == (297, 64)  # a reading every 84 ms
    np.testing.assert_allclose(np.diff(windows, axis=1), 1e-3)
    np.testing.assert_allclose(np.diff(windows[:, 0]), 0.084)
    coherent = SamplingSchedule.coherent()
    assert sample_times_s(coherent, 25.0).size == 250 * 96 and coherent.epoch_period_s == pytest.approx(0.1)
    power = np.broadcast_to(_channel(), (t_s.size, 4))
    epoch_t_s, readings = demodulated_power(ChainParams(), LOGS, t_s, power, np.random.default_rng(0))
    assert readings.shape == (297, 4)
    np.testing.assert_allclose(epoch_t_s, windows[:, 0] + 0.064)
    assert np.all(epoch_t_s > windows[:, -1]) and np.all(epoch_t_s[:-1] <= windows[1:, 0])
    assert epoch_t_s[-1] <= 25.0


def test_a_reading_uses_only_samples_up_to_its_timestamp() -> None:
    params = _noisy_params()
    t_s = sample_times_s(params.sampling, 1.0)
    power = np.broadcast_to(_channel(), (t_s.size, 4)).copy()
    epoch_t_s, before = demodulated_power(params, LOGS, t_s, power, np.random.default_rng(4))
    later = t_s > epoch_t_s[5]
    power[later] *= 3.0
    _, after = demodulated_power(params, LOGS, t_s, power, np.random.default_rng(4))
    np.testing.assert_array_equal(after[:6], before[:6])
    assert not np.allclose(after[6:], before[6:])


def test_permuting_the_leds_permutes_the_readings() -> None:
    order = [2, 0, 3, 1]
    phases = _phase_sets(1)[0]
    params = replace(_noisy_params().noiseless(), ambient=AmbientLight.mains(dc_w=5e-6, depth=0.1))
    power = _channel()
    readings = _run(params, power, phases=phases)
    permuted = _run(params, power[order], phases=phases[order], testbed=LOGS.permuted(order))
    np.testing.assert_allclose(permuted, readings[:, order], rtol=1e-12)


def test_the_user_guide_example_runs() -> None:
    import firefly_vlp.receiver as receiver

    assert receiver.__doc__ is not None
    example = receiver.__doc__.split("run the chain::")[1].split("\nThe readings")[0]
    namespace: dict[str, object] = {}
    exec(textwrap.dedent(example), namespace)
    readings = namespace["reading_w"]
    assert isinstance(readings, np.ndarray) and readings.shape == (297, 4) and np.all(readings > 0)


# --- input errors ---------------------------------------------------------------------------------


def test_bad_inputs_raise_one_clear_input_error() -> None:
    params = ChainParams()
    t_s = sample_times_s(params.sampling, 0.2)
    good = np.ones((t_s.size, 4)) * 1e-6
    rng = np.random.default_rng(0)
    with pytest.raises(InputError, match="whole windows of 64"):
        demodulated_power(params, LOGS, t_s[:-1], good[:-1], rng)
    with pytest.raises(InputError, match=r"shape \(128, 4\)"):
        demodulated_power(params, LOGS, t_s, good[:, :3], rng)
    with pytest.raises(InputError, match="powers >= 0"):
        demodulated_power(params, LOGS, t_s, -good, rng)
    slow = replace(params, sampling=replace(params.sampling, sample_rate_hz=800.0))
    with pytest.raises(InputError, match="Nyquist"):
        demodulated_power(slow, LOGS, sample_times_s(slow.sampling, 0.2), good, rng)
    with pytest.raises(InputError, match="2 values for 4 LEDs"):
        demodulated_power(replace(params, waves=SquareWaves(phase_rad=(0.0, 1.0))), LOGS, t_s, good, rng)
    with pytest.raises(InputError, match="light is never < 0"):
        AmbientLight(dc_w=1e-6, flicker_w=2e-6)
    with pytest.raises(InputError, match="duty_cycle"):
        SquareWaves(duty_cycle=1.0)
    with pytest.raises(InputError, match="sample_jitter_s"):
        ReceiverNoise(sample_jitter_s=-1.0)
    with pytest.raises(InputError, match="saturates"):
        PhotodiodeAmplifier(supply_v=1.3)


@pytest.mark.parametrize("noise_block", ["whole", "row by row"])
@pytest.mark.parametrize("chunk_windows", [1, 7, 256])
def test_the_chain_in_chunks_reads_the_whole_flights_bytes(
    chunk_windows: int, noise_block: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Chunk by chunk, with the powers asked for at each chunk's sample times: the same readings
    and window times, to the bit, as one pass over the flight, and the generator left alike,
    whether the noise is drawn as one block (a short flight) or row by row (a long one)."""
    from firefly_vlp.receiver import chain

    if noise_block == "row by row":
        monkeypatch.setattr(chain, "NOISE_BLOCK_BYTES", 0)
    testbed = Testbed.firefly_logs()
    params = ChainParams.firmware()
    t = sample_times_s(params.sampling, 3.0)  # 35 windows: chunks of 7 divide it, of 256 do not
    position = np.stack([0.8 + 0.1 * t, np.full_like(t, 1.1), 1.2 + 0.05 * np.sin(t)], axis=-1)
    power = received_power(testbed, position)
    whole_rng, chunk_rng = np.random.default_rng(11), np.random.default_rng(11)
    whole = demodulated_power(params, testbed, t, power, whole_rng)
    asked = []

    def power_at(t_chunk: np.ndarray) -> np.ndarray:
        asked.append(len(t_chunk))
        return power[np.searchsorted(t, t_chunk)]

    chunked = demodulated_power_in_chunks(
        params, testbed, t, power_at, chunk_rng, chunk_windows=chunk_windows
    )
    for a, b in zip(whole, chunked, strict=True):
        assert a.tobytes() == b.tobytes()
    assert max(asked) == min(chunk_windows, 35) * params.sampling.samples_per_window
    assert whole_rng.random() == chunk_rng.random()
    # With the sample times made a chunk at a time as well.
    over = chain.demodulated_power_over(
        params, testbed, 3.0, power_at, np.random.default_rng(11), chunk_windows=chunk_windows
    )
    assert all(a.tobytes() == b.tobytes() for a, b in zip(whole, over, strict=True))


def test_the_receivers_noise_is_measured_once_per_receiver_not_per_led_layout() -> None:
    """The chain never reads where the LEDs are: a testbed with its LEDs moved gets the same
    floor, crosstalk and ceilings, from the measurement already made."""
    from firefly_vlp.receiver import characterise

    testbed = Testbed.paper()
    moved = replace(
        testbed,
        leds=tuple(replace(led, position_m=(1.9, 0.1 * k, 0.0)) for k, led in enumerate(testbed.leds)),
    )
    params = ChainParams.firmware()
    first = (
        characterise.dark_floor_w(params, testbed),
        crosstalk(params, testbed),
        saturation_reading_w(params, testbed),
    )
    hits = characterise._crosstalk.cache_info().hits
    again = (
        characterise.dark_floor_w(params, moved),
        crosstalk(params, moved),
        saturation_reading_w(params, moved),
    )
    assert again == first
    assert characterise._crosstalk.cache_info().hits == hits + 1
    other = replace(
        testbed,
        leds=tuple(replace(led, frequency_hz=2 * led.frequency_hz) for led in testbed.leds[:3])
        + testbed.leds[3:],
    )
    assert crosstalk(params, other) != first[1]  # the frequencies do enter
