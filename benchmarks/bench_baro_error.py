"""Issue 17's height error taken apart: the barometer's and the accelerometer's errors against the
truth on the eight real flights, and where in the flight fusion's height error lies.

Run: python benchmarks/bench_baro_error.py [--part baro,acc,phases,oracle]

(needs the real flights, via FIREFLY_FLIGHTS_DIR or ../shared/data/firefly-flights).  Every
figure is in flight: from 0.5 s after the truth's lift-off (first 3 cm above the take-off
height), with the truth above 0.3 m.

* ``baro``: the barometer (relative to its first sample, from the take-off height) less the true
  height: per flight its own line (offset, drift rate) and the spread about it, its structure
  function ½E[(e(t+τ) − e(t))²]^½ about the line, and per group (t1-t4, t5-t8) the fit
  σ_n² + σ_w²(1 − e^(−τ/τ_w)) of it over τ ≤ 3 s: per-sample noise σ_n and a Gauss-Markov
  wander σ_w, τ_w.  Then how much of the spread about the line one covariate (true speed, tilt,
  acceleration, height) takes, fitted per flight, and with which sign.
* ``acc``: the vertical acceleration, less its mean over the first ``acc_bias_samples`` samples
  (as fusion takes it), integrated twice from the true speed: its miss of the true climb
  over 1, 2 and 4 s (rms), and the bias and scale that best explain 3 s windows.
* ``phases``: fusion's height error, leave-one-flight-out calibrated, by phase of the flight
  (the 2 s after lift-off, climb and descent by the true vertical speed beyond ±0.15 m/s,
  manoeuvres by a horizontal speed beyond 0.25 m/s, hover otherwise): mean (bias) and mean
  absolute error (cm).
* ``oracle`` (not in the default run): a diagnostic of what the barometer's drift costs, never a
  method.  Fusion, leave-one-flight-out calibrated with the Lambertian model (``loo-lambertian``) and with
  the diffuse term (``loo-diffuse``, channel eq. 1b), on the flights as logged and with the
  barometer's own per-flight drift (the slope of ``baro``'s line, measured against the truth)
  taken out from the truth's lift-off on: mean / macro-max / height MAE (cm) per group.  The
  Lambertian calibration's powers read the height low on every flight
  (``benchmarks/bench_pattern.py``: -8 to -11 cm at the true x, y; the diffuse model's +4 cm),
  which the barometer's upward drift on t2, t4, t5 and t8 partly cancels: without the drift the
  Lambertian fusion is worse, the diffuse one much better.
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.ndimage import uniform_filter1d
from scipy.optimize import least_squares

from _timing import real_flights  # benchmarks/ is on sys.path when a script runs
from firefly_vlp.analysis.evaluate import (
    LEAVE_ONE_OUT_DIFFUSE,
    LEAVE_ONE_OUT_LAMBERTIAN,
    calibrated_logs,
    flight_stats,
    score,
)
from firefly_vlp.localize import get_localizer
from firefly_vlp.localize.fusion import FusionParams
from firefly_vlp.log import FlightLog
from firefly_vlp.simulate.faults import barometer_ramp, true_liftoff_s

GROUPS = {"t1-t4": ("t1", "t2", "t3", "t4"), "t5-t8": ("t5", "t6", "t7", "t8")}
LAGS_S = (0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 3.0)
CM = 100.0


def short(log: FlightLog) -> str:
    return log.name.removeprefix("logcurve_").removesuffix(".mat")


def baro_error(log: FlightLog) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """In flight: the barometer's times (k,), its error against the truth (k,), and the mask of
    its samples (n,) that are in flight."""
    (truth, baro) = log.require("truth", "barometer", by="this benchmark")
    z0 = log.takeoff_height_m if log.takeoff_height_m is not None else float(truth.values[0, 2])
    reading = baro.values[:, 0] - baro.values[0, 0] + z0
    true_z = np.interp(baro.t_s, truth.t_s, truth.values[:, 2])
    keep = (baro.t_s > true_liftoff_s(log) + 0.5) & (true_z > 0.3)
    return baro.t_s[keep], (reading - true_z)[keep], keep


def structure(t_s: np.ndarray, e: np.ndarray) -> np.ndarray:
    """½E[(e(t+τ) − e(t))²] at each of :data:`LAGS_S` (samples at the barometer's median step)."""
    step = float(np.median(np.diff(t_s)))
    out = []
    for lag in LAGS_S:
        k = max(1, round(lag / step))
        out.append(0.5 * np.mean((e[k:] - e[:-k]) ** 2))
    return np.array(out)


def part_baro(logs: list[FlightLog]) -> None:
    print("\n## The barometer less the true height, in flight\n")
    print(
        "| flight | offset (cm) | drift (cm/s) | spread about the line (cm) | "
        + " | ".join(f"τ {x:g} s" for x in LAGS_S)
        + " |"
    )
    print("|---|---|---|---|" + "---|" * len(LAGS_S))
    functions: dict[str, np.ndarray] = {}
    for log in logs:
        t, e, _ = baro_error(log)
        line = np.polyfit(t - t[0], e, 1)
        about = e - np.polyval(line, t - t[0])
        functions[short(log)] = sf = structure(t, about)
        cells = " | ".join(f"{CM * np.sqrt(v):.1f}" for v in sf)
        print(
            f"| {short(log)} | {CM * line[1]:+.1f} | {CM * line[0]:+.2f} | {CM * about.std():.1f} | {cells} |"
        )
    lags = np.array(LAGS_S)
    print("\nfit of the structure function (τ ≤ 3 s): per-sample σ_n, wander σ_w, τ_w")
    for group, members in GROUPS.items():
        mean = np.mean([functions[m] for m in members if m in functions], axis=0)

        def miss(p: np.ndarray, mean: np.ndarray = mean) -> np.ndarray:
            return np.sqrt(p[0] ** 2 + p[1] ** 2 * (1 - np.exp(-lags / p[2]))) - np.sqrt(mean)

        fit = least_squares(miss, [0.04, 0.1, 1.0], bounds=([0, 0, 0.05], [1, 1, 20])).x
        print(f"  {group}: σ_n {fit[0]:.3f} m, σ_w {fit[1]:.3f} m, τ_w {fit[2]:.2f} s")
    print("\nspread about the line taken by one covariate, fitted per flight (cm, and its coefficient):")
    for log in logs:
        t, e, keep = baro_error(log)
        truth, baro, attitude = log.require("truth", "barometer", "attitude", by="this benchmark")
        smooth = uniform_filter1d(truth.values, 5, axis=0)
        speed = np.gradient(smooth, truth.t_s, axis=0)
        acc = uniform_filter1d(np.gradient(speed, truth.t_s, axis=0), 5, axis=0)
        at = baro.t_s[keep]

        def on(values: np.ndarray, times: np.ndarray = truth.t_s, at: np.ndarray = at) -> np.ndarray:
            return np.interp(at, times, values)

        tilt = attitude.values[:, 0] ** 2 + attitude.values[:, 1] ** 2
        covariates = {
            "v_z": on(speed[:, 2]),
            "v_h²": on(speed[:, 0] ** 2 + speed[:, 1] ** 2),
            "a_z": on(acc[:, 2]),
            "z": on(truth.values[:, 2]),
            "tilt²": np.interp(at, attitude.t_s, tilt),
        }
        base = np.stack([np.ones_like(t), t - t[0]], axis=1)
        spread = np.std(e - base @ np.linalg.lstsq(base, e, rcond=None)[0])
        taken: list[str] = []
        for name, c in covariates.items():
            a = np.column_stack([base, c])
            coef = np.linalg.lstsq(a, e, rcond=None)[0]
            taken.append(f"{name} {CM * (spread - np.std(e - a @ coef)):.1f} ({coef[-1]:+.2f})")
        print(f"  {short(log)} ({CM * spread:.1f}): " + ", ".join(taken))


def acc_windows(log: FlightLog, span_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Over in-flight windows of ``span_s`` (every 0.1 s): the vertical acceleration's double
    integral from the true speed (its bias taken as fusion takes it), and the truth's climb."""
    truth, acc = log.require("truth", "acceleration", by="this benchmark")
    a = acc.values[:, 2] - acc.values[: FusionParams().acc_bias_samples, 2].mean()
    speed = np.concatenate([[0.0], np.cumsum(0.5 * (a[1:] + a[:-1]) * np.diff(acc.t_s))])
    height = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(acc.t_s))])
    t0 = np.arange(true_liftoff_s(log) + 0.5, truth.t_s[-1] - span_s - 0.5, 0.1)
    z = truth.values[:, 2]
    t0 = t0[np.interp(t0, truth.t_s, z) > 0.3]
    v0 = (np.interp(t0 + 0.1, truth.t_s, z) - np.interp(t0 - 0.1, truth.t_s, z)) / 0.2
    own = np.interp(t0 + span_s, acc.t_s, height) - np.interp(t0, acc.t_s, height)
    own -= np.interp(t0, acc.t_s, speed) * span_s
    true = np.interp(t0 + span_s, truth.t_s, z) - np.interp(t0, truth.t_s, z) - v0 * span_s
    return own, true


