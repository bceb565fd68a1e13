"""2D trilateration at a known height: the linear least-squares start and the ML solve.

Both kernels are vectorised over epochs (leading axis n) and take a usable-LED mask (n, L).

*Linear least squares* (the start).  Each LED gives a circle |p − x_i|² = r_i² in the plane.
Subtracting the mean of the circle equations over the usable LEDs (rather than one reference
LED, so that the result does not depend on LED order) leaves a linear system::

    −2·(x_i − x̄)·p = (r_i² − mean r²) − (|x_i|² − mean |x|²)                  (eq. 5)

*Maximum likelihood* (the fix).  With the log-normal power noise of :class:`~firefly_vlp.testbed.Noise`,
the negative log-likelihood of (x, y) at height z is Σ_i (log P_i − log M_i(x, y, z))² / σ_i²,
where M is the one forward model :func:`~firefly_vlp.channel.received_power`, with or without
the receiver's attitude.  σ_i is the noise model's spread at the *measured* power P_i (with the
receiver's floor and the other LEDs' leakage, :meth:`~firefly_vlp.testbed.Noise.reading_log_std`), so the
weights do not move with (x, y): the cost is a fixed weighted least squares, whose
Gauss–Newton step is exact.  (Weighting at the model power M instead made the weights part of
the cost's gradient that the step ignores; near the noise floor the step then pointed uphill
and the solve crept on for tens of rejected steps.)  It is minimised by Levenberg–Marquardt
with the analytic gradient ∇ log M = ∇M / M (channel eq. 2), each step kept inside the room.
A row stops when its proposed step moves it less than ``tolerance_m`` (0.1 µm), whether or not
the step lowered the cost (at the optimum, rounding alone decides that), when an accepted step
lowered the cost by less than ``cost_tolerance`` (1e-8 of itself: scipy's ``ftol``, but on
the actual decrease alone, so a tiny step under heavy damping can end a row a little early),
or when the damping has grown past 1e8; each iteration works only on the rows still going.
It is a local solve: from a poor start, or with most LEDs weighted out (near the floor or
swamped by another LED's leakage), it can settle in the wrong one of two minima.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from firefly_vlp.channel import received_power_gradient, receiver_up_axis
from firefly_vlp.testbed import FloatArray, Testbed

#: Smallest model power taken into log space (W); LEDs outside the field of view get this.
TINY_W = 1e-15


def linear_ls_gain(anchors_xy_m: FloatArray, ok: np.ndarray) -> FloatArray:
    """The linear fix (eq. 5) as a matrix per epoch: (n, 2, L), NaN where there is no fix.

    p = G·(r² − |x|²) with G = (AᵀA)⁻¹·Aᵀ, from the LEDs alone: Indirect-H reuses one G for
    every candidate height of an epoch.  (The mean terms of eq. 5's right-hand side drop out:
    Aᵀ·1 = 0 because A's rows are centred on the usable LEDs' mean.)
    """
    w = ok.astype(float)
    count = w.sum(axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        x_mean = (w @ anchors_xy_m) / count  # (n, 2)
        a = -2.0 * (anchors_xy_m[None, :, :] - x_mean[:, None, :]) * w[..., None]  # (n, L, 2)
        ata = np.einsum("nli,nlj->nij", a, a)
        det = ata[:, 0, 0] * ata[:, 1, 1] - ata[:, 0, 1] * ata[:, 1, 0]
        row_0 = np.stack([ata[:, 1, 1], -ata[:, 0, 1]], axis=-1)
        row_1 = np.stack([-ata[:, 1, 0], ata[:, 0, 0]], axis=-1)
        adjugate = np.stack([row_0, row_1], axis=-2)  # (AᵀA)⁻¹ = adjugate / det
        gain = np.einsum("nij,nlj->nil", adjugate / det[:, None, None], a)  # a's rows carry w
    fixable = (count[:, 0] >= 3) & (np.abs(det) > 1e-12)
    return np.where(fixable[:, None, None], gain, np.nan)


def linear_ls_2d(anchors_m: FloatArray, r2_m2: FloatArray, usable: np.ndarray) -> FloatArray:
    """Eq. 5: least-squares (x, y) from squared horizontal ranges.

    anchors_m (L, 2); r2_m2 (n, L); usable (n, L) bool, at least three per row for a fix.
    Returns (n, 2); rows with fewer than three usable LEDs (or degenerate geometry) are NaN.
    """
    rhs = np.where(usable, r2_m2 - np.sum(anchors_m**2, axis=-1), 0.0)
    return np.einsum("nil,nl->ni", linear_ls_gain(anchors_m, usable), rhs)


@dataclass(frozen=True)
class MlSolution:
    """Result of :func:`ml_2d`: (n, 2) positions, (n,) model evaluations, (n,) final cost."""

    xy_m: FloatArray
    evals: np.ndarray
    cost: FloatArray


def _log_model(
    testbed: Testbed, xy: FloatArray, z: FloatArray, up_axis: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """log M (n, L) and its gradient in (x, y) (n, L, 2) at positions (xy, z), receivers' up axes (n, 3)."""
    p = np.concatenate([xy, z[:, None]], axis=-1)
    pr, grad = received_power_gradient(testbed, p, up_axis=up_axis)
    visible = pr > TINY_W
    log_m = np.log(np.maximum(pr, TINY_W))
    with np.errstate(invalid="ignore", divide="ignore"):
        dlog = np.where(visible[..., None], grad[..., :2] / pr[..., None], 0.0)
    return log_m, dlog


