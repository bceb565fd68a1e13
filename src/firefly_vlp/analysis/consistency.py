"""Consistency of a method's own uncertainty: the NEES of its estimates against ground truth.

A method that gives standard deviations σx, σy, σz with each estimate
(:attr:`~firefly_vlp.localize.base.Estimates.sigma_m`: fusion and fusion-smoother from their
covariance) says how far off it believes it is.  The normalised estimation error squared of
epoch k, with e_k = estimate − truth (the scored error of :func:`~firefly_vlp.analysis.evaluate.score`)::

    NEES_k = (e_x/σx)² + (e_y/σy)² + (e_z/σz)²                                   (eq. 1)

is, for a method whose errors are Gaussian with the σ it claims, χ² with 3 degrees of freedom:
mean 3, and inside :func:`nees_band` (0.22 .. 9.35 for 95 %) 95 % of the time.  Above the band
the method is overconfident (its σ too small for its errors), below it too cautious.  A flight's
average NEES (ANEES) is compared with 3; for independent epochs N·ANEES would be χ² with 3N
degrees of freedom, but a filter's errors are correlated in time, so that narrow band would
overstate the evidence and is not used.

This is the package's one NEES: a σ-based, diagonal NEES over x, y, z.  It uses the σ the
estimates carry because that is what the estimates file can carry (DESIGN.md: the columns
``t_s,x_m,y_m,z_m`` and, for a method that gives them, ``sx_m,sy_m,sz_m``; no covariance), so a
NEES computed from a file read back is the NEES of the method in memory, and every method with σ
is judged alike, fusion's full (3, 3) covariance
(:attr:`~firefly_vlp.localize.fusion.FusionResult.position_cov_m2`) included: its correlations
between the axes are left out.  The epochs are the scored ones (truth above the 0.25 m gate,
inside the truth's span) whose estimate is a fresh fix (``ok`` or ``degraded``) with every σ
finite and positive.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from firefly_vlp.analysis.evaluate import MIN_TRUE_HEIGHT_M, score
from firefly_vlp.localize.base import Estimates, fresh
from firefly_vlp.log import FlightLog
from firefly_vlp.testbed import FloatArray

#: Degrees of freedom of the position's NEES.
POSITION_DOF = 3


@dataclass(frozen=True)
class Consistency:
    """One flight's NEES (k,) at the times t_s (k,) of eq. 1's epochs."""

    t_s: FloatArray
    nees: FloatArray

    @property
    def mean(self) -> float:
        """The flight's average NEES (NaN without an epoch)."""
        return float(self.nees.mean()) if len(self.nees) else math.nan


def consistency(
    estimates: Estimates, log: FlightLog, min_true_height_m: float = MIN_TRUE_HEIGHT_M
) -> Consistency | None:
    """The NEES of ``estimates`` against ``log``'s truth (eq. 1), or None for estimates without σ."""
    if estimates.sigma_m is None:
        return None
    errors = score(estimates, log, min_true_height_m)
    sigma = estimates.sigma_m[errors.index]
    use = fresh(estimates.status[errors.index]) & np.all(np.isfinite(sigma) & (sigma > 0), axis=-1)
    nees = np.sum((errors.error_xyz_m[use] / sigma[use]) ** 2, axis=-1)
    return Consistency(t_s=errors.t_s[use], nees=nees)


def nees_band(probability: float = 0.95, dof: int = POSITION_DOF) -> tuple[float, float]:
    """The two-sided ``probability`` interval of a consistent NEES: χ²_dof quantiles."""
    from scipy.stats import chi2

    tail = (1.0 - probability) / 2
    return float(chi2.ppf(tail, dof)), float(chi2.ppf(1.0 - tail, dof))
