"""What the benchmark scripts share: best-of-n wall time, and the real flights when found."""

from __future__ import annotations

import os
import time
import warnings
from collections.abc import Callable
from pathlib import Path

from firefly_vlp.io import read_firefly_mat
from firefly_vlp.log import FlightLog


def real_flight_paths() -> list[Path]:
    """The eight real Firefly logs' paths, in ``FIREFLY_FLIGHTS_DIR`` or
    ``../shared/data/firefly-flights`` beside the project; empty when they are not there."""
    folder = Path(
        os.environ.get("FIREFLY_FLIGHTS_DIR", Path(__file__).parents[1] / "../shared/data/firefly-flights")
    )
    return sorted(folder.glob("logcurve_t*.mat")) if folder.is_dir() else []


def real_flights() -> list[FlightLog]:
    """The eight real Firefly logs (:func:`real_flight_paths`), read; empty when they are not there."""
    paths = real_flight_paths()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the logs' known trailing rows
        return [read_firefly_mat(p) for p in paths]


def best_of(n: int, run: Callable[[], object]) -> float:
    """The shortest of ``n`` wall times (s) of ``run()``: the least disturbed by other work."""
    best = float("inf")
    for _ in range(n):
        start = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - start)
    return best
