"""The flight's compiled kernels: a trajectory's polynomials and the quadrotor's disturbances and
attitude at many times, one pass over the times each.

The simulator asks for the pose at every ADC sample (hundreds a flight-second), and numpy spends
most of that time on temporaries: three interval searches of the trajectory's piecewise
polynomial, and an (n, K, 2) block of gust sines.  Each kernel here is the one definition of its
arithmetic, called by the function that documents the maths (:func:`.trajectory.evaluate_held`,
:class:`.quadrotor.Disturbances`, :func:`.quadrotor.attitude_for_thrust`), and does the same
operations in the same order as the numpy and scipy code it replaced, so the same bits:

* the polynomials as scipy's ``PPoly`` evaluates them: interval i with x[i] <= t < x[i+1] (the
  last interval for t = x[-1]), then, in local time s, the sum of c·s^j·(falling factorial) from
  the lowest power up;
* the gust's K sines per axis summed in order, the oscillation's one sine per axis;
* eq. 2's arctangents of the yawed specific thrust;
* eqs. 1, 2 and 4 together in one pass (:func:`flown`), with one exception to "the same bits":
  at the receiver's windows (times N samples 1/fs apart) the sines are taken once per window
  and carried along it by angle addition, which agrees with the direct sines to a few units in
  the last place (the ADC's quantisation leaves the readings' bits as they were).

Compiled on first use and cached on disk with the localizers' kernels
(:mod:`firefly_vlp.localize.compiled`, whose source hash includes this file).
"""

from __future__ import annotations

import math

import numpy as np

from firefly_vlp.localize.compiled.model import jit, jitable


@jitable
def _count_at_or_below(x: np.ndarray, value: float) -> int:
    """``np.searchsorted(x, value, side="right")`` for ascending ``x``: how many of x are <= value
    (all of them for a NaN, which numpy sorts last), by bisection (a fraction of the compile of
    numba's generic searchsorted)."""
    if value != value:
        return x.shape[0]
    lo, hi = 0, x.shape[0]
    while lo < hi:
        mid = (lo + hi) // 2
        if x[mid] <= value:
            lo = mid + 1
        else:
            hi = mid
    return lo


