"""Where a sweep's points run: a Dask ``LocalCluster``, a running Dask cluster, local processes.

:func:`open_executor` gives the CLI's executor: a :func:`local_cluster` on this machine's cores
(started and stopped with the block), the Dask cluster at ``--scheduler``, or, without Dask,
local processes (:class:`concurrent.futures.ProcessPoolExecutor`); with ``--workers 0``, none
(the points run in this process).

A Dask worker computes a point as fast as this process does only if its allocator is left
alone.  Dask's nanny starts each worker with ``MALLOC_TRIM_THRESHOLD_=65536`` (its config
``distributed.nanny.pre-spawn-environ``, meant to hand freed memory back to the system at
once).  Setting that variable turns off glibc's adaptive mmap threshold, so every temporary
array over 128 KiB is a fresh ``mmap`` whose pages fault in one by one and go back at ``free``:
a point of the sweep benchmark took about 16 400 page faults against 3-11 in this process, and
twice the CPU time (0.19 s against 0.10 s; this process with the variable set took 0.19 s
too).  :func:`local_cluster` starts its workers without it, whatever this process's environment
holds (a nanny started here before writes it into ``os.environ``, where later workers would
inherit it); the nannies' other settings (one BLAS thread each) stay.

Tasks go to Dask with ``pure=False``: a point submitted again (a sweep resumed while the
cancelled tasks of the interrupted run are still being released) is a new task, not a key the
scheduler may be cancelling.
"""

from __future__ import annotations

import concurrent.futures
import logging
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from firefly_vlp.errors import InputError

_ALLOCATOR_VARIABLE = "MALLOC_TRIM_THRESHOLD_"
#: Where a local cluster's scheduler serves its HTTP routes (a free port on the loopback).
LOOPBACK_ANY_PORT = "127.0.0.1:0"
#: The Dask settings of :func:`local_cluster`: no ``MALLOC_TRIM_THRESHOLD_`` in the workers'
#: environment (module docstring).
LOCAL_CLUSTER_CONFIG = {f"distributed.nanny.pre-spawn-environ.{_ALLOCATOR_VARIABLE}": None}


@contextmanager
def _without_environ(name: str) -> Iterator[None]:
    """``os.environ`` without ``name`` for the block (so child processes do not inherit it)."""
    saved = os.environ.pop(name, None)
    try:
        yield
    finally:
        if saved is not None:
            os.environ[name] = saved


@contextmanager
def local_cluster(n_workers: int, *, quiet: bool = True) -> Iterator[Any]:
    """A Dask ``LocalCluster`` of ``n_workers`` one-thread worker processes on 127.0.0.1 (no
    dashboard, no fixed port), started for the block and stopped after it; the workers' allocator left at
    glibc's defaults (module docstring).  ``quiet``: not the nannies' "still alive, killing" on
    the way out."""
    import dask
    from distributed import LocalCluster

    with (
        dask.config.set(LOCAL_CLUSTER_CONFIG),
        _without_environ(_ALLOCATOR_VARIABLE),  # for the nannies' spawns, restarts included
        LocalCluster(
            n_workers=n_workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,  # no dashboard; its HTTP routes on a free loopback port, not
            scheduler_kwargs={"dashboard_address": LOOPBACK_ANY_PORT},  # 8787 (taken: a warning)
            silence_logs=logging.ERROR if quiet else logging.WARNING,
        ) as cluster,
    ):
        yield cluster


def dask_executor(client: Any) -> concurrent.futures.Executor:
    """The ``concurrent.futures`` executor of a Dask ``client`` whose every submission is a task
    of its own (``pure=False``, module docstring)."""
    return client.get_executor(pure=False)


@contextmanager
def open_executor(
    scheduler: str | None, workers: int | None, say: Callable[[str], None]
) -> Iterator[concurrent.futures.Executor | None]:
    """The CLI's executor (module docstring); None for ``workers == 0`` (this process).  ``say``
    tells the user which one runs."""
    if workers is not None and workers < 0:
        raise InputError(f"--workers must be 0 (this process) or more, got {workers}")
    if workers == 0:
        if scheduler is not None:
            raise InputError("--workers 0 runs the points in this process; it takes no --scheduler")
        say("running the points in this process")
        yield None
        return
    try:
        from distributed import Client
    except ImportError:
        if scheduler is not None:
            raise InputError(
                "--scheduler needs Dask, which is not installed: pip install 'firefly-vlp[sweep]'"
            ) from None
        n = workers or os.cpu_count() or 1
        say(
            f"Dask is not installed: running on {n} local processes "
            "(pip install 'firefly-vlp[sweep]' for Dask)"
        )
        with concurrent.futures.ProcessPoolExecutor(max_workers=n) as pool:
            yield pool
        return
    if scheduler is not None:
        if workers is not None:
            raise InputError(
                "--workers starts a local cluster; with --scheduler the cluster has its own workers"
            )
        try:
            client = Client(scheduler, timeout=10)
        except (OSError, TimeoutError) as exc:
            raise InputError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        say(f"running on the Dask cluster at {scheduler}")
        with client:
            yield dask_executor(client)
        return
    n = workers or os.cpu_count() or 1
    with local_cluster(n) as cluster, Client(cluster) as client:
        say(f"running on a Dask LocalCluster of {n} worker(s) on this machine")
        yield dask_executor(client)


def require_sweep_extra() -> None:
    """An InputError naming the extra unless pyarrow (the results' Parquet table) and matplotlib
    (its figures) are installed."""
    try:
        import matplotlib  # noqa: F401
        import pyarrow  # noqa: F401
    except ImportError:
        raise InputError(
            "sweeps write Parquet tables and figures, which need pyarrow and matplotlib: "
            "pip install 'firefly-vlp[sweep]'"
        ) from None


__all__ = ["LOCAL_CLUSTER_CONFIG", "dask_executor", "local_cluster", "open_executor", "require_sweep_extra"]
