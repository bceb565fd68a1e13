"""The screen of a fix (:func:`~firefly_vlp.localize.base.screened_fixes`), compiled: how far
the forward model misses an epoch's readings at its fix, row by row (one row when streaming).
"""

from __future__ import annotations

import math

import numpy as np

from firefly_vlp.localize.compiled.model import expected_reading_w, jit, led_power


@jit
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
        if k:
            ordered = np.sort(miss[:k])
            half = k // 2
            miss_out[r] = ordered[half] if k % 2 else (ordered[half - 1] + ordered[half]) / 2