def _damped_step(jac: FloatArray, r: FloatArray, lam: FloatArray) -> FloatArray:
    """Levenberg–Marquardt steps (k, 2): −(JᵀJ + λ·diag JᵀJ)⁻¹·Jᵀr, by Cramer's rule (0 if undefined).

    ``jac`` (k, L, 2) and ``r`` (k, L) are the weighted residuals' Jacobian and values, ``lam`` (k,).
    """
    jx, jy = jac[..., 0], jac[..., 1]
    xx, yy, xy = (jx * jx).sum(-1), (jy * jy).sum(-1), (jx * jy).sum(-1)
    gx, gy = (jx * r).sum(-1), (jy * r).sum(-1)
    a = xx + lam * np.maximum(xx, 1e-12)
    d = yy + lam * np.maximum(yy, 1e-12)
    det = a * d - xy * xy
    with np.errstate(invalid="ignore", divide="ignore"):
        step = np.stack([d * gx - xy * gy, a * gy - xy * gx], axis=-1) / -det[:, None]
    return np.nan_to_num(step)


def ml_2d(
    testbed: Testbed,
    power_w: FloatArray,
    usable: np.ndarray,
    z_m: FloatArray,
    start_xy_m: FloatArray,
    attitude_rad: FloatArray | None = None,
    *,
    max_iterations: int = 30,
    tolerance_m: float = 1e-7,
    cost_tolerance: float = 1e-8,
) -> MlSolution:
    """Maximum-likelihood (x, y) at heights ``z_m`` (n,) from powers (n, L); see module docstring.

    ``start_xy_m`` (n, 2) must be finite where a fix is wanted; rows with fewer than three usable
    LEDs or a non-finite start come back NaN.  ``attitude_rad`` (n, 3) or None (level receiver).
    """
    n = len(z_m)
    lo = np.zeros(2)
    hi = np.asarray(testbed.room_m[:2], dtype=float)
    z = np.asarray(z_m, dtype=float)
    ok = (usable.sum(axis=-1) >= 3) & np.all(np.isfinite(start_xy_m), axis=-1) & np.isfinite(z)
    xy = np.clip(np.where(ok[:, None], start_xy_m, 0.5 * hi), lo, hi)
    w = usable.astype(float)
    log_p = np.log(np.where(usable, power_w, 1.0))
    # Every lit LED's leakage counts in the floors, a clipped or left-out one's too.
    inv_sigma_all = w / testbed.noise.reading_log_std(power_w)
    # The receivers' up axes, once: the attitude does not change while the solve iterates.
    up = receiver_up_axis(None if attitude_rad is None else np.asarray(attitude_rad, dtype=float), (n,))

    def cost_and_jac(xy_now: FloatArray, rows: np.ndarray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Cost (k,), weighted residuals (k, L) and their Jacobian (k, L, 2) of the given rows."""
        log_m, dlog = _log_model(testbed, xy_now, z[rows], up[rows])
        inv_sigma = inv_sigma_all[rows]
        r = (log_p[rows] - log_m) * inv_sigma
        jac = -dlog * inv_sigma[..., None]
        return np.sum(r**2, axis=-1), r, jac

    evals = np.ones(n, dtype=int)
    cost, r, jac = cost_and_jac(xy, np.arange(n))
    lam = np.full(n, 1e-3)
    active = np.flatnonzero(ok)
    # Each iteration works on the rows still converging only: their count falls fast.
    for _ in range(max_iterations):
        if not active.size:
            break
        lam_a = lam[active]
        xy_a = xy[active]
        trial = np.clip(xy_a + _damped_step(jac[active], r[active], lam_a), lo, hi)
        t_cost, t_r, t_jac = cost_and_jac(trial, active)
        evals[active] += 1
        old_cost = cost[active]
        better = t_cost <= old_cost
        flat = better & (old_cost - t_cost <= cost_tolerance * old_cost)
        moved = np.hypot(trial[:, 0] - xy_a[:, 0], trial[:, 1] - xy_a[:, 1])
        won = active[better]
        xy[won] = trial[better]
        cost[won] = t_cost[better]
        r[won] = t_r[better]
        jac[won] = t_jac[better]
        lam_a = np.where(better, lam_a / 3.0, lam_a * 4.0)
        lam[active] = lam_a
        active = active[~((moved < tolerance_m) | flat | (lam_a > 1e8))]
    xy = np.where(ok[:, None], xy, np.nan)
    return MlSolution(xy_m=xy, evals=np.where(ok, evals, 0), cost=np.where(ok, cost, np.nan))
