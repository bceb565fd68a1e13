"""The height filter's barometer screen (:mod:`~firefly_vlp.localize.height`; issue 11's
faults, beyond the paper), one raw reading at a time.

The barometer is screened sample by sample (:func:`screen_barometer`): a reading further than
``baro_fault_m`` from the median of the last readings taken in opens a *suspect spell* in
which readings are held out (the filter coasts on the acceleration: the barometer goes stale
after ``max_hold_s``).  ``baro_clear_after`` readings in a row back inside end it as a
transient (the propellers' spin-up dip on the pad, −1 to −1.8 m for 10-15 samples in every
real flight; a wild value); ``baro_step_after`` readings end it as a step in the barometer's
zero, which is then *re-anchored* (the step, a robust line through the spell's residuals
taken back to the window's middle, is taken off every later reading, so h_bar carries on
from where it was) if its level held, or as motion taken in as it reads if not (t3's and t7's
spin-up dips run straight into the climb).  While a spell is open eq. 7-8 do not pull toward
the barometer (k1 = k2 = 0).  The test is against the barometer's own recent readings rather
than against z (the screen does not depend on the filter's state): over the five samples'
0.25 s the drone climbs a few cm, and in the air the real flights t1-t4 (where the settings
were chosen; t5-t8 checked) stay within 0.81 m of that median (t3's fastest climb; the others
within 0.35 m).  The epochs of an open spell are flagged.  The
screen is armed ``baro_screen_after_s`` after the LEDs first give a trusted Indirect-H
height, once the drone is clear of the pad, at the first quiet second of the barometer.

Its settings are :class:`~firefly_vlp.localize.height.HeightFilterParams`'.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

if TYPE_CHECKING:
    from firefly_vlp.localize.height import HeightFilterParams


class BarometerScreen(NamedTuple):
    """What :func:`screen_barometer` makes of one reading: whether it is taken in, the reading
    in the re-anchored zero (m), and the screen's state after it (the window of readings taken
    in, offset, spell, cleared)."""

    accepted: bool
    reading_m: float
    window_m: tuple[float, ...]
    offset_m: float
    spell_m: tuple[float, ...]
    cleared: int


def screen_barometer(
    window_m: tuple[float, ...],
    offset_m: float,
    spell_m: tuple[float, ...],
    cleared: int,
    baro_m: float,
    params: HeightFilterParams,
    armed: bool = True,
    after_gap: bool = False,
) -> BarometerScreen:
    """The barometer's fault screen for one raw reading (see the module docstring).

    ``window_m``: the last readings taken in (re-anchored); ``offset_m``: the zero taken off
    readings; ``spell_m``, ``cleared``: the open suspect spell's residuals and its readings back
    inside in a row; ``armed``: whether the screen opens spells yet (:func:`arm_screen`);
    ``after_gap``: the previous reading is more than ``max_hold_s`` old (a gap in the stream,
    during which the drone moved: this reading is taken in and starts the window again).
    The one definition both the event functions and the batch form use.
    """
    reading = baro_m - offset_m
    if after_gap:
        return BarometerScreen(True, reading, (reading,), offset_m, (), 0)
    taken = (*window_m, reading)[-params.baro_average_samples :]  # the window if taken in
    if not window_m or not (armed or spell_m):
        return BarometerScreen(True, reading, taken, offset_m, (), 0)
    residual = reading - median(window_m)
    inside = abs(residual) <= params.baro_fault_m
    if not spell_m:
        if inside:
            return BarometerScreen(True, reading, taken, offset_m, (), 0)
        return BarometerScreen(False, reading, window_m, offset_m, (residual,), 0)
    spell = (*spell_m, residual)
    cleared = cleared + 1 if inside else 0
    if cleared >= params.baro_clear_after:  # a transient, over: this reading is taken in again
        return BarometerScreen(True, reading, taken, offset_m, (), 0)
    if len(spell) >= params.baro_step_after:
        # A step in the zero holds its level through the spell, but for the drone's own motion:
        # the residuals follow a line (Theil-Sen: robust to a wild reading), and the step is
        # that line back at the window's middle, which they are taken against (a descent of
        # 0.35 m/s had put a step measured by the spell's first readings 0.2 m off on t1).  A
        # spell whose level moved on (its halves' medians further apart than baro_fault_m: the
        # spin-up dip running into the take-off climb) was the air or the drone, and is taken
        # in as it reads: the window starts again from the spell's latest readings.
        half = len(spell) // 2
        step = _step_at(spell, -(len(window_m) + 1) / 2)
        if abs(median(spell[half:]) - median(spell[:half])) > params.baro_fault_m:
            reference = median(window_m)  # what the spell's residuals are taken against
            window = tuple(r + reference for r in spell[-params.baro_average_samples :])
            return BarometerScreen(True, reading, window, offset_m, (), 0)
        window = (*window_m, reading - step)[-len(taken) :]
        return BarometerScreen(True, reading - step, window, offset_m + step, (), 0)
    return BarometerScreen(False, reading, window_m, offset_m, spell, cleared)


def arm_screen(
    recent_m: tuple[float, ...], armed: bool, baro_m: float, lit: bool, params: HeightFilterParams
) -> tuple[tuple[float, ...], bool]:
    """Whether the barometer screen opens spells from this raw reading on, and the readings it
    keeps until then: (recent readings, armed).

    Armed, once and for good, at the first reading ``baro_screen_after_s`` after the first
    trusted Indirect-H height (``lit``: the LEDs seen well, the drone off the pad) at which the
    last ``baro_step_after`` readings all lie within ``baro_fault_m`` of their median: a quiet
    barometer, not in the middle of the spin-up dip (armed during the dip, the screen took its
    end for a step and held the height at the dip's level).
    """
    if armed:
        return (), True
    recent = (*recent_m, baro_m)[-params.baro_step_after :]
    if lit and len(recent) == params.baro_step_after:
        centre = median(recent)
        if max(abs(r - centre) for r in recent) <= params.baro_fault_m:
            return (), True
    return recent, False


def median(values: tuple[float, ...]) -> float:
    """``float(np.median(values))`` of a short tuple, bit for bit (the middle value, or the mean
    of the two middle ones; NaN if any is), without numpy's per-call cost: the screens call it
    for every barometer reading."""
    if any(v != v for v in values):
        return math.nan
    ordered = sorted(values)
    half = len(ordered) // 2
    return ordered[half] if len(ordered) % 2 else (ordered[half - 1] + ordered[half]) / 2


def _step_at(residuals: tuple[float, ...], k: float) -> float:
    """The Theil-Sen line through ``residuals`` (one per sample, indices 0, 1, ...) at index ``k``."""
    r = np.asarray(residuals)
    i, j = np.triu_indices(len(r), 1)
    slope = float(np.median((r[j] - r[i]) / (j - i)))
    return float(np.median(r - slope * np.arange(len(r)))) + slope * k
