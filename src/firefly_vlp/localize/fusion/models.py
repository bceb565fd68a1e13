"""The fusion filter's models, each with its Jacobian, and the Kalman updates that use them.

State x = [p (3), v (3), b] (:data:`P`, :data:`V`, :data:`B`; :data:`DIM` = 7).

* Process (eq. 10-11): x ← F(dt)·x + inputs, P ← F P Fᵀ + Q(dt) (:func:`transition_matrix`,
  :func:`process_noise`, :func:`predict`); F is also the mean's Jacobian.
* Received power (eq. 12), LED by LED in log space, through the one forward model
  (:func:`~firefly_vlp.channel.received_power_gradient`): :func:`power_measurement`.
* Barometer: y = p_z + b (:func:`barometer_measurement`).
* Bounds (the take-off pad, the room, the LED plane): a coordinate measured,
  :func:`bound_measurement`.

Each measurement function returns the model's prediction h(x) and its Jacobian ∂h/∂x, so that
the tests can hold the one against central finite differences of the other.
"""

from __future__ import annotations

import math

import numpy as np

from firefly_vlp.channel import geometry, received_power_gradient
from firefly_vlp.localize.fusion.params import FusionParams
from firefly_vlp.localize.trilateration import TINY_W
from firefly_vlp.testbed import FloatArray, Testbed

#: State layout: position, velocity, barometer offset; the state's dimension.
P, V, B, DIM = slice(0, 3), slice(3, 6), 6, 7


def transition_matrix(dt: float, prm: FusionParams) -> np.ndarray:
    """F of eq. 10-11 over ``dt`` (the acceleration enters as an input, not through F).

    Vertical: p_z ← p_z + v_z·dt; horizontal: v ← φ·v, p ← p + τ·(1 − φ)·v, φ = e^(−dt/τ); b
    constant.  It depends on the step's length only, and F(dt₁)·F(dt₂) = F(dt₁ + dt₂).
    """
    phi = math.exp(-dt / prm.horizontal_velocity_time_s)
    f = np.eye(DIM)
    f[2, 5] = dt
    for axis in (0, 1):
        f[axis, 3 + axis] = prm.horizontal_velocity_time_s * (1 - phi)
        f[3 + axis, 3 + axis] = phi
    return f


def process_noise(dt: float, prm: FusionParams) -> np.ndarray:
    """Q over ``dt`` (eq. 11): continuous white acceleration on each axis (densities q_h, q_h,
    q_z) integrated over the step, and a random-walk barometer offset."""
    q = np.zeros((DIM, DIM))
    densities = (prm.horizontal_acc_density, prm.horizontal_acc_density, prm.vertical_acc_density)
    for axis, density in enumerate(densities):  # continuous white acceleration over dt
        q_a = density**2
        q[axis, axis] = q_a * dt**3 / 3
        q[axis, 3 + axis] = q[3 + axis, axis] = q_a * dt**2 / 2
        q[3 + axis, 3 + axis] = q_a * dt
    q[B, B] = prm.baro_drift_std_m_per_sqrt_s**2 * dt
    return q


