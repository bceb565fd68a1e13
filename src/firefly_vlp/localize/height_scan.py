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
samples, h_ih and Δbaro from their own streams.  So every event's map is known before
the filter runs, and the state after each event is a prefix product of 4 × 4 homogeneous
matrices, which a log-depth scan computes vectorised over all events; chunks of
:data:`SCAN_CHUNK` events keep its memory bounded and carry the state from one to the next.

:func:`fuse_height` here is the batch path; the streaming localizers step the same filter one
event at a time with :mod:`~firefly_vlp.localize.height`'s event functions, and the two agree
to rounding (tested).  The one non-linear step, the start, is handled outside the product: the
state starts at the take-off height before the first event, or else at the first epoch with a
finite Indirect-H height.
"""

from __future__ import annotations

import numpy as np

from firefly_vlp.localize.height import (
    ACCELERATION,
    ATTITUDE,
    BAROMETER,
    EPOCH,
    HeightFilterParams,
    debiased_acceleration,
    event_order,
)
from firefly_vlp.log import FlightLog
from firefly_vlp.testbed import FloatArray

#: Events per scan: bounds the scan's memory (16 floats per event, a few copies) on long logs.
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


def _barometer_steps(baro_m: FloatArray, window: int) -> FloatArray:
    """Δbaro per barometer sample (n,): the change of the trailing moving average (0 at first)."""
    total = np.cumsum(baro_m)
    lagged = np.concatenate([np.zeros(window), total[:-window]]) if len(total) > window else 0.0
    counts = np.minimum(np.arange(1, len(baro_m) + 1), window)
    average = (total - lagged) / counts
    return np.diff(average, prepend=average[:1])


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


def _prefix_products(maps: FloatArray) -> FloatArray:
    """P_k = M_k·M_(k−1)···M_0 for every k (m, 4, 4): a work-efficient scan.

    Adjacent pairs are multiplied (M_1·M_0, M_3·M_2, ...), their prefix products (the odd
    P_k) found the same way at half the length, and each even P_k is M_k times the odd one
    before it: about 2m matrix products in log₂ m vectorised rounds.
    """
    n = len(maps)
    if n <= 1:
        return maps.copy()
    half = n // 2
    odd = _prefix_products(maps[1::2] @ maps[0::2][:half])
    products = np.empty_like(maps)
    products[0] = maps[0]
    products[1::2] = odd
    products[2::2] = maps[2::2] @ odd[: (n - 1) // 2]
    return products


def _run(maps: FloatArray, start: FloatArray) -> FloatArray:
    """States (m, 4) after each event's map, from ``start`` (4,) before the first, chunk by chunk."""
    states = np.empty((len(maps), 4))
    state = start
    for lo in range(0, len(maps), SCAN_CHUNK):
        chunk = _prefix_products(maps[lo : lo + SCAN_CHUNK]) @ state
        states[lo : lo + SCAN_CHUNK] = chunk
        state = chunk[-1]
    return states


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
    params = params or HeightFilterParams()
    query_t = np.asarray(query_t_s, dtype=float)
    ih = np.asarray(indirect_h_m, dtype=float)
    acc, att, baro = log.require("acceleration", "attitude", "barometer", by="the fused height")
    # Besides the samples and epochs, an event wherever a held input goes stale with no newer
    # sample before it (the event functions split their step there: stale_times).
    stale = [_stale_ends(s.t_s, params.max_hold_s) for s in (acc, baro)]
    kinds, index, t = event_order(acc.t_s, att.t_s, baro.t_s, query_t, *stale)
    kinds = np.minimum(kinds, STALE)  # both streams of stale times: one kind

    # The inputs each event's map holds: those taken in at the events before it.
    is_acc, is_att, is_baro, is_epoch = (kinds == k for k in (ACCELERATION, ATTITUDE, BAROMETER, EPOCH))
    limit = params.max_acceleration_mps2
    a_z = np.clip(debiased_acceleration(acc.values[:, 2:3], params.acc_bias_samples)[:, 0], -limit, limit)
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
    a_before = np.where(fresh_acc, a_before, 0.0)
    k1 = np.where(fresh_baro, params.gains[0], 0.0)
    k2 = np.where(fresh_baro, params.gains[1], 0.0)
    dt = np.diff(t, prepend=t[:1])
    delta = np.zeros(len(t))
    delta[is_baro] = _barometer_steps(baro.values[index[is_baro], 0], params.baro_average_samples)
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
    return out
