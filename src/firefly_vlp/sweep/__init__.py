"""Design studies: a scenario's parameters swept over a grid or a sample, times a list of methods.

``firefly sweep SWEEP.toml --out DIR`` (or :func:`run_sweep` with any executor) simulates and
evaluates every point, stores each as it finishes, and writes one table and its figures::

    spec.py     the sweep file: parsed and checked, every value built, before any work
    run.py      the engine: a point's scenario, its row, executors (Dask, local processes)
    results.py  the table (Parquet, CSV), error against each parameter, the report

Use::

    from firefly_vlp.sweep import load_sweep, run_sweep, write_results
    spec = load_sweep("spacing.toml")
    run_sweep(spec, "out/")                 # this process; or executor=client.get_executor()
    write_results(spec, "out/")             # out/results.parquet, results.csv, index.html
"""

from __future__ import annotations

from firefly_vlp.sweep.results import TIMING_COLUMNS, collect, write_results
from firefly_vlp.sweep.run import (
    SweepRun,
    claim_output_folder,
    open_executor,
    pending_points,
    point_scenario,
    require_sweep_extra,
    run_point,
    run_sweep,
)
from firefly_vlp.sweep.spec import Parameter, Point, SweepSpec, load_sweep, spec_from_table

__all__ = [
    "TIMING_COLUMNS",
    "Parameter",
    "Point",
    "SweepRun",
    "SweepSpec",
    "claim_output_folder",
    "collect",
    "load_sweep",
    "open_executor",
    "pending_points",
    "point_scenario",
    "require_sweep_extra",
    "run_point",
    "run_sweep",
    "spec_from_table",
    "write_results",
]
