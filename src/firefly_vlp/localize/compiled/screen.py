"""The screen of a fix (:func:`~firefly_vlp.localize.base.screened_fixes`), compiled: how far
the forward model misses an epoch's readings at its fix, row by row (one row when streaming).
"""

from __future__ import annotations

import math

import numpy as np

from firefly_vlp.localize import base
from firefly_vlp.localize.compiled.barometer_screen import window_median
from firefly_vlp.localize.compiled.model import direct_power_w, expected_reading_w, jit, jitable, led_power

counts = jitable(base.counts)  # the readings that count towards a fix (base.measured's rule)


@jitable
def model_miss_rows(
    model: tuple,
    floor_w: float,
    power_w: np.ndarray,
    counted: np.ndarray,
    position_m: np.ndarray,
    check: np.ndarray,
    miss_out: np.ndarray,
) -> None:
    """For each row r with ``check[r]``: the median over the LEDs ``counted[r]`` of
    |log(P / E)|, P the reading and E the mean reading
    (:meth:`~firefly_vlp.testbed.Noise.expected_reading_w`) of the channel's power at the row's
    position, level receiver (infinite for an LED the model does not see and no floor lifts);
    NaN for the other rows.  Into ``miss_out`` (n,)."""
    up = np.array([0.0, 0.0, 1.0])
    n, n_leds = power_w.shape
    miss = np.empty(n_leds)
    for r in range(n):
        miss_out[r] = math.nan
        if not check[r]:
            continue
        k = 0
        for i in range(n_leds):
            if counted[r, i]:
                m = led_power(model, i, position_m[r, 0], position_m[r, 1], position_m[r, 2], up)[0]
                e = expected_reading_w(m, floor_w)
                miss[k] = abs(math.log(power_w[r, i] / e)) if e > 0 else math.inf
                k += 1
        if k:  # no miss is NaN (a counted reading is finite and > 0; E <= 0 or NaN gives inf)
            miss_out[r] = window_median(miss, 0, k)  # np.median's bits, for a fraction of np.sort's compile


@jit
def screen_rows(
    model: tuple,
    floor_w: float,
    power_w: np.ndarray,
    usable: np.ndarray,
    position_m: np.ndarray,
    room_m: np.ndarray,
    margin_m: float,
    max_log_miss: float,
    fix_out: np.ndarray,
) -> None:
    """:func:`~firefly_vlp.localize.base.screened_fixes` row by row: each row's position
    (n, 3) into ``fix_out``, or NaN where it lies outside the room (0..``room_m`` (3,)) by more
    than ``margin_m``, fewer than three of the ``usable`` readings (n, L) count
    (:func:`~firefly_vlp.localize.base.counts`, of their line-of-sight parts), or the forward
    model misses those (:func:`model_miss_rows`) by more than ``max_log_miss`` (in log)."""
    n, n_leds = usable.shape
    diffuse = model[8]
    counted = np.empty((n, n_leds), dtype=np.bool_)
    for r in range(n):
        for i in range(n_leds):
            counted[r, i] = counts(usable[r, i], direct_power_w(power_w[r, i], diffuse[i]), floor_w)
    good = np.zeros(n, dtype=np.bool_)
    for r in range(n):
        inside = True
        for k in range(3):
            p = position_m[r, k]
            if not (p >= -margin_m and p <= room_m[k] + margin_m):  # NaN is outside
                inside = False
        readings = 0
        for i in range(n_leds):
            readings += counted[r, i]
        good[r] = inside and readings >= 3
    miss = np.empty(n)
    model_miss_rows(model, floor_w, power_w, counted, position_m, good, miss)
    for r in range(n):
        keep = good[r] and not miss[r] > max_log_miss
        for k in range(3):
            fix_out[r, k] = position_m[r, k] if keep else math.nan


@jit
def hold_rows(
    fix_m: np.ndarray,
    flagged: np.ndarray,
    before_m: np.ndarray,
    held_out: np.ndarray,
    status_out: np.ndarray,
) -> None:
    """Hold the last fix over the rows (n, 3) without one (a NaN), causal; from ``before_m``
    (3,), the last fix before these rows (NaN: none yet), until the first.  Into ``held_out``
    (n, 3) and ``status_out`` (n,), the index in :data:`~firefly_vlp.localize.base.STATUSES`:
    0 ok, 1 degraded (a fix where ``flagged`` (n,)), 2 held, 3 none."""
    last0, last1, last2 = before_m[0], before_m[1], before_m[2]
    have = not math.isnan(last0)
    for r in range(fix_m.shape[0]):
        x, y, z = fix_m[r, 0], fix_m[r, 1], fix_m[r, 2]
        if math.isfinite(x) and math.isfinite(y) and math.isfinite(z):
            last0, last1, last2, have = x, y, z, True
            status_out[r] = 1 if flagged[r] else 0
        else:
            status_out[r] = 2 if have else 3
        held_out[r, 0], held_out[r, 1], held_out[r, 2] = last0, last1, last2
