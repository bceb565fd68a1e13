"""Shared fixtures: the real Firefly flight logs (skipped where absent) and a synthetic flight.

The real logs are never part of the repository: they are read in place from
``FIREFLY_FLIGHTS_DIR``, by default ``../shared/data/firefly-flights`` next to the repository.
"""

from __future__ import annotations

import dataclasses
import os
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from firefly_vlp.io import read_firefly_mat
from firefly_vlp.log import DataWarning, FlightLog, Stream
from firefly_vlp.simulate.direct_readings import synthetic_flight
from firefly_vlp.testbed import Testbed

REPO_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_FLIGHTS_DIR = REPO_ROOT / "../shared/data/firefly-flights"
FLIGHTS = tuple(f"t{i}" for i in range(1, 9))
#: The real logs whose table ends with one all-NaN row, which the reader drops with a DataWarning.
TRAILING_NAN_TABLE = {"t1": "axayaz", "t4": "axayaz", "t5": "xyzrpy"}


def flights_dir_path() -> Path:
    """Where the real logs are looked for (``FIREFLY_FLIGHTS_DIR`` or the default)."""
    return Path(os.environ.get("FIREFLY_FLIGHTS_DIR", str(DEFAULT_FLIGHTS_DIR)))


def expected_data_warnings(flight: str) -> list[str]:
    """The DataWarning messages reading ``logcurve_<flight>.mat`` must give, in order."""
    table = TRAILING_NAN_TABLE.get(flight)
    if table is None:
        return []
    return [f"stream logcurve_{flight}.mat:{table}: dropped 1 trailing row(s) without a time stamp"]


def gapped_flight() -> tuple[FlightLog, FlightLog, np.ndarray, np.ndarray]:
    """A synthetic loop flight and its copy with no reading at all before 0.35 s and only two
    LEDs between 8 and 9 s (one NaN, one zero): (clean, gapped, epoch times, the gap's mask)."""
    log = synthetic_flight(Testbed.paper(), np.random.default_rng(9))
    power = log.power.values.copy()
    t = log.power.t_s
    gap = (t > 8.0) & (t < 9.0)
    power[gap, 0] = np.nan
    power[gap, 2] = 0.0
    power[t < 0.35, :] = np.nan  # nothing at all at the start: no fix yet
    return log, dataclasses.replace(log, power=Stream(t, power)), t, gap


@pytest.fixture(scope="session")
def flights_dir() -> Path:
    """The folder of the eight real Firefly logs, or skip the test with the reason."""
    folder = flights_dir_path()
    if not folder.is_dir():
        pytest.skip(
            f"real Firefly flight logs not found: {folder} is not a folder "
            "(set FIREFLY_FLIGHTS_DIR to the folder holding logcurve_t1.mat ... logcurve_t8.mat)"
        )
    missing = [f"logcurve_{f}.mat" for f in FLIGHTS if not (folder / f"logcurve_{f}.mat").is_file()]
    if missing:
        pytest.skip(f"real Firefly flight logs incomplete in {folder}: missing {', '.join(missing)}")
    return folder


@pytest.fixture(scope="session")
def load_real_flight(flights_dir: Path) -> Callable[[str], FlightLog]:
    """``load_real_flight("t4")``: read a real log, requiring exactly its known DataWarnings."""

    def load(flight: str) -> FlightLog:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            log = read_firefly_mat(flights_dir / f"logcurve_{flight}.mat")
        messages = [str(w.message) for w in caught]
        assert all(issubclass(w.category, DataWarning) for w in caught), messages
        assert messages == expected_data_warnings(flight)
        return log

    return load


@pytest.fixture(scope="session")
def flight_t1(flights_dir: Path) -> FlightLog:
    """Real flight t1 (its acceleration table ends with a NaN-time row: a DataWarning)."""
    with pytest.warns(DataWarning, match=r"logcurve_t1\.mat:axayaz: dropped 1 trailing row"):
        return read_firefly_mat(flights_dir / "logcurve_t1.mat")


@pytest.fixture(scope="session")
def flight_t2(load_real_flight: Callable[[str], FlightLog]) -> FlightLog:
    """Real flight t2 (reads without any warning)."""
    return load_real_flight("t2")


@pytest.fixture
def synthetic_log() -> FlightLog:
    """The synthetic loop flight over the paper's testbed, seed 1."""
    return synthetic_flight(Testbed.paper(), np.random.default_rng(1))
