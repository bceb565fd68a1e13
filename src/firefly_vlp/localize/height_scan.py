"""The height filter over a whole log at once: its recursion as a product of linear maps.

Between two events the filter of :mod:`~firefly_vlp.localize.height` is linear in its state
x = (z, v, h_bar): with the inputs held (vertical acceleration a, the tilt gate, the latest
Indirect-H height h_ih), eq. 7-8 over a step dt and eq. 9 at a barometer sample are affine maps::

    z' = (1 − k1·dt − k2·dt²/2)·z + dt·v + (k1·dt + k2·dt²/2)·h_bar + dt²/2·a    (eq. 7)
    v' = −k2·dt·z + v + k2·dt·h_bar + dt·a                                      (eq. 8)
    h_bar' = g·h_bar + c,  g = 1 − ε and c = (1 − ε)·Δbaro + ε·h_ih when level
                           and h_ih is known, else g = 1 and c = Δbaro          (eq. 9)

The inputs never depend on the state: a is the debiased (and clipped) acceleration, zero once
stale, the gains are zero once the barometer is stale (an extra event splits the step where an
input goes stale, as the event functions do), the gate comes from the attitude
samples, h_ih and Δbaro from their own streams.  So every event's map, a 4 × 4 homogeneous
matrix, is built vectorised before the filter runs, and the state after each event is the maps
applied in order (one compiled loop; it was a log-depth prefix-product scan in numpy, 2.5 times
slower); chunks of :data:`SCAN_CHUNK` events carry the state from one to the next.

:func:`fuse_height` here is the batch path; the streaming localizers step the same filter one
event at a time with :mod:`~firefly_vlp.localize.height`'s event functions, and the two agree
to rounding (tested).  The one non-linear step, the start, is handled outside the product: the
state starts at the take-off height before the first event, or else at the first epoch with a
finite Indirect-H height.

The fault screens are not linear but do not depend on the state either
(:func:`~firefly_vlp.localize.height.implausible_acceleration`,
:func:`~firefly_vlp.localize.height.screen_barometer`): they run first, over the samples alone
(the barometer's with the same per-reading function the event functions call), and a sample
they hold out is an event that only advances the state.
"""

from __future__ import annotations

import math

import numpy as np

from firefly_vlp.localize.height import (
    ACCELERATION,
    ATTITUDE,
    BAROMETER,
    EPOCH,
    HeightFilterParams,
    arm_screen,
    event_order,
    fault_suspected,
    implausible_acceleration,
    initial_state,
    on_acceleration,
    on_attitude,
    on_barometer,
    on_epoch,
    screen_barometer,
)
from firefly_vlp.localize.inputs import debiased_acceleration
from firefly_vlp.log import FlightLog
from firefly_vlp.testbed import FloatArray

#: Events per call of the compiled loop (the state is carried from one chunk to the next).
SCAN_CHUNK = 1 << 16


def _held(at_event: np.ndarray, values: FloatArray, initial: float) -> FloatArray:
    """Each event's latest value of an input: ``values`` (one per marked event), held forward.

    ``at_event`` (m,) marks the events that bring a new value; before the first, ``initial``.
    """
    filled = np.full(len(at_event), initial, dtype=float)
    filled[at_event] = values
    last = np.where(at_event, np.arange(len(at_event)), -1)
    last = np.maximum.accumulate(last)
    return np.where(last >= 0, filled[np.maximum(last, 0)], initial)


#: The kind of the events at which a held input goes stale (after the four of event_order).
STALE = EPOCH + 1


def _stale_ends(t_s: FloatArray, max_hold_s: float) -> FloatArray:
    """When each sample of a stream stops being held, where no newer sample came before."""
    ends = np.asarray(t_s, dtype=float) + max_hold_s
    following = np.append(np.asarray(t_s, dtype=float)[1:], np.inf)
    return ends[following > ends]


def _event_maps(
    dt_s: FloatArray,
    a_mps2: FloatArray,
    gain_h: FloatArray,
    offset_h_m: FloatArray,
    k1: FloatArray,
    k2: FloatArray,
) -> FloatArray:
    """Each event's affine map on (z, v, h_bar, 1) as a (m, 4, 4) matrix (see module docstring).

    All (m,): the step, the held acceleration, eq. 9's gain and offset, the gains of eq. 7-8.
    """
    half_dt2 = dt_s * dt_s / 2
    maps = np.zeros((len(dt_s), 4, 4))
    maps[:, 0, 0] = 1 - k1 * dt_s - k2 * half_dt2  # (eq. 7)
    maps[:, 0, 1] = dt_s
    maps[:, 0, 2] = k1 * dt_s + k2 * half_dt2
    maps[:, 0, 3] = half_dt2 * a_mps2
    maps[:, 1, 0] = -k2 * dt_s  # (eq. 8)
    maps[:, 1, 1] = 1.0
    maps[:, 1, 2] = k2 * dt_s
    maps[:, 1, 3] = dt_s * a_mps2
    maps[:, 2, 2] = gain_h  # (eq. 9)
    maps[:, 2, 3] = offset_h_m
    maps[:, 3, 3] = 1.0
    return maps


