"""What every localizer returns, and the helpers they share.

A localizer is a frozen dataclass of its parameters with one method,
``locate(log: FlightLog) -> Estimates``: one estimate per received-power epoch, on the log's
clock, causal (the estimate at t uses only samples with time stamps ≤ t).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from firefly_vlp.log import FlightLog
from firefly_vlp.testbed import FloatArray

#: Status of an estimate: a fresh fix, the last fix held (too few usable LEDs), or none yet.
STATUS_OK, STATUS_HELD, STATUS_NONE = "ok", "held", "none"


@dataclass(frozen=True)
class Estimates:
    """Time-stamped position estimates of one flight.

    t_s (n,); position_m (n, 3) testbed frame (NaN where status is "none"); evals (n,) model
    evaluations spent on each fix; n_leds (n,) usable LEDs; status (n,) "ok" | "held" | "none".
    """

    t_s: FloatArray
    position_m: FloatArray
    evals: np.ndarray
    n_leds: np.ndarray
    status: np.ndarray

    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def evals_per_fix(self) -> float:
        """Mean model evaluations per epoch that produced a fix."""
        fixed = self.status == STATUS_OK
        return float(self.evals[fixed].mean()) if fixed.any() else 0.0


class Localizer(Protocol):
    """Anything with a ``name`` and a causal ``locate``."""

    @property
    def name(self) -> str: ...

    def locate(self, log: FlightLog) -> Estimates: ...


def hold_missing(position_m: FloatArray, fixed: np.ndarray) -> tuple[FloatArray, np.ndarray]:
    """Hold the last fix over epochs without one; returns positions and status (causal)."""
    last = np.where(fixed, np.arange(len(fixed)), -1)
    last = np.maximum.accumulate(last) if len(last) else last
    held = np.where(last[:, None] >= 0, position_m[np.maximum(last, 0)], np.nan)
    status = np.where(fixed, STATUS_OK, np.where(last >= 0, STATUS_HELD, STATUS_NONE))
    return held, status


def estimates_from_fixes(log: FlightLog, position_m: FloatArray, evals: np.ndarray) -> Estimates:
    """Estimates of a memoryless localizer: per-epoch fixes (n, 3), NaN where none, held over."""
    held, status = hold_missing(position_m, np.all(np.isfinite(position_m), axis=-1))
    (power,) = log.require("power")
    return Estimates(
        t_s=power.t_s,
        position_m=held,
        evals=evals,
        n_leds=log.testbed.noise.usable(power.values).sum(-1),
        status=status,
    )
