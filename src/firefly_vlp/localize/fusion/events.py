"""Fusion's IMU events, compiled (numba, cached on disk): what the filter does with an
acceleration or attitude sample once only the vertical axis drives its state and the pad no
longer bounds it (:meth:`~firefly_vlp.localize.fusion.FusionFilter.acceleration`, ``attitude``),
and the batch replay's loop over a run of such samples (:func:`imu_run`).

Imported on first use, as :mod:`.kernels` is.
"""

from __future__ import annotations

import math

import numpy as np

from firefly_vlp.localize.compiled.height import beyond, clip_acceleration, debias_step, is_fresh
from firefly_vlp.localize.compiled.model import jit
from firefly_vlp.localize.fusion.kernels import predict

# The filter's IMU events, compiled: the one definition, which the streaming form calls once per
# sample (``FusionFilter.acceleration`` / ``attitude``) and the batch replay over a run of the
# event table (:func:`imu_run`).  Their state is one float array (``S_*`` below) beside x and P;
# their parameters another (``Q_*``: ``FusionFilter``'s ``_q``).

#: The IMU state's layout: the held acceleration (3,), debiased and clipped; the state's time
#: (NaN before the first sample); the times of the latest plausible and implausible
#: acceleration and of the latest strong one (``knock_mps2``); the vertical bias's running sum
#: and count (inputs.debias); the latest attitude (3,); the vertical acceleration's shake (its
#: exponentially weighted mean and variance, the time of its latest sample: :func:`track_shake`)
#: and the latest time it passed the touch-down level (or an implausible sample came).
S_A, S_T, S_ACC_T, S_FAULT_T, S_KNOCK_T, S_SUM_Z, S_COUNT, S_ATT = 0, 3, 4, 5, 6, 7, 8, 9
S_SHAKE_MEAN, S_SHAKE_VAR, S_SHAKE_T, S_IMPACT_T, S_SIZE = 12, 13, 14, 15, 16
#: The parameters' layout: max_hold_s, the process model's ten (models.process_arguments),
#: whether the horizontal acceleration drives the state, the input rules' limits, and the
#: touch-down detector's shake time constant and level (``FusionParams.touchdown_shake_*``).
Q_HOLD, Q_PROCESS, Q_HORIZONTAL, Q_IMPLAUSIBLE, Q_BIAS_N, Q_MAX_ACC, Q_KNOCK = 0, 1, 11, 12, 13, 14, 15
Q_SHAKE_TAU, Q_SHAKE_LEVEL = 16, 17
#: The event codes of :func:`imu_run`'s table.
EV_ACCELERATION, EV_ATTITUDE, EV_OTHER = 0, 1, 2


@jit
def advance(s: np.ndarray, x: np.ndarray, cov: np.ndarray, t_s: float, q: np.ndarray) -> bool:
    """In place, predict x, P and the state's time to ``t_s`` (eq. 10-11), the acceleration
    held while fresh (``inputs.is_fresh``), the step split where it goes stale (the rule of
    ``inputs.stale_split``).  False for the first sample (nothing predicted over)."""
    t = s[S_T]
    if math.isnan(t):
        s[S_T] = t_s
        return False
    hold, acc_t = q[Q_HOLD], s[S_ACC_T]
    stale = acc_t + hold
    split = t < stale < t_s
    for k in range(2 if split else 1):
        end = stale if split and k == 0 else t_s
        if end > t:
            a = np.zeros(3)  # no acceleration once it is stale
            if is_fresh(t, acc_t, hold):
                for axis in range(3):
                    a[axis] = s[S_A + axis]
            p, horizontal = Q_PROCESS, q[Q_HORIZONTAL] != 0.0
            predict(
                x,
                cov,
                a,
                end - t,
                q[p],
                q[p + 1],
                q[p + 2],
                q[p + 3],
                q[p + 4],
                q[p + 5],
                q[p + 6],
                q[p + 7],
                q[p + 8],
                q[p + 9],
                horizontal,
            )
            t = end
    s[S_T] = t
    return True


