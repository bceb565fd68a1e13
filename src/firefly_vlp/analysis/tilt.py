"""A log's attitude against its truth's motion: a check of the attitude's sign convention.

A quadrotor accelerates sideways by tilting its thrust: its horizontal acceleration is
g·(u_x, u_y)/u_z, u = R·e_z its up axis in the world (:func:`tilt_acceleration`).  Against the
truth's second derivative that acceleration correlates strongly and positively, axis by axis,
when the attitude is the package's (ZYX roll, pitch, yaw, body to world, in the testbed frame:
``DESIGN.md``); a mirrored axis (a sign flipped in roll or pitch, or a mapping that permutes
them improperly) shows as a strong negative correlation on that axis
(:func:`attitude_motion_correlation`; figures for the flights at hand: ``python
benchmarks/bench_attitude.py``).
"""

from __future__ import annotations

import numpy as np

from firefly_vlp.attitude import sideways_acceleration
from firefly_vlp.log import FlightLog, Stream
from firefly_vlp.testbed import FloatArray

#: The common grid the streams are compared on (Hz), and the moving average that takes the
#: truth's and the attitude's noise out before the truth is differentiated twice (s).
RATE_HZ = 20.0
SMOOTH_S = 0.5


def tilt_acceleration(attitude_rad: FloatArray) -> FloatArray:
    """The horizontal acceleration (n, 2) m/s² a thrust along the body's up axis gives at the
    attitudes (n, 3) (roll, pitch, yaw rad), the thrust balancing gravity: g·u_xy/u_z."""
    att = np.asarray(attitude_rad, dtype=float)
    return np.stack(sideways_acceleration(att[:, 0], att[:, 1], att[:, 2]), axis=-1)


def _smoothed(t_s: FloatArray, at_s: FloatArray, values: FloatArray) -> FloatArray:
    """``values`` (n, k) sampled at ``at_s``, on the grid ``t_s``, moving-averaged over :data:`SMOOTH_S`."""
    width = max(1, round(SMOOTH_S * RATE_HZ))
    kernel = np.ones(width) / width
    return np.stack([np.convolve(np.interp(t_s, at_s, v), kernel, mode="same") for v in values.T], -1)


def attitude_motion_correlation(
    log: FlightLog, attitude: Stream | None = None, min_height_m: float = 0.35, margin_s: float = 1.0
) -> tuple[float, float]:
    """Correlations (x, y) of the tilt-implied acceleration of ``attitude`` (default: the
    log's) with the second derivative of the log's truth, while the truth is above
    ``min_height_m`` (and ``margin_s`` inside that span: the take-off's and landing's own
    tilts), both smoothed over :data:`SMOOTH_S`.  NaN where the log has no truth or attitude."""
    attitude = log.attitude if attitude is None else attitude
    truth = log.truth
    if attitude is None or truth is None or len(truth) < 10:
        return float("nan"), float("nan")
    t = np.arange(float(truth.t_s[0]), float(truth.t_s[-1]), 1.0 / RATE_HZ)
    position = _smoothed(t, truth.t_s, truth.values)
    acceleration = np.gradient(np.gradient(position, t, axis=0), t, axis=0)
    tilted = _smoothed(t, attitude.t_s, tilt_acceleration(attitude.values))  # (no yaw wrap averaged)
    up = np.flatnonzero(position[:, 2] > min_height_m)
    if up.size == 0:
        return float("nan"), float("nan")
    keep = (t > t[up[0]] + margin_s) & (t < t[up[-1]] - margin_s) & (position[:, 2] > min_height_m)
    if np.count_nonzero(keep) < 10:
        return float("nan"), float("nan")
    cx, cy = (float(np.corrcoef(tilted[keep, k], acceleration[keep, k])[0, 1]) for k in range(2))
    return cx, cy


__all__ = ["RATE_HZ", "SMOOTH_S", "attitude_motion_correlation", "tilt_acceleration"]
