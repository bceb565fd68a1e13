"""Fusion's compiled kernels (numba, cached on disk): the one definition of its models'
arithmetic, which :mod:`.models` documents and the filter calls.

* :func:`transition` (:func:`transitions` over many steps), :func:`process_noise`,
  :func:`predict`: the process model (eq. 10-11);
* :func:`power_model`: the received power's model in log space and its Jacobian (eq. 12),
  through the channel's own compiled equations (:mod:`~firefly_vlp.localize.compiled.model`:
  eq. 1 and eq. 2 compiled from :mod:`~firefly_vlp.channel`'s source) and the noise's
  expected reading (:func:`~firefly_vlp.testbed.expected_reading_w`, compiled from its source);
* :func:`power_update`: the gated iterated EKF update with one epoch's powers;
* :func:`scalar_update`: the Kalman update with one scalar measurement;
* :func:`epoch_readings`: what a power epoch's update takes from its readings alone.

The IMU's event functions are :mod:`.events`'.  Imported on first use (by
:class:`~firefly_vlp.localize.fusion.FusionFilter` and the model functions), not with the
package, so that start-up does not import numba.
"""

from __future__ import annotations

import math

import numpy as np

from firefly_vlp import testbed as _testbed
from firefly_vlp.localize.compiled.linalg import solve
from firefly_vlp.localize.compiled.model import (
    direct_power_w,
    expected_reading_w,
    jit,
    jitable,
    lambertian_gradient,
    led_power,
    local_order,
    up_axis_components,
    visible,
)
from firefly_vlp.localize.compiled.screen import counts
from firefly_vlp.localize.fusion import bounds

present = jit(_testbed._present)  # a reading exists: finite and positive (Noise.usable's rule)
bound_update = jitable(bounds.bound_update)  # a coordinate outside the room, truncated at its bound

#: The state's dimension: position (3), velocity (3), barometer offset, the LEDs' common gain
#: (log) and order errors; with the barometer's error states (``FusionParams.baro_states``)
#: its drift rate and wander too (:data:`DIM_BARO`).  The kernels take the size from the
#: arrays they are given (``x.shape[0]``), so a filter without those states keeps the nine.
DIM = 9
DIM_BARO = 11
_B, _C, _M, _D, _W = 6, 7, 8, 9, 10
#: The lowest Lambertian order the order error may bring an LED to.
_LOWEST_ORDER = 0.5


@jit
def transition(dt: float, tau_s: float, tau_c: float, tau_w: float, n: int) -> np.ndarray:
    """F (n, n) over ``dt`` for the horizontal velocity's time constant ``tau_s``, the LEDs'
    common errors' ``tau_c`` (inf: constants) and, for a state of :data:`DIM_BARO`, the
    barometer wander's ``tau_w`` (see models)."""
    phi = math.exp(-dt / tau_s)
    f = np.eye(n)
    f[2, 5] = dt
    f[_C, _C] = f[_M, _M] = math.exp(-dt / tau_c)
    if n > _W:
        f[_B, _D] = dt  # the offset integrates its drift rate
        f[_W, _W] = math.exp(-dt / tau_w)
    for axis in range(2):
        f[axis, 3 + axis] = tau_s * (1 - phi)
        f[3 + axis, 3 + axis] = phi
    return f


@jit
def transitions(dt: np.ndarray, tau_s: float, tau_c: float, tau_w: float, n: int) -> np.ndarray:
    """:func:`transition` over each of the steps ``dt`` (k,): (k, n, n)."""
    f = np.empty((dt.shape[0], n, n))
    for k in range(dt.shape[0]):
        f_k = transition(dt[k], tau_s, tau_c, tau_w, n)
        for i in range(n):  # element by element: a slice copy compiles numba's shape error
            for j in range(n):
                f[k, i, j] = f_k[i, j]
    return f


