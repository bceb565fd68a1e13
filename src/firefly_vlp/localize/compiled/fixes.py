"""Firefly's fixes from its fused heights, compiled in one call: steps 2 and 3
(:func:`.solve.trilaterate_rows`), the screen of each fix and the hold of the last one
(:func:`.screen.screen_rows`, :func:`.screen.hold_rows`), row by row (one row when streaming).

The same kernels the Python parts call one after another
(:func:`~firefly_vlp.localize.firefly_fix.trilaterate_twice`,
:func:`~firefly_vlp.localize.base.screened_estimates`), in one call: a streamed epoch spent
most of its time in the Python and numpy between them, on arrays of one row.
"""

from __future__ import annotations

import math

import numpy as np

from firefly_vlp.localize.compiled.model import jit
from firefly_vlp.localize.compiled.screen import hold_rows, screen_rows
from firefly_vlp.localize.compiled.solve import trilaterate_rows


@jit
def fix_rows(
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
    before_evals: np.ndarray,
    screen_model: tuple,
    floor_w: float,
    room_m: np.ndarray,
    margin_m: float,
    max_log_miss: float,
    flagged: np.ndarray,
    before_m: np.ndarray,
    held_out: np.ndarray,
    status_out: np.ndarray,
    evals_out: np.ndarray,
) -> None:
    """Per row (n): the 2D fix at height ``z`` (:func:`.solve.trilaterate_rows`, its
    arguments), the position (x, y, z) a fix where all three are finite, its evaluations
    ``before_evals`` plus the solve's (0 where no fix) into ``evals_out``; then screened
    (:func:`.screen.screen_rows` with ``screen_model`` and the arguments after it) and held
    (:func:`.screen.hold_rows`: ``flagged`` (n,), ``before_m`` (3,)) into ``held_out`` (n, 3)
    and ``status_out`` (n,)."""
    n = power.shape[0]
    xy = np.full((n, 2), math.nan)
    evals = np.ones(n, dtype=np.int64)
    cost = np.full(n, math.nan)
    trilaterate_rows(
        model,
        power,
        usable,
        floor,
        log_var,
        z,
        attitude,
        tilted,
        level_iterations,
        max_iterations,
        tolerance_m,
        cost_tolerance,
        xy,
        evals,
        cost,
    )
    position = np.empty((n, 3))
    for r in range(n):
        x, y, h = xy[r, 0], xy[r, 1], z[r]
        position[r, 0], position[r, 1], position[r, 2] = x, y, h
        fixed = math.isfinite(x) and math.isfinite(y) and math.isfinite(h)
        evals_out[r] = before_evals[r] + evals[r] if fixed else 0
    fix = np.empty((n, 3))
    screen_rows(screen_model, floor_w, power, usable, position, room_m, margin_m, max_log_miss, fix)
    hold_rows(fix, flagged, before_m, held_out, status_out)
