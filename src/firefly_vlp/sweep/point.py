"""One sweep point: its scenario flown ``flights`` times with the point's seed, every method run
on those flights (:func:`firefly_vlp.analysis.evaluate.evaluate`), one row per method: the parameters,
the seed, every statistic of ``summary.csv`` and the time spent.  A point that raises records
its error in its rows (status ``failed``) and the sweep goes on.

:func:`run_point` is what an executor runs: a :class:`PointTask` in, a record (plain, JSON-ready
values) out; it reads and writes no file.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

from firefly_vlp.analysis.evaluate import FLIGHT_COLUMNS, evaluate
from firefly_vlp.simulate.scenario import Scenario
from firefly_vlp.sweep.scenarios import point_scenario
from firefly_vlp.sweep.spec import Point, SweepSpec, canonical

#: The statistics a point's row takes from the evaluation's summary, in order: every one of
#: summary.csv's (the evaluation's own list), and the number of flights.
STATISTICS = (*FLIGHT_COLUMNS, "n_flights")


@dataclass(frozen=True)
class PointTask:
    """What a worker needs to run one point (picklable): the sweep, the point and, built by the
    parent (which has the frequency plans and the receiver's noise cached), its scenario.

    ``submission`` names the run that submits it (unused by the point): an executor that keys a
    task by its arguments (Dask's default, ``pure=True``) then never takes a point of a resumed
    sweep for the same point of the interrupted run, whose task it may still be cancelling (the
    resubmitted task then comes back cancelled, and the point would be recorded as failed)."""

    spec: SweepSpec
    point: Point
    scenario: Scenario | None = None
    submission: str = ""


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


def _identity(spec: SweepSpec, point: Point) -> dict[str, Any]:
    """The cells every row of a point starts with: which point, its seed, its parameters."""
    return {
        "point": point.index,
        "repeat": point.repeat,
        "point_id": point.point_id,
        "seed": point.seed,
        **_cells(spec, point.values),
    }


def run_point(task: PointTask) -> dict[str, Any]:
    """Simulate and evaluate one point: its record (``rows``: one per method)."""
    spec, point = task.spec, task.point
    identity = _identity(spec, point)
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


def failed_record(spec: SweepSpec, point: Point, error: str) -> dict[str, Any]:
    """The record of a point whose worker, not the point, failed (killed too often, say)."""
    return {
        "point_id": point.point_id,
        "rows": _failed_rows(_identity(spec, point), spec.methods, error, math.nan),
    }


def finished(record: dict[str, Any] | None) -> bool:
    """Whether ``record`` is a point's that finished (every row ok; a failed one runs again)."""
    return record is not None and all(row.get("status") == "ok" for row in record["rows"])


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


__all__ = ["STATISTICS", "PointTask", "failed_record", "finished", "run_point"]