@jit
def polynomial_held(c: np.ndarray, x: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Value, first and second derivative (n, D) at ``t`` (n,) of the piecewise polynomial with
    coefficients ``c`` (k, m, D; highest power first) on breaks ``x`` (m + 1,), held at rest
    outside [x[0], x[-1]]: the value at the nearer end, the derivatives zero."""
    k, m, dims = c.shape
    n = t.size
    value = np.empty((n, dims))
    rate = np.empty((n, dims))
    curvature = np.empty((n, dims))
    power = np.empty(k)  # s^kp by repeated products, as scipy builds them for each sum
    start, end = x[0], x[m]
    j = 0
    for i in range(n):
        inside = start <= t[i] <= end
        ti = min(max(t[i], start), end)
        if not (x[j] <= ti < x[j + 1]):  # times come sorted: mostly the last interval again
            j = min(max(_count_at_or_below(x, ti) - 1, 0), m - 1)
        s = ti - x[j]
        power[0] = 1.0
        for kp in range(1, k):
            power[kp] = power[kp - 1] * s
        for d in range(dims):
            res0, res1, res2 = 0.0, 0.0, 0.0
            for kp in range(k):
                coefficient = c[k - kp - 1, j, d]
                res0 = res0 + coefficient * power[kp]
                if kp >= 1:
                    res1 = res1 + coefficient * power[kp - 1] * float(kp)
                if kp >= 2:
                    res2 = res2 + coefficient * power[kp - 2] * (float(kp) * float(kp - 1))
            value[i, d] = res0
            rate[i, d] = res1 if inside else 0.0
            curvature[i, d] = res2 if inside else 0.0
    return value, rate, curvature


@jitable
def smoothstep_at(u: float) -> float:
    """Eq. 2 of trajectory at one point: S(clip(u, 0, 1)) = x³·(10 − 15x + 6x²), powers as
    numpy's ``x**3`` and ``x**2``.  At the ends, where a flight spends most of its samples, S is
    0 and 1 exactly without the powers."""
    if u < 0.0:
        return 0.0
    if u == 0.0:
        return u  # ±0, as (±0)³·10
    if u >= 1.0:
        return 1.0
    return u**3.0 * (10.0 - 15.0 * u + 6.0 * u**2.0)


@jitable
def fade_at(t: float, rise_s: float, fall_s: float, ramp_s: float) -> float:
    """S((t − rise)/ramp)·S((fall − t)/ramp): 0 before ``rise_s`` and after ``fall_s``, 1
    between them once ``ramp_s`` has passed (the motors' ramp, the disturbances' fade)."""
    return smoothstep_at((t - rise_s) / ramp_s) * smoothstep_at((fall_s - t) / ramp_s)


@jit
def fades(t: np.ndarray, rise_s: float, fall_s: float, ramp_s: float) -> np.ndarray:
    """:func:`fade_at` over a flat array of times."""
    out = np.empty(t.size)
    for i in range(t.size):
        out[i] = fade_at(t[i], rise_s, fall_s, ramp_s)
    return out


@jitable
def sine_sum(frequency_hz: np.ndarray, phase_rad: np.ndarray, axis: int, t: float) -> float:
    """Σ_k sin(2π·f[k, axis]·t + ϕ[k, axis]) at one time, summed in k's order."""
    two_pi = 2 * np.pi
    total = math.sin(two_pi * frequency_hz[0, axis] * t + phase_rad[0, axis])
    for k in range(1, frequency_hz.shape[0]):
        total += math.sin(two_pi * frequency_hz[k, axis] * t + phase_rad[k, axis])
    return total


@jit
def sum_of_sines(
    t: np.ndarray, frequency_hz: np.ndarray, phase_rad: np.ndarray, amplitude: float
) -> np.ndarray:
    """amplitude · Σ_k sin(2π·f[k, a]·t + ϕ[k, a]) (n, A) at ``t`` (n,), for f, ϕ (K, A)."""
    n = t.size
    axes = frequency_hz.shape[1]
    out = np.empty((n, axes))
    for i in range(n):
        for a in range(axes):
            out[i, a] = amplitude * sine_sum(frequency_hz, phase_rad, a, t[i])
    return out


@jitable
def roll_pitch_for_thrust(fx: float, fy: float, fz: float, psi: float) -> tuple[float, float]:
    """Eq. 2: roll and pitch whose body z axis is along the specific thrust (fx, fy, fz), for yaw
    ``psi``.  At zero yaw cos ψ = 1 and sin ψ = ψ (±0) without calling them: libm's own values."""
    if psi == 0.0:
        c, s = 1.0, psi
    else:
        c, s = math.cos(psi), math.sin(psi)
    gx = c * fx + s * fy
    gy = -s * fx + c * fy
    return math.atan2(-gy, math.hypot(gx, fz)), math.atan2(gx, fz)


@jit
def thrust_attitude(f: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (n, 3) whose body z axis is along the specific thrust ``f`` (n, 3), for
    yaw ``psi`` (n,)."""
    n = f.shape[0]
    out = np.empty((n, 3))
    for i in range(n):
        out[i, 0], out[i, 1] = roll_pitch_for_thrust(f[i, 0], f[i, 1], f[i, 2], psi[i])
        out[i, 2] = psi[i]
    return out


@jit
def flown(
    t: np.ndarray,
    acceleration: np.ndarray,
    yaw: np.ndarray,
    liftoff_s: float,
    touchdown_s: float,
    blend_s: float,
    frequency_hz: np.ndarray,
    phase_rad: np.ndarray,
    n_gust: int,
    gust_amplitude: float,
    oscillation_amplitude: float,
    gravity: float,
    samples_per_window: int,
    sample_rate_hz: float,
    attitude: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """The specific thrust f (n, 3), eq. 1 with the gust (eq. 3) faded in over ``blend_s`` after
    lift-off and out before touchdown (:func:`fade_at`: the airborne weight), and, when
    ``attitude``, roll, pitch, yaw (n, 3): eq. 2 for f plus the faded oscillation (eq. 4), at
    ``t`` (n,) for the trajectory's ``acceleration`` (n, 3) and ``yaw`` (n,); the operations of
    the numpy code of :class:`~.quadrotor.FlightMotion` in its order.  The sines' frequencies
    and phases (S,) are the gust's ``n_gust`` for x, its ``n_gust`` for y, then the
    oscillation's for roll and pitch (:meth:`.quadrotor.Disturbances.sines`).

    Times that come in windows of ``samples_per_window`` samples ``1/sample_rate_hz`` apart
    (t[w·N + j] = t[w·N] + j/fs, as the receiver's sample times are made) have each sine taken
    once per window, at its first sample, and carried along the window by angle addition,
    sin(α + β_j) = sin α·cos β_j + cos α·sin β_j, with β_j = 2π·f·j/fs tabled once: 2 of the
    window's N sines per sine, equal to the direct sines within a few units in the last place.
    Any other window, and ``samples_per_window`` 1, is direct.
    """
    n = t.size
    n_sines = frequency_hz.size
    two_pi = 2 * np.pi
    window = max(samples_per_window, 1)
    offset = np.empty(window)
    cos_step = np.empty((window, n_sines))
    sin_step = np.empty((window, n_sines))
    for j in range(window):
        offset[j] = j / sample_rate_hz
        for k in range(n_sines):
            beta = two_pi * frequency_hz[k] * offset[j]
            cos_step[j, k] = math.cos(beta)
            sin_step[j, k] = math.sin(beta)
    sin_anchor = np.empty(n_sines)
    cos_anchor = np.empty(n_sines)
    value = np.empty(n_sines)  # each sine at sample i
    thrust = np.empty((n, 3))
    out = np.empty((n if attitude else 0, 3))
    on_grid = False
    for i in range(n):
        j = i % window
        if j == 0:  # a window starts: on the grid?  Then its anchors.
            on_grid = window > 1 and i + window <= n
            for m in range(window if on_grid else 0):
                if t[i + m] != t[i] + offset[m]:
                    on_grid = False
            for k in range(n_sines if on_grid else 0):
                alpha = two_pi * frequency_hz[k] * t[i] + phase_rad[k]
                sin_anchor[k] = math.sin(alpha)
                cos_anchor[k] = math.cos(alpha)
        if on_grid:
            for k in range(n_sines):
                value[k] = sin_anchor[k] * cos_step[j, k] + cos_anchor[k] * sin_step[j, k]
        else:
            for k in range(n_sines):
                value[k] = math.sin(two_pi * frequency_hz[k] * t[i] + phase_rad[k])
        gx, gy = float(value[0]), float(value[n_gust])  # (eq. 3), summed in k's order
        for k in range(1, n_gust):
            gx += value[k]
            gy += value[n_gust + k]
        w = fade_at(t[i], liftoff_s, touchdown_s, blend_s)
        fx = acceleration[i, 0] + 0.0 - (gust_amplitude * gx) * w  # (eq. 1), as numpy added it
        fy = acceleration[i, 1] + 0.0 - (gust_amplitude * gy) * w
        fz = acceleration[i, 2] + gravity - 0.0 * w
        thrust[i, 0], thrust[i, 1], thrust[i, 2] = fx, fy, fz
        if attitude:
            roll, pitch = roll_pitch_for_thrust(fx, fy, fz, yaw[i])  # (eq. 2)
            out[i, 0] = roll + (oscillation_amplitude * value[2 * n_gust]) * w  # (eq. 4)
            out[i, 1] = pitch + (oscillation_amplitude * value[2 * n_gust + 1]) * w
            out[i, 2] = yaw[i] + 0.0 * w
    return thrust, out