def part_acc(logs: list[FlightLog]) -> None:
    print("\n## The vertical acceleration integrated twice from the true speed, against the true climb\n")
    print("| flight | 1 s (cm rms) | 2 s | 4 s | bias over 3 s (m/s²) | scale |")
    print("|---|---|---|---|---|---|")
    for log in logs:
        misses = []
        for span in (1.0, 2.0, 4.0):
            own, true = acc_windows(log, span)
            misses.append(CM * np.sqrt(np.mean((own - true) ** 2)))
        own, true = acc_windows(log, 3.0)
        design = np.column_stack([own, -4.5 * np.ones_like(own)])  # true = s·own − β·3²/2
        scale, bias = np.linalg.lstsq(design, true, rcond=None)[0]
        cells = " | ".join(f"{m:.1f}" for m in misses)
        print(f"| {short(log)} | {cells} | {bias:+.4f} | {scale:.3f} |")


def part_phases(logs: list[FlightLog]) -> None:
    fusion = get_localizer("fusion")
    print("\n## Fusion's height error by phase, leave-one-flight-out (cm: bias / mean absolute; epochs)\n")
    phases = ("after lift-off", "climb", "descent", "manoeuvre", "hover")
    print("| flight | all | " + " | ".join(phases) + " |")
    print("|---|---|" + "---|" * len(phases))
    for log in logs:
        errors = score(fusion.locate(log), log)
        (truth,) = log.require("truth", by="this benchmark")
        speed = uniform_filter1d(np.gradient(truth.values, truth.t_s, axis=0), 5, axis=0)
        v = np.stack([np.interp(errors.t_s, truth.t_s, speed[:, k]) for k in range(3)], axis=1)
        phase = np.full(len(errors.t_s), "hover", dtype=object)
        phase[np.hypot(v[:, 0], v[:, 1]) > 0.25] = "manoeuvre"
        phase[v[:, 2] > 0.15] = "climb"
        phase[v[:, 2] < -0.15] = "descent"
        phase[errors.t_s < true_liftoff_s(log) + 2.0] = "after lift-off"
        ez = errors.height_error_m
        cells = [f"{CM * ez.mean():+.1f} / {CM * np.abs(ez).mean():.1f}"]
        for name in phases:
            m = phase == name
            cells.append(
                f"{CM * ez[m].mean():+.1f} / {CM * np.abs(ez[m]).mean():.1f}; {m.sum()}" if m.any() else ""
            )
        print(f"| {short(log)} | " + " | ".join(cells) + " |")


