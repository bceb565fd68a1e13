"""Issue 17: why fusion loses to Firefly on light synthesised onto Bitcraze's uSD flight, taken
apart by swapping the flight's pieces for exact ones.

Run: python benchmarks/bench_usd.py [--part swaps,speed,baro,settle,circle] [--seeds 1] [--set name=value ...]

(needs Bitcraze's ``flow_carpet_log01`` with its motion capture, via CRAZYFLIE_USD_DIR or
../shared/data/crazyflie-usd; ``speed`` and ``baro`` compare with the eight real flights when
they are there, via FIREFLY_FLIGHTS_DIR).  ``--set`` changes fusion's parameters
(``FusionParams``).  Parts:

* ``swaps``: fusion and firefly on the uSD flight lit with ``firefly-logs`` (``simulate
  --onto``, full receiver chain), with the LEDs known (the estimators given the testbed as
  lit) or not, and with pieces made exact: the barometer replaced by the true height plus white
  noise of the uSD barometer's per-sample spread (4.4 cm), and the powers read straight from
  the channel with a 5 % log error (``DirectReadings``: no receiver chain, so no inter-bin
  leakage).  Cells: mean 3D / horizontal / height MAE / height bias (cm); then fusion's
  horizontal error with firefly's height; then the height error (bias / MAE) by the truth's
  horizontal speed.
* ``speed``: the truth's horizontal speed above 0.5 m (median / 90th / 99th percentile, m/s),
  uSD against the real flights.
* ``baro``: the uSD barometer less the true height in flight, as ``bench_baro_error.py --part
  baro`` prints it for the real flights.
* ``settle``: how the barometer's zero moves after lift-off (the evidence for
  ``FusionParams.baro_settle_s``, :mod:`~firefly_vlp.localize.fusion.settle`): the barometer less
  the true height, its 1 s mean, and the mean rate of change of that over 3 s steps, by time since
  the truth's lift-off (0-10, 10-20, 20-40, 40-80 s; cm/s), on the uSD flight and the real ones.
* ``circle``: a clean synthetic flight with nothing but motion: noiseless sensors, the channel
  read exactly (5 % log error), a 0.4 m circle at 1.5 m height at 0.42 m/s over the LEDs'
  centre; fusion's and firefly's height error by 10 s.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable

import numpy as np
from scipy.ndimage import uniform_filter1d

from _timing import real_flights  # benchmarks/ is on sys.path when a script runs
from bench_baro_error import baro_error, structure
from bench_height import _setting, localizers, usd_flight
from firefly_vlp.analysis.evaluate import Errors, score
from firefly_vlp.flight import Quadrotor, SensorSuite
from firefly_vlp.flight.waypoints import WaypointTrajectory
from firefly_vlp.localize import Localizer
from firefly_vlp.log import FlightLog, Stream
from firefly_vlp.simulate.direct_readings import DirectReadings
from firefly_vlp.simulate.faults import true_liftoff_s
from firefly_vlp.simulate.onto import simulate_onto
from firefly_vlp.simulate.scenario import load_scenario
from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight

CM = 100.0
#: The uSD barometer's per-sample spread about its wander (bench_baro_error's σ_n, m).
BARO_WHITE_M = 0.044
#: Horizontal speed bands (m/s) of the truth for the height error.
SPEED_BANDS = ((0.0, 0.25), (0.25, 0.5), (0.5, 10.0))


def true_barometer(log: FlightLog, rng: np.random.Generator) -> FlightLog:
    """``log`` whose barometer reads the true height (from its first reading) plus white noise."""
    (baro, truth) = log.require("barometer", "truth", by="this benchmark")
    z = truth.interpolate(baro.t_s)[:, 2]
    reading = baro.values[0, 0] + z - z[0] + BARO_WHITE_M * rng.standard_normal(len(z))
    return dataclasses.replace(log, barometer=Stream(baro.t_s, reading[:, None]))


def horizontal_speed(log: FlightLog, t_s: np.ndarray) -> np.ndarray:
    """The truth's horizontal speed (m/s) at ``t_s``, smoothed over 9 samples."""
    (truth,) = log.require("truth", by="this benchmark")
    v = np.gradient(uniform_filter1d(truth.values, 9, axis=0), truth.t_s, axis=0)
    return np.hypot(np.interp(t_s, truth.t_s, v[:, 0]), np.interp(t_s, truth.t_s, v[:, 1]))


