"""The sweep engine: each point simulated and evaluated on an executor, stored as it finishes.

A point is its scenario (the base scenario's table with the point's values set,
:func:`point_table`) flown ``flights`` times with the point's own seed, every method run on
those flights (:func:`firefly_vlp.analysis.evaluate.evaluate`), one row per method: the parameters, the
seed, every statistic of ``summary.csv`` and the time spent.  A point that raises records its
error in its rows (status ``failed``) and the sweep goes on.

Executors.  :func:`run_sweep` takes any ``concurrent.futures``-style executor (``submit``
returning a :class:`concurrent.futures.Future`), or none (this process, one point at a time).
:func:`open_executor` gives the CLI's: a Dask ``LocalCluster`` on this machine's cores (started
and stopped with the block), the Dask cluster at ``--scheduler``, or, without Dask, local
processes (:class:`concurrent.futures.ProcessPoolExecutor`).  The parent writes each finished
point to ``DIR/points/<id>.json`` at once, atomically: a worker lost mid-point loses only that
point's work (Dask runs it again elsewhere), an interrupted sweep keeps every finished point,
and re-running the same command skips them.  A point's seed derives from the sweep's seed and
the point itself (:meth:`~firefly_vlp.sweep.spec.SweepSpec.all_points`), so any point re-run
alone gives the same row (its timings aside).
"""

from __future__ import annotations

import concurrent.futures
import copy
import functools
import json
import logging
import math
import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from firefly_vlp.analysis.evaluate import FLIGHT_COLUMNS, evaluate
from firefly_vlp.errors import InputError
from firefly_vlp.io.outputs import write_file
from firefly_vlp.io.tables import read_toml
from firefly_vlp.io.testbed_toml import testbed_to_table
from firefly_vlp.receiver import ChainParams, frequency_plan
from firefly_vlp.simulate.scenario import SCENARIOS, Scenario, scenario_from_table
from firefly_vlp.sweep.spec import Point, SweepSpec, canonical
from firefly_vlp.testbed import PRESETS, Testbed

POINTS_DIR = "points"
#: The marker and manifest of a sweep's output folder: the folder is the sweep's own.
MANIFEST = ".firefly-sweep.json"
#: The statistics a point's row takes from the evaluation's summary, in order: every one of
#: summary.csv's (the evaluation's own list), and the number of flights.
STATISTICS = (*FLIGHT_COLUMNS, "n_flights")


# --- the point's scenario ----------------------------------------------------------------------


def _base_table(spec: SweepSpec) -> tuple[dict[str, Any], str, Path]:
    """The base scenario as a scenario-file table, where it comes from, and its folder."""
    if spec.scenario in SCENARIOS:
        return {"preset": spec.scenario}, f"scenario {spec.scenario}", spec.folder
    path = spec.folder / spec.scenario
    return read_toml(path, missing=f"{path}: no such scenario file"), str(path), path.parent


def _base_scenario(spec: SweepSpec) -> Scenario:
    return _scenario_of(spec.scenario, spec.folder, spec.scenario_digest)


@functools.lru_cache(maxsize=8)
def _scenario_of(scenario: str, folder: Path, digest: str) -> Scenario:
    """The base scenario, built once per process (``digest`` keys an edited file apart)."""
    if scenario in SCENARIOS:
        return SCENARIOS[scenario]()
    path = folder / scenario
    return scenario_from_table(
        read_toml(path, missing=f"{path}: no such scenario file"), str(path), path.parent
    )


@functools.lru_cache(maxsize=32)
def _plan_frequencies(receiver: ChainParams, n_leds: int, min_frequency_hz: float) -> tuple[float, ...]:
    """The frequency IDs of a layout of ``n_leds`` on ``receiver`` (one plan per worker and size)."""
    return frequency_plan(receiver, n_leds, min_frequency_hz=min_frequency_hz).frequencies_hz


def _testbed_reference(testbed: Testbed) -> dict[str, Any]:
    """A scenario-file testbed table for ``testbed``: its preset's name, else its parameters (the
    noise left to the receiver to measure, as a file stating none)."""
    if testbed.name in PRESETS and PRESETS[testbed.name]() == testbed:
        return {"preset": testbed.name}
    table = testbed_to_table(testbed)
    table.pop("noise")
    return table