def without_drift(log: FlightLog) -> FlightLog:
    """``log`` with its barometer's drift (the slope of its in-flight error's line against the
    truth, :func:`baro_error`) taken out from the truth's lift-off on: an oracle."""
    t, e, _ = baro_error(log)
    slope = np.polyfit(t - t[0], e, 1)[0]
    (baro,) = log.require("barometer", by="this benchmark")
    lift = true_liftoff_s(log)
    span = float(baro.t_s[-1]) - lift
    return barometer_ramp(log, lift, span, -slope * span)


def part_oracle(logs: list[FlightLog]) -> None:
    fusion = get_localizer("fusion")
    print("\n## Fusion with the barometer's drift taken out by the truth (an oracle, a diagnostic)\n")
    print("cells: mean / macro-max / height MAE (cm), leave-one-flight-out\n")
    print("| calibration | barometer | " + " | ".join(GROUPS) + " | all eight |")
    print("|---|---|" + "---|" * (len(GROUPS) + 1))
    for label, mode in (("loo-lambertian", LEAVE_ONE_OUT_LAMBERTIAN), ("loo-diffuse", LEAVE_ONE_OUT_DIFFUSE)):
        calibrated = calibrated_logs(logs, mode)
        dedrifted = [without_drift(x) for x in calibrated]
        for baro, flights in (("as logged", calibrated), ("drift out", dedrifted)):
            stats = {short(x): flight_stats(score(fusion.locate(x), x)) for x in flights}
            cells = []
            for members in (*GROUPS.values(), tuple(stats)):
                rows = [stats[m] for m in members]
                keys = ("mean_m", "max_m", "height_mae_m")
                mean, top, h = (CM * np.mean([r[k] for r in rows]) for k in keys)
                cells.append(f"{mean:.2f} / {top:.2f} / {h:.2f}")
            print(f"| {label} | {baro} | " + " | ".join(cells) + " |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", default="baro,acc,phases")
    parts = set(parser.parse_args().part.split(","))
    logs = real_flights()
    if len(logs) != 8:
        print("the eight real flights are not there: nothing to take apart")
        return
    if "baro" in parts:
        part_baro(logs)
    if "acc" in parts:
        part_acc(logs)
    if "phases" in parts:
        part_phases(calibrated_logs(logs, LEAVE_ONE_OUT_LAMBERTIAN))
    if "oracle" in parts:
        part_oracle(logs)


if __name__ == "__main__":
    main()
