"""Firefly's height filter, compiled (:mod:`~firefly_vlp.localize.height`, eq. 7-9, and its
barometer screen, :mod:`~firefly_vlp.localize.barometer_screen`): its state in arrays, one
function per kind of event, and the event dispatch that the streaming form calls once per
sample and the batch replay calls over a whole event table.

These are the filter's one definition, on the arrays of :mod:`.height_state`; the barometer's
screen is :mod:`.barometer_screen`.

The IMU input rules are :mod:`~firefly_vlp.localize.inputs`' own functions, compiled from their
source (shared with fusion).
"""

from __future__ import annotations

import math

import numpy as np

from firefly_vlp.localize import inputs
from firefly_vlp.localize.compiled.barometer_screen import arm_screen, screen_barometer
from firefly_vlp.localize.compiled.height_state import (
    A_Z,
    ACC_BIAS_COUNT,
    ACC_BIAS_SUM,
    ACC_FAULT_T,
    ACC_T,
    ACCELERATION,
    ATTITUDE,
    BARO_AVERAGE,
    BARO_OFFSET,
    BARO_SEEN_T,
    BARO_T,
    BAROMETER,
    EPOCH,
    H_BAR,
    H_IH,
    LEVEL,
    LIT_T,
    MAX_REPLAY_EVENTS,
    N_SPELL,
    N_WINDOW,
    P_BIAS_N,
    P_CEILING,
    P_EPSILON,
    P_GATE,
    P_HOLD,
    P_IMPLAUSIBLE,
    P_K1,
    P_K2,
    P_MAX_ACC,
    P_SCREEN_AFTER,
    T,
    V,
    Z,
    copy_row,
    window_starts,
)
from firefly_vlp.localize.compiled.model import jit, jitable

debias_step = jitable(inputs.debias_step)
clip_acceleration = jitable(inputs.clip_acceleration)
is_fresh = jitable(inputs.is_fresh)
beyond = jitable(inputs.beyond)


@jitable
def advanced(s: np.ndarray, t_s: float, params: np.ndarray) -> tuple[float, float]:
    """Height and vertical speed carried from the state's time to ``t_s`` (eq. 7-8), with the
    inputs held: the acceleration and gains, zero for inputs gone stale (``is_fresh``), and no
    pull toward the barometer while a suspect spell holds it out; the step split where an input
    goes stale (``inputs.stale_split``, for the two inputs: the sorted stale times inside)."""
    z, v, t = s[Z], s[V], s[T]
    if not (math.isfinite(z) and math.isfinite(t)):
        return z, v
    hold = params[P_HOLD]
    acc_until, baro_until = s[ACC_T] + hold, s[BARO_T] + hold
    acc_inside = t < acc_until < t_s  # NaN compares False
    baro_inside = t < baro_until < t_s
    both = acc_inside and baro_inside
    first = min(acc_until, baro_until) if both else acc_until if acc_inside else baro_until
    second = max(acc_until, baro_until)
    n_ends = 2 if both else 1 if acc_inside or baro_inside else 0
    h_bar, a_held, spell = s[H_BAR], s[A_Z], s[N_SPELL] > 0
    for k in range(n_ends + 1):
        end = t_s if k == n_ends else first if k == 0 else second
        a = a_held if t < acc_until else 0.0
        fresh = t < baro_until and not spell
        k1 = params[P_K1] if fresh else 0.0
        k2 = params[P_K2] if fresh else 0.0
        dt = end - t
        e = h_bar - z
        z, v = z + v * dt + k1 * e * dt + (k2 * e + a) * dt * dt / 2, v + (k2 * e + a) * dt  # (eq. 7, 8)
        t = end
    return z, v


@jitable
def on_acceleration(s: np.ndarray, t_s: float, a_z_mps2: float, params: np.ndarray) -> None:
    """Take in a raw vertical acceleration sample (m/s², world frame, gravity removed).

    An implausible one is a fault: only its time is kept."""
    z, v = advanced(s, t_s, params)
    s[T], s[Z], s[V] = t_s, z, v
    if beyond(a_z_mps2, params[P_IMPLAUSIBLE]):
        s[ACC_FAULT_T] = t_s
        return
    debiased, total, count = debias_step(s[ACC_BIAS_SUM], s[ACC_BIAS_COUNT], a_z_mps2, params[P_BIAS_N])
    s[A_Z] = clip_acceleration(debiased, params[P_MAX_ACC])
    s[ACC_BIAS_SUM], s[ACC_BIAS_COUNT], s[ACC_T] = total, count, t_s


