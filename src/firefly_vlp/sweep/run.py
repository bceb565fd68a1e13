"""The sweep engine: each point simulated and evaluated on an executor, stored as it finishes.

:func:`run_sweep` takes any ``concurrent.futures``-style executor (``submit`` returning a
:class:`concurrent.futures.Future`; :mod:`~firefly_vlp.sweep.executors` gives the CLI's), or
none (this process, one point at a time).  The parent builds each point's scenario (where the
frequency plans and the receivers' noise are measured once for the whole sweep), the executor
runs it (:func:`~firefly_vlp.sweep.point.run_point`), and the parent writes each finished point
into the sweep's folder at once, whole (:mod:`~firefly_vlp.sweep.store`): a worker lost
mid-point loses only that point's work (Dask runs it again elsewhere), an interrupted sweep
keeps every finished point, and re-running the same command skips them.  A point's seed derives
from the sweep's seed and the point itself (:meth:`~firefly_vlp.sweep.spec.SweepSpec.all_points`),
so any point re-run alone gives the same row (its timings aside).
"""

from __future__ import annotations

import concurrent.futures
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from firefly_vlp.sweep.point import PointTask, failed_record, finished, run_point
from firefly_vlp.sweep.scenarios import point_scenario
from firefly_vlp.sweep.spec import Point, SweepSpec
from firefly_vlp.sweep.store import open_sweep_folder, pending_points, store_record


@dataclass(frozen=True)
class SweepRun:
    """What a run did: points in the sweep, skipped as already stored, run, and failed."""

    total: int
    skipped: int
    run: int
    failed: int
    wall_s: float


def run_sweep(
    spec: SweepSpec,
    folder: str | Path,
    *,
    executor: concurrent.futures.Executor | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> SweepRun:
    """Run every point of ``spec`` not already stored in ``folder``, storing each as it finishes.

    ``folder``: a sweep's folder to resume, or one the output policy lets the sweep make
    (:func:`~firefly_vlp.sweep.store.open_sweep_folder`).  ``executor``: any
    ``concurrent.futures``-style executor, or None for this process.  ``progress(done, failed)``
    is called after each point.  Failed points (stored with their error) run again on the next
    call; finished ones never do.
    """
    folder = open_sweep_folder(folder, spec)
    points = spec.all_points()
    todo = pending_points(spec, folder)
    start = time.perf_counter()
    done = failed = 0
    submission = uuid.uuid4().hex  # this run's tasks are its own (PointTask)

    def store(point: Point, record: dict[str, Any]) -> None:
        nonlocal done, failed
        store_record(folder, point, record)
        done += 1
        failed += not finished(record)
        if progress is not None:
            progress(done, failed)

    if executor is None:
        for point in todo:
            store(point, run_point(PointTask(spec, point)))
    else:
        futures: dict[concurrent.futures.Future[dict[str, Any]], Point] = {}
        try:
            for point in todo:
                try:
                    scenario = point_scenario(spec, point.values, f"{spec.name}: point {point.index}")
                except Exception:
                    store(point, run_point(PointTask(spec, point)))  # records the same error
                    continue
                task = PointTask(spec, point, scenario, submission)
                futures[executor.submit(run_point, task)] = point
            for future in concurrent.futures.as_completed(futures):
                point = futures[future]
                try:
                    record = future.result()
                except Exception as exc:  # the worker, not the point, failed (e.g. killed too often)
                    record = failed_record(spec, point, repr(exc))
                store(point, record)
        finally:
            for future in futures:
                future.cancel()
    return SweepRun(
        total=len(points),
        skipped=len(points) - len(todo),
        run=done,
        failed=failed,
        wall_s=time.perf_counter() - start,
    )


__all__ = ["SweepRun", "run_sweep"]
