"""User way-points (t, x, y, z) joined by a smooth spline, and their CSV file.

The way-points are interpolated by a quintic spline (scipy ``make_interp_spline``, k = 5) with
velocity and acceleration zero at both ends, so the drone leaves its first way-point and reaches
its last from rest with no jump in acceleration (a clamped cubic would jump there).  A rest is
written as the same position twice: the way-points are split at every such pair, each moving run
gets its own spline, and the drone stays put in between (one global spline through repeated
points would wander around them, below a pad for instance).  Within a run the spline is C⁴.

The run's splines are sampled at their way-points into the knots of a
:class:`~firefly_vlp.flight.trajectory.HermiteTrajectory`: a quintic is fixed by position,
velocity and acceleration at its two ends, so this represents each spline exactly.

File format: CSV with the header ``t_s,x_m,y_m,z_m`` and one way-point per row, times strictly
increasing, testbed frame; blank lines and lines starting with ``#`` are skipped.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import make_interp_spline

from firefly_vlp.errors import InputError
from firefly_vlp.flight.trajectory import (
    HermiteTrajectory,
    Kinematics,
    check_increasing,
    frozen_array,
    parse_numbers,
    read_csv_lines,
)
from firefly_vlp.testbed import FloatArray

WAYPOINT_COLUMNS = ("t_s", "x_m", "y_m", "z_m")


def _rests(position_m: FloatArray) -> NDArray[np.bool_]:
    """(m − 1,) True where way-points i and i + 1 are at the same position."""
    return np.all(np.diff(position_m, axis=0) == 0.0, axis=1)


def _knot_states(t_s: FloatArray, position_m: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Velocity and acceleration (m, 3) at the way-points: per moving run, a clamped quintic spline."""
    velocity = np.zeros_like(position_m)
    acceleration = np.zeros_like(position_m)
    moving = ~_rests(position_m)
    zero = np.zeros(3)
    i = 0
    while i < len(moving):
        if not moving[i]:
            i += 1
            continue
        j = i
        while j < len(moving) and moving[j]:
            j += 1
        run = slice(i, j + 1)  # way-points i..j, joined by moving pieces
        spline = make_interp_spline(
            t_s[run], position_m[run], k=5, bc_type=([(1, zero), (2, zero)], [(1, zero), (2, zero)])
        )
        velocity[run] = spline(t_s[run], 1)
        acceleration[run] = spline(t_s[run], 2)
        velocity[[i, j]] = 0.0  # exactly, not to rounding
        acceleration[[i, j]] = 0.0
        i = j
    return velocity, acceleration


@dataclass(frozen=True, kw_only=True, eq=False)
class WaypointTrajectory:
    """A smooth path through way-points: ``t_s`` (m,) strictly increasing, ``position_m`` (m, 3)."""

    t_s: FloatArray
    position_m: FloatArray
    _path: HermiteTrajectory = field(init=False, repr=False)

    def __post_init__(self) -> None:
        t = frozen_array(self.t_s, "way-point times t_s", (None,))
        check_increasing(t, "way-point times t_s")
        p = frozen_array(self.position_m, "way-point position_m", (len(t), 3))
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "position_m", p)
        velocity, acceleration = _knot_states(t, p)
        object.__setattr__(
            self,
            "_path",
            HermiteTrajectory(t_s=t, position_m=p, velocity_mps=velocity, acceleration_mps2=acceleration),
        )

    @property
    def start_s(self) -> float:
        return float(self.t_s[0])

    @property
    def end_s(self) -> float:
        return float(self.t_s[-1])

    def evaluate(self, t_s: ArrayLike) -> Kinematics:
        """Position, velocity, acceleration (n, 3) and yaw (n,) at ``t_s`` (n,)."""
        return self._path.evaluate(t_s)


def read_waypoints(path: str | Path) -> WaypointTrajectory:
    """Read a way-point CSV (module docstring); a malformed file raises one-line :class:`InputError`."""
    path = Path(path)
    rows = [(n, row) for n, row in read_csv_lines(path, "way-points") if row and "".join(row)]
    rows = [(n, row) for n, row in rows if not row[0].startswith("#")]
    if not rows:
        raise InputError(f"{path}: no way-points (expected the header {','.join(WAYPOINT_COLUMNS)})")
    n_header, header = rows[0]
    if tuple(header) != WAYPOINT_COLUMNS:
        want, got = ",".join(WAYPOINT_COLUMNS), ",".join(header)
        raise InputError(f"{path}: line {n_header}: expected the header {want}, got {got}")
    values = np.empty((len(rows) - 1, 4))
    for i, (n, row) in enumerate(rows[1:]):
        if len(row) != 4:
            raise InputError(
                f"{path}: line {n}: expected 4 fields ({','.join(WAYPOINT_COLUMNS)}), got {len(row)}"
            )
        values[i] = parse_numbers(path, n, row, WAYPOINT_COLUMNS)
    if len(values) < 2:
        raise InputError(f"{path}: needs at least two way-points, has {len(values)}")
    bad = np.flatnonzero(np.diff(values[:, 0]) <= 0)
    if bad.size:
        n = rows[int(bad[0]) + 2][0]
        raise InputError(
            f"{path}: line {n}: t_s must increase strictly, got {values[bad[0] + 1, 0]!r} "
            f"after {values[bad[0], 0]!r}"
        )
    return WaypointTrajectory(t_s=values[:, 0], position_m=values[:, 1:])