def predict(
    x: np.ndarray, cov: np.ndarray, a: np.ndarray, dt: float, prm: FusionParams
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 10-11 over dt: the vertical axis driven by the held acceleration ``a`` (3,) (all
    three with ``use_horizontal_acceleration``), the horizontal velocity decaying."""
    f = transition_matrix(dt, prm)
    x = f @ x
    driven = [2, 0, 1] if prm.use_horizontal_acceleration else [2]
    x[driven] += 0.5 * a[driven] * dt * dt
    x[[3 + k for k in driven]] += a[driven] * dt
    return x, f @ cov @ f.T + process_noise(dt, prm)


def power_measurement(testbed: Testbed, x: np.ndarray, up_axis: FloatArray) -> tuple[np.ndarray, np.ndarray]:
    """Received power's model in log space (eq. 12): log E_i (L,) at state ``x`` for a receiver
    whose up axis is ``up_axis`` (3,), and its Jacobian (L, DIM).

    E_i = sqrt(M_i(p)² + floor²) is the FFT bin's mean reading
    (:meth:`~firefly_vlp.testbed.Noise.expected_reading_w`) of the channel power M_i, so
    ∇ log E = M·∇M / E² (channel eq. 2): near the floor a reading says little, and its
    gradient says so too.
    """
    pr, grad = received_power_gradient(testbed, x[P], up_axis=up_axis)
    expected = np.maximum(testbed.noise.expected_reading_w(pr), TINY_W)
    jacobian = np.zeros((testbed.n_leds, DIM))
    jacobian[:, P] = grad * (pr / expected**2)[:, None]
    return np.log(expected), jacobian


def barometer_measurement(x: np.ndarray) -> tuple[float, np.ndarray]:
    """The barometer's model (relative altitude): y = p_z + b, and its Jacobian (DIM,)."""
    return float(x[2] + x[B]), BAROMETER_ROW


#: ∂y/∂x of the barometer's model: constant.
BAROMETER_ROW = np.zeros(DIM)
BAROMETER_ROW[2] = BAROMETER_ROW[B] = 1.0
BAROMETER_ROW.flags.writeable = False


def bound_measurement(x: np.ndarray, axis: int) -> tuple[float, np.ndarray]:
    """A bound's model (the pad, a wall, the floor or ceiling): the position coordinate
    ``axis`` (0-2; or a speed, 3-5, held at zero on the pad), and its Jacobian (DIM,)."""
    h = np.zeros(DIM)
    h[axis] = 1.0
    return float(x[axis]), h


def scalar_update(
    x: np.ndarray, cov: np.ndarray, h: np.ndarray, innovation: float, s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Kalman update with one scalar measurement of row ``h`` (DIM,): its innovation and its
    innovation variance s = h P hᵀ + r."""
    gain = cov @ h / s
    return x + gain * innovation, cov - np.outer(gain, h @ cov)


def power_update(
    testbed: Testbed,
    x: np.ndarray,
    cov: np.ndarray,
    power: np.ndarray,
    usable: np.ndarray,
    up_axis: FloatArray,
    prm: FusionParams,
) -> tuple[np.ndarray, np.ndarray, int, int, int]:
    """Gated iterated EKF update with the log powers of one epoch (eq. 12).

    The noise is taken at the measured reading P_i: n_i ~ N(0, σ_P² + (F_i / P_i)²)
    (:meth:`~firefly_vlp.testbed.Noise.reading_log_std`), so that a filter gone astray cannot
    discount the LEDs it mispredicts as "near the floor".  LEDs seen beyond
    ``max_emission_angle_deg`` or outside the innovation gate (at the first linearisation) are
    left out.  Returns the state, its covariance, the LEDs used, the LEDs the innovation gate
    rejected (not counting those beyond the trusted angle), and the model evaluations.
    """
    if not usable.any():
        return x, cov, 0, 0, 0
    log_p = np.log(np.where(usable, power, 1.0))
    # At the readings, so fixed over the iterations; every lit LED's leakage, a clipped one's too.
    r_var = testbed.noise.reading_log_std(power, prm.power_log_std) ** 2
    x_prior = x
    x_i = x.copy()
    keep = usable.copy()
    spent = 0
    for it in range(prm.iterations):
        log_expected, h = power_measurement(testbed, x_i, up_axis)
        spent += 1
        # IEKF: linearise at x_i, innovation relative to the prior.
        innovation = log_p - log_expected - h @ (x_prior - x_i)
        if it == 0:
            s_diag = np.einsum("lk,kj,lj->l", h, cov, h) + r_var
            # Beyond the calibrated pattern's range the model is not trusted (see FusionParams).
            _, _, cos_psi, _ = geometry(testbed, x_i[P], up_axis=up_axis)
            trusted = usable & (cos_psi >= math.cos(math.radians(prm.max_emission_angle_deg)))
            keep = trusted & (innovation**2 <= prm.gate_sigma**2 * s_diag)
            gated = int((trusted & ~keep).sum())
            if not keep.any():
                return x, cov, 0, gated, spent
        hk = h[keep]
        s = hk @ cov @ hk.T + np.diag(r_var[keep])
        gain = np.linalg.solve(s, hk @ cov).T
        x_i = x_prior + gain @ innovation[keep]
    new_cov = cov - gain @ hk @ cov
    return x_i, 0.5 * (new_cov + new_cov.T), int(keep.sum()), gated, spent


__all__ = [
    "BAROMETER_ROW",
    "DIM",
    "B",
    "P",
    "V",
    "barometer_measurement",
    "bound_measurement",
    "power_measurement",
    "power_update",
    "predict",
    "process_noise",
    "scalar_update",
    "transition_matrix",
]
