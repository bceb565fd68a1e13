"""Firefly's steps 2 and 3 (:mod:`~firefly_vlp.localize.firefly`): the 2D trilateration
twice at known heights (:func:`trilaterate_twice`), and the fixes from it screened, flagged and
held as estimates in one compiled call (:func:`fixed_estimates`, what a Firefly epoch ends with,
batch or streamed)."""

from __future__ import annotations

from typing import Any

import numpy as np

from firefly_vlp.localize.base import (
    Estimates,
    flagged_epochs,
    held_estimates,
    last_fix,
    screen_settings,
)
from firefly_vlp.localize.trilateration import (
    ML_COST_TOLERANCE,
    ML_MAX_ITERATIONS,
    ML_TOLERANCE_M,
    TINY_W,
    solve_readings,
)
from firefly_vlp.testbed import FloatArray, Testbed

#: Levenberg–Marquardt iterations of the level solve when the tilt-aware solve refines it.
LEVEL_START_ITERATIONS = 5


def trilaterate_twice(
    testbed: Testbed,
    power_w: FloatArray,
    usable: np.ndarray,
    z_m: FloatArray,
    attitude_rad: FloatArray | None,
) -> tuple[FloatArray, np.ndarray, FloatArray]:
    """Firefly steps 2 and 3 at known heights: (n, 2) positions, (n,) model evaluations, and
    (n,) the final solve's cost (the negative log-likelihood of the powers, up to a constant).

    Step 2: parallel-model distances (channel eq. 3), the linear start (eq. 5), the ML solve
    with a level receiver.  Step 3 (when ``attitude_rad`` (n, 3) is given): the ML solve with
    the tilt-aware model, started at step 2.  Rows without a fix are NaN.
    """
    from firefly_vlp.localize.compiled import model, solve  # numba: imported on first use

    z = np.ascontiguousarray(z_m, dtype=float)
    power, usable, floor = solve_readings(testbed, power_w, usable)
    n = len(z)
    tilted = attitude_rad is not None
    attitude = np.ascontiguousarray(attitude_rad, dtype=float) if tilted else np.zeros((n, 3))
    level_iterations = _level_iterations(tilted)
    xy, evals, cost = np.full((n, 2), np.nan), np.ones(n, dtype=np.int64), np.full(n, np.nan)
    # Per row: parallel-model ranges (channel eq. 3) at z, the linear start (eq. 5), the level ML
    # solve, the tilt-aware one from there (rows without a fix stay NaN).
    solve.trilaterate_rows(
        model.model_arrays(testbed, TINY_W),
        power,
        usable,
        floor,
        testbed.noise.log_std**2,
        z,
        attitude,
        tilted,
        level_iterations,
        ML_MAX_ITERATIONS,
        ML_TOLERANCE_M,
        ML_COST_TOLERANCE,
        xy,
        evals,
        cost,
    )
    return xy, evals, cost


def _level_iterations(tilted: bool) -> int:
    """The level solve's iterations: with a tilt pass to follow, it is only its starting point,
    and a few steps bring it into the tilted optimum's basin (converging it fully moved the final
    fixes by < 0.1 mm on the real flights and cost half the run time)."""
    return LEVEL_START_ITERATIONS if tilted else ML_MAX_ITERATIONS


def fixed_estimates(
    testbed: Testbed,
    t_s: FloatArray,
    power_w: FloatArray,
    usable: np.ndarray,
    z_m: FloatArray,
    attitude_rad: FloatArray | None,
    ih_evals: np.ndarray,
    degraded: np.ndarray,
    before_m: FloatArray | None,
) -> Estimates:
    """Steps 2 and 3 at the fused heights (n,) (:func:`trilaterate_twice`'s solves), each
    position (x, y, z) with its evaluations (Indirect-H's ``ih_evals`` and the solve's), then
    screened, flagged ``degraded`` (n,) or on weak geometry, and held from ``before_m``
    (:func:`~firefly_vlp.localize.base.screened_estimates`'s rules): one compiled call
    (:func:`~firefly_vlp.localize.compiled.fixes.fix_rows`)."""
    power, usable, floor = solve_readings(testbed, power_w, usable)
    n = len(power)
    tilted = attitude_rad is not None
    attitude = np.ascontiguousarray(attitude_rad, dtype=float) if tilted else np.zeros((n, 3))
    kernel, solve_model, log_var, (screen_model, floor_w, room, margin, max_log_miss) = _fix_settings(testbed)
    held, status, evals = np.empty((n, 3)), np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
    kernel(
        solve_model,
        power,
        usable,
        floor,
        log_var,
        np.ascontiguousarray(z_m, dtype=float),
        attitude,
        tilted,
        _level_iterations(tilted),
        ML_MAX_ITERATIONS,
        ML_TOLERANCE_M,
        ML_COST_TOLERANCE,
        np.ascontiguousarray(ih_evals, dtype=np.int64),
        screen_model,
        floor_w,
        room,
        margin,
        max_log_miss,
        flagged_epochs(testbed, usable, degraded),
        last_fix(before_m),
        held,
        status,
        evals,
    )
    return held_estimates(t_s, held, evals, usable, status)


def _fix_settings(
    testbed: Testbed,
) -> tuple[Any, tuple, float, tuple[tuple, float, FloatArray, float, float]]:
    """:func:`fixed_estimates`' kernel and what it takes from the testbed alone: the solve's
    model and σ², the screen's settings (kept for the last testbed, found by identity: a streamed
    epoch asks again for the same one)."""
    if _last_settings and _last_settings[0][0] is testbed:
        return _last_settings[0][1]
    from firefly_vlp.localize.compiled import fixes, model  # numba: imported on first use

    settings = (
        fixes.fix_rows,
        model.model_arrays(testbed, TINY_W),
        testbed.noise.log_std**2,
        screen_settings(testbed),
    )
    _last_settings[:] = [(testbed, settings)]
    return settings


#: :func:`_fix_settings`' last testbed and its settings.
_last_settings: list[tuple[Testbed, Any]] = []
