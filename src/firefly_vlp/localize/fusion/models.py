"""The fusion filter's models, each with its Jacobian, and the Kalman updates that use them.

State x = [p (3), v (3), b, c, Δm] (:data:`P`, :data:`V`, :data:`B`, :data:`C`, :data:`M`;
:data:`DIM` = 9): position, velocity, the barometer's zero offset, and the LEDs' common gain
error (log) and Lambertian order error (the two a calibration fits, here learnt in flight).
With the barometer's error states on (:attr:`FusionParams.baro_states`) two more follow,
[..., ḃ, w] (:data:`D`, :data:`W`; :data:`DIM_BARO` = 11): the offset's drift rate and the
barometer's wander (its error is then b + w + white noise: an offset that drifts, a
Gauss-Markov wander of about a second, and per-sample noise).  The state's size is
:func:`state_dim`'s; off, the filter is the nine-state one, bit for bit and as fast.

* Process (eq. 10-11): x ← F(dt)·x + inputs, P ← F P Fᵀ + Q(dt) (:func:`transition_matrix`,
  :func:`process_noise`, :func:`predict`); F is also the mean's Jacobian.
* Received power (eq. 12), LED by LED in log space, through the one forward model (the
  channel's eq. 1 and 2, compiled from :mod:`~firefly_vlp.channel`'s source):
  :func:`power_measurement`.
* Received power from LEDs of gain e^c and order m_i + Δm (:func:`power_measurement`).
* Barometer: y = p_z + b (+ w) (:func:`barometer_measurement`).
* Bounds (the take-off pad, the room, the LED plane): a coordinate measured,
  :func:`bound_measurement`.

Each measurement function returns the model's prediction h(x) and its Jacobian ∂h/∂x, so that
the tests can hold the one against central finite differences of the other.  The arithmetic
is compiled once, in :mod:`.kernels` (numba, imported on first use); these functions take the
package's types (:class:`FusionParams`, :class:`~firefly_vlp.testbed.Testbed`) and call it.
"""

from __future__ import annotations

import math

import numpy as np

from firefly_vlp.localize.fusion.params import FusionParams
from firefly_vlp.localize.trilateration import TINY_W
from firefly_vlp.testbed import FloatArray, Testbed

#: State layout: position, velocity, barometer offset, the LEDs' common gain (log) and order
#: errors; the state's dimension; the barometer's drift rate and wander (the state's last two
#: where it has them) and that state's dimension.
P, V, B, C, M, DIM = slice(0, 3), slice(3, 6), 6, 7, 8, 9
D, W, DIM_BARO = 9, 10, 11


def state_dim(prm: FusionParams) -> int:
    """The state's size for ``prm``: :data:`DIM_BARO` with the barometer's error states
    (:attr:`FusionParams.baro_states`), else :data:`DIM`."""
    return DIM_BARO if prm.baro_states else DIM


def _kernels():
    """The compiled kernels (numba), imported on first use."""
    from firefly_vlp.localize.fusion import kernels

    return kernels


def model_arrays(testbed: Testbed) -> tuple:
    """The testbed as the kernels take it (:func:`~firefly_vlp.localize.compiled.model.model_arrays`)."""
    from firefly_vlp.localize.compiled.model import model_arrays as arrays

    return arrays(testbed, TINY_W)


def transition_matrix(dt: float, prm: FusionParams) -> np.ndarray:
    """F of eq. 10-11 over ``dt`` (the acceleration enters as an input, not through F).

    Vertical: p_z ← p_z + v_z·dt; horizontal: v ← φ·v, p ← p + τ·(1 − φ)·v, φ = e^(−dt/τ); b
    constant (b ← b + ḃ·dt with the barometer's error states, and w ← e^(−dt/τ_w)·w);
    c ← e^(−dt/τ_c)·c (and Δm).  It depends on the step's length only, and F(dt₁)·F(dt₂) =
    F(dt₁ + dt₂).  Its size is :func:`state_dim`'s.
    """
    return _kernels().transition(
        float(dt),
        prm.horizontal_velocity_time_s,
        prm.power_common_time_s,
        prm.baro_wander_time_s,
        state_dim(prm),
    )


