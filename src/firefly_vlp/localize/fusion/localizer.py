"""The ``fusion`` localizer: its batch path, the replay of a log through :class:`FusionFilter`.

.. note:: The replay loop here (:func:`replay`) is one of the hand-written loops issue 12 asks
   to make one (``FlightLog``'s time-ordered event stream and one replay loop for every
   streaming localizer); when that loop lands, :func:`replay` should become a call of it.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.localize.base import STATUS_NONE, Estimates
from firefly_vlp.localize.fusion.filter import FusionFilter, FusionFix
from firefly_vlp.localize.fusion.params import FusionParams
from firefly_vlp.localize.height import ACCELERATION, ATTITUDE, BAROMETER, event_order
from firefly_vlp.log import FlightLog


@dataclass(frozen=True, kw_only=True)
class FusionResult:
    """Estimates plus the filter's own (n, 3, 3) position covariance at each epoch."""

    estimates: Estimates
    position_cov_m2: np.ndarray

    def nees(self, log: FlightLog, min_true_height_m: float = 0.25) -> np.ndarray:
        """Normalised estimation error squared eᵀ·P⁻¹·e of the position at each epoch with an
        estimate, while the true height exceeds ``min_true_height_m`` (as scored).

        A consistent filter's NEES averages the state dimension, 3.
        """
        if log.truth is None:
            raise InputError(f"flight {log.name}: NEES needs ground truth")
        truth = log.truth.interpolate(self.estimates.t_s)
        error = self.estimates.position_m - truth
        keep = (truth[:, 2] > min_true_height_m) & np.all(np.isfinite(error), axis=-1)
        cov = self.position_cov_m2[keep]
        return np.einsum("ni,ni->n", error[keep], np.linalg.solve(cov, error[keep][..., None])[..., 0])


@dataclass(frozen=True, kw_only=True)
class Fusion:
    """The fusion localizer (see the module docstring)."""

    params: FusionParams = field(default_factory=FusionParams)
    name: str = "fusion"

    def locate(self, log: FlightLog) -> Estimates:
        return self.run(log).estimates

    def run(self, log: FlightLog) -> FusionResult:
        """Estimates and covariances of ``log`` (causal)."""
        return _run(log, self.params)


def replay(flt: FusionFilter, log: FlightLog) -> Iterator[tuple[int, int, FusionFix | None]]:
    """Feed ``log``'s samples to ``flt`` in :func:`event_order`; after each, yield its stream
    kind, its index in that stream and, for a power epoch, the epoch's estimate."""
    acc, att, baro, power = log.require("acceleration", "attitude", "barometer", "power", by="fusion")
    for kind, i, _ in zip(*event_order(acc.t_s, att.t_s, baro.t_s, power.t_s), strict=True):
        fix = None
        if kind == ACCELERATION:
            flt.acceleration(float(acc.t_s[i]), acc.values[i])
        elif kind == ATTITUDE:
            flt.attitude(float(att.t_s[i]), att.values[i])
        elif kind == BAROMETER:
            flt.barometer(float(baro.t_s[i]), float(baro.values[i, 0]))
        else:
            fix = flt.power(float(power.t_s[i]), power.values[i])
        yield kind, i, fix


def _run(log: FlightLog, prm: FusionParams) -> FusionResult:
    """The log's samples replayed through a :class:`FusionFilter`."""
    flt = FusionFilter(log.testbed, prm, log.takeoff_height_m)
    (power,) = log.require("power", by="fusion")
    n = len(power)
    out = np.full((n, 3), np.nan)
    out_cov = np.full((n, 3, 3), np.nan)
    status = np.full(n, STATUS_NONE, dtype=object)
    evals = np.zeros(n, dtype=int)
    for _, i, fix in replay(flt, log):
        if fix is not None:
            out[i], out_cov[i], status[i], evals[i] = (
                fix.position_m,
                fix.position_cov_m2,
                fix.status,
                fix.evals,
            )
    return fusion_result(log, out, out_cov, status, evals)


def fusion_result(
    log: FlightLog, position_m: np.ndarray, cov_m2: np.ndarray, status: np.ndarray, evals: np.ndarray
) -> FusionResult:
    """The result of a fusion-filter run over ``log``'s power epochs: positions (n, 3), their
    covariances (n, 3, 3), statuses (n,) and evaluations (n,), with σ from the covariances."""
    power = log.power
    assert power is not None  # the run required it
    estimates = Estimates(
        t_s=power.t_s,
        position_m=position_m,
        evals=evals,
        n_leds=log.testbed.noise.usable(power.values).sum(-1),
        status=status.astype(str),
        sigma_m=position_std_m(cov_m2),
    )
    return FusionResult(estimates=estimates, position_cov_m2=cov_m2)


def position_std_m(position_cov_m2: np.ndarray) -> np.ndarray:
    """σx, σy, σz (..., 3) from position covariances (..., 3, 3)."""
    return np.sqrt(np.diagonal(position_cov_m2, axis1=-2, axis2=-1))


__all__ = ["Fusion", "FusionResult", "fusion_result", "position_std_m", "replay"]
