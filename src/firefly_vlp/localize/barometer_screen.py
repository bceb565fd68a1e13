"""The height filter's barometer screen (:mod:`~firefly_vlp.localize.height`; issue 11's
faults, beyond the paper), one raw reading at a time.

The barometer is screened sample by sample (:func:`screen_barometer`) against the height the
filter carries on without it: each reading's *zero*, the reading less the filter's height z
at its time, is compared with the median zero of the last readings taken in.  Between two
readings z moves by the integrated acceleration (and a small pull toward the last barometer
level), so a drone that climbs or descends moves both alike and the zero stays put, to the
barometer's noise (a few cm sample to sample on the real logs); a zero further than
``baro_fault_m`` from it is the barometer disagreeing with the accelerometer, and opens a
*suspect spell* in which readings are held out: eq. 7-8 do not pull toward the barometer
(k1 = k2 = 0), so z is the accelerometer's alone and the spell's residuals are the
barometer against the accelerometer-integrated height.  ``baro_clear_after`` readings in a
row back inside end it as a transient (a wild value; the propellers' spin-up dip on the pad,
−1 to −1.8 m for 10-15 samples in every real flight); ``baro_step_after`` readings end it as
a step in the barometer's zero if its level held: the step, a robust line through the
spell's residuals taken back to its first reading (before the coasting drifted), is taken
off that reading and every later one, and the spell's samples are *replayed* from the state
before it with the barometer so re-anchored (:func:`_replayed`; causal, the spell's own fixes
stay degraded), so the filter leaves the spell as if the step had been taken off from its
start.  A spell whose level moved on is taken in as it reads (t3's and t7's spin-up dips run
straight into the climb).  The light-derived height does not vote: Indirect-H is off the
truth by −0.2 to −0.35 m with a spread of 0.25 m on t1-t4, too coarse to refine a step.
The epochs of an open spell are flagged.  The screen is armed ``baro_screen_after_s`` after
the LEDs first give a trusted Indirect-H height, once the drone is clear of the pad, at the
first quiet second of the barometer (armed on the pad, it read t7's slowly deepening spin-up
dip as a step and put t7's mean error at 74 cm instead of 25).
Settings chosen on the real flights t1-t4, checked on t5-t8 (steps of ±1 m injected every
second of each flight, both calibrations): against the screen on the barometer's own readings
it had before, the height over the 3 s after the step moves from the clean flight's by a mean
6.0 cm instead of 9.3 (t1-t4) and 8.1 instead of 8.6 (t5-t8), at most 22 cm instead of 89
and 67.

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
    in the re-anchored zero (m), and the screen's state after it: the window of readings taken
    in and their zeros (reading − z), the offset, the open spell's residuals and readings, and
    its count of readings back inside in a row."""

    accepted: bool
    reading_m: float
    window_m: tuple[float, ...]
    zeros_m: tuple[float, ...]
    offset_m: float
    spell_m: tuple[float, ...]
    spell_readings_m: tuple[float, ...]
    cleared: int


def screen_barometer(
    window_m: tuple[float, ...],
    zeros_m: tuple[float, ...],
    offset_m: float,
    spell_m: tuple[float, ...],
    spell_readings_m: tuple[float, ...],
    cleared: int,
    baro_m: float,
    z_m: float,
    params: HeightFilterParams,
    armed: bool = True,
    after_gap: bool = False,
) -> BarometerScreen:
    """The barometer's fault screen for one raw reading (see the module docstring).

    ``window_m``: the last readings taken in (re-anchored); ``zeros_m``: each one's zero, the
    reading less the filter's height at its time; ``offset_m``: the zero taken off readings;
    ``spell_m``, ``spell_readings_m``, ``cleared``: the open suspect spell's residuals and
    readings, and its readings back inside in a row; ``z_m``: the filter's height carried to
    this reading (eq. 7-8: while a spell is open, on the accelerometer alone), NaN before the
    filter has started (the reading is then taken in); ``armed``: whether the screen opens
    spells yet (:func:`arm_screen`); ``after_gap``: the previous reading is more than
    ``max_hold_s`` old (a gap in the stream, during which the drone moved: this reading is taken
    in and starts the window again).  The one definition the event functions and the batch form use.
    """
    n = params.baro_average_samples
    reading = baro_m - offset_m
    zero = reading - z_m  # the barometer's zero against the filter's height
    known = math.isfinite(zero)
    if after_gap:
        restart: tuple[float, ...] = (zero,) if known else ()
        return BarometerScreen(True, reading, (reading,), restart, offset_m, (), (), 0)
    taken = (*window_m, reading)[-n:]  # the window if taken in
    taken_zeros = (*zeros_m, zero)[-n:] if known else ()
    if not (zeros_m and known) or not (armed or spell_m):
        return BarometerScreen(True, reading, taken, taken_zeros, offset_m, (), (), 0)
    reference = median(zeros_m)
    residual = zero - reference  # the reading against the height the accelerometer carried on
    inside = abs(residual) <= params.baro_fault_m
    if not spell_m:
        if inside:
            return BarometerScreen(True, reading, taken, taken_zeros, offset_m, (), (), 0)
        return BarometerScreen(False, reading, window_m, zeros_m, offset_m, (residual,), (reading,), 0)
    spell, readings = (*spell_m, residual), (*spell_readings_m, reading)
    cleared = cleared + 1 if inside else 0
    if cleared >= params.baro_clear_after:  # a transient, over: this reading is taken in again
        return BarometerScreen(True, reading, taken, taken_zeros, offset_m, (), (), 0)
    if len(spell) >= params.baro_step_after:
        # A step in the zero holds its level against the accelerometer's height, but for the
        # coasting's slow drift: the residuals follow a line (Theil-Sen: robust to a wild
        # reading), and the step is that line at the spell's first reading, before the coasting
        # drifted.  A spell whose level moved on (its halves' medians further apart than
        # baro_fault_m: the spin-up dip running into the take-off climb) was the air or the
        # drone, and is taken in as it reads: the window starts again from its latest readings.
        half = len(spell) // 2
        if abs(median(spell[half:]) - median(spell[:half])) > params.baro_fault_m:
            zeros = tuple(r + reference for r in spell[-n:])
            return BarometerScreen(True, reading, readings[-n:], zeros, offset_m, (), (), 0)
        step = _step_at(spell, 0.0)
        window = (*window_m, reading - step)[-len(taken) :]
        zeros = (*zeros_m, zero - step)[-len(taken_zeros) :]
        return BarometerScreen(True, reading - step, window, zeros, offset_m + step, (), (), 0)
    return BarometerScreen(False, reading, window_m, zeros_m, offset_m, spell, readings, cleared)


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
