"""The localizers' compiled kernels (numba, cached on disk): the iterative and swept inner loops.

Each kernel here is the one definition of its algorithm; the modules that document the maths
call it (:func:`~firefly_vlp.localize.trilateration.ml_2d` the Levenberg–Marquardt solve,
:func:`~firefly_vlp.localize.indirect_h.indirect_h_fix` the height sweep) on any number of rows
(epochs), one row when streaming, so batch and streaming run the same compiled code.  The
forward model inside is the channel's own eq. 1 and eq. 2
(:func:`~firefly_vlp.channel.lambertian_w`, :func:`~firefly_vlp.channel.lambertian_gradient`),
compiled from the same source.

numba is imported when a localizer first runs, not when the package is imported (start-up); the
compiled code is cached beside this file (``cache=True``), so only the first run on an install
compiles (a few seconds), later runs load it.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from firefly_vlp import channel

#: IEEE arithmetic (a division by zero gives inf or NaN, as numpy's), compiled once per install.
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")

_lambertian_w = _jit(channel.lambertian_w)
_lambertian_gradient = _jit(channel.lambertian_gradient)

_MAX_FLOAT = np.finfo(np.float64).max


@_jit
def _cost_and_jac(
    x: float,
    y: float,
    z: float,
    up: np.ndarray,
    leds: np.ndarray,
    normals: np.ndarray,
    orders: np.ndarray,
    constants: np.ndarray,
    fov_cos: float,
    tiny_w: float,
    log_p: np.ndarray,
    inv_sigma: np.ndarray,
    r: np.ndarray,
    jac: np.ndarray,
) -> float:
    """Weighted residuals r (L,), their Jacobian (L, 2) (written in place) and the cost at (x, y, z).

    r_i = (log P_i − log M_i)/σ_i with M the channel (eq. 1) and ∇ log M = ∇M / M (eq. 2); an LED
    outside the field of view, or behind, has M = 0, taken as ``tiny_w``, and no gradient.
    """
    cost = 0.0
    for i in range(leds.shape[0]):
        vx, vy, vz = x - leds[i, 0], y - leds[i, 1], z - leds[i, 2]
        d = math.sqrt(vx * vx + vy * vy + vz * vz)
        cos_psi = (vx * normals[i, 0] + vy * normals[i, 1] + vz * normals[i, 2]) / d
        cos_theta = (vx * up[0] + vy * up[1] + vz * up[2]) / d
        visible = cos_psi > 0 and cos_theta >= fov_cos and cos_theta > 0
        pr = _lambertian_w(constants[i], orders[i], cos_psi, cos_theta, d) if visible else 0.0
        if pr > tiny_w:
            m, va, vb, d2 = orders[i], cos_psi * d, cos_theta * d, d * d
            gx = _lambertian_gradient(pr, m, normals[i, 0], va, up[0], vb, vx, d2) / pr
            gy = _lambertian_gradient(pr, m, normals[i, 1], va, up[1], vb, vy, d2) / pr
            log_m = math.log(pr)
        else:
            gx, gy, log_m = 0.0, 0.0, math.log(tiny_w)
        r[i] = (log_p[i] - log_m) * inv_sigma[i]
        jac[i, 0] = -gx * inv_sigma[i]
        jac[i, 1] = -gy * inv_sigma[i]
        cost += r[i] * r[i]
    return cost


@_jit
def _clip(value: float, lo: float, hi: float) -> float:
    return min(max(value, lo), hi)


@_jit
def _finite_step(value: float) -> float:
    """np.nan_to_num of one step component: NaN -> 0, ±inf -> ± the largest float."""
    if math.isnan(value):
        return 0.0
    if math.isinf(value):
        return _MAX_FLOAT if value > 0 else -_MAX_FLOAT
    return value


@_jit
def ml_rows(
    leds: np.ndarray,
    normals: np.ndarray,
    orders: np.ndarray,
    constants: np.ndarray,
    fov_cos: float,
    tiny_w: float,
    room_xy: np.ndarray,
    log_p: np.ndarray,
    inv_sigma: np.ndarray,
    ok: np.ndarray,
    z: np.ndarray,
    up: np.ndarray,
    start_xy: np.ndarray,
    max_iterations: int,
    tolerance_m: float,
    cost_tolerance: float,
    xy_out: np.ndarray,
    evals_out: np.ndarray,
    cost_out: np.ndarray,
) -> None:
    """The Levenberg–Marquardt solve of :func:`~firefly_vlp.localize.trilateration.ml_2d`, row by
    row: (n, L) log powers and weights, (n,) heights, (n, 3) up axes, (n, 2) starts; the rows not
    ``ok`` are left to the caller.  Writes positions (n, 2), evaluations (n,) and costs (n,)."""
    n_leds = leds.shape[0]
    r = np.empty(n_leds)
    jac = np.empty((n_leds, 2))
    t_r = np.empty(n_leds)
    t_jac = np.empty((n_leds, 2))
    hi_x, hi_y = room_xy[0], room_xy[1]
    for row in range(log_p.shape[0]):
        if not ok[row]:
            continue
        x = _clip(start_xy[row, 0], 0.0, hi_x)
        y = _clip(start_xy[row, 1], 0.0, hi_y)
        z_row, up_row, log_p_row, inv_sigma_row = z[row], up[row], log_p[row], inv_sigma[row]
        cost = _cost_and_jac(
            x,
            y,
            z_row,
            up_row,
            leds,
            normals,
            orders,
            constants,
            fov_cos,
            tiny_w,
            log_p_row,
            inv_sigma_row,
            r,
            jac,
        )
        evals = 1
        lam = 1e-3
        for _ in range(max_iterations):
            # The damped step −(JᵀJ + λ·diag JᵀJ)⁻¹·Jᵀr by Cramer's rule.
            xx = yy = xy = gx = gy = 0.0
            for i in range(n_leds):
                jx, jy = jac[i, 0], jac[i, 1]
                xx += jx * jx
                yy += jy * jy
                xy += jx * jy
                gx += jx * r[i]
                gy += jy * r[i]
            a = xx + lam * max(xx, 1e-12)
            d = yy + lam * max(yy, 1e-12)
            det = a * d - xy * xy
            step_x = _finite_step((d * gx - xy * gy) / -det)
            step_y = _finite_step((a * gy - xy * gx) / -det)
            trial_x = _clip(x + step_x, 0.0, hi_x)
            trial_y = _clip(y + step_y, 0.0, hi_y)
            t_cost = _cost_and_jac(
                trial_x,
                trial_y,
                z_row,
                up_row,
                leds,
                normals,
                orders,
                constants,
                fov_cos,
                tiny_w,
                log_p_row,
                inv_sigma_row,
                t_r,
                t_jac,
            )
            evals += 1
            better = t_cost <= cost
            flat = better and (cost - t_cost <= cost_tolerance * cost)
            moved = math.hypot(trial_x - x, trial_y - y)
            if better:
                x, y, cost = trial_x, trial_y, t_cost
                r[:] = t_r
                jac[:, :] = t_jac
                lam = lam / 3.0
            else:
                lam = lam * 4.0
            if moved < tolerance_m or flat or lam > 1e8:
                break
        xy_out[row, 0] = x
        xy_out[row, 1] = y
        evals_out[row] = evals
        cost_out[row] = cost