def _run(maps: FloatArray, start: FloatArray) -> FloatArray:
    """States (m, 4) after each event's map, from ``start`` (4,) before the first: the maps applied
    in order by one compiled loop (:func:`~firefly_vlp.localize.compiled.height.affine_states`), chunk by
    chunk, each chunk carrying the state to the next."""
    from firefly_vlp.localize.compiled import height  # numba: imported on first use

    states = np.empty((len(maps), 4))
    state = np.asarray(start, dtype=float)
    for lo in range(0, len(maps), SCAN_CHUNK):
        chunk = states[lo : lo + SCAN_CHUNK]
        height.affine_states(np.ascontiguousarray(maps[lo : lo + SCAN_CHUNK]), state, chunk)
        state = chunk[-1].copy()
    return states


def screened_barometer(
    baro_m: FloatArray,
    z_m: FloatArray,
    params: HeightFilterParams,
    armed: np.ndarray | None = None,
    after_gap: np.ndarray | None = None,
) -> tuple[np.ndarray, FloatArray]:
    """The barometer's fault screen over a stream of readings (n,) and the filter's height at
    each (n,): which are taken in (n,) and, for each, Δbaro, the change of the moving average of
    the readings taken in (n,; 0 at the first and where held out), as
    :func:`~firefly_vlp.localize.height.on_barometer` takes them one by one (but for the replay
    of a spell ended as a step, which changes the heights after it).  ``armed`` (n,): where the
    screen opens spells (everywhere if not given); ``after_gap`` (n,): the readings after a gap
    in the stream (the first only if not given)."""
    accepted = np.zeros(len(baro_m), dtype=bool)
    delta = np.zeros(len(baro_m))
    window: tuple[float, ...] = ()
    zeros: tuple[float, ...] = ()
    spell: tuple[float, ...] = ()
    spell_readings: tuple[float, ...] = ()
    offset, cleared, average = 0.0, 0, math.nan
    arms = np.ones(len(baro_m), dtype=bool) if armed is None else np.asarray(armed, dtype=bool)
    gaps = np.arange(len(baro_m)) == 0 if after_gap is None else np.asarray(after_gap, dtype=bool)
    heights = np.asarray(z_m, dtype=float).tolist()
    for k, (value, z, arm, gap) in enumerate(
        zip(np.asarray(baro_m, dtype=float).tolist(), heights, arms.tolist(), gaps.tolist(), strict=True)
    ):
        screen = screen_barometer(
            window, zeros, offset, spell, spell_readings, cleared, value, z, params, arm, gap
        )
        offset, spell, cleared, zeros = screen.offset_m, screen.spell_m, screen.cleared, screen.zeros_m
        spell_readings = screen.spell_readings_m
        if screen.accepted:
            window = screen.window_m
            new = sum(window) / len(window)
            accepted[k], delta[k] = True, new - average if math.isfinite(average) else 0.0
            average = new
    return accepted, delta


def fuse_height(
    log: FlightLog,
    query_t_s: FloatArray,
    indirect_h_m: FloatArray,
    params: HeightFilterParams | None = None,
) -> FloatArray:
    """Fused height (m, testbed frame) at each query time (n,), causally.

    ``indirect_h_m`` (n,) is the Indirect-H height available from each query time on (NaN where
    none was computed).  The filter starts at the log's take-off height, or else at the first
    finite Indirect-H height; before it has started the output is NaN.  The same filter as the
    event functions of :mod:`~firefly_vlp.localize.height` (see the module docstring).
    """
    return fuse_height_and_faults(log, query_t_s, indirect_h_m, params)[0]


