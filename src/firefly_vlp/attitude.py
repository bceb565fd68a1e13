"""Attitude from an IMU alone: a complementary filter over gyroscope and accelerometer.

For a log that records the raw IMU but no attitude (a uSD-card log of ``estGyroscope`` and
``estAcceleration``), the attitude is estimated as the Crazyflie's own default estimator does:
a Mahony complementary filter on the unit quaternion q (body to world).  At each gyroscope
sample, with the accelerometer's specific force f (body frame, +1 g up at rest)::

    v = R(q)ᵀ·ẑ                       predicted "up" in the body frame
    e = (f/|f|) × v                   tilt error                                  (eq. 1)
    I ← I + e·dt                      integral of the error (gyroscope bias)
    ω' = ω + k_p·e + k_i·I            corrected rate
    q ← normalise(q + ½·q ⊗ (0, ω')·dt)                                           (eq. 2)

Roll and pitch converge on gravity's direction; yaw is the gyroscope's integral (it drifts; no
magnetometer), starting at 0.  Samples whose specific force is far from 1 g (|f| outside
0.5-1.5 g: a hard landing, free fall) leave the tilt uncorrected.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from firefly_vlp.channel import up_axis_components
from firefly_vlp.testbed import FloatArray

#: Standard gravity (m/s²): the 1 g the accelerometer reads at rest and a quadrotor's thrust
#: holds up (``flight.quadrotor.GRAVITY_MPS2`` is this); here, not in ``flight``, so that the
#: localizers that need it do not import the simulator's flight package.
STANDARD_GRAVITY_MPS2 = 9.80665

#: Gains of the Crazyflie's complementary estimator (2·0.4 and 2·0.001).
KP, KI = 0.8, 0.002


def complementary_attitude(
    t_s: FloatArray,
    gyro_radps: FloatArray,
    specific_force_mps2: FloatArray,
    *,
    kp: float = KP,
    ki: float = KI,
) -> FloatArray:
    """Roll, pitch, yaw (n, 3) rad (ZYX, body to world) at ``t_s`` (n,) from body rates (n, 3)
    rad/s and the specific force (n, 3) m/s² at the same times (see the module docstring)."""
    t = np.asarray(t_s, dtype=float)
    w = np.asarray(gyro_radps, dtype=float)
    f = np.asarray(specific_force_mps2, dtype=float)
    n = len(t)
    out = np.zeros((n, 3))
    if n == 0:
        return out
    fx, fy, fz = f[0]
    roll0, pitch0 = math.atan2(fy, fz), math.atan2(-fx, math.hypot(fy, fz))
    cr, sr, cp, sp = math.cos(roll0 / 2), math.sin(roll0 / 2), math.cos(pitch0 / 2), math.sin(pitch0 / 2)
    qw, qx, qy, qz = cr * cp, sr * cp, cr * sp, -sr * sp
    ix = iy = iz = 0.0
    for k in range(n):
        dt = t[k] - t[k - 1] if k else 0.0
        gx, gy, gz = w[k]
        fx, fy, fz = f[k]
        norm = math.sqrt(fx * fx + fy * fy + fz * fz)
        if 0.5 * STANDARD_GRAVITY_MPS2 < norm < 1.5 * STANDARD_GRAVITY_MPS2:
            fx, fy, fz = fx / norm, fy / norm, fz / norm
            vx = 2 * (qx * qz - qw * qy)
            vy = 2 * (qw * qx + qy * qz)
            vz = qw * qw - qx * qx - qy * qy + qz * qz
            ex, ey, ez = fy * vz - fz * vy, fz * vx - fx * vz, fx * vy - fy * vx  # (eq. 1)
            ix, iy, iz = ix + ex * dt, iy + ey * dt, iz + ez * dt
            gx, gy, gz = gx + kp * ex + ki * ix, gy + kp * ey + ki * iy, gz + kp * ez + ki * iz
        h = 0.5 * dt  # (eq. 2)
        qw, qx, qy, qz = (
            qw + h * (-qx * gx - qy * gy - qz * gz),
            qx + h * (qw * gx + qy * gz - qz * gy),
            qy + h * (qw * gy - qx * gz + qz * gx),
            qz + h * (qw * gz + qx * gy - qy * gx),
        )
        s = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        qw, qx, qy, qz = qw * s, qx * s, qy * s, qz * s
        out[k, 0] = math.atan2(2 * (qw * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy))
        out[k, 1] = math.asin(max(-1.0, min(1.0, 2 * (qw * qy - qz * qx))))
        out[k, 2] = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    return out


def attitude_from_rotation(rotation: FloatArray) -> FloatArray:
    """Roll, pitch, yaw (..., 3) rad of body-to-world rotations (..., 3, 3), ZYX (the inverse
    of :func:`firefly_vlp.channel.rotation_matrix`)."""
    r = np.asarray(rotation, dtype=float)
    roll = np.arctan2(r[..., 2, 1], r[..., 2, 2])
    pitch = -np.arcsin(np.clip(r[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(r[..., 1, 0], r[..., 0, 0])
    return np.stack([roll, pitch, yaw], axis=-1)


def sideways_acceleration(roll_rad: Any, pitch_rad: Any, yaw_rad: Any) -> tuple[Any, Any]:
    """The horizontal acceleration (x, y) m/s² of a thrust along the body's up axis u that
    balances gravity, g·(u_x, u_y)/u_z, at the attitudes given (arrays or floats): how a
    quadrotor accelerates sideways by tilting."""
    ux, uy, uz = up_axis_components(roll_rad, pitch_rad, yaw_rad)
    return STANDARD_GRAVITY_MPS2 * ux / uz, STANDARD_GRAVITY_MPS2 * uy / uz
