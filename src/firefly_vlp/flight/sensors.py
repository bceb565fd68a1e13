"""Sensor models: accelerometer, attitude estimate, barometer, and the clocks that stamp them.

Each model is a frozen dataclass of noise parameters, each source off at zero; each kernel maps
true values at the sample times (time first) to readings, drawing from an explicit Generator.
Every kernel always makes the same draws in the same order, whatever the parameters, so switching
one source off leaves the others' realisations as they were.

Clock (:func:`sample_times`).  Sample k of a stream of rate f is stamped on the Crazyflie's
millisecond clock::

    t_k = round(1000·(t₀ + offset + k/f) + j_k) / 1000,   j_k ~ N(0, σ_j²) clipped to ±0.4/f   (eq. 1)

with samples dropped with probability p_drop; repeated stamps are merged, so times increase
strictly.  A reading is taken at its own stamp.

Accelerometer (world frame, gravity removed, as the real logs' ``axayaz``), per axis::

    ã = a + b + n_d·√f·ξ₁ + σ_vib·m(t)·ξ₂,   b = b₀ + σ_b·ξ₀ drawn once per flight       (eq. 2)

with ξ standard normal, n_d the noise density (m/s²/√Hz; the discrete standard deviation of a
white density sampled at f is n_d·√f, the navigation convention), and m(t) the motor level
(eq. 5 of ``quadrotor.py``): the vibration of spinning propellers.

Attitude estimate: roll and pitch get a per-flight offset σ_o·ξ₀ and white noise σ·ξ, yaw white
noise σ_ψ·ξ::

    θ̃ = θ + σ_o·ξ₀ + σ·ξ                                                           (eq. 3)

Barometer (altitude, arbitrary offset h₀)::

    h̃ = z + h₀ + σ_w·ξ + x(t) + d(t) − D·m(t)·exp(−h_pad(t)/λ) + Σ_k s_k·H(t − t_k)     (eq. 4)

* white noise σ_w·ξ;
* wander x: first-order Gauss-Markov, stationary std σ_x, correlation time τ, exact on any
  time step Δ: x_k = e^{−Δ/τ}·x_{k−1} + σ_x·√(1 − e^{−2Δ/τ})·ξ_k, x₀ ~ N(0, σ_x²)           (eq. 5)
* zero drift d: random walk from 0 at the first sample, d_k = d_{k−1} + q·√Δ·ξ_k, so
  Var d(t) = q²·(t − t₀) grows linearly                                                  (eq. 6)
* propwash: the spinning propellers' wash lowers the pressure reading by up to D near the pad,
  fading with the height above it h_pad over λ (the real logs dip 0.9-2.6 m at spin-up);
* steps: the zero jumps by s_k at time t_k and stays there (H the unit step), for faults and
  for barometers less kind than the Firefly logs' (none by default).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.testbed import FloatArray


def _check_non_negative(owner: str, obj: object, names: tuple[str, ...]) -> None:
    for name in names:
        value = getattr(obj, name)
        values = value if isinstance(value, tuple) else (value,)
        if not all(math.isfinite(v) and v >= 0 for v in values):
            raise InputError(f"{owner} {name} must be finite and >= 0, got {value}")


@dataclass(frozen=True, kw_only=True)
class StreamClock:
    """Rate (Hz), phase ``offset_s``, stamp jitter (s, std) and drop probability of one stream."""

    rate_hz: float
    offset_s: float = 0.0
    jitter_std_s: float = 0.0
    drop_probability: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and 0 < self.rate_hz <= 1000):
            raise InputError(f"stream clock rate_hz must be in (0, 1000] (a ms clock), got {self.rate_hz}")
        if not (math.isfinite(self.offset_s) and self.offset_s >= 0):
            raise InputError(f"stream clock offset_s must be finite and >= 0, got {self.offset_s}")
        _check_non_negative("stream clock", self, ("jitter_std_s",))
        if not 0 <= self.drop_probability < 1:
            raise InputError(f"stream clock drop_probability must be in [0, 1), got {self.drop_probability}")


def sample_times(clock: StreamClock, start_s: float, end_s: float, rng: np.random.Generator) -> FloatArray:
    """Stamps (n,) in [start_s, end_s] on the millisecond clock, eq. 1."""
    period_ms = 1000.0 / clock.rate_hz
    first_ms = 1000.0 * (start_s + clock.offset_s)
    n = max(int(np.floor((1000.0 * end_s - first_ms) / period_ms + 1e-9)) + 1, 0)
    nominal = first_ms + period_ms * np.arange(n)
    jitter = np.clip(1000.0 * clock.jitter_std_s * rng.standard_normal(n), -0.4 * period_ms, 0.4 * period_ms)
    kept = rng.random(n) >= clock.drop_probability
    t_ms = np.unique(np.rint(nominal + jitter)[kept])  # (eq. 1)
    t_ms = t_ms[(t_ms >= np.ceil(1000.0 * start_s - 1e-6)) & (t_ms <= np.floor(1000.0 * end_s + 1e-6))]
    return t_ms / 1000.0


@dataclass(frozen=True, kw_only=True)
class Accelerometer:
    """World-frame, gravity-removed accelerometer, eq. 2 (SI; per-axis values are (x, y, z)).

    Defaults from the real logs (``flight/__init__``): 0.011-0.016 m/s² per axis on the pad with
    the motors off (n_d = 0.0018 m/s²/√Hz at 50 Hz), 0.11-0.27 m/s² above 1 Hz in flight, pad
    means within 0.025 m/s² of zero.
    """

    noise_density_mps2_per_rthz: float = 1.8e-3
    vibration_std_mps2: tuple[float, float, float] = (0.15, 0.15, 0.22)
    bias_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    bias_std_mps2: float = 0.01

    def __post_init__(self) -> None:
        _check_non_negative(
            "accelerometer", self, ("noise_density_mps2_per_rthz", "vibration_std_mps2", "bias_std_mps2")
        )
        if not (len(self.bias_mps2) == 3 and all(math.isfinite(b) for b in self.bias_mps2)):
            raise InputError(f"accelerometer bias_mps2 must be three finite numbers, got {self.bias_mps2}")
        if len(self.vibration_std_mps2) != 3:
            raise InputError(
                f"accelerometer vibration_std_mps2 needs three values, got {self.vibration_std_mps2}"
            )


def measure_acceleration(
    accelerometer: Accelerometer,
    acceleration_mps2: FloatArray,
    motor_level: FloatArray,
    rate_hz: float,
    rng: np.random.Generator,
) -> FloatArray:
    """Readings (n, 3) from true acceleration (n, 3) and motor level (n,) at ``rate_hz``, eq. 2."""
    a = np.asarray(acceleration_mps2, dtype=float)
    acc = accelerometer
    bias = np.asarray(acc.bias_mps2) + acc.bias_std_mps2 * rng.standard_normal(3)
    # a + b + white + vibration, summed in that order, in place (a long flight's (n, 3) arrays
    # are not all held at once).
    out = a + bias
    draws = rng.standard_normal(a.shape)
    draws *= acc.noise_density_mps2_per_rthz * math.sqrt(rate_hz)
    out += draws  # white
    vibration = np.asarray(acc.vibration_std_mps2) * np.asarray(motor_level)[:, None]
    vibration *= rng.standard_normal(a.shape, out=draws)
    out += vibration
    return out  # (eq. 2)


@dataclass(frozen=True, kw_only=True)
class AttitudeSensor:
    """The drone's attitude estimate, eq. 3 (rad).

    Defaults from the real logs on the pad: roll and pitch jitter 0.012-0.066° (0.04° here), yaw
    0.04-0.76° (0.2° here); the pad readings' means spread over about ±1°, partly the pad's own
    slope, so the per-flight offset is 0.5°.
    """

    noise_std_rad: float = math.radians(0.04)
    yaw_noise_std_rad: float = math.radians(0.2)
    offset_std_rad: float = math.radians(0.5)

    def __post_init__(self) -> None:
        _check_non_negative("attitude sensor", self, ("noise_std_rad", "yaw_noise_std_rad", "offset_std_rad"))


def measure_attitude(
    sensor: AttitudeSensor, attitude_rad: FloatArray, rng: np.random.Generator
) -> FloatArray:
    """Estimates (n, 3) of the true roll, pitch, yaw (n, 3), eq. 3."""
    att = np.asarray(attitude_rad, dtype=float)
    offset = np.array([*(sensor.offset_std_rad * rng.standard_normal(2)), 0.0])
    std = np.array([sensor.noise_std_rad, sensor.noise_std_rad, sensor.yaw_noise_std_rad])
    return att + offset + std * rng.standard_normal(att.shape)  # (eq. 3)


@dataclass(frozen=True, kw_only=True)
class Barometer:
    """Barometric altitude, eq. 4-6 (m, s).

    Defaults from the real logs (``flight/__init__``): white noise 0.036-0.060 m on the pad
    (0.045 here), a wander whose 1 s-smoothed increments reach a variance of 0.006 m² after 1 s and
    level off near 0.012-0.017 m² (σ_x 0.08 m, τ 1.5 s), a drift too slow to see in 25 s flights
    (0.02 m/√s: 0.1 m after 25 s), a propwash dip of 0.9-2.6 m (median 2 m) at spin-up that is gone
    a few centimetres above the pad, and the altitude the real t1 reads on its pad.
    """

    noise_std_m: float = 0.045
    wander_std_m: float = 0.08
    wander_time_s: float = 1.5
    drift_m_per_rts: float = 0.02
    propwash_dip_m: float = 2.0
    propwash_height_m: float = 0.01
    altitude_offset_m: float = -54.3
    #: Steps in the zero: (time s, size m) pairs, the time on the trajectory's clock.
    steps: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        _check_non_negative(
            "barometer", self, ("noise_std_m", "wander_std_m", "drift_m_per_rts", "propwash_dip_m")
        )
        for step in self.steps:
            if len(step) != 2 or not all(math.isfinite(v) for v in step):
                raise InputError(
                    f"barometer steps must be (time s, size m) pairs of finite numbers, got {step}"
                )
        for name in ("wander_time_s", "propwash_height_m"):
            if not getattr(self, name) > 0:
                raise InputError(f"barometer {name} must be positive, got {getattr(self, name)}")
        if not math.isfinite(self.altitude_offset_m):
            raise InputError(f"barometer altitude_offset_m must be finite, got {self.altitude_offset_m}")


def gauss_markov(t_s: FloatArray, std: float, time_s: float, rng: np.random.Generator) -> FloatArray:
    """Eq. 5 at times ``t_s`` (n,): stationary first-order Gauss-Markov noise."""
    xi = rng.standard_normal(len(t_s))
    if len(t_s) == 0:
        return xi
    decay = np.exp(-np.diff(t_s) / time_s)
    gain = std * np.sqrt(1.0 - decay**2)
    x = np.empty(len(t_s))
    x[0] = std * xi[0]
    # A recursion: each step needs the one before.  On Python floats (the same IEEE double
    # products and sums as numpy's scalars, a tenth of their cost per step), a block of steps
    # at a time (a long flight's floats are not all held at once).
    last = float(x[0])
    for lo in range(1, len(t_s), _RECURSION_BLOCK):
        hi = min(lo + _RECURSION_BLOCK, len(t_s))
        block = []
        for d, g, z in zip(
            decay[lo - 1 : hi - 1].tolist(), gain[lo - 1 : hi - 1].tolist(), xi[lo:hi].tolist(), strict=True
        ):
            last = d * last + g * z  # (eq. 5)
            block.append(last)
        x[lo:hi] = block
    return x


#: Steps of :func:`gauss_markov`'s recursion run on Python floats at once.
_RECURSION_BLOCK = 4096


def random_walk(t_s: FloatArray, rate_per_rts: float, rng: np.random.Generator) -> FloatArray:
    """Eq. 6 at times ``t_s`` (n,): a random walk starting at 0, variance rate² per second."""
    xi = rng.standard_normal(len(t_s))
    steps = rate_per_rts * np.sqrt(np.diff(t_s, prepend=t_s[:1])) * xi
    return np.cumsum(steps)  # (eq. 6)


def measure_barometer(
    barometer: Barometer,
    t_s: FloatArray,
    height_m: FloatArray,
    motor_level: FloatArray,
    height_above_pad_m: FloatArray,
    rng: np.random.Generator,
) -> FloatArray:
    """Readings (n,) from the true height z (n,) at stamps ``t_s``, with motor level and pad height, eq. 4."""
    b = barometer
    t = np.asarray(t_s, dtype=float)
    white = b.noise_std_m * rng.standard_normal(len(t))
    wander = gauss_markov(t, b.wander_std_m, b.wander_time_s, rng)
    drift = random_walk(t, b.drift_m_per_rts, rng)
    propwash = (
        -b.propwash_dip_m
        * np.asarray(motor_level)
        * np.exp(-np.asarray(height_above_pad_m) / b.propwash_height_m)
    )
    steps = sum((size * (t >= at) for at, size in b.steps), np.zeros(len(t)))
    return (
        np.asarray(height_m, dtype=float) + b.altitude_offset_m + white + wander + drift + propwash + steps
    )  # (eq. 4)


@dataclass(frozen=True, kw_only=True)
class SensorSuite:
    """The drone's sensors and their clocks, at the real logs' rates.

    The attitude and the ground truth share ``state_clock``, as they share the real logs'
    ``xyzrpy`` table.  By default the noise is the real logs' and the clocks are exact;
    :meth:`firefly_logs` adds their stamp jitter and lost samples, :meth:`noiseless` turns every
    source off.
    """

    accelerometer: Accelerometer = field(default_factory=Accelerometer)
    attitude: AttitudeSensor = field(default_factory=AttitudeSensor)
    barometer: Barometer = field(default_factory=Barometer)
    acceleration_clock: StreamClock = field(default_factory=lambda: StreamClock(rate_hz=50.0))
    state_clock: StreamClock = field(default_factory=lambda: StreamClock(rate_hz=20.0, offset_s=0.009))
    barometer_clock: StreamClock = field(default_factory=lambda: StreamClock(rate_hz=20.0, offset_s=0.042))

    @classmethod
    def noiseless(cls) -> SensorSuite:
        """Every noise source off, exact clocks, barometer reading the true height itself."""
        return cls(
            accelerometer=Accelerometer(
                noise_density_mps2_per_rthz=0.0, vibration_std_mps2=(0.0, 0.0, 0.0), bias_std_mps2=0.0
            ),
            attitude=AttitudeSensor(noise_std_rad=0.0, yaw_noise_std_rad=0.0, offset_std_rad=0.0),
            barometer=Barometer(
                noise_std_m=0.0,
                wander_std_m=0.0,
                drift_m_per_rts=0.0,
                propwash_dip_m=0.0,
                altitude_offset_m=0.0,
            ),
        )

    @classmethod
    def firefly_logs(cls) -> SensorSuite:
        """The default noise plus the real logs' timing: 2 ms stamp jitter (measured 1.9-2.4 ms)
        and lost samples (mean spacing 21-23.5 ms at 50 Hz, 50.3-55.3 ms at 20 Hz)."""
        jitter = 0.002
        return cls(
            acceleration_clock=StreamClock(rate_hz=50.0, jitter_std_s=jitter, drop_probability=0.1),
            state_clock=StreamClock(rate_hz=20.0, offset_s=0.009, jitter_std_s=jitter, drop_probability=0.05),
            barometer_clock=StreamClock(
                rate_hz=20.0, offset_s=0.042, jitter_std_s=jitter, drop_probability=0.05
            ),
        )
