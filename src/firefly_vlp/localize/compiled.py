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
from firefly_vlp.testbed import Testbed

#: IEEE arithmetic (a division by zero gives inf or NaN, as numpy's), compiled once per install.
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")

_lambertian_w = _jit(channel.lambertian_w)
_lambertian_gradient = _jit(channel.lambertian_gradient)
_visible = _jit(channel.visible)
_parallel_distance_power = _jit(channel.parallel_distance_power)
_distance_from_power = _jit(channel.distance_from_power)
_up_axis_components = _jit(channel.up_axis_components)

_MAX_FLOAT = np.finfo(np.float64).max


def model_arrays(testbed: Testbed, tiny_w: float) -> tuple:
    """The testbed as the kernels take it: LED positions (L, 3), axes (L, 3), Lambertian orders
    (L,), eq. 1's constants (L,), the field of view's cosine, the model's power floor, the
    room's extent in x and y (2,), and the sign that turns the body's up axis into b = −n (+1
    for a photodiode facing down, −1 facing up: ``Photodiode.facing``, as in the channel)."""
    return (
        testbed.led_positions_m,
        testbed.led_normals,
        testbed.lambertian_orders,
        testbed.power_constants_w,
        float(np.cos(testbed.photodiode.fov_half_angle_rad)),  # as the channel's own cut
        float(tiny_w),
        np.asarray(testbed.room_m[:2], dtype=float),
        -1.0 if testbed.photodiode.facing == "up" else 1.0,
    )


@_jit
def _led_power(
    model: tuple, i: int, x: float, y: float, z: float, up: np.ndarray
) -> tuple[float, float, float, float, float, float, float]:
    """LED i's received power at (x, y, z) for the receiver's up axis ``up`` (3,): eq. 1 with
    its cut, and the geometry (v (3), d, cos ψ, cos θ), as :func:`~firefly_vlp.channel.received_power`
    computes them (the same operations in the same order, so the same bits)."""
    leds, normals, orders, constants, fov_cos = model[0], model[1], model[2], model[3], model[4]
    b = model[7]  # b = −n = ±up (a photodiode facing down or up)
    vx, vy, vz = x - leds[i, 0], y - leds[i, 1], z - leds[i, 2]
    d = math.sqrt(vx * vx + vy * vy + vz * vz)
    cos_psi = ((vx * normals[i, 0] + vz * normals[i, 2]) + vy * normals[i, 1]) / d  # numpy's einsum order
    cos_theta = (vx * (b * up[0]) + vy * (b * up[1]) + vz * (b * up[2])) / d
    seen = _visible(cos_psi, cos_theta, fov_cos)
    pr = _lambertian_w(constants[i], orders[i], cos_psi, cos_theta, d) if seen else 0.0
    return pr, vx, vy, vz, d, cos_psi, cos_theta


