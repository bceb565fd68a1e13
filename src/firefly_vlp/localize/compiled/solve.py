"""Firefly's solves, compiled (:mod:`~firefly_vlp.localize.trilateration`,
:func:`~firefly_vlp.localize.firefly.trilaterate_twice`): the Levenberg–Marquardt solve of one
row, eq. 5's linear start, and steps 2-3 row by row."""

from __future__ import annotations

import math

import numpy as np

from firefly_vlp.localize.compiled.model import (
    clip,
    jit,
    jitable,
    lambertian_gradient,
    led_power,
    local_order,
    parallel_distance,
    reading_log_std,
    up_axis_components,
)

_MAX_FLOAT = np.finfo(np.float64).max


@jitable
def _cost_and_jac(
    model: tuple,
    x: float,
    y: float,
    z: float,
    up: np.ndarray,
    log_p: np.ndarray,
    inv_sigma: np.ndarray,
    r: np.ndarray,
    jac: np.ndarray,
) -> float:
    """Weighted residuals r (L,), their Jacobian (2, L) (written in place) and the cost at (x, y, z).

    r_i = (log P_i − log M_i)/σ_i with M the channel (eq. 1, 1b) and ∇ log M = ∇M / M (eq. 2 at
    the pattern's local order, the gradient of M's line-of-sight part); an LED outside the field
    of view, or behind, has no line of sight and no gradient, and a power M at or below the
    model's floor is taken as it.  ``model`` is :func:`model_arrays`' tuple.
    """
    normals, orders, tiny_w, shapes = model[1], model[2], model[5], model[9]
    cost = 0.0
    for i in range(normals.shape[0]):
        pr, vx, vy, _, d, cos_psi, cos_theta, direct = led_power(model, i, x, y, z, up)
        gx, gy, log_m = 0.0, 0.0, math.log(max(pr, tiny_w))
        if pr > tiny_w and direct > 0:
            va, vb, d2 = cos_psi * d, cos_theta * d, d * d
            m = local_order(orders[i], shapes[i], cos_psi)  # eq. 2's order: the pattern's local one
            b = model[7]  # as in led_power
            gx = lambertian_gradient(direct, m, normals[i, 0], va, b * up[0], vb, vx, d2) / pr
            gy = lambertian_gradient(direct, m, normals[i, 1], va, b * up[1], vb, vy, d2) / pr
        r[i] = (log_p[i] - log_m) * inv_sigma[i]
        jac[0, i] = -gx * inv_sigma[i]
        jac[1, i] = -gy * inv_sigma[i]
        cost += r[i] * r[i]
    return cost


@jitable
def _finite_step(value: float) -> float:
    """np.nan_to_num of one step component: NaN -> 0, ±inf -> ± the largest float."""
    if math.isnan(value):
        return 0.0
    if math.isinf(value):
        return _MAX_FLOAT if value > 0 else -_MAX_FLOAT
    return value


@jitable
def _ml_row(
    model: tuple,
    log_p: np.ndarray,
    inv_sigma: np.ndarray,
    z: float,
    up: np.ndarray,
    start_x: float,
    start_y: float,
    max_iterations: int,
    tolerance_m: float,
    cost_tolerance: float,
    work: np.ndarray,
) -> tuple[float, float, int, float]:
    """One row's Levenberg–Marquardt solve (see :mod:`~firefly_vlp.localize.trilateration`):
    (x, y, evaluations, cost).  ``work`` (6, L) is scratch space."""
    room_x, room_y = model[6][0], model[6][1]
    r, t_r = work[0], work[3]
    jac, t_jac = work[1:3], work[4:6]
    x = clip(start_x, 0.0, room_x)
    y = clip(start_y, 0.0, room_y)
    cost = _cost_and_jac(model, x, y, z, up, log_p, inv_sigma, r, jac)
    evals = 1
    lam = 1e-3
    for _ in range(max_iterations):
        # The damped step −(JᵀJ + λ·diag JᵀJ)⁻¹·Jᵀr by Cramer's rule (0 where undefined).
        xx = yy = xy = gx = gy = 0.0
        for i in range(r.shape[0]):
            jx, jy = jac[0, i], jac[1, i]
            xx += jx * jx
            yy += jy * jy
            xy += jx * jy
            gx += jx * r[i]
            gy += jy * r[i]
        a = xx + lam * max(xx, 1e-12)
        d = yy + lam * max(yy, 1e-12)
        det = a * d - xy * xy
        trial_x = clip(x + _finite_step((d * gx - xy * gy) / -det), 0.0, room_x)
        trial_y = clip(y + _finite_step((a * gy - xy * gx) / -det), 0.0, room_y)
        t_cost = _cost_and_jac(model, trial_x, trial_y, z, up, log_p, inv_sigma, t_r, t_jac)
        evals += 1
        better = t_cost <= cost
        flat = better and (cost - t_cost <= cost_tolerance * cost)
        moved = math.hypot(trial_x - x, trial_y - y)
        if better:
            x, y, cost = trial_x, trial_y, t_cost
            for i in range(r.shape[0]):
                r[i], jac[0, i], jac[1, i] = t_r[i], t_jac[0, i], t_jac[1, i]
            lam = lam / 3.0
        else:
            lam = lam * 4.0
        if moved < tolerance_m or flat or lam > 1e8:
            break
    return x, y, evals, cost


