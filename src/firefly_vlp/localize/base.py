"""What every localizer returns, and the helpers they share.

A localizer is a frozen dataclass of its parameters with one method,
``locate(log: FlightLog) -> Estimates``: one estimate per received-power epoch, on the log's
clock, causal (the estimate at t uses only samples with time stamps ≤ t).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Protocol

import numpy as np

from firefly_vlp.log import FlightLog
from firefly_vlp.testbed import FloatArray

if TYPE_CHECKING:
    import pandas as pd

#: Status of an estimate: a fresh fix, the last fix held (too few usable LEDs), or none yet.
STATUS_OK, STATUS_HELD, STATUS_NONE = "ok", "held", "none"


#: The estimates file's columns of the standard deviations, where a method gives them.
STD_COLUMNS = ("sx_m", "sy_m", "sz_m")


@dataclass(frozen=True, eq=False, repr=False)
class Estimates:
    """Time-stamped position estimates of one flight.

    t_s (n,); position_m (n, 3) testbed frame (NaN where status is "none"); evals (n,) model
    evaluations spent on each fix; n_leds (n,) usable LEDs; status (n,) "ok" | "held" | "none";
    sigma_m (n, 3) the method's own standard deviations σx, σy, σz (m) of each estimate, or None
    for a method that has none (NaN at epochs without one).  Equal when every field is (NaN
    equal to NaN); :meth:`to_dataframe` is the estimates file's table.
    """

    t_s: FloatArray
    position_m: FloatArray
    evals: np.ndarray
    n_leds: np.ndarray
    status: np.ndarray
    sigma_m: FloatArray | None = None

    def __len__(self) -> int:
        return len(self.t_s)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Estimates):
            return NotImplemented
        return all(
            np.shape(a) == np.shape(b) and bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))
            for a, b in (
                (np.asarray(getattr(self, f.name)), np.asarray(getattr(other, f.name))) for f in fields(self)
            )
        )

    def __repr__(self) -> str:
        statuses, numbers = np.unique(self.status, return_counts=True)
        counts = ", ".join(f"{s} {n}" for s, n in zip(statuses, numbers, strict=True))
        span = f", t_s {self.t_s[0]:g}..{self.t_s[-1]:g}" if len(self) else ""
        return f"Estimates({len(self)} epochs{span}; {counts or 'empty'})"

    def to_dataframe(self) -> pd.DataFrame:
        """The estimates as the estimates file's table: t_s, x_m, y_m, z_m, status, n_leds,
        evals, and sx_m, sy_m, sz_m where the method gives standard deviations."""
        import pandas as pd

        columns = {
            "t_s": self.t_s,
            "x_m": self.position_m[:, 0],
            "y_m": self.position_m[:, 1],
            "z_m": self.position_m[:, 2],
            "status": self.status,
            "n_leds": self.n_leds,
            "evals": self.evals,
        }
        if self.sigma_m is not None:
            columns |= {name: self.sigma_m[:, k] for k, name in enumerate(STD_COLUMNS)}
        return pd.DataFrame(columns)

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


def is_causal(localizer: Localizer) -> bool:
    """Whether ``localizer``'s estimate at t uses only samples at or before t (every method but
    those that say ``causal = False``, such as ``fusion-smoother``)."""
    return bool(getattr(localizer, "causal", True))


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
