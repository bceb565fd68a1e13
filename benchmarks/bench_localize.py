"""Throughput of the localizers, batch and streaming, in one run on one core of this machine.

Run: python benchmarks/bench_localize.py [--minutes M]
(uses the real flights when found, via FIREFLY_FLIGHTS_DIR or ../shared/data/firefly-flights,
else eight synthetic flights).  Prints, all measured in this one run:

1. batch fixes/s of every registered method over the flights (each flight one ``locate``
   call), and over one long log (the flights joined end to end), with the ratio to the slowest;
2. streaming fixes/s of the methods that stream (the flights replayed sample by sample through
   :func:`~firefly_vlp.localize.locate_per_epoch`) and the batch/streaming ratio;
3. evaluations per fix, exhaustive and fast Indirect-H, and their ratio;
4. the replay time of the flights through :func:`~firefly_vlp.analysis.evaluate.evaluate` (localize and
   score, what ``firefly evaluate`` runs) per method, and for firefly + indirect-h + pso;
5. a long-flight streaming run: ``--minutes`` (default 10) of synthetic flight streamed into
   Firefly, with its throughput, then its memory under ``tracemalloc`` (first chunk vs the rest).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import resource
import time
import tracemalloc

import numpy as np

from _timing import best_of, real_flights  # benchmarks/ is on sys.path when a script runs
from firefly_vlp.analysis.evaluate import evaluate
from firefly_vlp.flight import PaperRoute
from firefly_vlp.localize import (
    METHODS,
    Firefly,
    IndirectHParams,
    get_localizer,
    indirect_h_fix,
    is_causal,
    locate_per_epoch,
    streaming_localizer,
)
from firefly_vlp.log import FlightLog, Stream
from firefly_vlp.simulate.direct_readings import DirectReadings
from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight
from firefly_vlp.testbed import Testbed

#: The methods the 60 s replay budget of issue 4 is about.
CAMPAIGN = ("firefly", "indirect-h", "pso")


def _flights() -> tuple[str, list[FlightLog]]:
    real = real_flights()
    if real:
        return "real Firefly flights", real
    rng = np.random.default_rng(0)
    return "synthetic flights", [
        simulate_flight(
            SimulationParams(testbed=Testbed.paper(), receiver=DirectReadings()), PaperRoute(), rng
        )
        for _ in range(8)
    ]


def _span_s(log: FlightLog) -> float:
    return max(s.t_s[-1] for s in log.streams.values()) - min(s.t_s[0] for s in log.streams.values())


def _joined(logs: list[FlightLog]) -> FlightLog:
    """The flights one after another in one log (times shifted; a throughput test, not a flight)."""
    shifts = np.cumsum([0.0] + [_span_s(log) + 1.0 for log in logs[:-1]])
    starts = [min(s.t_s[0] for s in log.streams.values()) for log in logs]

    def join(name: str) -> Stream:
        parts = [getattr(log, name) for log in logs]
        t = np.concatenate([p.t_s - t0 + dt for p, t0, dt in zip(parts, starts, shifts, strict=True)])
        return Stream(t, np.concatenate([p.values for p in parts]))

    streams = {name: join(name) for name in logs[0].streams}
    return dataclasses.replace(logs[0], name="joined", **streams)  # type: ignore[arg-type]


def _batch(logs: list[FlightLog], long_log: FlightLog) -> dict[str, float]:
    epochs = sum(len(log.power) for log in logs)
    rates = {}
    print(f"\n1. batch: fixes/s (best of 3); per flight ({epochs} epochs in {len(logs)} calls) and joined")
    print(f"{'method':>16} {'per flight':>12} {'joined':>12}")
    for name in METHODS:
        localizer = get_localizer(name)
        per_flight = best_of(3, lambda loc=localizer: [loc.locate(log) for log in logs])
        joined = best_of(3, lambda loc=localizer: loc.locate(long_log))
        rates[name] = epochs / per_flight
        print(f"{name:>16} {epochs / per_flight:12.0f} {len(long_log.power) / joined:12.0f}")
    slowest = min(rates.values())
    ratios = ", ".join(f"{k} {v / slowest:.1f}x" for k, v in rates.items())
    print(f"ratio to the slowest (per flight): {ratios}")
    return rates


def _streaming(logs: list[FlightLog], batch_rates: dict[str, float]) -> None:
    epochs = sum(len(log.power) for log in logs)
    print("\n2. streaming: fixes/s, the flights replayed sample by sample (locate_per_epoch)")
    print(f"{'method':>16} {'streaming':>12} {'batch':>12} {'batch/streaming':>16}")
    for name in (m for m in METHODS if is_causal(get_localizer(m))):  # only causal methods stream
        localizer = get_localizer(name)
        seconds = best_of(1, lambda loc=localizer: [locate_per_epoch(loc, log) for log in logs])
        rate = epochs / seconds
        print(f"{name:>16} {rate:12.0f} {batch_rates[name]:12.0f} {batch_rates[name] / rate:15.1f}x")


def _evaluations(logs: list[FlightLog]) -> None:
    print("\n3. Indirect-H evaluations (candidate heights) per fix")
    counts = {}
    searches = {"exhaustive 1 mm": IndirectHParams(), "fast search": IndirectHParams(coarse_step_m=0.01)}
    for label, params in searches.items():
        evals = np.concatenate([indirect_h_fix(log.testbed, log.power.values, params)[1] for log in logs])
        counts[label] = float(evals[evals > 0].mean())
        print(f"{label:>16}: {counts[label]:7.0f}")
    ratio = counts["exhaustive 1 mm"] / counts["fast search"]
    print(f"{'ratio':>16}: {ratio:7.1f}x fewer with the fast search")
    firefly = np.mean([get_localizer("firefly").locate(log).evals_per_fix for log in logs])
    print(f"{'firefly':>16}: {firefly:7.0f} model evaluations per fix (all steps)")


def _replay(logs: list[FlightLog]) -> None:
    print(f"\n4. replay of the {len(logs)} flights through evaluate() (localize + score), seconds")
    for name in METHODS:
        seconds = best_of(1, lambda n=name: evaluate(logs, [n]))
        print(f"{name:>16}: {seconds:7.2f} s")
    together = best_of(1, lambda: evaluate(logs, list(CAMPAIGN)))
    print(f"{' + '.join(CAMPAIGN)}: {together:.2f} s in one evaluate() (budget 60 s)")


def _long_flight(minutes: float) -> None:
    chunk = simulate_flight(
        SimulationParams(testbed=Testbed.paper(), receiver=DirectReadings()),
        PaperRoute(),
        np.random.default_rng(0),
    )
    span = _span_s(chunk) + 0.1
    repeats = max(1, round(60 * minutes / span))
    power = chunk.power
    order = list(chunk.events(("acceleration", "attitude", "barometer", "power")))  # one repeat's samples

    def run(stream, k: int) -> None:
        shift = k * span
        for t, name, _, values in order:
            if name == "power":
                stream.push_power(t + shift, values)
            else:
                getattr(stream, f"push_{name}")(t + shift, values)

    print(
        f"\n5. long flight, streamed into firefly: {repeats} × the {span:.0f} s synthetic loop "
        f"({repeats * span / 60:.0f} min; {repeats * len(order)} samples, {repeats * len(power)} epochs)"
    )
    stream = streaming_localizer(Firefly(), chunk.testbed, chunk.takeoff_height_m)
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    start = time.perf_counter()
    for k in range(repeats):
        run(stream, k)
    seconds = time.perf_counter() - start
    rss_after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    fixes_per_s, samples_per_s = repeats * len(power) / seconds, repeats * len(order) / seconds
    load = seconds / (repeats * span)
    print(
        f"throughput: {fixes_per_s:.0f} fixes/s, {samples_per_s:.0f} samples/s, {load:.3f} s of computing "
        f"per s of flight; peak RSS grew {rss_after - rss_before} kB"
    )
    traced = min(repeats, 12)
    stream = streaming_localizer(Firefly(), chunk.testbed, chunk.takeoff_height_m)
    tracemalloc.start()
    run(stream, 0)
    first_current, first_peak = tracemalloc.get_traced_memory()
    for k in range(1, traced):
        run(stream, k)
    current, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    print(
        f"memory (tracemalloc, {traced} repeats): after the first, {first_current / 1e3:.1f} kB held and "
        f"peak {first_peak / 1e3:.0f} kB; after all, {current / 1e3:.1f} kB held "
        f"({(current - first_current) / 1e3:+.1f} kB) and peak {peak / 1e3:.0f} kB "
        f"({(peak - first_peak) / 1e3:+.0f} kB)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="length of the streamed long flight")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core, threads included
    what, logs = _flights()
    print(f"{len(logs)} {what}, {sum(len(log.power) for log in logs)} power epochs; one core")
    rates = _batch(logs, _joined(logs))
    _streaming(logs, rates)
    _evaluations(logs)
    _replay(logs)
    _long_flight(args.minutes)


if __name__ == "__main__":
    main()