@jitable
def on_attitude(s: np.ndarray, t_s: float, roll_rad: float, pitch_rad: float, params: np.ndarray) -> None:
    """Take in an attitude sample: it opens or closes the drift correction's tilt gate."""
    z, v = advanced(s, t_s, params)
    gate = params[P_GATE]
    s[T], s[Z], s[V] = t_s, z, v
    s[LEVEL] = 1.0 if abs(roll_rad) < gate and abs(pitch_rad) < gate else 0.0


@jitable
def on_barometer(state: np.ndarray, t_s: float, baro_m: float, params: np.ndarray) -> tuple[bool, bool]:
    """Take in a barometer altitude (m, any offset): screened first (:func:`screen_barometer`),
    then its moving average's change, and eq. 9.  Returns (a spell opened: its replay starts
    here, with ``state[1]`` the state before it; a spell ended as a step: replay it)."""
    s = state[0]
    had_spell, old_offset = s[N_SPELL] > 0, s[BARO_OFFSET]
    if not had_spell:  # what a spell opened by this reading is replayed from
        copy_row(s, state[1])
    z, v = advanced(s, t_s, params)
    lit = t_s >= s[LIT_T] + params[P_SCREEN_AFTER]  # False while lit_t_s is NaN
    armed = arm_screen(s, baro_m, lit, params)
    after_gap = not is_fresh(t_s, s[BARO_SEEN_T], params[P_HOLD])
    s[BARO_SEEN_T] = t_s
    accepted, _ = screen_barometer(s, baro_m, z, armed, after_gap, params)
    s[T], s[Z], s[V] = t_s, z, v
    if not accepted:
        return not had_spell, False
    window = window_starts(params)[0]
    count = int(s[N_WINDOW])
    total = 0.0
    for k in range(count):
        total += s[window + k]
    average = total / count
    prev = s[BARO_AVERAGE]
    delta = average - prev if math.isfinite(prev) else 0.0
    h_bar = s[H_BAR]
    if math.isfinite(h_bar):
        h_bar += delta
        if s[LEVEL] and math.isfinite(s[H_IH]):
            h_bar = h_bar * (1 - params[P_EPSILON]) + params[P_EPSILON] * s[H_IH]  # (eq. 9)
    s[H_BAR], s[BARO_AVERAGE], s[BARO_T] = h_bar, average, t_s
    return False, had_spell and s[BARO_OFFSET] != old_offset  # a step: re-anchored


@jitable
def on_epoch(s: np.ndarray, t_s: float, indirect_h_m: float, params: np.ndarray) -> float:
    """Take in a power epoch's Indirect-H height (NaN if none) and report the fused height,
    clipped to [0, ceiling]; NaN until the filter has started (at the take-off height, or else
    at the first finite Indirect-H height)."""
    z, v = advanced(s, t_s, params)
    h_bar = s[H_BAR]
    if math.isfinite(indirect_h_m):
        s[H_IH] = indirect_h_m
        if not math.isfinite(z):
            z, v, h_bar = indirect_h_m, 0.0, indirect_h_m
        if math.isnan(s[LIT_T]):
            s[LIT_T] = t_s
    s[T], s[Z], s[V], s[H_BAR] = t_s, z, v, h_bar
    return min(max(z, 0.0), params[P_CEILING]) if math.isfinite(z) else math.nan


@jitable
def fault_suspected(s: np.ndarray, t_s: float, params: np.ndarray) -> bool:
    """Is a sensor fault suspected at ``t_s``: a barometer spell open, or an implausible
    acceleration within ``max_hold_s``?  (The epoch's fix is then "degraded".)"""
    return s[N_SPELL] > 0 or is_fresh(t_s, s[ACC_FAULT_T], params[P_HOLD])


