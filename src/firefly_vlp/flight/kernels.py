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
* eq. 2's arctangents of the yawed specific thrust.

Compiled on first use and cached on disk with the localizers' kernels
(:mod:`firefly_vlp.localize.compiled`, whose source hash includes this file).
"""

from __future__ import annotations

import math

import numpy as np

from firefly_vlp.localize.compiled.model import jit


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
    start, end = x[0], x[m]
    j = 0
    for i in range(n):
        inside = start <= t[i] <= end
        ti = min(max(t[i], start), end)
        if not (x[j] <= ti < x[j + 1]):  # times come sorted: mostly the last interval again
            j = min(max(np.searchsorted(x, ti, side="right") - 1, 0), m - 1)
        s = ti - x[j]
        for d in range(dims):
            res0, res1, res2 = 0.0, 0.0, 0.0
            z0, z1, z2 = 1.0, 1.0, 1.0
            for kp in range(k):
                coefficient = c[k - kp - 1, j, d]
                res0 = res0 + coefficient * z0 * 1.0
                if kp < k - 1:
                    z0 *= s
                if kp >= 1:
                    res1 = res1 + coefficient * z1 * float(kp)
                    if kp < k - 1:
                        z1 *= s
                if kp >= 2:
                    res2 = res2 + coefficient * z2 * (float(kp) * float(kp - 1))
                    if kp < k - 1:
                        z2 *= s
            value[i, d] = res0
            rate[i, d] = res1 if inside else 0.0
            curvature[i, d] = res2 if inside else 0.0
    return value, rate, curvature


@jit
def sum_of_sines(
    t: np.ndarray, frequency_hz: np.ndarray, phase_rad: np.ndarray, amplitude: float
) -> np.ndarray:
    """amplitude · Σ_k sin(2π·f[k, a]·t + ϕ[k, a]) (n, A) at ``t`` (n,), for f, ϕ (K, A)."""
    n = t.size
    n_sines, axes = frequency_hz.shape
    out = np.empty((n, axes))
    two_pi = 2 * np.pi
    for i in range(n):
        for a in range(axes):
            total = math.sin(two_pi * frequency_hz[0, a] * t[i] + phase_rad[0, a])
            for k in range(1, n_sines):
                total += math.sin(two_pi * frequency_hz[k, a] * t[i] + phase_rad[k, a])
            out[i, a] = amplitude * total
    return out


@jit
def thrust_attitude(f: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (n, 3) whose body z axis is along the specific thrust ``f`` (n, 3), for
    yaw ``psi`` (n,)."""
    n = f.shape[0]
    out = np.empty((n, 3))
    for i in range(n):
        c, s = math.cos(psi[i]), math.sin(psi[i])
        fx = c * f[i, 0] + s * f[i, 1]
        fy = -s * f[i, 0] + c * f[i, 1]
        fz = f[i, 2]
        out[i, 0] = math.atan2(-fy, math.hypot(fx, fz))
        out[i, 1] = math.atan2(fx, fz)
        out[i, 2] = psi[i]
    return out
