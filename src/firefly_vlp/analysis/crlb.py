"""The Cramér-Rao lower bound on position error over the floor plane (``firefly bounds``).

Readings.  The receiver reports LED i's power as the amplitude of its FFT bin over one window of
N samples at fs (:mod:`~firefly_vlp.receiver.demodulate`), in the channel's units
(:func:`~firefly_vlp.channel.received_power`).  A white noise of one-sided spectral density N₀
at the amplifier output puts into that reading an in-phase part of variance N₀·B with
B = fs/N, the rectangular window's noise bandwidth (15.625 Hz for 64 samples at 1 kHz; the
per-sample σ·sqrt(2/N) of :mod:`~firefly_vlp.receiver.noise`).  Shot and thermal noise as in
Komine and Nakagawa 2004, for a transimpedance front end (the OPT101's) whose feedback
resistor R_f sets the thermal term, converted to the channel's units by the read-out scale
γ/(κ_D·ℜ·R_f) (demodulate eq. 3)::

    I = ℜ·(Σ_j P_j/γ + E_amb·A_r)            mean photocurrent (A); P_j/γ the mean optical power
    σ_shot² = 2·q·I·B·R_f²                   (V², noise eq. 1)
    σ_th²   = 4·k·T·B/R_f·R_f²               (V², noise eq. 2)
    σ_q²    = (Δ²/12)·(2/N)                  ADC of LSB Δ, optional (adc eq. 3)
    σ_i = γ/(κ_D·ℜ·R_f) · sqrt(σ_shot² + σ_th² + σ_q²)                          (eq. 1)

Every LED's bin sees the shot noise of the *whole* photocurrent (all LEDs share one photodiode
and its DC current); ``shot_from_all_leds=False`` keeps only LED i's own and the ambient's,
Komine and Nakagawa's single-transmitter form.

Fisher information.  With readings R_i ~ N(P_i(p), σ_i²), independent, σ_i taken at the true
position (its own dependence on p adds ½·(∂σ²/σ²)², about (1/d)² against (∇P/σ)² ≈ (P/(σd))²:
negligible at any useful SNR)::

    J(p) = Σ_i ∇P_i(p)·∇P_i(p)ᵀ / σ_i²                                         (eq. 2)
    CRLB_3D(p) = sqrt(tr J⁻¹),   CRLB_2D(p) = sqrt(tr (J_xy)⁻¹)                 (eq. 3)

J_xy is the (x, y) block of J: the bound with the height known exactly (as Firefly's fused
height approximates).  ∇P comes from :func:`~firefly_vlp.channel.received_power_gradient`, the
one forward model.  Scaling: with thermal noise only σ is fixed and CRLB ∝ 1/Pt; with shot
noise of the LEDs' own light only σ² ∝ Pt and CRLB ∝ 1/sqrt(Pt).  Where fewer than three
LEDs are in view (or the geometry is singular) the bound is infinite.

Indirect-H's false heights are :mod:`~firefly_vlp.analysis.ambiguity`; the floor grid both
maps share is :mod:`~firefly_vlp.analysis.floor_grid`.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np

from firefly_vlp.analysis.floor_grid import (
    CHUNK_ELEMENTS,
    check_height,
    chunks,
    floor_grid,
    grid_positions,
)
from firefly_vlp.channel import received_power_gradient
from firefly_vlp.errors import InputError
from firefly_vlp.receiver.adc import Adc
from firefly_vlp.receiver.chain import ChainParams
from firefly_vlp.receiver.demodulate import readout_scale
from firefly_vlp.receiver.noise import shot_noise_std_v, thermal_noise_std_v
from firefly_vlp.receiver.photodiode import PhotodiodeAmplifier
from firefly_vlp.testbed import FloatArray, Testbed


@dataclass(frozen=True, kw_only=True)
class ReadingNoise:
    """Noise of one FFT reading, eq. 1.  Defaults: the Firefly deck in a dark room.

    * ``amplifier`` — responsivity ℜ (0.45 A/W) and feedback R_f (100 kΩ) of the Firefly deck
      (:meth:`PhotodiodeAmplifier.firefly_deck`);
    * ``temperature_k`` — 300 K, the feedback resistor's temperature;
    * ``sample_rate_hz``, ``samples_per_window`` — 1000 Hz and 64 (the firmware): B = fs/N;
    * ``duty_cycle`` — 0.5, the LEDs' square waves (sets κ_D of the read-out scale);
    * ``ambient_irradiance_w_per_m2`` — 0 (dark room); multiplied by the testbed's photodiode
      area.  Office light of about 500 lx is of the order of 1 W/m² at the photodiode;
    * ``shot``, ``thermal`` — switch either term off; ``shot_from_all_leds`` as the module says;
    * ``adc`` — ``None`` (no quantisation noise, the Komine-Nakagawa bound) or an
      :class:`~firefly_vlp.receiver.adc.Adc` whose LSB adds Δ²/12 per sample;
    * ``model_log_std`` — empty (the default: the receiver's noise only), or the estimators'
      own model error as a spread of log power, one per LED or one for all: a reading is then
      off the model by a factor exp(N(0, s_i²)) besides the receiver's noise, so
      σ_i² = σ_receiver² + (s_i·P_i)² (independent between LEDs and epochs).  The calibrated
      spread (:attr:`firefly_vlp.analysis.calibrate.LedFit.residual_log_spread`, 0.3-0.6 on the real
      LEDs) gives the bound that applies to real LEDs, far above the receiver's.
    """

    amplifier: PhotodiodeAmplifier = field(default_factory=PhotodiodeAmplifier.firefly_deck)
    temperature_k: float = 300.0
    sample_rate_hz: float = 1000.0
    samples_per_window: int = 64
    duty_cycle: float = 0.5
    ambient_irradiance_w_per_m2: float = 0.0
    shot: bool = True
    thermal: bool = True
    shot_from_all_leds: bool = True
    adc: Adc | None = None
    model_log_std: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        spreads = self.model_log_std
        if not isinstance(spreads, tuple) or not all(
            isinstance(v, int | float) and math.isfinite(v) and v >= 0 for v in spreads
        ):
            raise InputError(f"reading noise model_log_std must be a tuple of numbers >= 0, got {spreads!r}")
        for name in ("temperature_k", "sample_rate_hz"):
            value = getattr(self, name)
            if not (isinstance(value, numbers.Real) and math.isfinite(value) and float(value) > 0):
                raise InputError(f"reading noise {name} must be a positive number, got {value!r}")
        window = self.samples_per_window
        if isinstance(window, bool) or not isinstance(window, numbers.Integral) or window < 4:
            raise InputError(f"reading noise samples_per_window must be an integer >= 4, got {window!r}")
        if not 0 < self.duty_cycle < 1:
            raise InputError(f"reading noise duty_cycle must be in (0, 1), got {self.duty_cycle!r}")
        ambient = self.ambient_irradiance_w_per_m2
        if not (math.isfinite(ambient) and ambient >= 0):
            raise InputError(f"reading noise ambient_irradiance_w_per_m2 must be >= 0, got {ambient!r}")
        if not (self.shot or self.thermal or self.adc is not None):
            raise InputError("reading noise: every source is off (shot, thermal, adc); the bound would be 0")

    def describe(self) -> str:
        """One line naming the sources and their settings, for reports."""
        sources = [name for name, on in (("shot", self.shot), ("thermal", self.thermal)) if on]
        if self.adc is not None:
            sources.append(f"{self.adc.bits}-bit ADC quantisation")
        amp = self.amplifier
        return (
            f"{' + '.join(sources)} noise; responsivity {amp.responsivity_a_per_w:g} A/W, "
            f"R_f {amp.transimpedance_ohm:g} Ω, {self.temperature_k:g} K; B = fs/N = "
            f"{self.bandwidth_hz:g} Hz ({self.samples_per_window} samples at {self.sample_rate_hz:g} Hz); "
            f"ambient {self.ambient_irradiance_w_per_m2:g} W/m²" + self._describe_model_error()
        )

    def _describe_model_error(self) -> str:
        if not self.model_log_std:
            return "; no model error (the receiver's limit: perfectly known LEDs)"
        spreads = ", ".join(f"{v:.2f}" for v in self.model_log_std)
        return f"; plus model error: log-power spread {spreads} (σ = s·P per LED)"

    @property
    def bandwidth_hz(self) -> float:
        """B = fs/N: the noise bandwidth of one reading (Hz)."""
        return self.sample_rate_hz / self.samples_per_window

    @classmethod
    def from_chain(cls, params: ChainParams, testbed: Testbed) -> ReadingNoise:
        """The noise the receiver chain ``params`` puts into its readings (ambient DC included).

        Jitter and the window's leakage between LEDs are not noise in this sense and are left out.
        """
        return cls(
            amplifier=params.amplifier,
            temperature_k=params.noise.temperature_k,
            sample_rate_hz=params.sampling.sample_rate_hz,
            samples_per_window=params.sampling.samples_per_window,
            duty_cycle=params.waves.duty_cycle,
            ambient_irradiance_w_per_m2=params.ambient.dc_w / testbed.photodiode.area_m2,
            shot=params.noise.shot,
            thermal=params.noise.thermal,
            adc=params.adc if params.adc.quantise else None,
        )


def reading_std_w(testbed: Testbed, power_w: FloatArray, noise: ReadingNoise) -> FloatArray:
    """Eq. 1: standard deviation (W, channel units) of each reading, from channel powers (..., L)."""
    power = np.asarray(power_w, dtype=float)
    gamma = testbed.photodiode.gain
    amp = noise.amplifier
    bandwidth = noise.bandwidth_hz
    ambient_w = noise.ambient_irradiance_w_per_m2 * testbed.photodiode.area_m2
    optical_w = power.sum(-1, keepdims=True) if noise.shot_from_all_leds else power
    current_a = amp.responsivity_a_per_w * (optical_w / gamma + ambient_w)
    variance_v2 = np.zeros(np.broadcast_shapes(power.shape, current_a.shape))
    if noise.shot:
        variance_v2 = variance_v2 + shot_noise_std_v(amp, current_a, bandwidth) ** 2
    if noise.thermal:
        variance_v2 = variance_v2 + thermal_noise_std_v(amp, bandwidth, noise.temperature_k) ** 2
    if noise.adc is not None:
        variance_v2 = variance_v2 + noise.adc.lsb_v**2 / 12.0 * 2.0 / noise.samples_per_window
    sigma = readout_scale(testbed, amp, noise.duty_cycle) * np.sqrt(variance_v2)  # (eq. 1)
    if noise.model_log_std:
        spread = np.asarray(noise.model_log_std, dtype=float)
        if spread.size not in (1, power.shape[-1]):
            raise InputError(
                f"reading noise model_log_std has {spread.size} values for {power.shape[-1]} LEDs"
            )
        sigma = np.sqrt(sigma**2 + (spread * power) ** 2)
    return sigma


def fisher_information(
    testbed: Testbed,
    position_m: FloatArray,
    noise: ReadingNoise | None = None,
    attitude_rad: FloatArray | None = None,
) -> FloatArray:
    """Eq. 2: Fisher information of the position (1/m²), (..., 3) -> (..., 3, 3)."""
    noise = noise or ReadingNoise()
    power, grad = received_power_gradient(testbed, position_m, attitude_rad)
    sigma = reading_std_w(testbed, power, noise)
    # A reading at the receiver's ceiling says nothing of where the receiver is.
    weighted = np.where(testbed.noise.usable(power)[..., None], grad / sigma[..., None], 0.0)
    return np.einsum("...li,...lj->...ij", weighted, weighted)  # (eq. 2)


def _root_trace_inverse(information: FloatArray) -> FloatArray:
    """sqrt(tr J⁻¹) of symmetric matrices (..., k, k); inf where J is singular to working precision."""
    eig = np.linalg.eigvalsh(information)
    top = np.max(np.abs(eig), axis=-1, keepdims=True)
    singular = np.any(eig <= 64 * np.finfo(float).eps * top, axis=-1) | (top[..., 0] <= 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        value = np.sqrt(np.sum(1.0 / eig, axis=-1))
    return np.where(singular, np.inf, value)


def crlb_m(
    testbed: Testbed,
    position_m: FloatArray,
    noise: ReadingNoise | None = None,
    *,
    known_height: bool = False,
    attitude_rad: FloatArray | None = None,
) -> FloatArray:
    """Eq. 3: the RMS position error bound (m) at positions (..., 3) -> (...).

    ``known_height=True`` bounds the horizontal error with the height given (the (x, y) block).
    """
    information = fisher_information(testbed, position_m, noise, attitude_rad)
    if known_height:
        information = information[..., :2, :2]
    return _root_trace_inverse(information)  # (eq. 3)


@dataclass(frozen=True)
class CrlbMap:
    """The bound over the floor plane at one height: ``x_m`` (nx,), ``y_m`` (ny,) cell centres,
    ``crlb_3d_m`` and ``crlb_2d_m`` (ny, nx), the RMS error bounds (m) without and with the
    height known; ``led_positions_m`` (L, 3) of the testbed it was computed for."""

    testbed_name: str
    height_m: float
    x_m: FloatArray
    y_m: FloatArray
    crlb_3d_m: FloatArray
    crlb_2d_m: FloatArray
    led_positions_m: FloatArray
    noise: ReadingNoise


def crlb_map(
    testbed: Testbed,
    height_m: float,
    noise: ReadingNoise | None = None,
    *,
    grid_step_m: float = 0.05,
    attitude_rad: FloatArray | None = None,
) -> CrlbMap:
    """Eq. 3 on a grid over the room's floor plane at ``height_m`` (level receiver by default)."""
    height_m = check_height(testbed, height_m)
    noise = noise or ReadingNoise()
    x, y = floor_grid(testbed, grid_step_m)
    positions = grid_positions(x, y, height_m).reshape(-1, 3)
    attitude = None if attitude_rad is None else np.asarray(attitude_rad, dtype=float)
    if attitude is not None and attitude.ndim > 1:
        attitude = np.broadcast_to(attitude, (len(y), len(x), 3)).reshape(-1, 3)
    crlb_3d, crlb_2d = np.empty(len(positions)), np.empty(len(positions))
    for part in chunks(len(positions), CHUNK_ELEMENTS // (4 * testbed.n_leds)):
        att = attitude[part] if attitude is not None and attitude.ndim > 1 else attitude
        information = fisher_information(testbed, positions[part], noise, att)
        crlb_3d[part] = _root_trace_inverse(information)
        crlb_2d[part] = _root_trace_inverse(information[..., :2, :2])
    return CrlbMap(
        testbed_name=testbed.name,
        height_m=height_m,
        x_m=x,
        y_m=y,
        crlb_3d_m=crlb_3d.reshape(len(y), len(x)),
        crlb_2d_m=crlb_2d.reshape(len(y), len(x)),
        led_positions_m=testbed.led_positions_m,
        noise=noise,
    )
