"""The channel model's residuals on the real flights (issue 17): where log P − log E misses.

Run: python benchmarks/bench_pattern.py [--calibration loo-lambertian|loo-diffuse|...|none] [--flights t1,...]

(needs the real flights, via FIREFLY_FLIGHTS_DIR or ../shared/data/firefly-flights). Each flight is
scored with its own testbed: uncalibrated, or calibrated on the other flights of the run
(leave-one-flight-out, ``loo-lambertian``, the default: the paper's model, which ``loo`` fits for
the paper's methods; ``loo-diffuse`` fits each LED's diffuse term, channel eq. 1b, too;
``loo-pattern``, ``loo-pattern-diffuse`` the pattern's shoulder). Prints the residuals' robust
spread (1.4826·MAD) and the spread of their part common to the LEDs of an epoch, then the mean
residual at the true pose (:func:`firefly_vlp.analysis.residuals.power_residuals`) by emission
angle for the flights of each half (t1-t4, where the model is chosen; t5-t8, where it is checked)
and per LED; by distance at fixed emission angles (an additive term grows as the direct power
falls, a pattern does not); by incidence minus emission angle on tilted epochs (the receiver's
response); by flight; and the height the powers alone give at the true horizontal position, against
the truth.
"""

from __future__ import annotations

import argparse
import itertools
from collections.abc import Sequence

import numpy as np

from _timing import real_flights  # benchmarks/ is on sys.path when a script runs
from firefly_vlp.analysis.calibrate import truth_samples
from firefly_vlp.analysis.evaluate import LEAVE_ONE_OUT_NAMES, calibrated_logs
from firefly_vlp.analysis.residuals import Residuals, binned_mean, power_heights, power_residuals
from firefly_vlp.log import FlightLog

GROUPS = {"t1-t4": ("t1", "t2", "t3", "t4"), "t5-t8": ("t5", "t6", "t7", "t8")}
EMISSION_EDGES = (0, 10, 20, 30, 40, 50, 60, 70, 80)


def short(name: str) -> str:
    return name.removeprefix("logcurve_").removesuffix(".mat")


def row(label: str, means: np.ndarray, counts: np.ndarray, width: int = 14) -> str:
    cells = "".join(f"{m:+7.2f}({c:4d})" if c else f"{'':>13}" for m, c in zip(means, counts, strict=True))
    return f"{label:<{width}}{cells}"


def header(edges: Sequence[float], unit: str, width: int = 14) -> str:
    return f"{'':<{width}}" + "".join(f"{f'{a:g}-{b:g}{unit}':>13}" for a, b in itertools.pairwise(edges))


def in_group(res: Residuals, members: tuple[str, ...]) -> np.ndarray:
    names = np.array([short(f) for f in res.flights])
    return np.isin(names[res.flight], members)


def spread(values: np.ndarray) -> float:
    return float(1.4826 * np.median(np.abs(values - np.median(values))))


def common_mode(res: Residuals) -> np.ndarray:
    """Each epoch's mean residual over its LEDs."""
    _, index = np.unique(np.stack([res.flight, res.epoch], axis=1), axis=0, return_inverse=True)
    index = index.ravel()
    return np.bincount(index, weights=res.residual) / np.bincount(index)


def tables(res: Residuals) -> None:
    for group, members in GROUPS.items():
        sub = res.select(in_group(res, members))
        print(
            f"{group}: residual spread {spread(sub.residual):.3f} (1.4826·MAD, "
            f"{len(sub.residual)} readings), of the epochs' common part {spread(common_mode(sub)):.3f}"
        )
    print("\nmean residual log(P/E) at the true pose (count) by emission angle ψ")
    print(header(EMISSION_EDGES, "°"))
    for group, members in GROUPS.items():
        sub = res.select(in_group(res, members))
        print(row(group, *binned_mean(sub.residual, sub.emission_deg, EMISSION_EDGES)))
        for led in range(int(res.led.max()) + 1):
            one = sub.select(sub.led == led)
            print(
                row(f"  {group} LED{led + 1}", *binned_mean(one.residual, one.emission_deg, EMISSION_EDGES))
            )
    for k, name in enumerate(res.flights):
        one = res.select(res.flight == k)
        print(row(short(name), *binned_mean(one.residual, one.emission_deg, EMISSION_EDGES)))

    print("\nby distance (m) at fixed emission angle (an additive term grows with distance; t1-t4)")
    dist_edges = (0.5, 0.8, 1.0, 1.2, 1.4, 1.7, 2.2)
    sub = res.select(in_group(res, GROUPS["t1-t4"]))
    print(header(dist_edges, "m"))
    for lo, hi in ((0, 20), (20, 40), (40, 55), (55, 70)):
        band = sub.select((sub.emission_deg >= lo) & (sub.emission_deg < hi))
        print(row(f"ψ {lo}-{hi}°", *binned_mean(band.residual, band.distance_m, dist_edges)))

    print("\nby leakage / direct power (t1-t4): leakage the mean model leaves out")
    leak_edges = (0, 0.1, 0.3, 1, 3, 10, 100)
    print(header(leak_edges, ""))
    for lo, hi in ((0, 30), (30, 50), (50, 70)):
        band = sub.select((sub.emission_deg >= lo) & (sub.emission_deg < hi))
        print(row(f"ψ {lo}-{hi}°", *binned_mean(band.residual, band.leak_ratio, leak_edges)))

    print("\nby θ − ψ (deg) on tilted epochs (tilt > 4°): the receiver's angular response (t1-t4)")
    diff_edges = (-20, -10, -5, -2, 2, 5, 10, 20)
    tilted = sub.select(sub.tilt_deg > 4)
    print(header(diff_edges, "°"))
    for lo, hi in ((0, 30), (30, 50), (50, 70)):
        band = tilted.select((tilted.emission_deg >= lo) & (tilted.emission_deg < hi))
        print(
            row(
                f"ψ {lo}-{hi}°",
                *binned_mean(band.residual, band.incidence_deg - band.emission_deg, diff_edges),
            )
        )

    print("\nby true height (m), all angles (t1-t4 / t5-t8)")
    h_edges = (0.5, 0.7, 0.9, 1.1, 1.3, 1.5, 2.0)
    print(header(h_edges, "m"))
    for group, members in GROUPS.items():
        part = res.select(in_group(res, members))
        print(row(group, *binned_mean(part.residual, part.height_m, h_edges)))


def height_table(logs: Sequence[FlightLog]) -> None:
    print("\npower-only height at the true horizontal position (cm: mean bias / median bias / MAE)")
    grid = np.arange(0.3, 2.6, 0.01)
    for group, members in GROUPS.items():
        bias = [
            power_heights(log, grid) - truth_samples(log, 0.5)[1][:, 2]
            for log in logs
            if short(log.name) in members
        ]
        if bias:
            b = 100 * np.concatenate(bias)
            print(f"{group}: {b.mean():+.1f} / {np.median(b):+.1f} / {np.abs(b).mean():.1f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calibration", choices=(*LEAVE_ONE_OUT_NAMES, "none"), default="loo-lambertian")
    parser.add_argument("--flights", default="", help="comma-separated short names (default: all eight)")
    args = parser.parse_args()
    logs = real_flights()
    if not logs:
        raise SystemExit("the real flights are not there (FIREFLY_FLIGHTS_DIR)")
    if args.flights:
        wanted = set(args.flights.split(","))
        logs = [log for log in logs if short(log.name) in wanted]
    scored = calibrated_logs(logs, LEAVE_ONE_OUT_NAMES.get(args.calibration))
    tables(power_residuals(scored))
    height_table(scored)


if __name__ == "__main__":
    main()
