"""Indirect-H's height sweeps, compiled (:mod:`~firefly_vlp.localize.indirect_h`, eq. 3, 5, 6):
the exhaustive sweep and the fast (coarse, then fine) search, row by row."""

from __future__ import annotations

import math

import numpy as np

from firefly_vlp.localize.compiled.model import (
    anchor_squares,
    jit,
    jitable,
    parallel_distance,
    shouldered_distance,
    total_power_w,
)


@jitable
def _shouldered(
    scale: np.ndarray,
    heights: np.ndarray,
    reference: np.ndarray,
    anchors: np.ndarray,
    shoulders: np.ndarray,
    out: np.ndarray,
) -> bool:
    """One epoch's eq. 3 distances at each height (H,) into ``out`` (H, L) where an LED has a
    pattern shoulder (``shoulders`` (2, L): orders and shoulders): ``scale`` (L,) and
    ``reference`` (H, L) are then the LEDs' Lambertian part's, and each distance is refined from
    it (``channel.shouldered_distance``); the other LEDs' distance as it is, scale × reference.
    False (nothing written) where no LED has a shoulder: :func:`_sweep_row` takes scale and
    reference as they are."""
    shaped = False
    for i in range(shoulders.shape[1]):
        shaped = shaped or shoulders[1, i] != 0.0
    if not shaped:
        return False
    for k in range(heights.shape[0]):
        for i in range(shoulders.shape[1]):
            d = scale[i] * reference[k, i]
            if shoulders[1, i] != 0.0:
                d = shouldered_distance(d, shoulders[0, i], shoulders[1, i], heights[k] - anchors[i, 2])
            out[k, i] = d
    return True


@jitable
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


@jit
def sweep_rows(
    scale: np.ndarray,
    ok: np.ndarray,
    heights: np.ndarray,
    reference: np.ndarray,
    gain: np.ndarray,
    anchors: np.ndarray,
    shoulders: np.ndarray,
    cost_out: np.ndarray,
    xy_out: np.ndarray,
) -> None:
    """Indirect-H's sweep (:func:`~firefly_vlp.localize.indirect_h._sweep`, eq. 3, 5, 6), row by row.

    ``scale`` (n, L) eq. 3's distance per reference distance (0 for the LEDs that do not enter),
    ``ok`` (n, L) the LEDs that enter, ``heights`` (1 or n, H) with ``reference`` (1 or n, H, L)
    eq. 3 at the reference powers there, ``gain`` (n, 2, L) eq. 5's matrix per row, ``anchors``
    (L, 3), ``shoulders`` (2, L) the LEDs' orders and pattern shoulders (:func:`_shouldered`).
    Writes costs (n, H) (inf where there is no fix) and fixes (n, H, 2).
    """
    shared = heights.shape[0] == 1
    anchor_sq = anchor_squares(anchors)
    ones = np.ones(scale.shape[1])
    exact = np.empty(reference.shape[1:])
    for row in range(scale.shape[0]):
        h_row = 0 if shared else row
        shaped = _shouldered(scale[row], heights[h_row], reference[h_row], anchors, shoulders, exact)
        _sweep_row(
            ones if shaped else scale[row],
            ok[row],
            heights[h_row],
            exact if shaped else reference[h_row],
            gain[row],
            anchors,
            anchor_sq,
            cost_out[row],
            xy_out[row],
        )


@jit
def distance_scale_rows(
    model: tuple,
    power: np.ndarray,
    reference_height_m: float,
    reference: np.ndarray,
    keep: np.ndarray,
    scale_out: np.ndarray,
    ok_out: np.ndarray,
) -> None:
    """Each reading's eq. 3 distance per unit reference distance
    (:func:`~firefly_vlp.localize.indirect_h._distance_scale`), row by row: d(P, h0) / d(K, h0)
    for the powers (n, L) at ``reference_height_m`` h0, ``reference`` (L,) d(K, h0).  The LEDs
    that enter (into ``ok_out`` (n, L)) are those ``keep`` (1 or n, L) with a finite scale;
    ``scale_out`` (n, L) is 0 for the others."""
    shared = keep.shape[0] == 1
    for row in range(power.shape[0]):
        k_row = 0 if shared else row
        for i in range(power.shape[1]):
            s = parallel_distance(model, i, power[row, i], reference_height_m) / reference[i]
            ok = keep[k_row, i] and math.isfinite(s)
            ok_out[row, i] = ok
            scale_out[row, i] = s if ok else 0.0


