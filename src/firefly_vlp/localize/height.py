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
Indirect-H height in and reports z).  These functions are the filter's one definition: Firefly's
streaming form (:class:`~firefly_vlp.localize.firefly.FireflyStream`) calls them as samples
arrive, and its batch path is the same form replayed over the log's event stream
(:func:`~firefly_vlp.localize.streaming.replay`, in :data:`~firefly_vlp.log.EVENT_ORDER`).  A
sample at the same time as an epoch is used by it (causal: ≤ t).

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
* The barometer is screened sample by sample (:mod:`~firefly_vlp.localize.barometer_screen`)
  against the height the filter carries on without it: a reading that disagrees with the
  accelerometer opens a *suspect spell* in which readings are held out (eq. 7-8 do not pull
  toward the barometer, k1 = k2 = 0), ended as a transient, as motion, or as a step in the
  barometer's zero, after which the spell's samples are *replayed* from the state before it
  with the barometer re-anchored (:func:`_replayed`).  The epochs of an open spell are flagged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

from firefly_vlp.errors import InputError
from firefly_vlp.localize.barometer_screen import arm_screen, screen_barometer
from firefly_vlp.localize.inputs import InputParams, debias, implausible, is_fresh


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


def fault_suspected(state: HeightFilterState, t_s: float, params: HeightFilterParams) -> bool:
    """Is a sensor fault suspected at ``t_s``: a barometer spell open, or an implausible
    acceleration within ``max_hold_s``?  (The epoch's fix is then "degraded".)"""
    return bool(state.baro_spell_m) or is_fresh(t_s, state.acc_fault_t_s, params.max_hold_s)


def stale_times(state: HeightFilterState, t_s: float, params: HeightFilterParams) -> list[float]:
    """The times in (state's time, ``t_s``) at which a held input goes stale, in order.

    A step that crosses one is split there, so that a gap in every stream (a radio drop-out)
    integrates the last inputs for ``max_hold_s`` only, not for the whole gap.
    """
    ends = (state.acc_t_s + params.max_hold_s, state.baro_t_s + params.max_hold_s)
    return sorted(end for end in ends if state.t_s < end < t_s)  # NaN compares False


def _advanced(state: HeightFilterState, t_s: float, params: HeightFilterParams) -> tuple[float, float]:
    """Height and vertical speed carried from the state's time to ``t_s`` (eq. 7-8), with the
    inputs held: the acceleration and gains, zero for inputs gone stale (:func:`is_fresh`), and no
    pull toward the barometer while a suspect spell holds it out; the step split where one goes
    stale (:func:`stale_times`)."""
    z, v, t = state.z_m, state.v_mps, state.t_s
    if not (math.isfinite(z) and math.isfinite(t)):
        return z, v
    hold = params.max_hold_s
    acc_until, baro_until = state.acc_t_s + hold, state.baro_t_s + hold
    ends: tuple[float, ...] = (t_s,)
    if t < acc_until < t_s or t < baro_until < t_s:  # NaN compares False
        ends = (*stale_times(state, t_s, params), t_s)
    h_bar, a_held, spell = state.h_bar_m, state.a_z_mps2, bool(state.baro_spell_m)
    for end in ends:
        a = a_held if t < acc_until else 0.0  # is_fresh, written out: once per sample
        k1, k2 = params.gains if t < baro_until and not spell else (0.0, 0.0)
        dt = end - t
        e = h_bar - z
        z, v = z + v * dt + k1 * e * dt + (k2 * e + a) * dt * dt / 2, v + (k2 * e + a) * dt  # (eq. 7, 8)
        t = end
    return z, v


#: The kinds of the events a spell's replay keeps (:func:`_recorded`).
ACCELERATION, ATTITUDE, BAROMETER, EPOCH = 0, 1, 2, 3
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