def cells(e: Errors) -> str:
    h = np.hypot(e.error_xyz_m[:, 0], e.error_xyz_m[:, 1]).mean()
    ez = e.height_error_m
    return (
        f"{CM * e.error_m.mean():.1f} / {CM * h:.1f} / {CM * np.abs(ez).mean():.1f} / {CM * ez.mean():+.1f}"
    )


def part_swaps(seeds: list[int], methods: list[Localizer]) -> None:
    flight = usd_flight()
    if flight is None:
        return
    params = load_scenario("firefly-logs").params
    assert params.true_testbed is not None
    direct = dataclasses.replace(params, receiver=DirectReadings(log_std=0.05))
    variants: dict[str, Callable[[int], FlightLog]] = {
        "chain, uncalibrated": lambda s: simulate_onto(flight, params, np.random.default_rng(s)),
        "chain, LEDs known": lambda s: known(simulate_onto(flight, params, np.random.default_rng(s))),
        "chain, LEDs known, true barometer": lambda s: true_barometer(
            known(simulate_onto(flight, params, np.random.default_rng(s))), np.random.default_rng(s)
        ),
        "exact powers, LEDs known": lambda s: known(simulate_onto(flight, direct, np.random.default_rng(s))),
        "exact powers, LEDs known, true barometer": lambda s: true_barometer(
            known(simulate_onto(flight, direct, np.random.default_rng(s))), np.random.default_rng(s)
        ),
    }

    def known(log: FlightLog) -> FlightLog:
        return dataclasses.replace(log, testbed=params.true_testbed)

    print("\n## uSD flight, pieces made exact (cm: mean 3D / horizontal / height MAE / height bias)\n")
    names = [m.name for m in methods]
    print("| variant | seed | " + " | ".join(names) + " | " + f"{names[0]} xy + {names[-1]} height |")
    print("|---|---|" + "---|" * (len(names) + 1))
    bands: dict[str, list[str]] = {}
    for label, make in variants.items():
        for seed in seeds:
            log = make(seed)
            errors = [score(m.locate(log), log) for m in methods]
            a, b = errors[0], errors[-1]
            _, ia, ib = np.intersect1d(a.t_s, b.t_s, return_indices=True)
            mixed = np.linalg.norm(np.column_stack([a.error_xyz_m[ia, :2], b.error_xyz_m[ib, 2]]), axis=1)
            row = " | ".join(cells(e) for e in errors)
            print(f"| {label} | {seed} | {row} | {CM * mixed.mean():.1f} |", flush=True)
            for m, e in zip(methods, errors, strict=True):
                speed = horizontal_speed(log, e.t_s)
                ez = e.height_error_m
                parts = []
                for lo, hi in SPEED_BANDS:
                    k = (speed >= lo) & (speed < hi)
                    parts.append(f"{CM * ez[k].mean():+.0f} / {CM * np.abs(ez[k]).mean():.0f} ({k.sum()})")
                bands.setdefault(f"{label}, seed {seed}", []).append(f"{m.name}: " + "; ".join(parts))
    print(
        "\nheight error by the truth's horizontal speed, bias / MAE cm (epochs), bands (m/s): "
        + ", ".join(f"{lo}-{hi}" for lo, hi in SPEED_BANDS)
    )
    for label, rows in bands.items():
        print(f"  {label}: " + " | ".join(rows))


def part_speed() -> None:
    flight = usd_flight()
    logs = ([flight] if flight is not None else []) + real_flights()
    print("\n## The truth's horizontal speed above 0.5 m (m/s: median / 90th / 99th percentile)\n")
    for log in logs:
        (truth,) = log.require("truth", by="this benchmark")
        up = truth.values[:, 2] > 0.5
        speed = horizontal_speed(log, truth.t_s)[up]
        p = np.percentile(speed, [50, 90, 99])
        print(f"  {log.name}: {p[0]:.2f} / {p[1]:.2f} / {p[2]:.2f}")