def fuse_height_and_faults(
    log: FlightLog,
    query_t_s: FloatArray,
    indirect_h_m: FloatArray,
    params: HeightFilterParams | None = None,
) -> tuple[FloatArray, np.ndarray]:
    """:func:`fuse_height`, and whether a sensor fault is suspected at each query time (n,)
    (as :func:`~firefly_vlp.localize.height.fault_suspected` says it in the event functions).

    The barometer screen compares each reading with the filter's height, so it is not known
    before the filter has run: the filter runs first with every reading taken in (one product
    of maps), and the screen then runs over the readings with the heights it gave.  Where it
    holds no reading out, those heights are the filter's exactly (the screen changes nothing
    until it first holds one out); where it does, the log is replayed through the event
    functions instead (:func:`replayed_height`)."""
    params = params or HeightFilterParams()
    log.require("acceleration", "attitude", by="the fused height")
    query_t = np.asarray(query_t_s, dtype=float)
    (baro,) = log.require("barometer", by="the fused height")
    out, faults, baro_z, armed, after_gap = _scan(log, query_t, indirect_h_m, params)
    accepted, _ = screened_barometer(baro.values[:, 0], baro_z, params, armed, after_gap)
    if accepted.all():
        return out, faults
    return replayed_height(log, query_t_s, indirect_h_m, params)


def replayed_height(
    log: FlightLog, query_t_s: FloatArray, indirect_h_m: FloatArray, params: HeightFilterParams
) -> tuple[FloatArray, np.ndarray]:
    """:func:`fuse_height_and_faults` by the event functions, one sample at a time."""
    acc, att, baro = log.require("acceleration", "attitude", "barometer", by="the fused height")
    query_t = np.asarray(query_t_s, dtype=float)
    ih = np.asarray(indirect_h_m, dtype=float).tolist()
    ceiling = float(log.testbed.room_m[2])
    state = initial_state(log.takeoff_height_m)
    out, faults = np.full(len(query_t), np.nan), np.zeros(len(query_t), dtype=bool)
    acc_z, baro_v = acc.values[:, 2].tolist(), baro.values[:, 0].tolist()
    roll, pitch = att.values[:, 0].tolist(), att.values[:, 1].tolist()
    kinds, index, times = event_order(acc.t_s, att.t_s, baro.t_s, query_t)
    for kind, i, t in zip(kinds.tolist(), index.tolist(), times.tolist(), strict=True):
        if kind == ACCELERATION:
            state = on_acceleration(state, t, acc_z[i], params)
        elif kind == ATTITUDE:
            state = on_attitude(state, t, roll[i], pitch[i], params)
        elif kind == BAROMETER:
            state = on_barometer(state, t, baro_v[i], params)
        else:
            state, out[i] = on_epoch(state, t, ih[i], params, ceiling)
            faults[i] = fault_suspected(state, t, params)
    return out, faults