def process_noise(dt: float, prm: FusionParams) -> np.ndarray:
    """Q over ``dt`` (eq. 11): continuous white acceleration on each axis (densities q_h, q_h,
    q_z) integrated over the step, a random-walk barometer offset, the LEDs' common gain
    and order errors as Gauss-Markov processes (σ_c, σ_m, τ_c), and with the barometer's error
    states its drift rate's random walk (σ_ḃ) and its wander (σ_w, τ_w)."""
    return _kernels().process_noise(float(dt), *process_arguments(prm)[1:10], state_dim(prm))


def process_arguments(
    prm: FusionParams,
) -> tuple[float, float, float, float, float, float, float, float, float, float, bool]:
    """The process model's parameters in the order the kernels take them (after dt): τ, q_h,
    q_z, σ_b, σ_c, σ_m, τ_c, σ_ḃ, σ_w, τ_w and whether the horizontal acceleration drives
    the state."""
    return (
        prm.horizontal_velocity_time_s,
        prm.horizontal_acc_density,
        prm.vertical_acc_density,
        prm.baro_drift_std_m_per_sqrt_s,
        prm.power_gain_std,
        prm.power_order_std,
        prm.power_common_time_s,
        prm.baro_rate_walk_mps_per_sqrt_s,
        prm.baro_wander_std_m,
        prm.baro_wander_time_s,
        prm.use_horizontal_acceleration,
    )


def predict(
    x: np.ndarray, cov: np.ndarray, a: np.ndarray, dt: float, prm: FusionParams
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 10-11 over dt: the vertical axis driven by the held acceleration ``a`` (3,) (all
    three with ``use_horizontal_acceleration``), the horizontal velocity decaying."""
    x, cov = np.array(x, dtype=float), np.array(cov, dtype=float)
    _kernels().predict(x, cov, np.ascontiguousarray(a, dtype=float), float(dt), *process_arguments(prm))
    return x, cov


def power_measurement(testbed: Testbed, x: np.ndarray, up_axis: FloatArray) -> tuple[np.ndarray, np.ndarray]:
    """Received power's model in log space (eq. 12): log E_i (L,) at state ``x`` for a receiver
    whose up axis is ``up_axis`` (3,), and its Jacobian (L, len(x)).

    E_i = sqrt(M_i(p)² + floor²) is the FFT bin's mean reading
    (:meth:`~firefly_vlp.testbed.Noise.expected_reading_w`) of the channel power M_i (eq. 1,
    the channel's own compiled equations), so ∇ log E = M·∇M / E² (channel eq. 2): near the
    floor a reading says little, and its gradient says so too.
    """
    n = testbed.n_leds
    log_expected, jacobian, cos_psi = np.empty(n), np.empty((n, len(x))), np.empty(n)
    _kernels().power_model(
        model_arrays(testbed),
        testbed.noise.floor_w,
        TINY_W,
        np.ascontiguousarray(x, dtype=float),
        np.ascontiguousarray(up_axis, dtype=float),
        log_expected,
        jacobian,
        cos_psi,
    )
    return log_expected, jacobian


def barometer_measurement(x: np.ndarray) -> tuple[float, np.ndarray]:
    """The barometer's model (relative altitude): y = p_z + b (+ w where the state has the
    wander), and its Jacobian (len(x),)."""
    if len(x) > W:
        return float(x[2] + x[B] + x[W]), BAROMETER_ROW_BARO
    return float(x[2] + x[B]), BAROMETER_ROW


def barometer_error(x: np.ndarray) -> float:
    """The barometer's error the state holds: its offset b (+ its wander w where the state has
    it), the reading less the height."""
    return float(x[B] + x[W]) if len(x) > W else float(x[B])


#: ∂y/∂x of the barometer's model: constant (the nine-state filter's, and that with the
#: barometer's error states).
BAROMETER_ROW = np.zeros(DIM)
BAROMETER_ROW[2] = BAROMETER_ROW[B] = 1.0
BAROMETER_ROW_BARO = np.zeros(DIM_BARO)
BAROMETER_ROW_BARO[2] = BAROMETER_ROW_BARO[B] = BAROMETER_ROW_BARO[W] = 1.0


def bound_measurement(x: np.ndarray, axis: int) -> tuple[float, np.ndarray]:
    """A bound's model (the pad, a wall, the floor or ceiling): the position coordinate
    ``axis`` (0-2; or a speed, 3-5, held at zero on the pad), and its Jacobian (len(x),)."""
    h = np.zeros(len(x))
    h[axis] = 1.0
    return float(x[axis]), h


def scalar_update(
    x: np.ndarray, cov: np.ndarray, h: np.ndarray, innovation: float, s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Kalman update with one scalar measurement of row ``h`` (len(x),): its innovation and its
    innovation variance s = h P hᵀ + r."""
    x, cov = np.array(x, dtype=float), np.array(cov, dtype=float)
    _kernels().scalar_update(x, cov, np.ascontiguousarray(h, dtype=float), float(innovation), float(s))
    return x, cov


