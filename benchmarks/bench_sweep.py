"""Sweep throughput: the same sweep on a 2-worker Dask LocalCluster and in one process.

A design study of the ceiling room: LED grids of 2 × 2, 3 × 3 and 4 × 4 luminaires at four
spacings (0.6-1.2 m), 17 seeds each (204 points), a 12 s hop per point, Firefly and the fast
Indirect-H on each.  Prints, for each run, the wall time, the points per second and the median
compute per point (simulate + evaluate, measured inside the worker), the cluster's speed-up over
one process, the load average before and after, and checks that the tables agree (timings
aside).  The cluster's start and stop are timed apart from the sweep itself.

``--dask-default``: also run the cluster with Dask's own worker environment (its nanny's
``MALLOC_TRIM_THRESHOLD_=65536``, which :func:`firefly_vlp.sweep.local_cluster` leaves out), to
show what that costs in the same run.  ``--rounds``: repeat the whole comparison.  Absolute
figures depend on the machine and its load (report the load average with them); the ratios are
measured in one run.

    python benchmarks/bench_sweep.py [--repeats 17] [--workers 2] [--rounds 1] [--dask-default]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pandas as pd

from firefly_vlp.sweep import (
    TIMING_COLUMNS,
    SweepRun,
    SweepSpec,
    collect,
    dask_executor,
    load_sweep,
    local_cluster,
    run_sweep,
)
from firefly_vlp.sweep.executors import LOOPBACK_ANY_PORT

HOP = """t_s,x_m,y_m,z_m
0,2.0,2.0,0.2
2,2.0,2.0,0.2
5,2.0,2.0,1.2
8,2.6,2.4,1.4
11,1.5,1.7,1.0
12,1.5,1.7,1.0
"""


def _files(folder: Path, repeats: int) -> Path:
    (folder / "hop.csv").write_text(HOP)
    (folder / "base.toml").write_text(
        'preset = "ceiling"\n[trajectory]\nkind = "waypoints"\nfile = "hop.csv"\n'
    )
    sweep = folder / "grid.toml"
    sweep.write_text(
        'name = "grid-spacing"\nscenario = "base.toml"\nmethods = ["firefly", "indirect-h-fast"]\n'
        f'sampling = "grid"\nrepeats = {repeats}\nseed = 7\n\n[parameters]\n'
        '"layout.grid" = [2, 3, 4]\n"layout.spacing_m" = [0.6, 0.8, 1.0, 1.2]\nflights = [1]\n'
    )
    return sweep


def _comparable(table: pd.DataFrame) -> pd.DataFrame:
    return table.drop(columns=list(TIMING_COLUMNS)).reset_index(drop=True)


@contextlib.contextmanager
def _dask_default_cluster(n_workers: int) -> Iterator[Any]:
    """A LocalCluster as Dask starts one (its nanny's environment kept), for comparison."""
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=n_workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        scheduler_kwargs={"dashboard_address": LOOPBACK_ANY_PORT},
    ) as cluster:
        yield cluster


def _on_cluster(spec: SweepSpec, folder: Path, workers: int, default: bool) -> tuple[SweepRun, float, float]:
    from distributed import Client

    start = time.perf_counter()
    starting = _dask_default_cluster(workers) if default else local_cluster(workers)
    with starting as cluster, Client(cluster) as client:
        started = time.perf_counter()
        run = run_sweep(spec, folder, executor=dask_executor(client))
        stopping = time.perf_counter()
    return run, started - start, time.perf_counter() - stopping


def _load() -> str:
    return "/".join(f"{v:.2f}" for v in os.getloadavg())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=17)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--dask-default", action="store_true")
    args = parser.parse_args()
    if "MALLOC_TRIM_THRESHOLD_" in os.environ:
        print(f"note: MALLOC_TRIM_THRESHOLD_={os.environ['MALLOC_TRIM_THRESHOLD_']} is set here")

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        spec = load_sweep(_files(folder, args.repeats))
        n = len(spec.all_points())
        print(f"sweep: {n} points x {len(spec.methods)} methods ({', '.join(spec.methods)})")
        labels = {"one": "one process", "cluster": f"{args.workers}-worker LocalCluster"}
        if args.dask_default:
            labels["default"] = f"{args.workers}-worker, Dask's env"
        for round_ in range(args.rounds):
            runs: dict[str, SweepRun] = {}
            for name in labels:
                out = folder / f"{name}-{round_}"
                before = _load()
                if name == "one":
                    runs[name] = run_sweep(spec, out)
                    extra = ""
                else:
                    runs[name], up, down = _on_cluster(spec, out, args.workers, name == "default")
                    extra = f", cluster start {up:.1f} s / stop {down:.1f} s (untimed)"
                table = collect(spec, out).drop_duplicates("point_id")
                compute = (table["simulate_s"] + table["evaluate_s"]).median()
                run = runs[name]
                print(
                    f"round {round_ + 1} {labels[name]:>24}: {run.wall_s:7.1f} s wall, "
                    f"{run.run / run.wall_s:6.2f} points/s, median compute per point {compute:.3f} s, "
                    f"{run.failed} failed; load {before} -> {_load()}{extra}"
                )
            one = runs["one"].wall_s
            for name in [name for name in labels if name != "one"]:
                speed_up = one / runs[name].wall_s
                print(f"round {round_ + 1} speed-up of the {labels[name]} over one process: {speed_up:.2f}x")
            tables = [_comparable(collect(spec, folder / f"{name}-{round_}")) for name in labels]
            same = all(t.equals(tables[0]) for t in tables)
            print(f"round {round_ + 1} tables identical but for timings: {same}")


if __name__ == "__main__":
    main()
