"""Sweep throughput: the same sweep on a 2-worker Dask LocalCluster and in one process.

A design study of the ceiling room: LED grids of 2 × 2, 3 × 3 and 4 × 4 luminaires at four
spacings (0.6-1.2 m), 17 seeds each (204 points), a 12 s hop per point, Firefly and the fast
Indirect-H on each.  Prints the wall time and points per second of each run and their ratio,
and checks that the two tables agree (their timings aside).  The cluster's start and stop are
timed apart from the sweep itself.  Absolute figures depend on the machine and its load; the
ratio is measured in one run.

    python benchmarks/bench_sweep.py [--repeats 17] [--workers 2]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import pandas as pd

from firefly_vlp.sweep import TIMING_COLUMNS, collect, load_sweep, run_sweep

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=17)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    from distributed import Client, LocalCluster

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        spec = load_sweep(_files(folder, args.repeats))
        n = len(spec.all_points())
        print(f"sweep: {n} points x {len(spec.methods)} methods ({', '.join(spec.methods)})")

        start = time.perf_counter()
        with (
            LocalCluster(
                n_workers=args.workers,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address=None,
            ) as cluster,
            Client(cluster) as client,
        ):
            started = time.perf_counter()
            cluster_run = run_sweep(spec, folder / "cluster", executor=client.get_executor())
            stopping = time.perf_counter()
        stopped = time.perf_counter()
        one = run_sweep(spec, folder / "one")

        tables = {name: collect(spec, folder / name) for name in ("cluster", "one")}
        same = _comparable(tables["cluster"]).equals(_comparable(tables["one"]))
        print(f"cluster start {started - start:.1f} s, stop {stopped - stopping:.1f} s (untimed)")
        for label, run in ((f"{args.workers}-worker LocalCluster", cluster_run), ("one process", one)):
            print(
                f"{label:>22}: {run.wall_s:7.1f} s wall, {run.run / run.wall_s:6.3f} points/s, "
                f"{run.failed} failed"
            )
        for name, table in tables.items():
            per_point = table.drop_duplicates("point_id")
            compute = per_point["simulate_s"] + per_point["evaluate_s"]
            print(f"{name:>22}: median compute per point {compute.median():.3f} s (simulate + evaluate)")
        print(f"speed-up of the cluster over one process: {one.wall_s / cluster_run.wall_s:.2f}x")
        print(f"tables identical but for timings: {same}")


if __name__ == "__main__":
    main()
