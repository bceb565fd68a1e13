"""Issue 17's figures: fusion's height on the real flights, under barometer faults, and on light
synthesised onto a flight from another barometer.

Run: python benchmarks/bench_height.py [--part real,faults,issue11,usd] [--seeds 1,2,3]
                                       [--method fusion ...] [--set name=value ...]
                                       [--calibration loo|loo-lambertian|loo-pattern-diffuse|...|none]

(needs the real flights, via FIREFLY_FLIGHTS_DIR or ../shared/data/firefly-flights, and for
``usd`` Bitcraze's uSD flight with its motion capture, via CRAZYFLIE_USD_DIR or
../shared/data/crazyflie-usd).  ``--set`` changes fusion's parameters (``FusionParams``) for
every fusion method of the run, to compare settings; the figures of the closing note are those
of the defaults.  ``--calibration`` is the leave-one-flight-out calibration of the real flights:
by default ``loo``, each method in the channel model its estimator assumes (the paper's methods
the Lambertian, fusion and its smoother the pattern shoulder and diffuse term:
``analysis.testbeds``), or every method in one (``loo-lambertian``, ``loo-diffuse``,
``loo-pattern``, ``loo-pattern-diffuse``); ``none`` scores ``real``, ``faults`` and ``issue11``'s
calibrated half on the flights as logged (uncalibrated).  ``faults`` and ``issue11`` run fusion
on fusion's testbeds.  Parts:

* ``real``: the eight real flights, leave-one-flight-out calibrated (each method's calibration
  printed), mean / macro-max / height MAE per method over t1-t4 (where fusion's parameters are
  chosen), t5-t8 (where they are checked) and all eight.
* ``faults``: issue 17's barometer faults on the same calibrated flights, fusion only: a drift
  of 0.3 m over 2 s in mid-flight (then kept), a +0.6 m step 2 s before lift-off, a +0.5 m and a
  -0.5 m step 0.5 s into the climb, and the take-off height stated 0.1 m high or low.  Each
  row: the macro mean error over the flights of each group, faulty ÷ clean, and the worst
  flight's own ratio.  Lift-off is the truth's (first above the take-off height + 3 cm).
* ``issue11``: issue 11's faults (``fault_injection.FAULTS`` plus a +0.5 m step) 10 s into t1
  and t3, uncalibrated and calibrated (``--calibration``; ``loo`` if ``none``), for fusion: the
  3 s after the fault against the clean flight's same 3 s, the recovery time, and whether every
  fix of the fault's first 0.5 s was "degraded".
* ``usd``: Bitcraze's ``flow_carpet_log01`` (another drone's barometer, 50 Hz; IMU 1 kHz) lit
  with the ``firefly-logs`` testbed for each seed (``simulate --onto``): mean error and height
  MAE of fusion, fusion learning the LEDs' common gain and order in flight (:data:`LEARNT_LEDS`,
  as for a testbed nobody calibrated), firefly and indirect-h, per seed and on average; twice,
  uncalibrated (the estimators believe the testbed's nominal LEDs) and with the LEDs known (the
  estimators given the LEDs as the synthesis lit them: a perfect calibration).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from _timing import real_flights  # benchmarks/ is on sys.path when a script runs
from firefly_vlp.analysis.evaluate import LEAVE_ONE_OUT, LEAVE_ONE_OUT_NAMES, evaluate, flight_stats, score
from firefly_vlp.analysis.testbeds import calibrated_logs, scored_logs, summary_label
from firefly_vlp.channel_models import channel_model
from firefly_vlp.localize import Localizer, get_localizer
from firefly_vlp.localize.base import STATUS_DEGRADED
from firefly_vlp.log import FlightLog
from firefly_vlp.simulate.faults import (
    FAULTS,
    barometer_ramp,
    barometer_step,
    fault_end,
    inject,
    recovery,
    true_liftoff_s,
)

#: Fusion learning the LEDs' common gain and order in flight (``FusionParams.power_gain_std``),
#: for the uncalibrated testbed of the ``usd`` part: chosen on uSD seed 1.
LEARNT_LEDS = {"power_gain_std": 0.5, "power_order_std": 1.5, "power_common_time_s": 60.0}
GROUPS = {"t1-t4 (chosen on)": ("t1", "t2", "t3", "t4"), "t5-t8 (checked on)": ("t5", "t6", "t7", "t8")}
USD_DIR = Path(
    os.environ.get("CRAZYFLIE_USD_DIR", Path(__file__).parents[1] / "../shared/data/crazyflie-usd")
)


def short(log: FlightLog) -> str:
    return log.name.removeprefix("logcurve_").removesuffix(".mat")


def present(groups: dict[str, tuple[str, ...]], flights: Iterable[str]) -> dict[str, tuple[str, ...]]:
    """The groups restricted to the flights of the run, those left empty dropped."""
    there = set(flights)
    kept = {g: tuple(f for f in members if f in there) for g, members in groups.items()}
    return {g: members for g, members in kept.items() if members}


def localizers(methods: Sequence[str], settings: dict[str, object]) -> list[Localizer]:
    """The methods, fusion's (and its smoother's) with ``settings``, labelled by their names."""
    return [
        get_localizer(m, label=m, **settings) if m.startswith("fusion") and settings else get_localizer(m)
        for m in methods
    ]


def part_real(
    logs: list[FlightLog],
    methods: list[Localizer],
    mode: str | None,
    wanted: set[str],
    calibration: str = "leave-one-flight-out",
) -> None:
    """The methods on the flights ``wanted`` (all if empty), each in its testbeds under ``mode``
    (each fold fitted once per channel model, on all the flights but the one it scores)."""
    scored, labels = scored_logs(logs, mode, methods)
    chosen = [log for log in logs if not wanted or short(log) in wanted]
    runs = [
        evaluate([log for log in scored[m.name] if not wanted or short(log) in wanted], [m]).flights
        for m in methods
    ]
    flights = pd.concat(runs, ignore_index=True)
    flights = flights.assign(short=[name.removeprefix("logcurve_") for name in flights["flight"]])
    print(f"\n## Eight real flights, {calibration} calibration (cm: mean / macro-max / height MAE)\n")
    used = "; ".join(f"{m.name} {summary_label(labels[m.name])}" for m in methods)
    print(f"calibration per method: {used}\n")
    groups = present({**GROUPS, "all eight": tuple(short(log) for log in chosen)}, map(short, chosen))
    print("| method | " + " | ".join(groups) + " |")
    print("|---|" + "---|" * len(groups))
    for m in methods:
        cells = []
        for members in groups.values():
            rows = flights[(flights["method"] == m.name) & flights["short"].isin(members)]
            mean, top, h = (100 * rows[c].mean() for c in ("mean_m", "max_m", "height_mae_m"))
            cells.append(f"{mean:.2f} / {top:.2f} / {h:.2f}")
        print(f"| {m.name} | " + " | ".join(cells) + " |")
    print("\nper flight (cm, mean / max / height MAE):")
    for m in methods:
        rows = flights[flights["method"] == m.name]
        print(
            f"  {m.name}: "
            + ", ".join(
                f"{r.short} {100 * r.mean_m:.1f}/{100 * r.max_m:.1f}/{100 * r.height_mae_m:.1f}"
                for r in rows.itertuples()
            )
        )


def height_faults() -> dict[str, Callable[[FlightLog], FlightLog]]:
    """Issue 17's faults, each a function of a flight (placed by the truth's lift-off)."""

    def mid(log: FlightLog) -> float:
        lift = true_liftoff_s(log)
        return lift + 0.5 * (float(log.truth.t_s[-1]) - lift)  # type: ignore[union-attr]

    def z0(log: FlightLog, error_m: float) -> FlightLog:
        assert log.takeoff_height_m is not None
        return dataclasses.replace(log, takeoff_height_m=log.takeoff_height_m + error_m)

    return {
        "drift 0.3 m in 2 s, mid-flight": lambda log: barometer_ramp(log, mid(log), 2.0, 0.3),
        "step +0.6 m, 2 s before lift-off": lambda log: barometer_step(log, true_liftoff_s(log) - 2.0, 0.6),
        "step +0.5 m, 0.5 s into the climb": lambda log: barometer_step(log, true_liftoff_s(log) + 0.5, 0.5),
        "step -0.5 m, 0.5 s into the climb": lambda log: barometer_step(log, true_liftoff_s(log) + 0.5, -0.5),
        "z0 stated +0.1 m": lambda log: z0(log, 0.1),
        "z0 stated -0.1 m": lambda log: z0(log, -0.1),
    }


def part_faults(logs: list[FlightLog], fusion: Localizer, calibration: str = "leave-one-flight-out") -> None:
    clean = {short(log): flight_stats(score(fusion.locate(log), log)) for log in logs}
    groups = present({**GROUPS, "all eight": tuple(clean)}, clean)
    print(f"\n## Barometer faults, {fusion.name}, {calibration} calibration\n")
    print("cells: macro mean faulty / clean (cm) = ratio; worst flight's ratio; target ratio <= 1.5\n")
    print("| fault | " + " | ".join(groups) + " |")
    print("|---|" + "---|" * len(groups))
    means = {g: np.mean([clean[f]["mean_m"] for f in members]) for g, members in groups.items()}
    print("| clean | " + " | ".join(f"{100 * v:.2f}" for v in means.values()) + " |")
    for name, fault in height_faults().items():
        faulty = {}
        for log in logs:
            # Scored against the flight's own truth (a stated take-off height changes no truth).
            faulty[short(log)] = flight_stats(score(fusion.locate(fault(log)), log))
        cells = []
        for g, members in groups.items():
            f_mean = np.mean([faulty[f]["mean_m"] for f in members])
            worst = max(faulty[f]["mean_m"] / clean[f]["mean_m"] for f in members)
            cells.append(f"{100 * f_mean:.2f} / {100 * means[g]:.2f} = {f_mean / means[g]:.2f}; {worst:.2f}")
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)


def part_issue11(all_logs: list[FlightLog], fusion: Localizer, mode: str) -> None:
    start_s = 10.0
    print(f"\n## Issue 11's faults, {fusion.name}, 10 s into the flight\n")
    columns = ["flight", "calibration", "fault", "clean 3 s (cm)", "3 s after (cm)", "ratio", "recovery (s)"]
    columns += ["degraded in first 0.5 s"]
    print("| " + " | ".join(columns) + " |")
    print("|" + "---|" * len(columns))
    calibrated = calibrated_logs(all_logs, mode, channel_model(fusion))
    loo = dict(zip(map(short, all_logs), calibrated, strict=True))
    raw = {short(log): log for log in all_logs}
    for name in ("t1", "t3"):
        for calibration, log in (("none", raw[name]), ("loo", loo[name])):
            t0 = float(log.power.t_s[0]) + start_s  # type: ignore[union-attr]
            clean = score(fusion.locate(log), log)
            for fault in (*FAULTS, "barometer +0.5 m"):
                faulty = (
                    barometer_step(log, t0, 0.5) if fault == "barometer +0.5 m" else inject(log, fault, t0)
                )
                estimates = fusion.locate(faulty)
                end = fault_end(estimates, "barometer" if "barometer" in fault else fault, t0)
                r = recovery(clean, score(estimates, log), end)
                first = (estimates.t_s >= t0 + (0.15 if "barometer" in fault else 0.05)) & (
                    estimates.t_s < t0 + 0.5
                )
                flagged = bool(np.all(estimates.status[first] == STATUS_DEGRADED))
                cells = [
                    name,
                    calibration,
                    fault,
                    f"{100 * r.clean_window_m:.1f}",
                    f"{100 * r.fault_window_m:.1f}",
                ]
                cells += [f"{r.window_ratio:.2f}", f"{r.recovery_s:.1f}", "yes" if flagged else "NO"]
                print("| " + " | ".join(cells) + " |", flush=True)


def usd_flight() -> FlightLog | None:
    from firefly_vlp.io import load_flight

    log_path, mocap = USD_DIR / "flow_carpet_log01", USD_DIR / "flow_carpet_mocap01.npy"
    if not (log_path.is_file() and mocap.is_file()):
        print(f"\n(usd: Bitcraze's flow_carpet_log01 and its motion capture are not in {USD_DIR}: skipped)")
        return None
    return load_flight(log_path, mocap=mocap)


def part_usd(seeds: Sequence[int], methods: list[Localizer]) -> None:
    from firefly_vlp.simulate.onto import simulate_onto
    from firefly_vlp.simulate.scenario import load_scenario

    flight = usd_flight()
    if flight is None:
        return
    params = load_scenario("firefly-logs").params
    assert params.true_testbed is not None
    lit = [
        dataclasses.replace(simulate_onto(flight, params, np.random.default_rng(seed)), name=f"seed {seed}")
        for seed in seeds
    ]
    known = [dataclasses.replace(log, testbed=params.true_testbed) for log in lit]
    for title, logs in (
        ("uncalibrated: the testbed as the estimators believe it", lit),
        ("LEDs known: the testbed as lit (a perfect calibration)", known),
    ):
        result = evaluate(logs, methods)
        print(f"\n## Bitcraze flow_carpet_log01 lit with firefly-logs, {title}; cm: mean / height MAE\n")
        names = [log.name for log in logs]
        print("| method | " + " | ".join(names) + " | mean over seeds |")
        print("|---|" + "---|" * (len(names) + 1))
        for m in methods:
            rows = result.flights[result.flights["method"] == m.name]
            cells = [f"{100 * r.mean_m:.2f} / {100 * r.height_mae_m:.2f}" for r in rows.itertuples()]
            cells.append(f"{100 * rows['mean_m'].mean():.2f} / {100 * rows['height_mae_m'].mean():.2f}")
            print(f"| {m.name} | " + " | ".join(cells) + " |", flush=True)


def _setting(text: str) -> tuple[str, object]:
    name, _, value = text.partition("=")
    for kind in (int, float):
        try:
            return name, kind(value)
        except ValueError:
            pass
    return name, {"true": True, "false": False}.get(value.lower(), value)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", default="real,faults,issue11,usd")
    parser.add_argument("--seeds", default="1,2,3")
    parser.add_argument(
        "--method", action="append", help="for real and usd (default: fusion, fusion-smoother, firefly)"
    )
    parser.add_argument("--set", action="append", default=[], type=_setting, metavar="NAME=VALUE")
    parser.add_argument("--flights", default="", help="real and faults on these flights only (t1,t2,...)")
    parser.add_argument("--calibration", choices=(*LEAVE_ONE_OUT_NAMES, "none"), default="loo")
    args = parser.parse_args()
    parts = set(args.part.split(","))
    settings = dict(args.set)
    methods = localizers(args.method or ["fusion", "fusion-smoother", "firefly"], settings)
    fusion = localizers(["fusion"], settings)[0]
    if parts & {"real", "faults", "issue11"}:
        logs = real_flights()
        if len(logs) != 8:
            print("the eight real flights are not there: real, faults and issue11 skipped")
        else:
            wanted = set(args.flights.split(",")) - {""}
            mode = LEAVE_ONE_OUT_NAMES.get(args.calibration)
            title = {"none": "no", "loo": "leave-one-flight-out (each method's own channel model)"}
            title_text = title.get(args.calibration, args.calibration)
            if "real" in parts:
                part_real(logs, methods, mode, wanted, title_text)
            if "faults" in parts:
                # Fusion on its own testbeds (its channel model's fit under a per-method mode).
                loo = logs if mode is None else calibrated_logs(logs, mode, channel_model(fusion))
                part_faults([log for log in loo if not wanted or short(log) in wanted], fusion, title_text)
            if "issue11" in parts:
                part_issue11(logs, fusion, mode or LEAVE_ONE_OUT)
    if "usd" in parts:
        usd_methods = localizers(args.method or ["fusion", "firefly", "indirect-h"], settings)
        if not args.method:
            learnt = {**LEARNT_LEDS, **settings}
            usd_methods.insert(1, get_localizer("fusion", label="fusion, LEDs learnt", **learnt))
        part_usd([int(s) for s in args.seeds.split(",")], usd_methods)


if __name__ == "__main__":
    main()