@jit
def track_shake(s: np.ndarray, t_s: float, a_z_mps2: float, q: np.ndarray) -> None:
    """The vertical acceleration's shake, for the touch-down detector: its mean and variance
    weighted exponentially over time (time constant ``q[Q_SHAKE_TAU]``: weight
    α = 1 − e^(−dt/τ) for a sample dt after the last; v ← (1 − α)(v + α·d²), d the sample's
    difference from the mean), the time kept whenever the spread passes ``q[Q_SHAKE_LEVEL]``."""
    last = s[S_SHAKE_T]
    if math.isnan(last):
        s[S_SHAKE_MEAN], s[S_SHAKE_T] = a_z_mps2, t_s
        return
    if not t_s > last:
        return
    alpha = -math.expm1(-(t_s - last) / q[Q_SHAKE_TAU])
    d = a_z_mps2 - s[S_SHAKE_MEAN]
    s[S_SHAKE_MEAN] += alpha * d
    s[S_SHAKE_VAR] = (1.0 - alpha) * (s[S_SHAKE_VAR] + alpha * d * d)
    s[S_SHAKE_T] = t_s
    if s[S_SHAKE_VAR] > q[Q_SHAKE_LEVEL] ** 2:
        s[S_IMPACT_T] = t_s


@jit
def take_vertical_acceleration(s: np.ndarray, t_s: float, a_z_mps2: float, q: np.ndarray) -> bool:
    """Take in a raw vertical acceleration (m/s²) when only that axis drives the state: an
    implausible one (``inputs.implausible``) is a fault, only its time kept (also as an impact's,
    for the touch-down detector) (False); else debiased and clipped (``inputs.debias``) and
    held, a strong one's time kept, and its shake tracked (:func:`track_shake`)."""
    if beyond(a_z_mps2, q[Q_IMPLAUSIBLE]):
        s[S_FAULT_T] = s[S_IMPACT_T] = t_s
        return False
    track_shake(s, t_s, a_z_mps2, q)
    debiased, total, count = debias_step(s[S_SUM_Z], s[S_COUNT], a_z_mps2, q[Q_BIAS_N])
    s[S_A + 2] = clip_acceleration(debiased, q[Q_MAX_ACC])
    s[S_SUM_Z], s[S_COUNT], s[S_ACC_T] = total, count, t_s
    if abs(s[S_A + 2]) > q[Q_KNOCK]:
        s[S_KNOCK_T] = t_s
    return True


@jit
def on_vertical_acceleration(
    s: np.ndarray, x: np.ndarray, cov: np.ndarray, t_s: float, a_z_mps2: float, q: np.ndarray
) -> None:
    """An acceleration sample once the pad no longer bounds the state: predicted to it, taken in."""
    advance(s, x, cov, t_s, q)
    take_vertical_acceleration(s, t_s, a_z_mps2, q)


@jit
def on_attitude(
    s: np.ndarray,
    x: np.ndarray,
    cov: np.ndarray,
    t_s: float,
    roll: float,
    pitch: float,
    yaw: float,
    q: np.ndarray,
) -> None:
    """An attitude sample (rad) once the pad no longer bounds the state: predicted to it, kept."""
    advance(s, x, cov, t_s, q)
    s[S_ATT], s[S_ATT + 1], s[S_ATT + 2] = roll, pitch, yaw


@jit
def imu_run(
    s: np.ndarray,
    x: np.ndarray,
    cov: np.ndarray,
    q: np.ndarray,
    codes: np.ndarray,
    index: np.ndarray,
    times: np.ndarray,
    acc_z: np.ndarray,
    attitude: np.ndarray,
    start: int,
) -> int:
    """The events of an event table (``codes`` (m,) :data:`EV_ACCELERATION`, :data:`EV_ATTITUDE`
    or another, ``index`` their rows, ``times``) from ``start`` on, taken in one by one by
    :func:`on_vertical_acceleration` and :func:`on_attitude` up to the first other event: its
    position (m at the table's end)."""
    i = start
    while i < codes.shape[0]:
        code = codes[i]
        if code == EV_ACCELERATION:
            on_vertical_acceleration(s, x, cov, times[i], acc_z[index[i]], q)
        elif code == EV_ATTITUDE:
            row = index[i]
            on_attitude(s, x, cov, times[i], attitude[row, 0], attitude[row, 1], attitude[row, 2], q)
        else:
            break
        i += 1
    return i