@jit
def take(
    state: np.ndarray,
    record: np.ndarray,
    meta: np.ndarray,
    kind: int,
    t_s: float,
    value: float,
    other: float,
    params: np.ndarray,
) -> tuple[float, bool]:
    """Take in one event (``kind``; ``value``, ``other``: the vertical acceleration; roll and
    pitch; the barometer altitude; the epoch's Indirect-H height), in time order: for an epoch,
    (the fused height, whether a fault is suspected); (NaN, False) for the others.

    While a suspect spell is open its events are recorded; a spell that ends as a step is
    replayed from the state before it with the barometer re-anchored (causal: only events
    already taken in; the spell's own fixes stay as they were, degraded), which may open, and
    replay, a spell again.
    """
    if not meta[0]:
        meta[1], meta[2] = 0, 0
    row = meta[2]
    record[row, 0], record[row, 1], record[row, 2], record[row, 3] = kind, t_s, value, other
    meta[2] = row + 1
    cursor = row
    height, fault = math.nan, False
    s = state[0]
    while cursor < meta[2]:
        if meta[0] and cursor - meta[1] >= MAX_REPLAY_EVENTS:
            meta[0] = 0  # the replay grew too long: a step is re-anchored from the coasting state
        k, t, a, b = int(record[cursor, 0]), record[cursor, 1], record[cursor, 2], record[cursor, 3]
        if k == ACCELERATION:
            on_acceleration(s, t, a, params)
        elif k == ATTITUDE:
            on_attitude(s, t, a, b, params)
        elif k == BAROMETER:
            opened, stepped = on_barometer(state, t, a, params)
            if opened:
                meta[0], meta[1] = 1, cursor
            elif stepped and meta[0]:
                offset = s[BARO_OFFSET]
                copy_row(state[1], s)
                s[BARO_OFFSET] = offset
                meta[0] = 0
                cursor = meta[1]
                continue
            elif not s[N_SPELL]:
                meta[0] = 0
        else:
            height = on_epoch(s, t, a, params)
            fault = fault_suspected(s, t, params)
        cursor += 1
    if not meta[0]:
        meta[2] = 0
    elif meta[1]:  # keep the open replay at the start of the record
        start, end = meta[1], meta[2]
        for row in range(end - start):
            for c in range(4):
                record[row, c] = record[start + row, c]
        meta[1], meta[2] = 0, end - start
    return height, fault


@jit
def take_table(
    state: np.ndarray,
    record: np.ndarray,
    meta: np.ndarray,
    params: np.ndarray,
    kinds: np.ndarray,
    index: np.ndarray,
    times: np.ndarray,
    acceleration_z: np.ndarray,
    attitude: np.ndarray,
    barometer: np.ndarray,
    indirect_h: np.ndarray,
    last_attitude: np.ndarray,
    height_out: np.ndarray,
    fault_out: np.ndarray,
    attitude_out: np.ndarray,
) -> None:
    """:func:`take` for every event of a table, in its order: ``kinds`` (m,) event kinds,
    ``index`` (m,) the event's row in its stream, ``times`` (m,); the streams' values (vertical
    accelerations (a,), attitudes (r, 3), barometer altitudes (b,), the epochs' Indirect-H
    heights (n,)).  Writes per epoch its fused height, fault flag and the latest attitude
    (``last_attitude`` (3,), updated: level before the first sample)."""
    for e in range(kinds.shape[0]):
        kind, i = kinds[e], index[e]
        other = 0.0
        if kind == ACCELERATION:
            value = acceleration_z[i]
        elif kind == ATTITUDE:
            for c in range(3):
                last_attitude[c] = attitude[i, c]
            value, other = attitude[i, 0], attitude[i, 1]
        elif kind == BAROMETER:
            value = barometer[i]
        else:
            value = indirect_h[i]
        # One call site: the dispatch is compiled (and inlined) once.
        height, fault = take(state, record, meta, kind, times[e], value, other, params)
        if kind == EPOCH:
            height_out[i], fault_out[i] = height, fault
            for c in range(3):
                attitude_out[i, c] = last_attitude[c]