@jit
def process_noise(
    dt: float,
    q_h: float,
    q_z: float,
    sigma_b: float,
    sigma_c: float,
    sigma_m: float,
    tau_c: float,
    sigma_d: float,
    sigma_w: float,
    tau_w: float,
    n: int,
) -> np.ndarray:
    """Q (n, n) over ``dt`` (see models): white acceleration of density q_h, q_h, q_z; σ_b²·dt;
    the LEDs' common gain and order errors' Gauss-Markov σ²·(1 − e^(−2dt/τ_c)), σ = σ_c, σ_m;
    for a state of :data:`DIM_BARO`, the barometer drift rate's random walk σ_d (integrated
    into the offset as an acceleration is into a position) and its wander's σ_w²·(1 − e^(−2dt/τ_w))."""
    q = np.zeros((n, n))
    for axis in range(3):
        density = q_z if axis == 2 else q_h
        q_a = density**2
        q[axis, axis] = q_a * dt**3 / 3
        q[axis, 3 + axis] = q[3 + axis, axis] = q_a * dt**2 / 2
        q[3 + axis, 3 + axis] = q_a * dt
    q[_B, _B] = sigma_b**2 * dt
    q[_C, _C] = sigma_c**2 * -math.expm1(-2 * dt / tau_c)
    q[_M, _M] = sigma_m**2 * -math.expm1(-2 * dt / tau_c)
    if n > _W:
        q[_B, _B] += sigma_d**2 * dt**3 / 3
        q[_B, _D] = q[_D, _B] = sigma_d**2 * dt**2 / 2
        q[_D, _D] = sigma_d**2 * dt
        q[_W, _W] = sigma_w**2 * -math.expm1(-2 * dt / tau_w)
    return q


@jit
def predict(
    x: np.ndarray,
    cov: np.ndarray,
    a: np.ndarray,
    dt: float,
    tau_s: float,
    q_h: float,
    q_z: float,
    sigma_b: float,
    sigma_c: float,
    sigma_m: float,
    tau_c: float,
    sigma_d: float,
    sigma_w: float,
    tau_w: float,
    horizontal: bool,
) -> None:
    """In place: x ← F x + the held acceleration's kinematics on the driven axes, P ← F P Fᵀ + Q
    (the state's size that of ``x``)."""
    n = x.shape[0]
    f = transition(dt, tau_s, tau_c, tau_w, n)
    x_old = x.copy()
    for i in range(n):
        total = 0.0
        for k in range(n):
            total += f[i, k] * x_old[k]
        x[i] = total
    for axis in (2, 0, 1):
        if axis == 2 or horizontal:
            x[axis] += 0.5 * a[axis] * dt * dt
            x[3 + axis] += a[axis] * dt
    # F P Fᵀ + Q, in loops: small matrices, where a BLAS call costs more than its arithmetic.
    fp = np.zeros((n, n))
    for i in range(n):
        for k in range(n):
            if f[i, k] != 0.0:
                for j in range(n):
                    fp[i, j] += f[i, k] * cov[k, j]
    q = process_noise(dt, q_h, q_z, sigma_b, sigma_c, sigma_m, tau_c, sigma_d, sigma_w, tau_w, n)
    for i in range(n):
        for j in range(n):
            total = 0.0
            for k in range(n):
                total += fp[i, k] * f[j, k]
            cov[i, j] = total + q[i, j]


@jit
def power_model(
    model: tuple,
    floor_w: float,
    tiny_w: float,
    x: np.ndarray,
    up: np.ndarray,
    log_expected: np.ndarray,
    jacobian: np.ndarray,
    cos_psi: np.ndarray,
) -> None:
    """Into ``log_expected`` (L,), ``jacobian`` (L, state size) and ``cos_psi`` (L,): log E_i at state
    ``x`` for the receiver's up axis ``up``, its Jacobian (∇ log E = M·∇M / E², ∇M that of the
    line-of-sight part: the diffuse term does not move), and each LED's emission cosine.
    E = max(sqrt(M² + floor²), ``tiny_w``).

    M is eq. 1b of LEDs whose gain is e^c and order m + Δm (c, Δm: the state's last two, common
    to all LEDs, what a calibration fits): the line-of-sight part e^c·M_d(p; m)·cos^Δm ψ·
    (m + Δm + 1)/(m + 1) (the order kept above ``_LOWEST_ORDER``) plus the diffuse term as it
    is; ∇M is eq. 2 at the order m + Δm."""
    normals, orders, sign, shapes = model[1], model[2], model[7], model[9]
    for i in range(log_expected.shape[0]):
        pr, vx, vy, vz, d, c_psi, c_theta, direct = led_power(model, i, x[0], x[1], x[2], up)
        cos_psi[i] = c_psi
        for k in range(jacobian.shape[1]):
            jacobian[i, k] = 0.0
        seen = visible(c_psi, c_theta, model[4])
        order = max(orders[i] + x[_M], _LOWEST_ORDER)
        if seen and (x[_C] != 0.0 or x[_M] != 0.0):
            diffuse = pr - direct
            direct *= math.exp(x[_C]) * c_psi ** (order - orders[i]) * (order + 1) / (orders[i] + 1)
            pr = direct + diffuse
        expected = max(expected_reading_w(pr, floor_w), tiny_w)
        log_expected[i] = math.log(expected)
        if seen:
            va, vb, d2 = c_psi * d, c_theta * d, d * d
            mu = local_order(order, shapes[i], c_psi)  # eq. 2's order: the pattern's local one
            scale = pr / expected**2
            v = (vx, vy, vz)
            for k in range(3):
                grad = lambertian_gradient(direct, mu, normals[i, k], va, sign * up[k], vb, v[k], d2)
                jacobian[i, k] = grad * scale
            jacobian[i, _C] = direct * scale
            if orders[i] + x[_M] > _LOWEST_ORDER:
                jacobian[i, _M] = direct * scale * (math.log(c_psi) + 1 / (order + 1))


