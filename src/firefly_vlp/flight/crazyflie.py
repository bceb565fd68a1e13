"""Crazyflie piecewise-polynomial trajectories (the CSV of crazyflie-lib-python / uav_trajectories).

Each row of the file is one piece: its ``Duration`` (s) and eight ascending coefficients for
each of x, y, z (m) and yaw (rad), in the piece's own local time s ∈ [0, Duration]::

    x(s) = Σ_{k=0..7} x^k · s^k      (likewise y, z, yaw)                          (eq. 1)

Header (33 columns, as the Bitcraze examples and ``genTrajectory`` write it)::

    Duration,x^0,...,x^7,y^0,...,y^7,z^0,...,z^7,yaw^0,...,yaw^7

The header may be in any case, may be preceded by ``#`` (numpy ``savetxt``) and may be left out;
a trailing empty field (a trailing comma) is accepted.  Positions are in the file's frame, which
is usually relative to where the Crazyflie started: ``origin_m`` shifts them into the testbed
frame.  Consecutive pieces must join in position (1 mm) and velocity (1 cm/s): a jump would mean
an unbounded acceleration, and the file is rejected.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import PPoly

from firefly_vlp.errors import InputError
from firefly_vlp.flight.trajectory import (
    Kinematics,
    frozen_array,
    kinematics_from,
    parse_numbers,
    piecewise_polynomial,
    read_csv_lines,
)
from firefly_vlp.testbed import FloatArray

AXIS_NAMES = ("x", "y", "z", "yaw")
CRAZYFLIE_COLUMNS = ("Duration", *(f"{a}^{k}" for a in AXIS_NAMES for k in range(8)))
#: How far consecutive pieces may be apart where they join.
JOIN_TOLERANCE_M, JOIN_TOLERANCE_MPS = 1e-3, 1e-2


@dataclass(frozen=True, kw_only=True, eq=False)
class CrazyflieTrajectory:
    """Pieces of ``durations_s`` (m,) with ``coefficients`` (m, 4, 8): axis (x, y, z, yaw), power.

    The trajectory starts at ``start_s``; ``origin_m`` is added to every position.
    """

    durations_s: FloatArray
    coefficients: FloatArray
    origin_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    start_s: float = 0.0
    _pp: PPoly = field(init=False, repr=False)

    def __post_init__(self) -> None:
        durations = frozen_array(self.durations_s, "Crazyflie durations_s", (None,))
        if len(durations) < 1:
            raise InputError("Crazyflie trajectory needs at least one piece")
        bad = np.flatnonzero(durations <= 0)
        if bad.size:
            i = int(bad[0])
            raise InputError(
                f"Crazyflie trajectory piece {i + 1}: Duration must be positive, got {durations[i]!r}"
            )
        coefficients = frozen_array(self.coefficients, "Crazyflie coefficients", (len(durations), 4, 8))
        if not (len(self.origin_m) == 3 and np.all(np.isfinite(self.origin_m))):
            raise InputError(f"Crazyflie origin_m must be three finite numbers, got {self.origin_m}")
        if not np.isfinite(self.start_s):
            raise InputError(f"Crazyflie start_s must be finite, got {self.start_s}")
        _check_joins(durations, coefficients)
        object.__setattr__(self, "durations_s", durations)
        object.__setattr__(self, "coefficients", coefficients)
        breaks = self.start_s + np.concatenate([[0.0], np.cumsum(durations)])
        # (m, 4, 8) axis-major -> (m, 8, 4) power-major, as piecewise_polynomial wants.
        object.__setattr__(self, "_pp", piecewise_polynomial(breaks, np.swapaxes(coefficients, 1, 2)))

    @property
    def end_s(self) -> float:
        return float(self._pp.x[-1])

    def evaluate(self, t_s: ArrayLike) -> Kinematics:
        """Position, velocity, acceleration (n, 3) and yaw (n,) at ``t_s`` (n,), eq. 1."""
        return kinematics_from(self._pp, t_s, offset_m=np.asarray(self.origin_m, dtype=float))


def _check_joins(durations: FloatArray, coefficients: FloatArray) -> None:
    powers = np.arange(8)
    end_pos = np.einsum("mak,mk->ma", coefficients, durations[:, None] ** powers)
    end_vel = np.einsum("mak,mk->ma", coefficients[:, :, 1:], powers[1:] * durations[:, None] ** powers[:-1])
    start_pos, start_vel = coefficients[:, :, 0], coefficients[:, :, 1]
    for name, end, start, tol, unit in (
        ("position", end_pos, start_pos, JOIN_TOLERANCE_M, "m"),
        ("velocity", end_vel, start_vel, JOIN_TOLERANCE_MPS, "m/s"),
    ):
        gap = np.abs(start[1:, :3] - end[:-1, :3])
        bad = np.argwhere(gap > tol)
        if bad.size:
            i, axis = (int(v) for v in bad[0])
            raise InputError(
                f"Crazyflie trajectory piece {i + 2} does not continue piece {i + 1}: {AXIS_NAMES[axis]} "
                f"{name} jumps by {gap[i, axis]:.4g} {unit} (tolerance {tol} {unit})"
            )


def _is_header(row: list[str]) -> bool:
    """A header's first field is a name ("Duration", perhaps after "#"), a piece's a number."""
    return bool(row) and not _is_number(row[0])


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_crazyflie_csv(
    path: str | Path, *, origin_m: tuple[float, float, float] = (0.0, 0.0, 0.0), start_s: float = 0.0
) -> CrazyflieTrajectory:
    """Read a Crazyflie polynomial CSV (module docstring); a malformed file raises one-line InputError."""
    path = Path(path)
    lines = read_csv_lines(path, "the Crazyflie trajectory")
    rows = [(n, row[:-1] if row and row[-1] == "" else row) for n, row in lines if "".join(row)]
    if rows and _is_header(rows[0][1]):
        n, header = rows.pop(0)
        names = [c.lstrip("#").strip().lower() for c in header]
        if names != [c.lower() for c in CRAZYFLIE_COLUMNS]:
            raise InputError(
                f"{path}: line {n}: expected the Crazyflie header Duration,x^0..x^7,y^0..y^7,z^0..z^7,"
                f"yaw^0..yaw^7 (33 columns), got {len(header)} columns starting {','.join(header[:3])}"
            )
    if not rows:
        raise InputError(f"{path}: no trajectory pieces")
    values = np.empty((len(rows), len(CRAZYFLIE_COLUMNS)))
    for i, (n, row) in enumerate(rows):
        if len(row) != len(CRAZYFLIE_COLUMNS):
            raise InputError(
                f"{path}: line {n}: expected 33 fields (Duration and 4 × 8 coefficients), got {len(row)}"
            )
        values[i] = parse_numbers(path, n, row, CRAZYFLIE_COLUMNS)
        if values[i, 0] <= 0:
            raise InputError(f"{path}: line {n}: Duration must be positive, got {row[0]!r}")
    try:
        return CrazyflieTrajectory(
            durations_s=values[:, 0],
            coefficients=values[:, 1:].reshape(len(values), 4, 8),
            origin_m=origin_m,
            start_s=start_s,
        )
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