@jit
def refinement_grid(
    model: tuple,
    grid: np.ndarray,
    offsets: np.ndarray,
    lowest_m: float,
    top_m: float,
    heights_out: np.ndarray,
    reference_out: np.ndarray,
) -> None:
    """The fast search's fine heights about every coarse height: ``grid`` (H,) plus ``offsets``
    (R,), clipped to [``lowest_m``, ``top_m``], into ``heights_out`` (H, R), and eq. 3 at the
    reference powers there into ``reference_out`` (H, R, L).  Built once per testbed and settings
    (:func:`~firefly_vlp.localize.indirect_h._sweep_setup`): the refinement at each fix then looks
    its heights up instead of inverting the channel at each of them again."""
    anchors = model[0]
    for k in range(grid.shape[0]):
        for r in range(offsets.shape[0]):
            h = min(max(grid[k] + offsets[r], lowest_m), top_m)
            heights_out[k, r] = h
            for i in range(anchors.shape[0]):
                reference_w = total_power_w(model[3][i], model[8][i])  # the reading of line of sight K_i
                reference_out[k, r, i] = parallel_distance(model, i, reference_w, h)


@jit
def fast_search_rows(
    anchors: np.ndarray,
    scale: np.ndarray,
    ok: np.ndarray,
    gain: np.ndarray,
    grid: np.ndarray,
    grid_reference: np.ndarray,
    refine: np.ndarray,
    refine_reference: np.ndarray,
    candidates: int,
    shoulders: np.ndarray,
    cost_out: np.ndarray,
    pos_out: np.ndarray,
) -> None:
    """Indirect-H's fast search (:mod:`~firefly_vlp.localize.indirect_h`), row by row: the coarse
    sweep over ``grid`` (H,) (eq. 3 at the reference powers there, (H, L)), then the fine sweep
    about each of the ``candidates`` lowest local minima of the coarse costs (ranked by cost, the
    lower height first where costs tie; the best one repeated where there are fewer) at the
    heights ``refine`` (H, R) holds for that coarse height (eq. 3 at the reference powers there,
    ``refine_reference`` (H, R, L): :func:`refinement_grid`); the lowest fine cost (the first
    where they tie).  ``anchors`` (L, 3); ``scale``, ``ok`` (n, L), ``gain`` (n, 2, L) and
    ``shoulders`` (2, L) as for :func:`sweep_rows`.  Writes the best cost (n,) and fix (n, 3)."""
    n_leds = anchors.shape[0]
    anchor_sq = anchor_squares(anchors)
    n_grid, n_refine = grid.shape[0], refine.shape[1]
    n_local = candidates * n_refine
    cost = np.empty(n_grid)
    xy = np.empty((n_grid, 2))
    key = np.empty(n_grid)
    picked = np.empty(candidates, dtype=np.int64)
    local = np.empty(n_local)
    local_reference = np.empty((n_local, n_leds))
    local_cost = np.empty(n_local)
    local_xy = np.empty((n_local, 2))
    ones = np.ones(n_leds)
    exact = np.empty((n_grid, n_leds))
    local_exact = np.empty((n_local, n_leds))
    for row in range(scale.shape[0]):
        shaped = _shouldered(scale[row], grid, grid_reference, anchors, shoulders, exact)
        row_scale = ones if shaped else scale[row]
        _sweep_row(
            row_scale,
            ok[row],
            grid,
            exact if shaped else grid_reference,
            gain[row],
            anchors,
            anchor_sq,
            cost,
            xy,
        )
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
            for r in range(n_refine):
                local[j * n_refine + r] = refine[picked[j], r]
                for i in range(n_leds):
                    local_reference[j * n_refine + r, i] = refine_reference[picked[j], r, i]
        if shaped:
            _shouldered(scale[row], local, local_reference, anchors, shoulders, local_exact)
        local_ref = local_exact if shaped else local_reference
        _sweep_row(row_scale, ok[row], local, local_ref, gain[row], anchors, anchor_sq, local_cost, local_xy)
        first = np.argmin(local_cost)
        cost_out[row] = local_cost[first]
        pos_out[row, 0], pos_out[row, 1], pos_out[row, 2] = (
            local_xy[first, 0],
            local_xy[first, 1],
            local[first],
        )