@jit
def scalar_update(x: np.ndarray, cov: np.ndarray, h: np.ndarray, innovation: float, s: float) -> None:
    """In place: the Kalman update with one scalar measurement of row ``h``, its innovation and
    its innovation variance s = h P hᵀ + r."""
    gain = cov @ h / s
    hp = h @ cov
    dim = x.shape[0]
    for i in range(dim):
        x[i] += gain[i] * innovation
        for j in range(dim):
            cov[i, j] -= gain[i] * hp[j]


@jit
def keep_in_room(x: np.ndarray, cov: np.ndarray, low: np.ndarray, high: np.ndarray) -> None:
    """In place: a coordinate outside its bounds ``low``, ``high`` (3,) (the room; the LED plane
    above) becomes its normal truncated at the bound (:mod:`.bounds`), an update that moves the
    correlated states along (a barometer that reads the drone above the ceiling has its offset
    moved), and its speed further into that bound is zeroed; then clipped."""
    dim = x.shape[0]
    for axis in range(3):
        value = x[axis]
        if not low[axis] <= value <= high[axis] and cov[axis, axis] > 0.0:
            h = np.zeros(dim)
            h[axis] = 1.0
            innovation, s = bound_update(value, cov[axis, axis], low[axis], high[axis])
            scalar_update(x, cov, h, innovation, s)
            speed = x[3 + axis]  # found beyond the bound: not moving further into it
            x[3 + axis] = min(speed, 0.0) if value > high[axis] else max(speed, 0.0)
    for axis in range(3):
        value = x[axis]
        if value <= low[axis]:
            x[axis], x[3 + axis] = min(low[axis], high[axis]), max(x[3 + axis], 0.0)
        elif value >= high[axis]:
            x[axis], x[3 + axis] = high[axis], min(x[3 + axis], 0.0)


