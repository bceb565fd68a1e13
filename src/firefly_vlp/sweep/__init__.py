"""Design studies: a scenario's parameters swept over a grid or a sample, times a list of methods.

``firefly sweep SWEEP.toml --out DIR`` (or :func:`run_sweep` with any executor) simulates and
evaluates every point, stores each as it finishes, and writes one table and its figures::

    spec.py       the sweep file: parsed and checked, every value built, before any work
    scenarios.py  a point's scenario: the base scenario with the point's values set
    point.py      one point: simulated, evaluated, its rows (what a worker runs)
    store.py      the sweep's folder (the output policy's, resumable) and its stored points
    run.py        the engine: points submitted to an executor, each stored as it finishes
    executors.py  where points run: a Dask LocalCluster, a Dask cluster, local processes
    results.py    the table (Parquet, CSV), error against each parameter, the report

Use::

    from firefly_vlp.sweep import load_sweep, run_sweep, write_results
    spec = load_sweep("spacing.toml")
    run_sweep(spec, "out/")                 # this process; or executor=dask_executor(client)
    write_results(spec, "out/")             # out/results.parquet, results.csv, index.html
"""

from __future__ import annotations

from firefly_vlp.sweep.executors import dask_executor, local_cluster, open_executor, require_sweep_extra
from firefly_vlp.sweep.point import PointTask, run_point
from firefly_vlp.sweep.results import TIMING_COLUMNS, collect, write_results
from firefly_vlp.sweep.run import SweepRun, run_sweep
from firefly_vlp.sweep.scenarios import input_files, point_scenario
from firefly_vlp.sweep.spec import Parameter, Point, SweepSpec, load_sweep, spec_from_table
from firefly_vlp.sweep.store import open_sweep_folder, pending_points

__all__ = [
    "TIMING_COLUMNS",
    "Parameter",
    "Point",
    "PointTask",
    "SweepRun",
    "SweepSpec",
    "collect",
    "dask_executor",
    "input_files",
    "load_sweep",
    "local_cluster",
    "open_executor",
    "open_sweep_folder",
    "pending_points",
    "point_scenario",
    "require_sweep_extra",
    "run_point",
    "run_sweep",
    "spec_from_table",
    "write_results",
]
