"""The height filter's barometer screen, compiled (:mod:`~firefly_vlp.localize.barometer_screen`
describes it): the screen of one raw reading, its arming, and the robust statistics they use
(a median, the Theil-Sen step), on the filter's state row (:mod:`.height_state`)."""

from __future__ import annotations

import math

import numpy as np

from firefly_vlp.localize.compiled.height_state import (
    BARO_ARMED,
    BARO_CLEARED,
    BARO_OFFSET,
    N_RECENT,
    N_SPELL,
    N_WINDOW,
    N_ZEROS,
    P_AVERAGE_N,
    P_CLEAR_AFTER,
    P_FAULT,
    P_STEP_AFTER,
    push_window,
    window_starts,
)
from firefly_vlp.localize.compiled.model import jit, jitable


@jitable
def window_median(values: np.ndarray, start: int, n: int) -> float:
    """``float(np.median(values[start : start + n]))``, bit for bit (the middle value, or the
    mean of the two middle ones; NaN if any is)."""
    ordered = np.empty(n)
    for i in range(n):  # insertion sort: the windows are short (a spell's slopes, 190, the longest)
        v = values[start + i]
        if v != v:
            return math.nan
        j = i
        while j > 0 and ordered[j - 1] > v:
            ordered[j] = ordered[j - 1]
            j -= 1
        ordered[j] = v
    half = n // 2
    return ordered[half] if n % 2 else (ordered[half - 1] + ordered[half]) / 2


#: :func:`window_median` with an entry from Python (its bit-for-bit test against ``np.median``).
median = jit(window_median)


@jitable
def step_at(residuals: np.ndarray, k: float) -> float:
    """The Theil-Sen line through ``residuals`` (one per sample, indices 0, 1, ...) at index ``k``."""
    n = len(residuals)
    slopes = np.empty(n * (n - 1) // 2)
    p = 0
    for i in range(n):
        for j in range(i + 1, n):
            slopes[p] = (residuals[j] - residuals[i]) / (j - i)
            p += 1
    slope = window_median(slopes, 0, len(slopes))
    detrended = np.empty(n)
    for i in range(n):
        detrended[i] = residuals[i] - slope * i
    return window_median(detrended, 0, n) + slope * k


@jitable
def arm_screen(s: np.ndarray, baro_m: float, lit: bool, params: np.ndarray) -> bool:
    """Whether the barometer screen opens spells from this raw reading on (updating the readings
    it keeps until then): armed, once and for good, at the first reading after ``lit`` (
    ``baro_screen_after_s`` after the first trusted Indirect-H height) at which the last
    ``baro_step_after`` readings all lie within ``baro_fault_m`` of their median."""
    if s[BARO_ARMED]:
        return True
    recent = window_starts(params)[4]
    m = int(params[P_STEP_AFTER])
    push_window(s, N_RECENT, recent, m, baro_m)
    if lit and int(s[N_RECENT]) == m:
        centre = window_median(s, recent, m)
        spread = abs(s[recent] - centre)  # Python's max: the first of equals, NaN only first
        for k in range(1, m):
            d = abs(s[recent + k] - centre)
            if d > spread:
                spread = d
        if spread <= params[P_FAULT]:
            s[N_RECENT] = 0
            s[BARO_ARMED] = 1.0
            return True
    return False


@jitable
def _take_reading(s: np.ndarray, reading: float, zero: float, known: bool, params: np.ndarray) -> None:
    """The window if the reading is taken in: ``reading`` appended to the window, its ``zero``
    to theirs (or theirs emptied, if the zero is not known)."""
    window, zeros = window_starts(params)[:2]
    n = int(params[P_AVERAGE_N])
    push_window(s, N_WINDOW, window, n, reading)
    if known:
        push_window(s, N_ZEROS, zeros, n, zero)
    else:
        s[N_ZEROS] = 0


@jit
def screen_barometer(
    s: np.ndarray, baro_m: float, z_m: float, armed: bool, after_gap: bool, params: np.ndarray
) -> tuple[bool, float]:
    """The barometer's fault screen for one raw reading (see
    :mod:`~firefly_vlp.localize.barometer_screen`), against the filter's height ``z_m`` carried to
    it (NaN before the filter has started): the windows, offset, spell and its count of
    readings back inside updated in ``s``; returns (taken in, the reading in the re-anchored
    zero)."""
    window, zeros, spell, readings = window_starts(params)[:4]
    n, fault_m = int(params[P_AVERAGE_N]), params[P_FAULT]
    offset = s[BARO_OFFSET]
    reading = baro_m - offset
    zero = reading - z_m  # the barometer's zero against the filter's height
    known = math.isfinite(zero)
    if after_gap:  # the window starts again from this reading
        s[window], s[N_WINDOW] = reading, 1
        s[zeros], s[N_ZEROS] = zero, 1 if known else 0
        s[N_SPELL], s[BARO_CLEARED] = 0, 0
        return True, reading
    n_spell, n_zeros = int(s[N_SPELL]), int(s[N_ZEROS])
    if not (n_zeros and known) or not (armed or n_spell):
        _take_reading(s, reading, zero, known, params)
        s[N_SPELL], s[BARO_CLEARED] = 0, 0
        return True, reading
    reference = window_median(s, zeros, n_zeros)
    residual = zero - reference  # the reading against the height the accelerometer carried on
    inside = abs(residual) <= fault_m
    if not n_spell:
        if inside:
            _take_reading(s, reading, zero, known, params)
            s[BARO_CLEARED] = 0
            return True, reading
        s[spell], s[readings], s[N_SPELL], s[BARO_CLEARED] = residual, reading, 1, 0
        return False, reading
    s[spell + n_spell], s[readings + n_spell] = residual, reading
    n_spell += 1
    cleared = s[BARO_CLEARED] + 1 if inside else 0.0
    if cleared >= params[P_CLEAR_AFTER]:  # a transient, over: this reading is taken in again
        _take_reading(s, reading, zero, known, params)
        s[N_SPELL], s[BARO_CLEARED] = 0, 0
        return True, reading
    if n_spell >= params[P_STEP_AFTER]:
        # A step in the zero holds its level against the accelerometer's height, but for the
        # coasting's slow drift: the residuals follow a line (Theil-Sen: robust to a wild
        # reading), and the step is that line at the spell's first reading, before the coasting
        # drifted.  A spell whose level moved on (its halves' medians further apart than
        # baro_fault_m: the spin-up dip running into the take-off climb) was the air or the
        # drone, and is taken in as it reads: the window starts again from its latest readings.
        half = n_spell // 2
        s[N_SPELL], s[BARO_CLEARED] = 0, 0
        if abs(window_median(s, spell + half, n_spell - half) - window_median(s, spell, half)) > fault_m:
            kept = min(n, n_spell)
            for k in range(kept):
                s[window + k] = s[readings + n_spell - kept + k]
                s[zeros + k] = s[spell + n_spell - kept + k] + reference
            s[N_WINDOW], s[N_ZEROS] = kept, kept
            return True, reading
        step = step_at(s[spell : spell + n_spell], 0.0)
        _take_reading(s, reading - step, zero - step, known, params)
        s[BARO_OFFSET] = offset + step
        return True, reading - step
    s[N_SPELL], s[BARO_CLEARED] = n_spell, cleared
    return False, reading