@jit
def power_update(
    model: tuple,
    floor_w: float,
    tiny_w: float,
    x: np.ndarray,
    cov: np.ndarray,
    log_p: np.ndarray,
    usable: np.ndarray,
    r_var: np.ndarray,
    attitude: np.ndarray,
    iterations: int,
    gate_sigma: float,
    cos_trusted: float,
    hold_vertical: bool,
) -> tuple[int, int, int]:
    """In place, the gated iterated EKF update (see models.power_update) of ``x`` and ``cov``
    at the receiver's ``attitude``: (LEDs used, LEDs gated out among the trusted, model
    evaluations).  ``hold_vertical``: a Schmidt update that moves neither the height, its speed
    nor the barometer's offset (nor its drift rate and wander, where the state has them; their
    gain rows zeroed, the covariance in Joseph form)."""
    n, dim = log_p.shape[0], x.shape[0]
    if not usable.any():
        return 0, 0, 0
    # Products by numba's @ (the BLAS numpy's @ calls: the same bits); the element-wise sums,
    # gathers and copies in loops, which compile in a fraction of the time array expressions,
    # fancy indexing and slice copies take (numba's generic machinery for a few additions).
    up = np.empty(3)
    up[0], up[1], up[2] = up_axis_components(attitude[0], attitude[1], attitude[2])
    log_e = np.empty(n)
    h = np.zeros((n, dim))
    cos_psi = np.empty(n)
    x_i = x.copy()
    keep = usable.copy()
    gated = 0
    spent = 0
    new_x = x.copy()
    step = np.empty(dim)
    innovation = np.empty(n)
    rows = np.empty(n, dtype=np.int64)
    k = 0
    hk = np.zeros((0, dim))
    gain = np.zeros((dim, 0))
    for it in range(iterations):
        power_model(model, floor_w, tiny_w, x_i, up, log_e, h, cos_psi)
        spent += 1
        # IEKF: linearise at x_i, innovation relative to the prior.
        for j in range(dim):
            step[j] = x[j] - x_i[j]
        moved = h @ step
        for i in range(n):
            innovation[i] = log_p[i] - log_e[i] - moved[i]
        if it == 0:
            for i in range(n):
                hc = h[i] @ cov
                s_ii = 0.0
                for j in range(dim):
                    s_ii += hc[j] * h[i, j]
                s_ii += r_var[i]
                trusted = usable[i] and cos_psi[i] >= cos_trusted
                keep[i] = trusted and innovation[i] ** 2 <= gate_sigma**2 * s_ii
                gated += 1 if trusted and not keep[i] else 0
            if not keep.any():
                return 0, gated, spent
        k = 0
        for i in range(n):
            if keep[i]:
                rows[k] = i
                k += 1
        hk = np.empty((k, dim))
        kept = np.empty(k)
        for a in range(k):
            kept[a] = innovation[rows[a]]
            for j in range(dim):
                hk[a, j] = h[rows[a], j]
        hp = hk @ cov
        s = hp @ hk.T
        for a in range(k):
            for b in range(k):
                s[a, b] += r_var[rows[a]] if a == b else 0.0  # + diag(R), as numpy adds it
        gain = solve(s, hp).T  # np.linalg.solve's bits, compiled in a fraction of its time
        if hold_vertical:
            for a in range(k):
                gain[2, a] = gain[5, a] = gain[_B, a] = 0.0
                if dim > _W:  # the barometer's drift rate and wander too
                    gain[_D, a] = gain[_W, a] = 0.0
        moved = gain @ kept
        for j in range(dim):
            new_x[j] = x[j] + moved[j]
            x_i[j] = new_x[j]
    if hold_vertical:
        r_kept = np.zeros((k, k))
        for a in range(k):
            r_kept[a, a] = r_var[rows[a]]
        a_matrix = gain @ hk
        for i in range(dim):
            for j in range(dim):
                a_matrix[i, j] = (1.0 if i == j else 0.0) - a_matrix[i, j]  # I − K H
        new_cov = a_matrix @ cov @ a_matrix.T
        noise = gain @ r_kept @ gain.T
        for i in range(dim):
            for j in range(dim):
                new_cov[i, j] += noise[i, j]
    else:
        new_cov = gain @ hk @ cov
        for i in range(dim):
            for j in range(dim):
                new_cov[i, j] = cov[i, j] - new_cov[i, j]
    for i in range(dim):
        x[i] = new_x[i]
        for j in range(dim):
            cov[i, j] = 0.5 * (new_cov[i, j] + new_cov[j, i])
    return int(keep.sum()), gated, spent


@jit
def epoch_readings(
    power: np.ndarray,
    ceilings_w: np.ndarray,
    diffuse_w: np.ndarray,
    floor_w: float,
    strong_w: float,
    usable: np.ndarray,
    line_of_sight: np.ndarray,
    tallies: np.ndarray,
) -> None:
    """Into ``usable`` and ``line_of_sight`` (n, L) and ``tallies`` (n, 3), for the readings
    ``power`` (n, L): each reading usable (``Noise.usable``: it exists and, where the receiver
    clips, lies below its ceiling ``ceilings_w`` (L,; empty: none)), its line-of-sight part
    (channel eq. 1b inverted, with the diffuse terms ``diffuse_w``), and per epoch how many
    are usable, strong (line of sight at least ``strong_w``) and count towards a fix
    (``base.counts`` with the noise floor ``floor_w``)."""
    clips = ceilings_w.shape[0] > 0
    for k in range(power.shape[0]):
        n_usable = n_strong = n_counted = 0
        for i in range(power.shape[1]):
            reading = power[k, i]
            ok = present(reading) and not (clips and not reading < ceilings_w[i])
            direct = direct_power_w(reading, diffuse_w[i])
            usable[k, i], line_of_sight[k, i] = ok, direct
            if ok:
                n_usable += 1
                if direct >= strong_w:
                    n_strong += 1
            if counts(ok, direct, floor_w):
                n_counted += 1
        tallies[k, 0], tallies[k, 1], tallies[k, 2] = n_usable, n_strong, n_counted
