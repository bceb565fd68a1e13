"""The estimates file (DESIGN.md): ``t_s,x_m,y_m,z_m`` then ``status,n_leds,evals``, then
``sx_m,sy_m,sz_m`` (the estimate's standard deviations) for a method that gives them.

One row per received-power epoch, testbed frame, time order.  Written atomically.  Numbers are
written as the shortest decimal that reads back to the same double (Python's ``repr``): exact
round trip, and no float noise (``172.118``, not ``172.11799999999999``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from firefly_vlp.errors import InputError
from firefly_vlp.io.canonical import ROUND_TRIP
from firefly_vlp.io.outputs import write_file
from firefly_vlp.localize.base import STD_COLUMNS, Estimates

COLUMNS = ["t_s", "x_m", "y_m", "z_m", "status", "n_leds", "evals"]


def write_estimates(estimates: Estimates, path: str | Path, *, force: bool = False) -> Path:
    """Write ``estimates`` to ``path`` whole or not at all; an existing file only with ``force``
    (the output policy of :mod:`firefly_vlp.io.outputs`)."""
    path = Path(path)
    table = estimates.to_dataframe()
    text = table.to_csv(index=False, na_rep="nan")  # the shortest round-trip repr
    return write_file(path, text, force=force)


def read_estimates(path: str | Path) -> Estimates:
    """Read an estimates file (the four leading columns are required; the rest are optional)."""
    path = Path(path)
    try:
        table = pd.read_csv(path, keep_default_na=False, na_values=["nan", "NaN", ""], **ROUND_TRIP)
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise InputError(f"{path}: not a readable estimates file ({exc})") from None
    if list(table.columns[:4]) != COLUMNS[:4]:
        raise InputError(f"{path}: columns must start with {COLUMNS[:4]}, got {list(table.columns)}")
    n = len(table)
    return Estimates(
        t_s=table["t_s"].to_numpy(float),
        position_m=table[["x_m", "y_m", "z_m"]].to_numpy(float),
        evals=table["evals"].to_numpy(int) if "evals" in table else np.zeros(n, dtype=int),
        n_leds=table["n_leds"].to_numpy(int) if "n_leds" in table else np.zeros(n, dtype=int),
        status=table["status"].to_numpy(str) if "status" in table else np.full(n, "ok"),
        sigma_m=table[list(STD_COLUMNS)].to_numpy(float) if set(STD_COLUMNS) <= set(table) else None,
    )
