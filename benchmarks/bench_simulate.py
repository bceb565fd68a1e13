"""Simulator speed and realism, in one run.

Run: python benchmarks/bench_simulate.py
Prints the time to simulate the eight-flight paper campaign sample by sample at 1 kHz (one
core), Indirect-H's and Firefly's error per tilt bin on it, and the `firefly-logs` scenario
beside the real flights (per-LED received power and each method's error) when they are found.
"""

from __future__ import annotations

import itertools
import time

import numpy as np

from _timing import real_flights  # benchmarks/ is on sys.path when a script runs
from firefly_vlp.analysis.evaluate import LEAVE_ONE_OUT, CampaignResult, evaluate, score
from firefly_vlp.log import FlightLog
from firefly_vlp.report.plots_campaign import errors_with_tilt
from firefly_vlp.simulate.scenario import Scenario

TILT_BINS_DEG = (0, 1, 2, 3, 4, 6, 10)


def error_by_tilt(campaign: CampaignResult, method: str) -> list[str]:
    """Mean error per tilt bin of ``method`` over the campaign's flights, from its scored estimates."""
    pairs = [
        errors_with_tilt(log, score(est, log))
        for log, est in zip(campaign.scored_logs(method), campaign.estimates[method], strict=True)
    ]
    tilt = np.concatenate([p[0] for p in pairs])
    err = np.concatenate([p[1] for p in pairs])
    cells = []
    for lo, hi in itertools.pairwise(TILT_BINS_DEG):
        inside = (tilt >= lo) & (tilt < hi)
        cells.append(
            f"{lo}-{hi}°: {100 * err[inside].mean():.1f} cm (n={inside.sum()})"
            if inside.any()
            else f"{lo}-{hi}°: -"
        )
    return cells


def power_medians_uw(logs: list[FlightLog]) -> np.ndarray:
    values = []
    for log in logs:
        z = log.truth.interpolate(log.power.t_s)[:, 2]
        values.append(log.power.values[z > 1.0])
    return 1e6 * np.median(np.concatenate(values), axis=0)


def main() -> None:
    scenario = Scenario.paper()
    scenario.simulate(flights=1, seed=0)  # warm-up (imports, caches)
    start = time.perf_counter()
    logs = scenario.simulate(flights=8, seed=1)
    seconds = time.perf_counter() - start
    samples = sum(len(log.power) for log in logs) * scenario.params.receiver.sampling.samples_per_window
    print(f"paper campaign: 8 flights, {samples} ADC samples x 4 LEDs, simulated in {seconds:.2f} s")
    campaign = evaluate(logs, ["firefly", "indirect-h"])
    result = campaign.summary.set_index("method")
    for method in ("firefly", "indirect-h"):
        print(
            f"  {method:>10}: mean {100 * result.loc[method, 'mean_m']:.2f} cm; by tilt: "
            + "; ".join(error_by_tilt(campaign, method))
        )

    real = real_flights()
    if not real:
        print("real flights not found: no side-by-side comparison")
        return
    simulated = Scenario.firefly_logs().simulate(flights=8, seed=1)
    print("median received power above 1 m, per LED (µW):")
    print(f"  real      {np.round(power_medians_uw(real), 3)}")
    print(f"  simulated {np.round(power_medians_uw(simulated), 3)}")
    methods = ["firefly", "indirect-h"]
    for name, logs_, cal in (
        ("real", real, None),
        ("simulated", simulated, None),
        ("real LOFO", real, LEAVE_ONE_OUT),
    ):
        summary = evaluate(logs_, methods, calibration=cal).summary.set_index("method")
        cells = [
            f"{m} {100 * summary.loc[m, 'mean_m']:.1f} cm (height {100 * summary.loc[m, 'height_mae_m']:.1f})"
            for m in methods
        ]
        print(f"  {name:>10}: " + ", ".join(cells))


if __name__ == "__main__":
    main()
