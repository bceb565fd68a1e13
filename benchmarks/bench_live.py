"""Live latency per sample: an emulated Crazyflie (in this process) streaming a flight through
cflib's UDP link into ``run_live``, for firefly and fusion, measured in one run.

Run: python benchmarks/bench_live.py [--speed S] [--flight PATH]
(default: real flight t2 when found, via FIREFLY_FLIGHTS_DIR or ../shared/data/firefly-flights,
else a simulated paper flight).  Prints per method, over every power epoch:

1. push -> fix: the localizer's own time for one epoch (push_power until its estimate);
2. arrival -> fix written: from cflib handing over the power packet until its CSV row is
   written, which includes waiting for the next packet (the merge's ordering) and the queue;

as median, 95th percentile and maximum in ms, with fusion's/firefly's ratio of the medians;
and the largest difference of live's estimates from ``locate`` on the same flight (m).
The emulator, cflib's threads and the localizer share this process (and the machine): the
arrival figures are an upper bound of what a dedicated ground station would see.
"""

from __future__ import annotations

import argparse
import logging
import tempfile
import warnings
from pathlib import Path

import numpy as np

from _timing import real_flights  # benchmarks/ is on sys.path when a script runs
from firefly_vlp.io import load_flight, read_estimates
from firefly_vlp.live.client import run_live
from firefly_vlp.live.emulator import Emulator, logged_flight
from firefly_vlp.localize import get_localizer
from firefly_vlp.log import FlightLog
from firefly_vlp.simulate.scenario import load_scenario


def flight(path: str | None) -> FlightLog:
    if path:
        return load_flight(path)
    found = real_flights()
    if found:
        for log in found:
            if log.name == "logcurve_t2":
                return log
        return found[0]
    return load_scenario("paper").simulate(flights=1, seed=1)[0]


def run(log: FlightLog, method: str, speed: float) -> tuple[dict[str, np.ndarray], float]:
    """Latencies (s) per power epoch, and the largest difference (m) from ``locate`` on ``log``."""
    localizer = get_localizer(method)
    with tempfile.TemporaryDirectory() as folder, Emulator(logged_flight(log), speed=speed) as emulator:
        out = Path(folder) / "est.csv"
        result = run_live(
            emulator.uri, localizer, log.testbed, out, takeoff_height_m=log.takeoff_height_m, idle_stop_s=1.0
        )
        live = read_estimates(out)
    assert result.estimates == len(log.require("power")[0]), result.estimates
    batch = localizer.locate(log)
    assert list(batch.status) == list(live.status)
    difference = float(np.nanmax(np.abs(batch.position_m - live.position_m)))
    return {"push": np.array(result.push_to_fix_s), "arrival": np.array(result.arrival_to_fix_s)}, difference


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speed", type=float, default=4.0, help="emulated flight speed (default 4x)")
    parser.add_argument("--flight", help="a flight to serve (default: real t2 or a simulated one)")
    args = parser.parse_args()
    logging.getLogger("cflib").addHandler(logging.NullHandler())
    logging.getLogger("cflib").propagate = False
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = flight(args.flight)
    print(f"flight {log.name}: {len(log.power)} power epochs, served at {args.speed:g}x real time")
    print("(machine shared and loaded: compare the ratios, not the absolute figures)\n")
    medians = {}
    print("| method | push->fix median ms | p95 | max | arrival->fix median ms | p95 | max | vs locate (m) |")
    print("|---|---|---|---|---|---|---|---|")
    for method in ("firefly", "fusion"):
        figures, difference = run(log, method, args.speed)
        row = []
        for key in ("push", "arrival"):
            ms = figures[key] * 1000.0
            row += [np.median(ms), np.percentile(ms, 95), ms.max()]
        medians[method] = row[0]
        print(f"| {method} | " + " | ".join(f"{v:.2f}" for v in row) + f" | {difference:.3g} |")
    print(f"\nfusion / firefly, median push->fix: {medians['fusion'] / medians['firefly']:.1f}x")


if __name__ == "__main__":
    main()