def _grid_leds(
    testbed: Testbed, receiver: ChainParams, layout: dict[str, Any], where: str
) -> list[dict[str, Any]]:
    """The LED tables of a grid layout (``layout.grid``, ``layout.spacing_m``, ``layout.z_m``)
    of the base testbed's first LED, centred in its room, at a frequency plan's IDs."""
    grid = layout.get("grid")
    if grid is None:
        n = round(math.sqrt(testbed.n_leds))
        grid = [n, n] if n * n == testbed.n_leds else None
        if grid is None:
            raise InputError(
                f"{where}: layout.spacing_m or z_m needs layout.grid (the base is no square grid)"
            )
    counts: list[Any] = [grid, grid] if not isinstance(grid, list) else list(grid)
    if len(counts) != 2:
        raise InputError(f"{where}: layout.grid must be a count or [nx, ny], got {grid!r}")
    nx, ny = counts
    for what, count in (("grid", nx), ("grid", ny)):
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise InputError(
                f"{where}: layout.{what} must be a count or [nx, ny] of counts >= 1, got {grid!r}"
            )
    if nx * ny < 3:
        raise InputError(f"{where}: layout.grid {grid!r} has {nx * ny} LEDs; at least three are needed")
    room = testbed.room_m
    spacing = layout.get("spacing_m", min(room[0] / nx, room[1] / ny))
    z = layout.get("z_m", float(testbed.led_positions_m[:, 2].mean()))
    for key, value in (("spacing_m", spacing), ("z_m", z)):
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise InputError(f"{where}: layout.{key} must be a number, got {value!r}")
    lowest = min(led.frequency_hz for led in testbed.leds)
    frequencies = _plan_frequencies(receiver, nx * ny, lowest)
    template = {
        k: v
        for k, v in testbed_to_table(testbed)["leds"][0].items()
        if k not in ("position_m", "frequency_hz")
    }
    leds: list[dict[str, Any]] = []
    for j in range(ny):
        for i in range(nx):
            x = room[0] / 2 + (i - (nx - 1) / 2) * spacing
            y = room[1] / 2 + (j - (ny - 1) / 2) * spacing
            leds.append({**template, "position_m": [x, y, float(z)], "frequency_hz": frequencies[len(leds)]})
    return leds


def _set_path(table: dict[str, Any], path: list[str], value: Any, where: str) -> None:
    """table[path[0]][path[1]]... = value, creating tables on the way."""
    node = table
    for key in path[:-1]:
        child = node.setdefault(key, {})
        if not isinstance(child, dict):
            raise InputError(f"{where}: {key!r} is not a table in the base scenario")
        node = child
    node[path[-1]] = copy.deepcopy(value)


def point_table(spec: SweepSpec, values: dict[str, Any], where: str) -> tuple[dict[str, Any], str, Path]:
    """The scenario-file table of a point: the base's with ``values`` set (module docstring)."""
    table, source, folder = _base_table(spec)
    table = copy.deepcopy(table)
    layout = {k.partition(".")[2]: v for k, v in values.items() if k.startswith("layout.")}
    per_led = {k.partition(".")[2]: v for k, v in values.items() if k.startswith("leds.")}
    for name, value in values.items():
        if not name.startswith(("layout.", "leds.")):
            _set_path(table, name.split("."), value, where)
    if layout or per_led:
        base = _base_scenario(spec)
        if not isinstance(table.get("testbed"), dict):
            table["testbed"] = _testbed_reference(base.params.testbed)
        if layout:
            receiver = base.params.receiver
            if any(k.startswith("receiver.") for k in values):  # the point's own receiver
                receiver = scenario_from_table(
                    {**table, "testbed": table["testbed"]}, where, folder
                ).params.receiver
            table["testbed"]["leds"] = _grid_leds(base.params.testbed, receiver, layout, where)
        if per_led:
            leds = table["testbed"].get("leds") or testbed_to_table(base.params.testbed)["leds"]
            table["testbed"]["leds"] = [{**led, **copy.deepcopy(per_led)} for led in leds]
    return table, source, folder