def horizontal_update(
    x: np.ndarray, cov: np.ndarray, fix: np.ndarray, std_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """The state updated with a 2D fix (2,) of spread ``std_m`` as a measurement of x and y
    that moves the horizontal position and speed only (a Schmidt update: the gain's other rows
    zeroed, the covariance in Joseph form, so it stays that of the estimate): the fix is taken
    at the filter's own height, so it must not move the height or the barometer's offset."""
    x, cov = x.copy(), cov.copy()
    horizontal = [0, 1, 3, 4]
    for axis in range(2):
        gain = np.zeros(len(x))
        gain[horizontal] = cov[horizontal, axis] / (cov[axis, axis] + std_m**2)
        x += gain * (float(fix[axis]) - x[axis])
        a = np.eye(len(x))
        a[:, axis] -= gain
        cov = a @ cov @ a.T + std_m**2 * np.outer(gain, gain)
    return x, 0.5 * (cov + cov.T)


def power_update(
    testbed: Testbed,
    x: np.ndarray,
    cov: np.ndarray,
    power: np.ndarray,
    usable: np.ndarray,
    attitude_rad: np.ndarray,
    prm: FusionParams,
    model: tuple | None = None,
    *,
    in_place: bool = False,
    hold_vertical: bool = False,
) -> tuple[np.ndarray, np.ndarray, int, int, int]:
    """Gated iterated EKF update with the log powers of one epoch (eq. 12), linearised at each
    iterate (IEKF) because log M is strongly curved at the Lambertian orders of real LEDs.

    The noise is taken at the measured reading P_i: n_i ~ N(0, σ_P² + (F_i / P_i)²)
    (:meth:`~firefly_vlp.testbed.Noise.reading_log_std`), so that a filter gone astray cannot
    discount the LEDs it mispredicts as "near the floor".  LEDs seen beyond
    ``max_emission_angle_deg`` or outside the innovation gate (at the first linearisation) are
    left out.  Returns the state, its covariance, the LEDs used, the LEDs the innovation gate
    rejected (not counting those beyond the trusted angle), and the model evaluations.
    ``model``: :func:`model_arrays` of the testbed, when the caller keeps it; ``in_place``:
    update ``x`` and ``cov`` themselves (C-contiguous float arrays) rather than copies;
    ``hold_vertical``: a Schmidt update that moves neither the height, its speed nor the
    barometer's offset, nor its drift rate and wander (while the barometer is suspect:
    ``FusionParams.hold_height_on_suspect``).
    """
    log_p = np.log(np.where(usable, power, 1.0))
    # At the readings, so fixed over the iterations; every lit LED's leakage, a clipped one's too.
    r_var = testbed.noise.reading_log_std(power, prm.power_log_std) ** 2
    if not in_place:
        x, cov = np.array(x, dtype=float), np.array(cov, dtype=float)
    used, gated, spent = _kernels().power_update(
        model_arrays(testbed) if model is None else model,
        testbed.noise.floor_w,
        TINY_W,
        x,
        cov,
        log_p,
        np.ascontiguousarray(usable, dtype=bool),
        r_var,
        np.ascontiguousarray(attitude_rad, dtype=float),
        prm.iterations,
        prm.gate_sigma,
        math.cos(math.radians(prm.max_emission_angle_deg)),
        hold_vertical,
    )
    return x, cov, used, gated, spent


__all__ = [
    "BAROMETER_ROW",
    "BAROMETER_ROW_BARO",
    "DIM",
    "DIM_BARO",
    "B",
    "C",
    "D",
    "M",
    "P",
    "V",
    "W",
    "barometer_error",
    "barometer_measurement",
    "bound_measurement",
    "horizontal_update",
    "model_arrays",
    "power_measurement",
    "power_update",
    "predict",
    "process_arguments",
    "process_noise",
    "scalar_update",
    "state_dim",
    "transition_matrix",
]