@_jit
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

    r_i = (log P_i − log M_i)/σ_i with M the channel (eq. 1) and ∇ log M = ∇M / M (eq. 2); an LED
    outside the field of view, or behind, has M = 0, taken as the model's floor, and no gradient.
    ``model`` is :func:`model_arrays`' tuple.
    """
    normals, orders, tiny_w = model[1], model[2], model[5]
    cost = 0.0
    for i in range(normals.shape[0]):
        pr, vx, vy, _, d, cos_psi, cos_theta = _led_power(model, i, x, y, z, up)
        if pr > tiny_w:
            m, va, vb, d2 = orders[i], cos_psi * d, cos_theta * d, d * d
            b = model[7]  # as in _led_power
            gx = _lambertian_gradient(pr, m, normals[i, 0], va, b * up[0], vb, vx, d2) / pr
            gy = _lambertian_gradient(pr, m, normals[i, 1], va, b * up[1], vb, vy, d2) / pr
            log_m = math.log(pr)
        else:
            gx, gy, log_m = 0.0, 0.0, math.log(tiny_w)
        r[i] = (log_p[i] - log_m) * inv_sigma[i]
        jac[0, i] = -gx * inv_sigma[i]
        jac[1, i] = -gy * inv_sigma[i]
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
    x = _clip(start_x, 0.0, room_x)
    y = _clip(start_y, 0.0, room_y)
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
        trial_x = _clip(x + _finite_step((d * gx - xy * gy) / -det), 0.0, room_x)
        trial_y = _clip(y + _finite_step((a * gy - xy * gx) / -det), 0.0, room_y)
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


@_jit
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


@_jit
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


@_jit
def ls_gain_rows(anchors_xy: np.ndarray, ok: np.ndarray, gain: np.ndarray) -> None:
    """:func:`ls_gain_row` for every row of ``ok`` (n, L) into ``gain`` (n, 2, L)."""
    for row in range(ok.shape[0]):
        ls_gain_row(anchors_xy, ok[row], gain[row])


@_jit
def _parallel_distance(model: tuple, i: int, power_w: float, z: float) -> float:
    """Eq. 3 for LED i (:func:`~firefly_vlp.channel.parallel_distance`): NaN where it has none."""
    ratio = _parallel_distance_power(model[3][i], model[2][i], z - model[0][i, 2], power_w)
    return _distance_from_power(ratio, model[2][i]) if ratio > 0 else math.nan


@_jit
def trilaterate_rows(
    model: tuple,
    power: np.ndarray,
    usable: np.ndarray,
    log_p: np.ndarray,
    inv_sigma: np.ndarray,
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
    receiver's up axis from ``attitude`` (n, 3), started there.  Powers and usable LEDs (n, L),
    the solve's log powers and weights (n, L), heights (n,).  Rows with fewer than three usable
    LEDs or no height are left as they are."""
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
    centre_x, centre_y = 0.5 * model[6][0], 0.5 * model[6][1]
    for row in range(power.shape[0]):
        count = 0
        for i in range(n_leds):
            count += 1 if usable[row, i] else 0
        if count < 3 or not math.isfinite(z[row]):
            continue
        for i in range(n_leds):
            d = _parallel_distance(model, i, power[row, i], z[row])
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
            up[0], up[1], up[2] = _up_axis_components(attitude[row, 0], attitude[row, 1], attitude[row, 2])
        for solve in range(2 if tilted else 1):
            x, y, solve_evals, cost = _ml_row(
                model,
                log_p[row],
                inv_sigma[row],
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


@_jit
def _sweep_row(
    scale: np.ndarray,
    ok: np.ndarray,
    heights: np.ndarray,
    reference: np.ndarray,
    gain: np.ndarray,
    anchors: np.ndarray,
    anchor_sq: np.ndarray,
    cost_out: np.ndarray,
    xy_out: np.ndarray,
) -> None:
    """One epoch's sweep: eq. 3, 5 and 6 at each height (H,), with eq. 3 at the reference powers
    there (H, L) and eq. 5's matrix (2, L); writes costs (H,) and fixes (H, 2)."""
    n_leds = scale.shape[0]
    count = 0.0
    for i in range(n_leds):
        count += 1.0 if ok[i] else 0.0
    denominator = max(count, 1.0)
    d = np.empty(n_leds)
    q = np.empty(n_leds)
    for k in range(heights.shape[0]):
        h = heights[k]
        x = 0.0
        y = 0.0
        for i in range(n_leds):
            dz = h - anchors[i, 2]
            q[i] = dz * dz + anchor_sq[i]  # (h − z_i)² + |x_i|²
            d[i] = scale[i] * reference[k, i]  # eq. 3
            rhs = d[i] * d[i] - q[i]  # eq. 5's right-hand side, up to terms that cancel
            x += rhs * gain[0, i]
            y += rhs * gain[1, i]
        cost = 0.0
        for i in range(n_leds):
            fit = x * (-2.0 * anchors[i, 0]) + y * (-2.0 * anchors[i, 1])
            fit += x * x + y * y
            fit += q[i]
            fit = math.sqrt(max(fit, 0.0))  # |p(h) − x_i|, ≥ 0 but for rounding
            e = d[i] - fit
            cost += e * e * (1.0 if ok[i] else 0.0)
        cost /= denominator  # eq. 6
        cost_out[k] = cost if math.isfinite(cost) else math.inf
        xy_out[k, 0] = x
        xy_out[k, 1] = y


@_jit
def _anchor_squares(anchors: np.ndarray) -> np.ndarray:
    out = np.empty(anchors.shape[0])
    for i in range(anchors.shape[0]):
        out[i] = anchors[i, 0] ** 2 + anchors[i, 1] ** 2
    return out


@_jit
def sweep_rows(
    scale: np.ndarray,
    ok: np.ndarray,
    heights: np.ndarray,
    reference: np.ndarray,
    gain: np.ndarray,
    anchors: np.ndarray,
    cost_out: np.ndarray,
    xy_out: np.ndarray,
) -> None:
    """Indirect-H's sweep (:func:`~firefly_vlp.localize.indirect_h._sweep`, eq. 3, 5, 6), row by row.

    ``scale`` (n, L) eq. 3's distance per reference distance (0 for the LEDs that do not enter),
    ``ok`` (n, L) the LEDs that enter, ``heights`` (1 or n, H) with ``reference`` (1 or n, H, L)
    eq. 3 at the reference powers there, ``gain`` (n, 2, L) eq. 5's matrix per row, ``anchors``
    (L, 3).  Writes costs (n, H) (inf where there is no fix) and fixes (n, H, 2).
    """
    shared = heights.shape[0] == 1
    anchor_sq = _anchor_squares(anchors)
    for row in range(scale.shape[0]):
        h_row = 0 if shared else row
        _sweep_row(
            scale[row],
            ok[row],
            heights[h_row],
            reference[h_row],
            gain[row],
            anchors,
            anchor_sq,
            cost_out[row],
            xy_out[row],
        )


@_jit
def fast_search_rows(
    model: tuple,
    scale: np.ndarray,
    ok: np.ndarray,
    gain: np.ndarray,
    grid: np.ndarray,
    grid_reference: np.ndarray,
    offsets: np.ndarray,
    lowest_m: float,
    top_m: float,
    candidates: int,
    cost_out: np.ndarray,
    pos_out: np.ndarray,
) -> None:
    """Indirect-H's fast search (:mod:`~firefly_vlp.localize.indirect_h`), row by row: the coarse
    sweep over ``grid`` (H,) (eq. 3 at the reference powers there, (H, L)), then the fine sweep
    at ``offsets`` (R,) about each of the ``candidates`` lowest local minima of the coarse costs
    (ranked by cost, the lower height first where costs tie; the best one repeated where there
    are fewer), clipped to [``lowest_m``, ``top_m``]; the lowest fine cost (the first where they
    tie).  ``scale``, ``ok`` (n, L) and ``gain`` (n, 2, L) as for :func:`sweep_rows`.  Writes the
    best cost (n,) and fix (n, 3)."""
    anchors = model[0]
    n_leds = anchors.shape[0]
    anchor_sq = _anchor_squares(anchors)
    n_grid, n_local = grid.shape[0], candidates * offsets.shape[0]
    cost = np.empty(n_grid)
    xy = np.empty((n_grid, 2))
    key = np.empty(n_grid)
    picked = np.empty(candidates, dtype=np.int64)
    local = np.empty(n_local)
    local_reference = np.empty((n_local, n_leds))
    local_cost = np.empty(n_local)
    local_xy = np.empty((n_local, 2))
    for row in range(scale.shape[0]):
        _sweep_row(scale[row], ok[row], grid, grid_reference, gain[row], anchors, anchor_sq, cost, xy)
        n_min = 0
        for k in range(n_grid):
            lower_left = k == 0 or cost[k] <= cost[k - 1]
            lower_right = k == n_grid - 1 or cost[k] <= cost[k + 1]
            is_min = lower_left and lower_right
            n_min += 1 if is_min else 0
            key[k] = cost[k] if is_min else math.inf
        # The lowest keys in order, ties to the lower index (a stable sort's first ones).
        for j in range(max(min(n_min, candidates), 1)):
            best = -1
            for k in range(n_grid):
                if key[k] == -math.inf:  # taken
                    continue
                if best < 0 or key[k] < key[best]:
                    best = k
            picked[j] = best
            key[best] = -math.inf
        for j in range(max(min(n_min, candidates), 1), candidates):
            picked[j] = picked[0]
        for j in range(candidates):
            for r in range(offsets.shape[0]):
                h = min(max(grid[picked[j]] + offsets[r], lowest_m), top_m)
                local[j * offsets.shape[0] + r] = h
                for i in range(n_leds):
                    local_reference[j * offsets.shape[0] + r, i] = _parallel_distance(
                        model, i, model[3][i], h
                    )
        _sweep_row(
            scale[row], ok[row], local, local_reference, gain[row], anchors, anchor_sq, local_cost, local_xy
        )
        first = np.argmin(local_cost)
        cost_out[row] = local_cost[first]
        pos_out[row, 0], pos_out[row, 1], pos_out[row, 2] = (
            local_xy[first, 0],
            local_xy[first, 1],
            local[first],
        )


@_jit
def affine_states(maps: np.ndarray, start: np.ndarray, states_out: np.ndarray) -> None:
    """The height filter's states (:mod:`~firefly_vlp.localize.height_scan`): x_k = M_k·x_(k−1)
    from x_(−1) = ``start`` (4,), for the event maps ``maps`` (m, 4, 4), written into (m, 4)."""
    s0, s1, s2, s3 = start[0], start[1], start[2], start[3]
    for k in range(maps.shape[0]):
        m = maps[k]
        t0 = m[0, 0] * s0 + m[0, 1] * s1 + m[0, 2] * s2 + m[0, 3] * s3
        t1 = m[1, 0] * s0 + m[1, 1] * s1 + m[1, 2] * s2 + m[1, 3] * s3
        t2 = m[2, 0] * s0 + m[2, 1] * s1 + m[2, 2] * s2 + m[2, 3] * s3
        t3 = m[3, 0] * s0 + m[3, 1] * s1 + m[3, 2] * s2 + m[3, 3] * s3
        s0, s1, s2, s3 = t0, t1, t2, t3
        states_out[k, 0], states_out[k, 1], states_out[k, 2], states_out[k, 3] = s0, s1, s2, s3


@_jit
def _fitness(
    model: tuple,
    x: float,
    y: float,
    z: float,
    target: np.ndarray,
    usable: np.ndarray,
    pt: np.ndarray,
    level: np.ndarray,
) -> float:
    """PSO's eq. 7 at (x, y, z), level receiver: Σ over the usable LEDs of (H_i − Pr_i/Pt_i)²."""
    f = 0.0
    for i in range(target.shape[0]):
        if usable[i]:  # (the others add 0)
            diff = _led_power(model, i, x, y, z, level)[0] / pt[i] - target[i]
            f += diff * diff
    return f


@_jit
def swarm_rows(
    model: tuple,
    target: np.ndarray,
    usable: np.ndarray,
    pt: np.ndarray,
    draws: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    inertia: float,
    cognitive: float,
    social: float,
    best_out: np.ndarray,
) -> None:
    """The particle swarm of :func:`~firefly_vlp.localize.pso._swarm` (eq. 8-9), epoch by epoch:
    targets Pr/Pt (m, L), usable LEDs (m, L), transmit powers (L,), each epoch's uniform draws
    (m, iterations + 1, 2, P, 3) (the start's, then each iteration's), the box.  Writes the swarm
    bests (m, 3)."""
    n_particles = draws.shape[3]
    x = np.empty((n_particles, 3))
    v = np.empty((n_particles, 3))
    best_x = np.empty((n_particles, 3))
    best_f = np.empty(n_particles)
    v_max = upper - lower  # Vmax = Xmax (Eberhart & Shi 2000)
    level = np.array([0.0, 0.0, 1.0])
    for e in range(target.shape[0]):
        start = draws[e, 0]
        for j in range(n_particles):
            for k in range(3):
                x[j, k] = lower[k] + (upper[k] - lower[k]) * start[0, j, k]
                v[j, k] = v_max[k] * (2.0 * start[1, j, k] - 1.0)
                best_x[j, k] = x[j, k]
            best_f[j] = _fitness(model, x[j, 0], x[j, 1], x[j, 2], target[e], usable[e], pt, level)
        g = np.argmin(best_f)
        sb0, sb1, sb2 = best_x[g, 0], best_x[g, 1], best_x[g, 2]
        for it in range(1, draws.shape[1]):
            r = draws[e, it]
            for j in range(n_particles):
                for k in range(3):
                    sb = sb0 if k == 0 else (sb1 if k == 1 else sb2)
                    vk = (
                        inertia * v[j, k]
                        + cognitive * r[0, j, k] * (best_x[j, k] - x[j, k])
                        + social * r[1, j, k] * (sb - x[j, k])
                    )  # (eq. 8)
                    vk = min(max(vk, -v_max[k]), v_max[k])  # (eq. 9)
                    v[j, k] = vk
                    x[j, k] = min(max(x[j, k] + vk, lower[k]), upper[k])
            # Synchronous update: every particle moves before the bests change.
            for j in range(n_particles):
                f = _fitness(model, x[j, 0], x[j, 1], x[j, 2], target[e], usable[e], pt, level)
                if f < best_f[j]:
                    best_f[j] = f
                    best_x[j, 0], best_x[j, 1], best_x[j, 2] = x[j, 0], x[j, 1], x[j, 2]
            g = np.argmin(best_f)
            sb0, sb1, sb2 = best_x[g, 0], best_x[g, 1], best_x[g, 2]
        best_out[e, 0], best_out[e, 1], best_out[e, 2] = sb0, sb1, sb2


@_jit
def fitness_rows(
    model: tuple,
    positions: np.ndarray,
    target: np.ndarray,
    usable: np.ndarray,
    pt: np.ndarray,
    out: np.ndarray,
) -> None:
    """:func:`_fitness` at positions (n, P, 3) for the epochs' targets and usable LEDs (n, L) into (n, P)."""
    level = np.array([0.0, 0.0, 1.0])
    for e in range(positions.shape[0]):
        for j in range(positions.shape[1]):
            p = positions[e, j]
            out[e, j] = _fitness(model, p[0], p[1], p[2], target[e], usable[e], pt, level)