def point_scenario(spec: SweepSpec, values: dict[str, Any], where: str) -> Scenario:
    """The scenario of a point (every check of :func:`~firefly_vlp.simulate.scenario.scenario_from_table`)."""
    table, source, folder = point_table(spec, values, where)
    return scenario_from_table(table, f"{where} (on {source})", folder)


def check_values(spec: SweepSpec, where: str) -> None:
    """Build every parameter's every value alone on the base scenario: an InputError names the
    first that does not build (an unknown field, a wrong type), before any point runs."""
    _base_scenario(spec)
    for parameter in spec.parameters:
        for value in parameter.values or (parameter.low, parameter.high):
            if parameter.integer and isinstance(value, float):
                value = round(value)
            point_scenario(spec, {parameter.name: value}, f"{where}: parameter {parameter.name} = {value!r}")


# --- one point ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class PointTask:
    """What a worker needs to run one point (picklable): the sweep, the point and, built by the
    parent (which has the frequency plans and the receiver's noise cached), its scenario."""

    spec: SweepSpec
    point: Point
    scenario: Scenario | None = None


def _cells(spec: SweepSpec, values: dict[str, Any]) -> dict[str, Any]:
    """A point's parameter values as table cells: a parameter whose values are all numbers, or
    all strings, as they are; any other (lists, tables, a mix) as JSON text, in every row."""
    out = {}
    for parameter in spec.parameters:
        value = values[parameter.name]
        kinds = {
            str if isinstance(v, str) else float if isinstance(v, int | float) else list
            for v in parameter.values
        }
        out[parameter.name] = value if len(kinds) <= 1 and list not in kinds else canonical(value)
    return out


def run_point(task: PointTask) -> dict[str, Any]:
    """Simulate and evaluate one point: its record (``rows``: one per method)."""
    spec, point = task.spec, task.point
    identity = {
        "point": point.index,
        "repeat": point.repeat,
        "point_id": point.point_id,
        "seed": point.seed,
        **_cells(spec, point.values),
    }
    start = time.perf_counter()
    simulate_s = math.nan
    try:
        scenario = task.scenario or point_scenario(spec, point.values, f"{spec.name}: point {point.index}")
        logs = scenario.simulate(seed=point.seed)
        simulate_s = time.perf_counter() - start
        result = evaluate(logs, spec.methods)
        summary = result.summary.set_index("method")
        evaluate_s = time.perf_counter() - start - simulate_s
        rows = [
            {
                **identity,
                "method": m,
                # Every statistic of summary.csv (a failed point's rows have STATISTICS, NaN).
                **{k: _plain(summary[k].loc[m]) for k in summary.columns},
                "simulate_s": simulate_s,
                "evaluate_s": evaluate_s,
                "status": "ok",
                "error": "",
            }
            for m in spec.methods
        ]
    except Exception as exc:  # a failed point records why; the sweep goes on
        rows = _failed_rows(identity, spec.methods, f"{type(exc).__name__}: {exc}", simulate_s)
    return {"point_id": point.point_id, "rows": rows}


def _plain(value: Any) -> Any:
    """A table cell as a plain Python value (JSON has no numpy scalars)."""
    return value.item() if hasattr(value, "item") else value


def _failed_rows(
    identity: dict[str, Any], methods: tuple[str, ...], error: str, simulate_s: float
) -> list[dict]:
    nan = math.nan
    return [
        {
            **identity,
            "method": m,
            **dict.fromkeys(STATISTICS, nan),
            "simulate_s": simulate_s,
            "evaluate_s": nan,
            "status": "failed",
            "error": error.splitlines()[0] if error else "failed",
        }
        for m in methods
    ]


# --- the output folder ----------------------------------------------------------------------------


def claim_output_folder(folder: Path, spec: SweepSpec) -> None:
    """Make ``folder`` the sweep's own, or refuse it: a missing or empty folder gets the manifest;
    a folder with a sweep's manifest is resumed (any sweep's: points are keyed by what they
    are); anything else is the user's and is refused.  (The one place the policy lives.)"""
    folder = Path(folder)
    manifest = folder / MANIFEST
    if folder.exists() and not folder.is_dir():
        raise InputError(f"{folder}: exists and is not a folder")
    if folder.is_dir() and any(folder.iterdir()) and not manifest.is_file():
        raise InputError(f"{folder}: folder exists and is not a firefly sweep's output; not writing into it")
    try:
        (folder / POINTS_DIR).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{folder}: cannot create it ({exc.strerror or exc})") from None
    if not manifest.is_file():
        text = json.dumps({"written_by": "firefly-vlp sweep", "name": spec.name}, indent=2) + "\n"
        write_file(manifest, text)


