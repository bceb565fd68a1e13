"""Shared fixtures: the real Firefly flight logs (skipped where absent) and a synthetic flight;
:func:`spawn`, a command as a child process that cannot outlive the test run.

The real logs are never part of the repository: they are read in place from
``FIREFLY_FLIGHTS_DIR``, by default ``../shared/data/firefly-flights`` next to the repository.
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import os
import signal
import subprocess
import sys
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from firefly_vlp.flight import PaperRoute
from firefly_vlp.io import read_firefly_mat
from firefly_vlp.log import DataWarning, FlightLog, Stream
from firefly_vlp.simulate.direct_readings import DirectReadings
from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight
from firefly_vlp.testbed import Testbed

# The suite runs on every core through pytest-xdist (pyproject's ``-n auto``; the hook below);
# the commands' first-run warm-up children (cli.warmup) would only take CPU from the other
# workers.  Its own tests turn it on where they test it.
os.environ["FIREFLY_WARMUP"] = "0"


def pytest_xdist_auto_num_workers(config: pytest.Config) -> int:
    """``-n auto``: one worker per core this process may use (at most :data:`MAX_WORKERS`);
    none (the tests run in this process) on one core, or where the run names its tests or a
    ``-k`` (a few tests start faster without workers).  Each test file goes whole to one
    worker (``--dist loadfile``), so a module's fixtures (the real flights' evaluations) are
    computed once."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    whole_suite = config.args_source == pytest.Config.ArgsSource.TESTPATHS or all(
        Path(arg).resolve() == Path(__file__).parent for arg in config.args
    )
    if cores < 2 or not whole_suite or config.option.keyword:
        return 0
    return min(cores, MAX_WORKERS)


#: At most this many workers: each compiles (or loads) the kernels its files call and holds the
#: session fixtures (the real flights, their evaluations) in its own memory, so more than a few
#: cost more than they save on this suite.
MAX_WORKERS = 4


#: The paper's testbed read by the direct-readings receiver (no receiver chain).
PAPER_DIRECT = SimulationParams(testbed=Testbed.paper(), receiver=DirectReadings())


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
    log = simulate_flight(PAPER_DIRECT, PaperRoute(), np.random.default_rng(9), name="synthetic")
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
def real_logs(load_real_flight: Callable[[str], FlightLog]) -> dict[str, FlightLog]:
    """The eight real logs by flight name (``"t1"`` .. ``"t8"``), read once for the whole run.
    Their arrays are read-only: a test that changes a reading works on a copy, never on the
    logs the other tests share."""
    logs = {}
    for flight in FLIGHTS:
        log = load_real_flight(flight)
        for stream in log.streams.values():
            stream.t_s.flags.writeable = False
            stream.values.flags.writeable = False
        logs[flight] = log
    return logs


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
    return simulate_flight(PAPER_DIRECT, PaperRoute(), np.random.default_rng(1), name="synthetic")


# --- child processes that cannot outlive the test run ------------------------------------------
#
# ``firefly emulate`` serves until it is stopped, and ``firefly live`` until its link times out:
# a test run killed in the middle (Ctrl-C twice, SIGTERM, SIGKILL, a CI timeout) used to leave
# them running.  :func:`spawn` starts each in a process group of its own, asks the kernel to send
# it SIGTERM when the test run's process dies however it dies (Linux ``PR_SET_PDEATHSIG``; both
# commands stop cleanly on SIGTERM), and the autouse fixture below ends the group of every child
# still running when its test ends, passed, failed or interrupted.

#: The command as a user runs it (``python -m firefly_vlp``).
FIREFLY = [sys.executable, "-m", "firefly_vlp"]
_PR_SET_PDEATHSIG = 1
_LIBC: Any = ctypes.CDLL(None, use_errno=True) if sys.platform.startswith("linux") else None
_CHILDREN: list[subprocess.Popen[str]] = []


def _die_with_the_test_run() -> None:  # runs in the child, between fork and exec
    if _LIBC is not None:
        _LIBC.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


def spawn(argv: list[str], **options: Any) -> subprocess.Popen[str]:
    """``subprocess.Popen(argv, text=True, **options)`` in a new session (its own process group),
    SIGTERMed by the kernel if the test run dies, and stopped at the end of the test."""
    process = subprocess.Popen(
        argv, text=True, start_new_session=True, preexec_fn=_die_with_the_test_run, **options
    )
    _CHILDREN.append(process)
    return process


def run_command(argv: list[str], timeout_s: float, **options: Any) -> subprocess.CompletedProcess[str]:
    """``subprocess.run(argv, capture_output=True, text=True, timeout=...)`` through :func:`spawn`:
    on a timeout the child's whole group is killed before the error is raised."""
    process = spawn(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, **options)
    try:
        out, err = process.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        stop_group(process)
        raise
    return subprocess.CompletedProcess(argv, process.returncode, out, err)


def stop_group(process: subprocess.Popen[str], grace_s: float = 5.0) -> None:
    """End ``process`` and its group while it runs: SIGTERM, then SIGKILL after ``grace_s``.
    (A child already reaped is left alone: its group id may belong to another process by now.)"""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        if process.poll() is not None:
            break
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(process.pid, sig)
        with contextlib.suppress(subprocess.TimeoutExpired):
            process.wait(timeout=grace_s)
    with contextlib.suppress(ValueError, OSError, subprocess.TimeoutExpired):
        process.communicate(timeout=grace_s)  # close its pipes


@pytest.fixture(autouse=True)
def _children_stopped() -> Iterator[None]:
    """Every child :func:`spawn` started in a test is stopped when the test ends."""
    first = len(_CHILDREN)
    try:
        yield
    finally:
        for process in _CHILDREN[first:]:
            stop_group(process)
        del _CHILDREN[first:]