@jit
def ml_rows(
    model: tuple,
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
    """:func:`~firefly_vlp.localize.trilateration.ml_2d`'s solve, row by row: (n, L) log powers
    and weights, (n,) heights, (n, 3) up axes, (n, 2) starts; the rows not ``ok`` are left as
    they are.  Writes positions (n, 2), evaluations (n,) and costs (n,)."""
    work = np.empty((6, log_p.shape[1]))
    for row in range(log_p.shape[0]):
        if ok[row]:
            x, y, evals, cost = _ml_row(
                model,
                log_p[row],
                inv_sigma[row],
                z[row],
                up[row],
                start_xy[row, 0],
                start_xy[row, 1],
                max_iterations,
                tolerance_m,
                cost_tolerance,
                work,
            )
            xy_out[row, 0], xy_out[row, 1], evals_out[row], cost_out[row] = x, y, evals, cost


@jitable
def ml_inputs_row(
    power: np.ndarray,
    usable: np.ndarray,
    floor: np.ndarray,
    log_var: float,
    log_p_out: np.ndarray,
    inv_sigma_out: np.ndarray,
) -> None:
    """One epoch's solve inputs (:func:`~firefly_vlp.localize.trilateration.ml_inputs`): log P
    and 1/σ (L,) of its usable readings (0 for the others), σ the reading's log spread from σ²
    ``log_var`` and its floor (:meth:`~firefly_vlp.testbed.Noise.reading_log_std`)."""
    for i in range(power.shape[0]):
        if usable[i]:
            log_p_out[i] = math.log(power[i])
            inv_sigma_out[i] = 1.0 / reading_log_std(log_var, floor[i], power[i])
        else:
            log_p_out[i] = 0.0
            inv_sigma_out[i] = 0.0


@jit
def ml_inputs_rows(
    power: np.ndarray,
    usable: np.ndarray,
    floor: np.ndarray,
    log_var: float,
    log_p_out: np.ndarray,
    inv_sigma_out: np.ndarray,
) -> None:
    """:func:`ml_inputs_row` for every row (n, L)."""
    for row in range(power.shape[0]):
        ml_inputs_row(power[row], usable[row], floor[row], log_var, log_p_out[row], inv_sigma_out[row])


@jitable
def ls_gain_row(anchors_xy: np.ndarray, ok: np.ndarray, gain: np.ndarray) -> None:
    """Eq. 5 as a matrix G = (AᵀA)⁻¹·Aᵀ (2, L) for one epoch (see
    :func:`~firefly_vlp.localize.trilateration.linear_ls_gain`), written into ``gain``; NaN where
    fewer than three LEDs are usable or the geometry is degenerate."""
    n_leds = anchors_xy.shape[0]
    count = mean_x = mean_y = 0.0
    for i in range(n_leds):
        if ok[i]:
            count += 1.0
            mean_x += anchors_xy[i, 0]
            mean_y += anchors_xy[i, 1]
    mean_x /= count
    mean_y /= count
    s00 = s01 = s11 = 0.0
    for i in range(n_leds):
        w = 1.0 if ok[i] else 0.0
        ax, ay = -2.0 * (anchors_xy[i, 0] - mean_x) * w, -2.0 * (anchors_xy[i, 1] - mean_y) * w
        s00 += ax * ax
        s01 += ax * ay
        s11 += ay * ay
    det = s00 * s11 - s01 * s01
    fixable = count >= 3 and abs(det) > 1e-12
    for i in range(n_leds):
        w = 1.0 if ok[i] else 0.0
        ax, ay = -2.0 * (anchors_xy[i, 0] - mean_x) * w, -2.0 * (anchors_xy[i, 1] - mean_y) * w
        gain[0, i] = (s11 / det * ax + -s01 / det * ay) if fixable else math.nan
        gain[1, i] = (-s01 / det * ax + s00 / det * ay) if fixable else math.nan


@jit
def ls_gain_rows(anchors_xy: np.ndarray, ok: np.ndarray, gain: np.ndarray) -> None:
    """:func:`ls_gain_row` for every row of ``ok`` (n, L) into ``gain`` (n, 2, L)."""
    for row in range(ok.shape[0]):
        ls_gain_row(anchors_xy, ok[row], gain[row])


@jit
def trilaterate_rows(
    model: tuple,
    power: np.ndarray,
    usable: np.ndarray,
    floor: np.ndarray,
    log_var: float,
    z: np.ndarray,
    attitude: np.ndarray,
    tilted: bool,
    level_iterations: int,
    max_iterations: int,
    tolerance_m: float,
    cost_tolerance: float,
    xy_out: np.ndarray,
    evals_out: np.ndarray,
    cost_out: np.ndarray,
) -> None:
    """Firefly steps 2 and 3 (:func:`~firefly_vlp.localize.firefly.trilaterate_twice`), row by
    row: the parallel-model ranges (eq. 3) at the height, eq. 5's start from them (the room's
    centre where it fails), the level solve, then (``tilted``) the tilt-aware solve with the
    receiver's up axis from ``attitude`` (n, 3), started there.  Powers, usable LEDs and the
    readings' floors (n, L) with σ² ``log_var`` (the solve's log powers and weights,
    :func:`ml_inputs_row`), heights (n,).  Rows with fewer than three usable LEDs or no height
    are left as they are."""
    leds = model[0]
    n_leds = leds.shape[0]
    anchors_xy = np.ascontiguousarray(leds[:, :2])
    anchor_sq = np.empty(n_leds)
    for i in range(n_leds):
        anchor_sq[i] = anchors_xy[i, 0] ** 2 + anchors_xy[i, 1] ** 2
    gain = np.empty((2, n_leds))
    work = np.empty((6, n_leds))
    level = np.array([0.0, 0.0, 1.0])  # (a local array: the one type of up axis the solve is compiled for)
    r2 = np.empty(n_leds)
    ranged = np.empty(n_leds, dtype=np.bool_)
    up = np.empty(3)
    log_p = np.empty(n_leds)
    inv_sigma = np.empty(n_leds)
    centre_x, centre_y = 0.5 * model[6][0], 0.5 * model[6][1]
    for row in range(power.shape[0]):
        count = 0
        for i in range(n_leds):
            count += 1 if usable[row, i] else 0
        if count < 3 or not math.isfinite(z[row]):
            continue
        ml_inputs_row(power[row], usable[row], floor[row], log_var, log_p, inv_sigma)
        for i in range(n_leds):
            d = parallel_distance(model, i, power[row, i], z[row])
            dz = z[row] - leds[i, 2]
            r2[i] = d * d - dz * dz
            ranged[i] = usable[row, i] and math.isfinite(r2[i]) and r2[i] >= 0
        ls_gain_row(anchors_xy, ranged, gain)
        sx = sy = 0.0
        for i in range(n_leds):
            rhs = (r2[i] - anchor_sq[i]) if ranged[i] else 0.0
            sx += gain[0, i] * rhs
            sy += gain[1, i] * rhs
        # Where the ranges are inconsistent the linear start can fail; the room's centre will do.
        sx = sx if math.isfinite(sx) else centre_x
        sy = sy if math.isfinite(sy) else centre_y
        # The level solve from the linear start, then (tilted) the tilt-aware one from there: one
        # call site, so that the solve is compiled once.
        x, y, evals, cost = sx, sy, 1, math.nan
        if tilted:
            up[0], up[1], up[2] = up_axis_components(attitude[row, 0], attitude[row, 1], attitude[row, 2])
        for solve in range(2 if tilted else 1):
            x, y, solve_evals, cost = _ml_row(
                model,
                log_p,
                inv_sigma,
                z[row],
                level if solve == 0 else up,
                x,
                y,
                level_iterations if solve == 0 else max_iterations,
                tolerance_m,
                cost_tolerance,
                work,
            )
            evals += solve_evals
        xy_out[row, 0], xy_out[row, 1], evals_out[row], cost_out[row] = x, y, evals, cost