def part_baro() -> None:
    flight = usd_flight()
    if flight is None:
        return
    print("\n## The uSD barometer less the true height, in flight (as bench_baro_error.py --part baro)\n")
    t, e, _ = baro_error(flight)
    line = np.polyfit(t - t[0], e, 1)
    about = e - np.polyval(line, t - t[0])
    sf = " / ".join(f"{CM * np.sqrt(v):.1f}" for v in structure(t, about))
    print(
        f"  offset {CM * line[1]:+.1f} cm, drift {CM * line[0]:+.2f} cm/s, spread about the line "
        f"{CM * about.std():.1f} cm, structure function at 0.05 ... 3 s: {sf} cm"
    )
    edges = np.arange(t[0], t[-1], 10.0)
    print(
        "  mean error by 10 s: " + ", ".join(f"{CM * e[(t >= a) & (t < a + 10)].mean():+.0f}" for a in edges)
    )


def part_settle() -> None:
    flight = usd_flight()
    logs = ([flight] if flight is not None else []) + real_flights()
    windows, lag_s = ((0, 10), (10, 20), (20, 40), (40, 80)), 3.0
    print("\n## The barometer's zero after lift-off: mean rate of (barometer - true height), cm/s\n")
    print("| flight | airborne (s) | " + " | ".join(f"{a}-{b} s" for a, b in windows) + " |")
    print("|---|---|" + "---|" * len(windows))
    for log in logs:
        t, e, _ = baro_error(log)
        age = t - true_liftoff_s(log)
        step = float(np.median(np.diff(t)))
        mean_1s = uniform_filter1d(e, max(1, round(1.0 / step)))
        k = round(lag_s / step)
        rate, start = (mean_1s[k:] - mean_1s[:-k]) / lag_s, age[:-k]
        cells = []
        for a, b in windows:
            inside = (start >= a) & (start < b)
            cells.append(f"{CM * rate[inside].mean():+.1f}" if inside.sum() > k else "")
        print(f"| {log.name} | {age[-1]:.0f} | " + " | ".join(cells) + " |")


def part_circle(methods: list[Localizer]) -> None:
    base = load_scenario("firefly-logs").params
    assert base.true_testbed is not None
    params = SimulationParams(
        testbed=base.true_testbed,
        receiver=DirectReadings(log_std=0.05),
        quadrotor=Quadrotor.ideal(),
        sensors=SensorSuite.noiseless(),
    )
    t = np.arange(6.0, 70.0, 0.25)
    phase = 2 * np.pi * (t - 6.0) / 6.0
    loop = np.column_stack([1 + 0.4 * np.cos(phase), 1 + 0.4 * np.sin(phase), np.full(len(t), 1.5)])
    track = np.vstack([[1.4, 1.0, 0.2], [1.4, 1.0, 0.2], loop])
    log = simulate_flight(
        params,
        WaypointTrajectory(t_s=np.concatenate([[0.0, 3.0], t]), position_m=track),
        np.random.default_rng(1),
    )
    print("\n## A clean circle: 0.4 m radius at 1.5 m, 0.42 m/s, noiseless sensors, exact powers\n")
    print("height error by 10 s (cm), and the mean horizontal error:")
    for m in methods:
        e = score(m.locate(log), log)
        ez = e.height_error_m
        by = " ".join(f"{CM * ez[(e.t_s >= a) & (e.t_s < a + 10)].mean():+.0f}" for a in range(0, 70, 10))
        print(f"  {m.name}: {by}; horizontal {CM * np.hypot(*e.error_xyz_m[:, :2].T).mean():.1f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", default="swaps,speed,baro,settle,circle")
    parser.add_argument("--seeds", default="1")
    parser.add_argument("--set", action="append", default=[], type=_setting, metavar="NAME=VALUE")
    args = parser.parse_args()
    parts = set(args.part.split(","))
    methods = localizers(["fusion", "firefly"], dict(args.set))
    if "swaps" in parts:
        part_swaps([int(s) for s in args.seeds.split(",")], methods)
    if "speed" in parts:
        part_speed()
    if "baro" in parts:
        part_baro()
    if "settle" in parts:
        part_settle()
    if "circle" in parts:
        part_circle(methods)


if __name__ == "__main__":
    main()