def _point_path(folder: Path, point: Point) -> Path:
    return Path(folder) / POINTS_DIR / f"{point.point_id}.json"


def stored_record(folder: Path, point: Point) -> dict[str, Any] | None:
    """The point's stored record, or None if it has not finished (or its file is unreadable)."""
    path = _point_path(folder, point)
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return record if isinstance(record, dict) and isinstance(record.get("rows"), list) else None


# --- the engine -----------------------------------------------------------------------------------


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

    ``executor``: any ``concurrent.futures``-style executor, or None for this process.
    ``progress(done, failed)`` is called after each point.  Failed points (stored with their
    error) run again on the next call; finished ones never do.
    """
    folder = Path(folder)
    claim_output_folder(folder, spec)
    points = spec.all_points()
    todo = pending_points(spec, folder)
    start = time.perf_counter()
    done = failed = 0

    def store(point: Point, record: dict[str, Any]) -> None:
        nonlocal done, failed
        write_file(_point_path(folder, point), json.dumps(record, allow_nan=True) + "\n")
        done += 1
        failed += not _finished(record)
        if progress is not None:
            progress(done, failed)

    if executor is None:
        for point in todo:
            store(point, run_point(PointTask(spec, point)))
    else:
        # Each point's scenario is built here, where the frequency plans and the receivers' noise
        # are measured once for the whole sweep; a point whose scenario does not build fails here.
        futures: dict[concurrent.futures.Future[dict[str, Any]], Point] = {}
        try:
            for point in todo:
                try:
                    scenario = point_scenario(spec, point.values, f"{spec.name}: point {point.index}")
                except Exception:
                    store(point, run_point(PointTask(spec, point)))  # records the same error
                    continue
                futures[executor.submit(run_point, PointTask(spec, point, scenario))] = point
            for future in concurrent.futures.as_completed(futures):
                point = futures[future]
                try:
                    record = future.result()
                except Exception as exc:  # the worker, not the point, failed (e.g. killed too often)
                    identity = {"point": point.index, "repeat": point.repeat, "point_id": point.point_id}
                    identity |= {"seed": point.seed, **_cells(spec, point.values)}
                    record = {
                        "point_id": point.point_id,
                        "rows": _failed_rows(identity, spec.methods, repr(exc), math.nan),
                    }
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


def pending_points(spec: SweepSpec, folder: str | Path) -> list[Point]:
    """The points of ``spec`` not stored as finished in ``folder`` (failed ones run again)."""
    return [p for p in spec.all_points() if not _finished(stored_record(Path(folder), p))]


def _finished(record: dict[str, Any] | None) -> bool:
    return record is not None and all(row.get("status") == "ok" for row in record["rows"])


@contextmanager
def open_executor(
    scheduler: str | None, workers: int | None, say: Callable[[str], None]
) -> Iterator[concurrent.futures.Executor]:
    """The CLI's executor (module docstring); ``say`` tells the user which one runs."""
    if workers is not None and workers < 1:
        raise InputError(f"--workers must be at least 1, got {workers}")
    try:
        from distributed import Client, LocalCluster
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
            yield client.get_executor()
        return
    n = workers or os.cpu_count() or 1
    with (
        LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            silence_logs=logging.ERROR,  # not the nannies' "still alive, killing" on the way out
        ) as cluster,
        Client(cluster) as client,
    ):
        say(f"running on a Dask LocalCluster of {n} worker(s) on this machine")
        yield client.get_executor()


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


__all__ = [
    "MANIFEST",
    "POINTS_DIR",
    "STATISTICS",
    "PointTask",
    "SweepRun",
    "check_values",
    "claim_output_folder",
    "open_executor",
    "pending_points",
    "point_scenario",
    "point_table",
    "require_sweep_extra",
    "run_point",
    "run_sweep",
    "stored_record",
]
