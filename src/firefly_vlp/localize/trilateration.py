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
or when the damping has grown past 1e8.  The rows are solved one after another in one compiled
kernel (:func:`~firefly_vlp.localize.compiled.solve.ml_rows`), a whole flight or, streaming, one epoch.
It is a local solve: from a poor start, or with most LEDs weighted out (near the floor or
swamped by another LED's leakage), it can settle in the wrong one of two minima.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from firefly_vlp.channel import receiver_up_axis
from firefly_vlp.testbed import FloatArray, Testbed

#: Smallest model power taken into log space (W); LEDs outside the field of view get this.
TINY_W = 1e-15
#: The ML solve's stopping rules (module docstring): a step under 0.1 µm, a relative decrease
#: under 1e-8; at most this many iterations unless told otherwise.
ML_TOLERANCE_M = 1e-7
ML_COST_TOLERANCE = 1e-8
ML_MAX_ITERATIONS = 30


def linear_ls_gain(anchors_xy_m: FloatArray, ok: np.ndarray) -> FloatArray:
    """The linear fix (eq. 5) as a matrix per epoch: (n, 2, L), NaN where there is no fix.

    p = G·(r² − |x|²) with G = (AᵀA)⁻¹·Aᵀ, from the LEDs alone: Indirect-H reuses one G for
    every candidate height of an epoch.  (The mean terms of eq. 5's right-hand side drop out:
    Aᵀ·1 = 0 because A's rows are centred on the usable LEDs' mean.)  Computed row by row in
    :func:`~firefly_vlp.localize.compiled.solve.ls_gain_row` (AᵀA inverted by its adjugate); fewer than
    three usable LEDs, or a degenerate geometry (|det AᵀA| ≤ 1e-12), give NaN.
    """
    from firefly_vlp.localize.compiled import solve  # numba: imported on first use

    ok = np.ascontiguousarray(ok, dtype=bool)
    gain = np.empty((len(ok), 2, ok.shape[-1]))
    solve.ls_gain_rows(np.ascontiguousarray(anchors_xy_m, dtype=float), ok, gain)
    return gain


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


def ml_2d(
    testbed: Testbed,
    power_w: FloatArray,
    usable: np.ndarray,
    z_m: FloatArray,
    start_xy_m: FloatArray,
    attitude_rad: FloatArray | None = None,
    *,
    max_iterations: int = ML_MAX_ITERATIONS,
    tolerance_m: float = ML_TOLERANCE_M,
    cost_tolerance: float = ML_COST_TOLERANCE,
) -> MlSolution:
    """Maximum-likelihood (x, y) at heights ``z_m`` (n,) from powers (n, L); see module docstring.

    ``start_xy_m`` (n, 2) must be finite where a fix is wanted; rows with fewer than three usable
    LEDs or a non-finite start come back NaN.  ``attitude_rad`` (n, 3) or None (level receiver).
    """
    from firefly_vlp.localize.compiled import model, solve  # numba: imported on first use

    n = len(z_m)
    z = np.ascontiguousarray(z_m, dtype=float)
    ok = (usable.sum(axis=-1) >= 3) & np.all(np.isfinite(start_xy_m), axis=-1) & np.isfinite(z)
    log_p, inv_sigma = ml_inputs(testbed, power_w, usable)
    # The receivers' up axes, once: the attitude does not change while the solve iterates.
    up = receiver_up_axis(None if attitude_rad is None else np.asarray(attitude_rad, dtype=float), (n,))
    xy, evals, cost = np.full((n, 2), np.nan), np.zeros(n, dtype=np.int64), np.full(n, np.nan)
    solve.ml_rows(
        model.model_arrays(testbed, TINY_W),
        log_p,
        inv_sigma,
        ok,
        z,
        np.ascontiguousarray(up),
        np.ascontiguousarray(start_xy_m, dtype=float),
        max_iterations,
        tolerance_m,
        cost_tolerance,
        xy,
        evals,
        cost,
    )
    return MlSolution(xy_m=xy, evals=evals, cost=cost)


def ml_inputs(testbed: Testbed, power_w: FloatArray, usable: np.ndarray) -> tuple[FloatArray, FloatArray]:
    """The solve's log powers (n, L) (0 where not usable) and weights 1/σ (n, L) (0 where not
    usable), at the measured powers: every lit LED's leakage counts in the floors, a clipped or
    left-out one's too (σ as :meth:`~firefly_vlp.testbed.Noise.reading_log_std`; computed by
    :func:`~firefly_vlp.localize.compiled.solve.ml_inputs_row`, which the compiled solves call too)."""
    from firefly_vlp.localize.compiled import solve  # numba: imported on first use

    power, usable, floor = solve_readings(testbed, power_w, usable)
    log_p, inv_sigma = np.empty(power.shape), np.empty(power.shape)
    solve.ml_inputs_rows(power, usable, floor, testbed.noise.log_std**2, log_p, inv_sigma)
    return log_p, inv_sigma


def solve_readings(
    testbed: Testbed, power_w: FloatArray, usable: np.ndarray
) -> tuple[FloatArray, np.ndarray, FloatArray]:
    """Readings (n, L) as the compiled solves take them: the powers, which are usable, and each
    reading's floor (:meth:`~firefly_vlp.testbed.Noise.reading_floor_w`), contiguous."""
    power = np.ascontiguousarray(power_w, dtype=float)
    floor = np.ascontiguousarray(testbed.noise.reading_floor_w(power))
    return power, np.ascontiguousarray(usable, dtype=bool), floor
