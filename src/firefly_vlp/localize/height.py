"""Firefly step 1: height from barometer and vertical acceleration (paper §III-A).

A second-order complementary filter: the barometer height h_bar enters through a low-pass, the
world-frame vertical acceleration a_z through a double integration (high-pass).  Over a time
step dt, with e = h_bar − z::

    z  ← z + v·dt + k1·e·dt + (k2·e + a_z)·dt²/2                                 (eq. 7)
    v  ← v + (k2·e + a_z)·dt                                                      (eq. 8)

The barometer's zero drift is pulled toward the Indirect-H height h_ih with a small weight ε at
each barometer sample, only while the drone is nearly level (|roll|, |pitch| < gate), since
Indirect-H assumes a level receiver::

    h_bar ← (h_bar + Δbaro)·(1 − ε) + ε·h_ih     if level and h_ih is known        (eq. 9)
    h_bar ← h_bar + Δbaro                         otherwise

Δbaro is the change of the barometer's trailing moving average.  The accelerometer bias is the
running mean of the first samples (causal: at any time only samples already seen count).

The filter is event-driven and its recursive state is explicit: a :class:`HeightFilterState`
(a handful of numbers and the barometer window, so O(1) memory however long the flight) and
one pure function per kind of event, each stepping eq. 7-8 from the state's time to the event's
with the latest inputs held and then taking the event in: :func:`on_acceleration`,
:func:`on_attitude`, :func:`on_barometer` and :func:`on_epoch` (a power epoch: takes the
Indirect-H height in and reports z).  The streaming localizers
(:mod:`~firefly_vlp.localize.streaming`) call these functions as samples arrive, in
:func:`event_order`.  The batch path, :func:`~firefly_vlp.localize.height_scan.fuse_height`,
runs the same filter over a whole log as one product of linear maps.  A sample at the same time
as an epoch is used by it (causal: ≤ t).

Robustness, beyond the paper (see :class:`HeightFilterParams`): the debiased acceleration is
clipped at ``max_acceleration_mps2``, and an input is held for ``max_hold_s`` only: after that
the acceleration counts as zero and the barometer stops pulling (k1 = k2 = 0), a step being
split where an input goes stale (:func:`stale_times`).  So a gap in a stream, or in all of them,
neither integrates a stale acceleration nor pulls toward a stale barometer.

Faults, beyond the paper (see :class:`HeightFilterParams`; tested on the real flights t1 and t3
with a ±1 m barometer step and a 0.5 s 50 g burst):

* A vertical acceleration beyond ``implausible_acceleration_mps2`` (3 g; a Crazyflie's thrust
  gives at most about 1 g, the real flights stay below 0.75 g in the air) is a knock or a
  sensor fault: it is not taken in at all (neither integrated nor counted in the bias), and the
  epochs within ``max_hold_s`` of it are flagged (:func:`fault_suspected`).
* The barometer is screened sample by sample (:func:`screen_barometer`) against the height the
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
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.localize.inputs import InputParams, debias, implausible, is_fresh
from firefly_vlp.testbed import FloatArray


@dataclass(frozen=True, kw_only=True)
class HeightFilterParams(InputParams):
    """Complementary filter and drift-correction settings (paper's defaults).

    The accelerometer's bias, clip, fault and stale-input rules and their parameters
    (``acc_bias_samples``, ``max_acceleration_mps2``, ``max_hold_s``,
    ``implausible_acceleration_mps2``) are :class:`~firefly_vlp.localize.inputs.InputParams`,
    shared with fusion; without fresh barometer samples eq. 7-8 stop pulling toward the stale
    h_bar after ``max_hold_s`` too.
    """

    gains: tuple[float, float] = (1.4, 1.0)
    epsilon: float = 0.003
    tilt_gate_deg: float = 3.0
    baro_average_samples: int = 5
    #: Faults (see the module docstring): a barometer reading this far (m) from the median of
    #: the last ``baro_average_samples`` readings taken in opens a suspect spell, ended as a
    #: transient by ``baro_clear_after`` readings in a row back inside it or, after
    #: ``baro_step_after`` readings (1 s at the real logs' 20 Hz), as a step in the barometer's
    #: zero (re-anchored).  Chosen on the real flights t1-t4, checked on t5-t8.
    baro_fault_m: float = 0.5
    baro_clear_after: int = 3
    baro_step_after: int = 20
    #: The screen opens spells only this long (s) after the first trusted Indirect-H height
    #: and once the barometer is quiet (:func:`arm_screen`): before, the spin-up dip runs into
    #: the take-off climb on t3 and t7 (the readings rise at 2 m/s out of it), which no test of
    #: the readings alone tells from a step.  A step on the pad is left to the drift correction
    #: (eq. 9).
    baro_screen_after_s: float = 2.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not all(g > 0 for g in self.gains):
            raise InputError(f"height filter gains must be positive, got {self.gains}")
        if not 0 <= self.epsilon < 1:
            raise InputError(f"height filter epsilon must be in [0, 1), got {self.epsilon}")
        if self.baro_average_samples < 1:
            raise InputError("height filter sample counts must be at least 1")
        if not self.baro_fault_m > 0:
            raise InputError("height filter baro_fault_m must be positive")
        if not 1 <= self.baro_clear_after < self.baro_step_after:
            raise InputError("height filter needs 1 <= baro_clear_after < baro_step_after")


class HeightFilterState(NamedTuple):
    """The height filter between two events (SI units; NaN where not known yet).

    An immutable record, replaced (not modified) by each event function.  (A named tuple rather
    than a frozen dataclass: it is rebuilt once per sample, and building a tuple is cheaper.)
    """

    #: Time of the last event taken in (s, log clock).
    t_s: float
    #: Fused height (m, testbed frame) and vertical speed (m/s) at ``t_s``.
    z_m: float
    v_mps: float
    #: Drift-corrected barometer height (m, testbed frame).
    h_bar_m: float
    #: Latest debiased vertical acceleration (m/s²), held between samples.
    a_z_mps2: float
    #: Whether the latest attitude sample was inside the tilt gate.
    level: bool
    #: Latest Indirect-H height (m).
    h_ih_m: float
    #: The last ``baro_average_samples`` barometer readings (m) and their previous mean.
    baro_window_m: tuple[float, ...]
    baro_average_m: float
    #: Sum and count of the first ``acc_bias_samples`` vertical accelerations (the bias).
    acc_bias_sum_mps2: float
    acc_bias_count: int
    #: Times of the latest acceleration and barometer samples taken in (s; NaN before the first).
    acc_t_s: float
    baro_t_s: float
    #: Faults: the time of the latest implausible acceleration (s; NaN if none yet), the
    #: barometer's re-anchored zero (m, taken off every reading), and the residuals (m) of
    #: the open suspect spell (empty if none) with its count of readings back inside in a row.
    acc_fault_t_s: float = math.nan
    baro_offset_m: float = 0.0
    baro_spell_m: tuple[float, ...] = ()
    baro_cleared: int = 0
    #: The zeros (reading − z) of the readings in ``baro_window_m``, and the open spell's readings.
    baro_zeros_m: tuple[float, ...] = ()
    baro_spell_readings_m: tuple[float, ...] = ()
    #: While a spell is open: the state before its first reading, then the events taken in
    #: since, (kind, time, values...), taken in again once the spell ends as a step (re-anchored).
    baro_replay: tuple[Any, ...] = ()
    #: Time of the first epoch with a trusted Indirect-H height (s; NaN before): arms the screen.
    lit_t_s: float = math.nan
    #: Whether the screen is armed, and the raw readings it keeps until it is (:func:`arm_screen`).
    baro_armed: bool = False
    baro_recent_m: tuple[float, ...] = ()
    #: Time of the latest barometer reading, taken in or not (s; NaN before the first).
    baro_seen_t_s: float = math.nan


def initial_state(takeoff_height_m: float | None = None) -> HeightFilterState:
    """The filter before any sample: started at the take-off height when it is known.

    Otherwise it starts at the first Indirect-H height an epoch brings (see :func:`on_epoch`).
    """
    nan = math.nan
    if takeoff_height_m is None:
        z, v = nan, nan
    else:
        z, v = float(takeoff_height_m), 0.0
    return HeightFilterState(nan, z, v, z, 0.0, False, nan, (), nan, 0.0, 0, nan, nan)


def implausible_acceleration(a_mps2: Any, params: HeightFilterParams) -> Any:
    """Is a raw vertical acceleration sample (m/s²) beyond what the drone can do (a fault)?
    (A float, or an array of samples: the batch form screens a stream at once.)"""
    return implausible(a_mps2, params)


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
    reference = _median(zeros_m)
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
        if abs(_median(spell[half:]) - _median(spell[:half])) > params.baro_fault_m:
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
        centre = _median(recent)
        if max(abs(r - centre) for r in recent) <= params.baro_fault_m:
            return (), True
    return recent, False


def _median(values: tuple[float, ...]) -> float:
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


def fault_suspected(state: HeightFilterState, t_s: float, params: HeightFilterParams) -> bool:
    """Is a sensor fault suspected at ``t_s``: a barometer spell open, or an implausible
    acceleration within ``max_hold_s``?  (The epoch's fix is then "degraded".)"""
    return bool(state.baro_spell_m) or is_fresh(t_s, state.acc_fault_t_s, params.max_hold_s)


def held_inputs(state: HeightFilterState, params: HeightFilterParams) -> tuple[float, tuple[float, float]]:
    """The acceleration and gains eq. 7-8 use from the state's time on: zero for inputs gone
    stale, and no pull toward the barometer while a suspect spell holds it out."""
    fresh_acc = is_fresh(state.t_s, state.acc_t_s, params.max_hold_s)
    fresh_baro = is_fresh(state.t_s, state.baro_t_s, params.max_hold_s) and not state.baro_spell_m
    return (state.a_z_mps2 if fresh_acc else 0.0), (params.gains if fresh_baro else (0.0, 0.0))


def stale_times(state: HeightFilterState, t_s: float, params: HeightFilterParams) -> list[float]:
    """The times in (state's time, ``t_s``) at which a held input goes stale, in order.

    A step that crosses one is split there, so that a gap in every stream (a radio drop-out)
    integrates the last inputs for ``max_hold_s`` only, not for the whole gap.
    """
    ends = (state.acc_t_s + params.max_hold_s, state.baro_t_s + params.max_hold_s)
    return sorted(end for end in ends if state.t_s < end < t_s)  # NaN compares False


def _advanced(state: HeightFilterState, t_s: float, params: HeightFilterParams) -> tuple[float, float]:
    """Height and vertical speed carried from the state's time to ``t_s``, inputs held (eq. 7-8)."""
    if not (math.isfinite(state.z_m) and math.isfinite(state.t_s)):
        return state.z_m, state.v_mps
    for end in (*stale_times(state, t_s, params), t_s):
        a, (k1, k2) = held_inputs(state, params)
        z, v, dt = state.z_m, state.v_mps, end - state.t_s
        e = state.h_bar_m - z
        z, v = z + v * dt + k1 * e * dt + (k2 * e + a) * dt * dt / 2, v + (k2 * e + a) * dt  # (eq. 7, 8)
        state = state._replace(t_s=end, z_m=z, v_mps=v)
    return state.z_m, state.v_mps


#: At most this many events are kept for a spell's replay (a barometer that stops mid-spell):
#: past it the spell, if it ends as a step, is re-anchored from the coasting state instead.
MAX_REPLAY_EVENTS = 4096


def _recorded(state: HeightFilterState, event: tuple[Any, ...]) -> HeightFilterState:
    """``state`` with ``event`` kept for the open spell's replay (if one is open and not full)."""
    if not state.baro_replay:
        return state
    if len(state.baro_replay) > MAX_REPLAY_EVENTS:
        return state._replace(baro_replay=())
    return state._replace(baro_replay=(*state.baro_replay, event))


def _replayed(replay: tuple[Any, ...], offset_m: float, params: HeightFilterParams) -> HeightFilterState:
    """The state after a spell that ended as a step: the spell's events taken in again from the
    state before it, the barometer re-anchored (``offset_m``) from the spell's first reading on
    (causal: only samples already taken in; the spell's own fixes stay as they were, degraded)."""
    start, *events = replay
    state = start._replace(baro_offset_m=offset_m)
    for kind, t_s, *values in events:
        if kind == ACCELERATION:
            state = on_acceleration(state, t_s, values[0], params)
        elif kind == ATTITUDE:
            state = on_attitude(state, t_s, values[0], values[1], params)
        elif kind == BAROMETER:
            state = on_barometer(state, t_s, values[0], params)
        else:
            state = on_epoch(state, t_s, values[0], params, values[1])[0]
    return state


def on_acceleration(
    state: HeightFilterState, t_s: float, a_z_mps2: float, params: HeightFilterParams
) -> HeightFilterState:
    """Take in a raw vertical acceleration sample (m/s², world frame, gravity removed).

    An implausible one (:func:`implausible_acceleration`) is a fault: only its time is kept."""
    state = _recorded(state, (ACCELERATION, t_s, a_z_mps2))
    z, v = _advanced(state, t_s, params)
    if implausible_acceleration(a_z_mps2, params):
        return state._replace(t_s=t_s, z_m=z, v_mps=v, acc_fault_t_s=t_s)
    a_z, total, count = debias(state.acc_bias_sum_mps2, state.acc_bias_count, a_z_mps2, params)
    return state._replace(
        t_s=t_s, z_m=z, v_mps=v, a_z_mps2=a_z, acc_bias_sum_mps2=total, acc_bias_count=count, acc_t_s=t_s
    )


def on_attitude(
    state: HeightFilterState, t_s: float, roll_rad: float, pitch_rad: float, params: HeightFilterParams
) -> HeightFilterState:
    """Take in an attitude sample: it opens or closes the drift correction's tilt gate."""
    state = _recorded(state, (ATTITUDE, t_s, roll_rad, pitch_rad))
    z, v = _advanced(state, t_s, params)
    gate = math.radians(params.tilt_gate_deg)
    return state._replace(t_s=t_s, z_m=z, v_mps=v, level=abs(roll_rad) < gate and abs(pitch_rad) < gate)


def on_barometer(
    state: HeightFilterState, t_s: float, baro_m: float, params: HeightFilterParams
) -> HeightFilterState:
    """Take in a barometer altitude (m, any offset): its moving average's change, and eq. 9.

    Screened first (:func:`screen_barometer`): a reading held out leaves the filter coasting;
    a spell that ends as a step is replayed (:func:`_replayed`)."""
    before = state
    state = _recorded(state, (BAROMETER, t_s, baro_m))
    z, v = _advanced(state, t_s, params)
    lit = t_s >= state.lit_t_s + params.baro_screen_after_s  # False while lit_t_s is NaN
    recent, armed = arm_screen(state.baro_recent_m, state.baro_armed, baro_m, lit, params)
    after_gap = not is_fresh(t_s, state.baro_seen_t_s, params.max_hold_s)
    state = state._replace(baro_recent_m=recent, baro_armed=armed, baro_seen_t_s=t_s)
    screen = screen_barometer(
        state.baro_window_m,
        state.baro_zeros_m,
        state.baro_offset_m,
        state.baro_spell_m,
        state.baro_spell_readings_m,
        state.baro_cleared,
        baro_m,
        z,
        params,
        armed,
        after_gap,
    )
    if before.baro_spell_m and screen.offset_m != before.baro_offset_m and state.baro_replay:
        return _replayed(state.baro_replay, screen.offset_m, params)  # a step: re-anchored
    state = state._replace(
        baro_offset_m=screen.offset_m,
        baro_spell_m=screen.spell_m,
        baro_spell_readings_m=screen.spell_readings_m,
        baro_cleared=screen.cleared,
        baro_zeros_m=screen.zeros_m,
        baro_replay=state.baro_replay if screen.spell_m else (),
    )
    if not screen.accepted:
        if not before.baro_spell_m:  # a spell opens: what its replay starts from, and its first reading
            state = state._replace(baro_replay=(before, (BAROMETER, t_s, baro_m)))
        return state._replace(t_s=t_s, z_m=z, v_mps=v)
    window = screen.window_m
    average = sum(window) / len(window)
    prev = state.baro_average_m
    delta = average - prev if math.isfinite(prev) else 0.0
    h_bar = state.h_bar_m
    if math.isfinite(h_bar):
        h_bar += delta
        if state.level and math.isfinite(state.h_ih_m):
            h_bar = h_bar * (1 - params.epsilon) + params.epsilon * state.h_ih_m  # (eq. 9)
    return state._replace(
        t_s=t_s,
        z_m=z,
        v_mps=v,
        h_bar_m=h_bar,
        baro_window_m=window,
        baro_average_m=average,
        baro_t_s=t_s,
    )


def on_epoch(
    state: HeightFilterState,
    t_s: float,
    indirect_h_m: float,
    params: HeightFilterParams,
    ceiling_m: float,
) -> tuple[HeightFilterState, float]:
    """Take in a power epoch's Indirect-H height (NaN if none) and report the fused height.

    The height is clipped to [0, ``ceiling_m``]; it is NaN until the filter has started (at the
    take-off height, or else at the first finite Indirect-H height).
    """
    state = _recorded(state, (EPOCH, t_s, indirect_h_m, ceiling_m))
    z, v = _advanced(state, t_s, params)
    h_bar, h_ih = state.h_bar_m, state.h_ih_m
    if math.isfinite(indirect_h_m):
        h_ih = indirect_h_m
        if not math.isfinite(z):
            z, v, h_bar = h_ih, 0.0, h_ih
    lit = t_s if math.isnan(state.lit_t_s) and math.isfinite(indirect_h_m) else state.lit_t_s
    new = state._replace(t_s=t_s, z_m=z, v_mps=v, h_bar_m=h_bar, h_ih_m=h_ih, lit_t_s=lit)
    return new, (min(max(z, 0.0), ceiling_m) if math.isfinite(z) else math.nan)


#: Event kinds, in the order they are handled when time stamps tie (sensors before epochs).
ACCELERATION, ATTITUDE, BAROMETER, EPOCH = 0, 1, 2, 3


def event_order(
    acceleration_t_s: FloatArray,
    attitude_t_s: FloatArray,
    barometer_t_s: FloatArray,
    epoch_t_s: FloatArray,
    *more_t_s: FloatArray,
) -> tuple[np.ndarray, np.ndarray, FloatArray]:
    """The samples of the three sensor streams and the epochs merged in the order they are taken in.

    Returns kinds (m,) (``ACCELERATION``, ``ATTITUDE``, ``BAROMETER``, ``EPOCH``, then 4, 5, …
    for ``more_t_s``), each event's index (m,) in its own stream, and its time (m,): by time,
    and at equal times in that order of kinds.
    """
    streams = (acceleration_t_s, attitude_t_s, barometer_t_s, epoch_t_s, *more_t_s)
    times = np.concatenate([np.asarray(s, dtype=float) for s in streams])
    kinds = np.concatenate([np.full(len(s), k) for k, s in enumerate(streams)])
    index = np.concatenate([np.arange(len(s)) for s in streams])
    order = np.lexsort((kinds, times))
    return kinds[order], index[order], times[order]