def _scan(
    log: FlightLog, query_t: FloatArray, indirect_h_m: FloatArray, params: HeightFilterParams
) -> tuple[FloatArray, np.ndarray, FloatArray, np.ndarray, np.ndarray]:
    """The filter with every barometer reading taken in, as one product of maps: heights and
    faults at the query times, the height at each barometer reading, and where the screen is
    armed and where a reading follows a gap."""
    ih = np.asarray(indirect_h_m, dtype=float)
    acc_all, att, baro_all = log.require("acceleration", "attitude", "barometer", by="the fused height")
    # The fault screens first: a sample held out is an event that only advances the state.
    acc_ok = ~np.asarray(implausible_acceleration(acc_all.values[:, 2], params), dtype=bool)
    lit = np.flatnonzero(np.isfinite(ih))
    lit_t = float(query_t[lit[0]]) if len(lit) else np.nan
    armed = np.zeros(len(baro_all), dtype=bool)
    recent: tuple[float, ...] = ()
    for k, (t_b, value) in enumerate(zip(baro_all.t_s.tolist(), baro_all.values[:, 0].tolist(), strict=True)):
        recent, armed[k] = arm_screen(
            recent,
            bool(armed[k - 1]) if k else False,
            value,
            t_b >= lit_t + params.baro_screen_after_s,
            params,
        )
    seen = baro_all.t_s
    after_gap = np.ones(len(seen), dtype=bool)
    after_gap[1:] = ~(seen[1:] < seen[:-1] + params.max_hold_s)  # as is_fresh
    # Every reading taken in (the screen unarmed): the screen itself runs after, on the heights.
    unarmed = np.zeros(len(baro_all), dtype=bool)
    no_height = np.full(len(baro_all), np.nan)
    baro_ok, baro_delta = screened_barometer(baro_all.values[:, 0], no_height, params, unarmed, after_gap)
    acc_t, baro_t = acc_all.t_s[acc_ok], baro_all.t_s[baro_ok]
    # Besides the samples and epochs, an event wherever a held input goes stale with no newer
    # sample before it (the event functions split their step there: stale_times).
    stale = [_stale_ends(s, params.max_hold_s) for s in (acc_t, baro_t)]
    kinds, index, t = event_order(acc_all.t_s, att.t_s, baro_all.t_s, query_t, *stale)
    kinds = np.minimum(kinds, STALE)  # both streams of stale times: one kind

    # The inputs each event's map holds: those taken in at the events before it.
    is_acc, is_att, is_baro, is_epoch = (kinds == k for k in (ACCELERATION, ATTITUDE, BAROMETER, EPOCH))
    rejected_acc = is_acc & ~acc_ok[np.where(is_acc, index, 0)]
    acc_fault_t = _held(rejected_acc, t[rejected_acc], np.nan)
    spell_open = _held(is_baro, (~baro_ok[index[is_baro]]).astype(float), 0.0) > 0
    is_acc &= acc_ok[np.where(is_acc, index, 0)]
    is_baro &= baro_ok[np.where(is_baro, index, 0)]
    # Indices into the samples taken in.
    acc_index = np.cumsum(acc_ok) - 1
    baro_index = np.cumsum(baro_ok) - 1
    index = np.where(is_acc, acc_index[np.where(is_acc, index, 0)], index)
    index = np.where(is_baro, baro_index[np.where(is_baro, index, 0)], index)
    limit = params.max_acceleration_mps2
    acc_values = acc_all.values[acc_ok, 2:3]
    a_z = np.clip(debiased_acceleration(acc_values, params.acc_bias_samples)[:, 0], -limit, limit)
    gate = np.radians(params.tilt_gate_deg)
    level = np.all(np.abs(att.values[:, :2]) < gate, axis=-1).astype(float)
    ih_events = ih[index[is_epoch]]
    ih_known = is_epoch.copy()
    ih_known[is_epoch] = np.isfinite(ih_events)
    a_held = _held(is_acc, a_z[index[is_acc]], 0.0)
    level_held = _held(is_att, level[index[is_att]], 0.0)
    ih_held = _held(ih_known, ih_events[np.isfinite(ih_events)], np.nan)

    def before(held: FloatArray, initial: float) -> FloatArray:
        return np.concatenate([[initial], held[:-1]])

    a_before, ih_before = before(a_held, 0.0), before(ih_held, np.nan)
    # Inputs gone stale are not held (HeightFilterParams.max_hold_s): as held_inputs does.
    t_before = before(t, np.nan)
    with np.errstate(invalid="ignore"):
        fresh_acc = t_before < before(_held(is_acc, t[is_acc], np.nan), np.nan) + params.max_hold_s
        fresh_baro = t_before < before(_held(is_baro, t[is_baro], np.nan), np.nan) + params.max_hold_s
    fresh_baro &= ~before(spell_open.astype(float), 0.0).astype(bool)  # no pull while held out
    a_before = np.where(fresh_acc, a_before, 0.0)
    k1 = np.where(fresh_baro, params.gains[0], 0.0)
    k2 = np.where(fresh_baro, params.gains[1], 0.0)
    dt = np.diff(t, prepend=t[:1])
    delta = np.zeros(len(t))
    delta[is_baro] = baro_delta[baro_ok][index[is_baro]]
    pulled = is_baro & (before(level_held, 0.0) > 0) & np.isfinite(ih_before)
    eps = params.epsilon
    gain_h = np.where(pulled, 1 - eps, 1.0)
    offset_h = np.where(pulled, (1 - eps) * delta + eps * np.where(pulled, ih_before, 0.0), delta)

    # The start (the one non-linear step), then the product of the maps after it.
    z = np.full(len(t), np.nan)
    if log.takeoff_height_m is not None:
        first, z0 = 0, float(log.takeoff_height_m)
        dt[0] = 0.0  # nothing to carry the state over before the first event
    elif ih_known.any():
        start = int(np.argmax(ih_known))
        z0 = float(ih_held[start])
        z[start] = z0
        first = start + 1
    else:
        first, z0 = len(t), np.nan
    maps = _event_maps(dt[first:], a_before[first:], gain_h[first:], offset_h[first:], k1[first:], k2[first:])
    z[first:] = _run(maps, np.array([z0, 0.0, z0, 1.0]))[:, 0]

    out = np.full(len(query_t), np.nan)
    out[index[is_epoch]] = np.clip(z[is_epoch], 0.0, float(log.testbed.room_m[2]))
    faults = np.zeros(len(query_t), dtype=bool)
    with np.errstate(invalid="ignore"):
        acc_fault = t < acc_fault_t + params.max_hold_s  # as is_fresh: False before any
    faults[index[is_epoch]] = (spell_open | acc_fault)[is_epoch]
    baro_z = np.full(len(baro_all), np.nan)
    baro_z[index[is_baro]] = z[is_baro]
    return out, faults, baro_z, armed, after_gap
