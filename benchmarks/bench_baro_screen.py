"""Firefly's barometer screen on the real flights: ±1 m steps injected at every second.

Run: python benchmarks/bench_baro_screen.py
(needs the real flights, via FIREFLY_FLIGHTS_DIR or ../shared/data/firefly-flights). The height
filter alone (:class:`firefly_vlp.localize.height.HeightFilter`'s compiled event functions,
Indirect-H computed once per flight and calibration), for t1-t4 (where the screen's settings
were chosen) and t5-t8 (where they are checked), uncalibrated and leave-one-flight-out
calibrated: a +1 m and a -1 m step at every whole second from 6 s after the first power epoch to
5 s before the last. For each step, the handling's end (the first fix after 0.2 s that is not
degraded) and, over the 3 s after it while the drone is above the scoring gate, the mean height
deviation from the clean flight's filter and the ratio of the height errors (faulty ÷ clean).
Printed: their mean, 90th percentile and maximum, the share of steps flagged throughout their
handling, and the epochs the screen flags on the clean flights.
"""

from __future__ import annotations

import numpy as np

from _timing import real_flights  # benchmarks/ is on sys.path when a script runs
from firefly_vlp.analysis.calibrate import fit_calibration
from firefly_vlp.localize import height as H
from firefly_vlp.localize.firefly import FireflyParams, drift_reference
from firefly_vlp.log import FlightLog
from firefly_vlp.simulate.faults import inject

GATE_M = 0.25  # the evaluation's truth-height gate


def height_filter(
    log: FlightLog, ih: np.ndarray, params: H.HeightFilterParams
) -> tuple[np.ndarray, np.ndarray]:
    """Fused heights and fault flags at the power epochs: the log's events through the filter's
    compiled dispatch, one after another."""
    acc, att, baro, _ = log.require("acceleration", "attitude", "barometer", "power", by="the benchmark")
    height = H.HeightFilter(params, float(log.testbed.room_m[2]), log.takeoff_height_m)
    ordered, kinds, index, times = log.event_table(("acceleration", "attitude", "barometer", "power"))
    codes = np.array([H.EVENT_KINDS[name] for name in ordered])[kinds]
    z, flagged, _ = height.take_table(
        codes, index, times, acc.values[:, 2], att.values, baro.values[:, 0], ih, np.zeros(3)
    )
    return z, flagged


def main() -> None:
    logs = {log.name.removeprefix("logcurve_").removesuffix(".mat"): log for log in real_flights()}
    params = H.HeightFilterParams()
    rows: dict[str, list[tuple[float, float, bool]]] = {"t1-t4": [], "t5-t8": []}
    clean_flags = []
    for name, raw in logs.items():
        others = [log for other, log in logs.items() if other != name]
        group = "t1-t4" if name in ("t1", "t2", "t3", "t4") else "t5-t8"
        for calibration, log in (
            ("none", raw),
            ("loo", raw.with_testbed(fit_calibration(others).apply(raw.testbed))),
        ):
            t, p = log.power.t_s, FireflyParams()
            ih, _ = drift_reference(
                log.testbed,
                log.power.values,
                log.testbed.noise.usable(log.power.values),
                p,
                np.arange(len(t)) % p.indirect_h_every == 0,
            )
            truth = log.truth.latest(t)[:, 2]
            air = truth > GATE_M
            z_clean, f_clean = height_filter(log, ih, params)
            clean_flags.append(f"{name} {calibration}: {int(f_clean.sum())}")
            for at in np.arange(t[0] + 6.0, t[-1] - 5.0, 1.0):
                for fault in ("barometer +1 m", "barometer -1 m"):
                    z, flagged = height_filter(inject(log, fault, float(at)), ih, params)
                    after = np.flatnonzero((t >= at + 0.2) & ~flagged)
                    end = t[after[0]] if len(after) else t[-1]
                    window = (t >= end) & (t < end + 3.0) & air
                    if window.sum() < 5:
                        continue
                    deviation = float(np.mean(np.abs(z[window] - z_clean[window])))
                    ratio = float(
                        np.mean(np.abs(z[window] - truth[window]))
                        / np.mean(np.abs(z_clean[window] - truth[window]))
                    )
                    held = bool(np.all(flagged[(t >= at + 0.15) & (t < end - 0.05)])) and end <= at + 2.6
                    rows[group].append((deviation, ratio, held))
    print(
        "| flights | steps | deviation mean / p90 / max (cm) | height-error ratio median / p90 "
        "| flagged throughout |"
    )
    print("|---|---|---|---|---|")
    for group, r in rows.items():
        a = np.array(r, dtype=float)
        print(
            f"| {group} | {len(a)} | {100 * a[:, 0].mean():.1f} / {100 * np.percentile(a[:, 0], 90):.1f} / "
            f"{100 * a[:, 0].max():.1f} | {np.median(a[:, 1]):.2f} / {np.percentile(a[:, 1], 90):.2f} | "
            f"{a[:, 2].mean():.2f} |"
        )
    print("epochs flagged on the clean flights: " + ", ".join(clean_flags))


if __name__ == "__main__":
    main()
