"""Trajectories: where the drone is, as smooth functions of time, in the testbed frame.

Every trajectory has ``start_s``, ``end_s`` and ``evaluate(t_s) -> Kinematics``: position (n, 3)
m, velocity (n, 3) m/s, acceleration (n, 3) m/s² and yaw (n,) rad at arbitrary times t_s (n,).
Outside [start_s, end_s] the drone rests where the trajectory starts or ends (position held,
velocity and acceleration zero), as a drone does on its pad before take-off and after landing.

All trajectories of this package are piecewise polynomials in the local time s = t − t_i of each
piece [t_i, t_{i+1}] (held by :class:`scipy.interpolate.PPoly`), so velocity and acceleration are
the exact derivatives of the position, not finite differences.

Most are quintic Hermite paths: between knots i and i+1, with h = t_{i+1} − t_i and u = s/h, the
one quintic with the knots' position p, velocity v and acceleration a at both ends is::

    p(u) = H0·p_i + H1·h·v_i + H2·h²·a_i + H3·p_{i+1} + H4·h·v_{i+1} + H5·h²·a_{i+1}     (eq. 1)

    H0 = 1 − 10u³ + 15u⁴ − 6u⁵         H3 = 10u³ − 15u⁴ + 6u⁵
    H1 = u − 6u³ + 8u⁴ − 3u⁵           H4 = −4u³ + 7u⁴ − 3u⁵
    H2 = (u² − 3u³ + 3u⁴ − u⁵)/2       H5 = (u³ − 2u⁴ + u⁵)/2

Knot states are shared by the pieces on both sides, so the path is C²: acceleration, and with it
the attitude a quadrotor needs (``quadrotor.py``), is continuous.  With v = a = 0 at both ends
eq. 1 is the minimum-jerk step S(u) = 10u³ − 15u⁴ + 6u⁵ (eq. 2), used for climbs and descents.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import PPoly

from firefly_vlp.errors import InputError
from firefly_vlp.testbed import FloatArray, Testbed

AXES = ("x_m", "y_m", "z_m")


@dataclass(frozen=True, eq=False)
class Kinematics:
    """The state of a trajectory at n times: position, velocity, acceleration (n, 3); yaw (n,)."""

    position_m: FloatArray
    velocity_mps: FloatArray
    acceleration_mps2: FloatArray
    yaw_rad: FloatArray


class Trajectory(Protocol):
    """What the quadrotor model needs from a trajectory (see the module docstring)."""

    @property
    def start_s(self) -> float: ...

    @property
    def end_s(self) -> float: ...

    def evaluate(self, t_s: ArrayLike) -> Kinematics: ...


#: Eq. 1 as a matrix: row k holds the coefficients of u^k for (p0, h·v0, h²·a0, p1, h·v1, h²·a1).
_HERMITE5 = np.array(
    [
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.5, 0.0, 0.0, 0.0],
        [-10.0, -6.0, -1.5, 10.0, -4.0, 0.5],
        [15.0, 8.0, 1.5, -15.0, 7.0, -1.0],
        [-6.0, -3.0, -0.5, 6.0, -3.0, 0.5],
    ]
)


def smoothstep(u: ArrayLike) -> FloatArray:
    """Eq. 2: 0 → 1 for u in [0, 1] (clipped outside), zero slope and curvature at both ends.
    (Compiled: :func:`firefly_vlp.flight.kernels.smoothstep_at`.)"""
    from firefly_vlp.flight.kernels import fades  # compiled on first use

    x = np.asarray(u, dtype=float)
    # S(u) is the fade that rises at 0 over 1 and never falls: S((u - 0)/1)·S(∞) = S(u)·1.
    return fades(np.ascontiguousarray(x.ravel()), 0.0, np.inf, 1.0).reshape(x.shape)


def quintic_hermite_coefficients(
    t_s: FloatArray, position_m: FloatArray, velocity_mps: FloatArray, acceleration_mps2: FloatArray
) -> FloatArray:
    """Eq. 1 for every piece: knots (m,) and states (m, D) -> coefficients (m − 1, 6, D).

    Coefficient j of piece i multiplies (t − t_i)^j (ascending powers of local time).
    """
    h = np.diff(t_s)[:, None]
    p, v, a = position_m, velocity_mps, acceleration_mps2
    ends = np.stack([p[:-1], h * v[:-1], h**2 * a[:-1], p[1:], h * v[1:], h**2 * a[1:]], axis=1)
    in_u = np.einsum("kj,mjd->mkd", _HERMITE5, ends)  # (eq. 1)
    return in_u / h[:, :, None] ** np.arange(6)[None, :, None]


def piecewise_polynomial(breaks_s: FloatArray, coefficients: FloatArray) -> PPoly:
    """A PPoly from breaks (m + 1,) and ascending local-time coefficients (m, K, D)."""
    c = np.moveaxis(np.asarray(coefficients, dtype=float)[:, ::-1, :], 1, 0)
    return PPoly(c, np.asarray(breaks_s, dtype=float), extrapolate=False)


def evaluate_held(pp: PPoly, t_s: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray, tuple[int, ...]]:
    """Value, first and second derivative (n, D) of ``pp`` at ``t_s``, held at rest outside its span.

    Returns the arrays flattened over the shape of ``t_s`` and that shape.
    """
    t = np.asarray(t_s, dtype=float)
    if t.size and not (-np.inf < t.min() and t.max() < np.inf):  # NaN fails both
        raise InputError("trajectory times t_s must be finite")
    from firefly_vlp.flight.kernels import polynomial_held  # compiled on first use

    coefficients = np.ascontiguousarray(pp.c, dtype=float)
    breaks = np.ascontiguousarray(pp.x, dtype=float)
    value, rate, curvature = polynomial_held(coefficients, breaks, np.ascontiguousarray(t.ravel()))
    return value, rate, curvature, t.shape


def kinematics_from(pp: PPoly, t_s: ArrayLike, *, offset_m: FloatArray | None = None) -> Kinematics:
    """Kinematics from a PPoly of (x, y, z) or (x, y, z, yaw), with an optional position offset."""
    value, rate, curvature, shape = evaluate_held(pp, t_s)
    position = value[:, :3] if offset_m is None else value[:, :3] + offset_m
    yaw = value[:, 3] if value.shape[1] > 3 else np.zeros(len(value))
    return Kinematics(
        position_m=position.reshape(*shape, 3),
        velocity_mps=rate[:, :3].reshape(*shape, 3),
        acceleration_mps2=curvature[:, :3].reshape(*shape, 3),
        yaw_rad=yaw.reshape(shape),
    )


def frozen_array(values: ArrayLike, name: str, shape: tuple[int | None, ...]) -> FloatArray:
    """A read-only float copy of ``values``, checked for finiteness and shape (None: any length)."""
    arr = np.array(values, dtype=float)
    if arr.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, arr.shape, strict=True)):
        want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
        raise InputError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} has non-finite values")
    arr.setflags(write=False)
    return arr


def check_increasing(t_s: FloatArray, name: str) -> None:
    """Raise :class:`InputError` unless ``t_s`` has at least two strictly increasing times."""
    if len(t_s) < 2:
        raise InputError(f"{name} needs at least two times, has {len(t_s)}")
    bad = np.flatnonzero(np.diff(t_s) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise InputError(f"{name} must increase strictly: row {i + 1} has {t_s[i]!r} after {t_s[i - 1]!r}")


@dataclass(frozen=True, kw_only=True, eq=False)
class HermiteTrajectory:
    """A C² path through knots with given position, velocity and acceleration (eq. 1).

    ``t_s`` (m,) strictly increasing; ``position_m``, ``velocity_mps``, ``acceleration_mps2``
    (m, 3) in the testbed frame.  Yaw is zero.
    """

    t_s: FloatArray
    position_m: FloatArray
    velocity_mps: FloatArray
    acceleration_mps2: FloatArray
    _pp: PPoly = field(init=False, repr=False)

    def __post_init__(self) -> None:
        t = frozen_array(self.t_s, "knot times t_s", (None,))
        check_increasing(t, "knot times t_s")
        states = {
            "position_m": frozen_array(self.position_m, "knot position_m", (len(t), 3)),
            "velocity_mps": frozen_array(self.velocity_mps, "knot velocity_mps", (len(t), 3)),
            "acceleration_mps2": frozen_array(self.acceleration_mps2, "knot acceleration_mps2", (len(t), 3)),
        }
        object.__setattr__(self, "t_s", t)
        for name, value in states.items():
            object.__setattr__(self, name, value)
        coefficients = quintic_hermite_coefficients(
            t, states["position_m"], states["velocity_mps"], states["acceleration_mps2"]
        )
        object.__setattr__(self, "_pp", piecewise_polynomial(t, coefficients))

    @property
    def start_s(self) -> float:
        return float(self.t_s[0])

    @property
    def end_s(self) -> float:
        return float(self.t_s[-1])

    def evaluate(self, t_s: ArrayLike) -> Kinematics:
        """Position, velocity, acceleration (n, 3) and yaw (n,) at ``t_s`` (n,)."""
        return kinematics_from(self._pp, t_s)


def grid_times(start_s: float, end_s: float, n: int, lo: int, hi: int) -> FloatArray:
    """``np.linspace(start_s, end_s, n)[lo:hi]`` (n >= 2, 0 <= lo <= hi <= n), to the bit, as
    numpy computes it (k·step + start, the last exactly ``end_s``), without the whole grid."""
    delta = float(np.subtract(end_s, start_s, dtype=float))
    div = n - 1
    step = delta / div
    k = np.arange(lo, hi, dtype=float)
    t = k / div * delta if step == 0 else k * step
    t += start_s
    if hi == n and hi > lo:
        t[-1] = end_s
    return t


#: Samples of the room check evaluated at once.
_ROOM_CHUNK = 1 << 15


def check_inside_room(
    trajectory: Trajectory, testbed: Testbed, *, margin_m: float = 0.0, step_s: float = 1e-3
) -> None:
    """Raise :class:`InputError` at the first time the trajectory leaves ``testbed``'s room.

    The room is [0, room_m] on each axis, shrunk by ``margin_m``; the trajectory is sampled every
    ``step_s`` from its start to its end (and at both ends).
    """
    if not step_s > 0:
        raise InputError(f"room check step_s must be positive, got {step_s}")
    n = max(int(np.ceil((trajectory.end_s - trajectory.start_s) / step_s)) + 1, 2)
    low = np.full(3, margin_m)
    high = np.asarray(testbed.room_m, dtype=float) - margin_m
    for lo in range(0, n, _ROOM_CHUNK):  # a chunk of samples at a time: memory bounded by it
        t = grid_times(trajectory.start_s, trajectory.end_s, n, lo, min(lo + _ROOM_CHUNK, n))
        p = trajectory.evaluate(t).position_m
        outside = (p < low) | (p > high)
        rows = np.flatnonzero(outside.any(axis=1))
        if rows.size:
            break
    else:
        return
    i = int(rows[0])
    axis = int(np.flatnonzero(outside[i])[0])
    below = p[i, axis] < low[axis]
    limit = low[axis] if below else high[axis]
    side = "below the room's lower limit" if below else "above the room's upper limit"
    raise InputError(
        f"trajectory leaves the room of testbed {testbed.name!r} at t_s {t[i]:.3f}: "
        f"{AXES[axis]} {p[i, axis]:.3f} is {side} {limit:.3f} m"
    )


def read_csv_lines(path: Path, what: str) -> list[tuple[int, list[str]]]:
    """Every line of a CSV file as (line number, its fields stripped); unreadable or non-text
    files raise a one-line :class:`InputError` saying it could not read ``what``."""
    try:
        with path.open(newline="") as f:
            return [(n, [c.strip() for c in row]) for n, row in enumerate(csv.reader(f), start=1)]
    except OSError as exc:
        raise InputError(f"{path}: cannot read {what} ({exc.strerror})") from None
    except (UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"{path}: not a text CSV file ({exc})") from None


def parse_numbers(path: Path, line: int, fields: list[str], names: tuple[str, ...]) -> FloatArray:
    """A CSV line's fields as finite floats, or a one-line :class:`InputError` naming the column."""
    values = np.empty(len(fields))
    for k, (name, text) in enumerate(zip(names, fields, strict=True)):
        try:
            values[k] = float(text)
        except ValueError:
            raise InputError(f"{path}: line {line}: {name} is not a number: {text!r}") from None
        if not np.isfinite(values[k]):
            raise InputError(f"{path}: line {line}: {name} is not finite: {text!r}")
    return values
