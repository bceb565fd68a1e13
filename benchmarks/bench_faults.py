"""Issue 11's fault figures on the real flights t1 and t3: how firefly and fusion recover.

Run: python benchmarks/bench_faults.py
(needs the real flights, via FIREFLY_FLIGHTS_DIR or ../shared/data/firefly-flights).  For each
flight, calibration (none, or leave-one-flight-out: fitted on the other seven), method and
fault of :data:`~firefly_vlp.simulate.faults.FAULTS` injected 10 s after the first power
epoch, one row: the clean flight's mean error, the fault's handling time (how long its fixes
are "degraded"), the mean error over the 3 s after it against the clean flight's over the same
window, and the recovery time (:func:`~firefly_vlp.simulate.faults.recovery`).
``tests/test_faults.py`` asserts the same figures.
"""

from __future__ import annotations

from _timing import real_flights  # benchmarks/ is on sys.path when a script runs
from firefly_vlp.analysis.calibrate import fit_calibration
from firefly_vlp.analysis.evaluate import score
from firefly_vlp.localize import get_localizer
from firefly_vlp.simulate.faults import FAULTS, fault_end, inject, recovery

FAULT_START_S = 10.0


def main() -> None:
    logs = {log.name.removeprefix("logcurve_").removesuffix(".mat"): log for log in real_flights()}
    columns = ["flight", "calibration", "method", "fault", "clean mean (cm)", "handled (s)"]
    columns += ["3 s after (cm)", "clean, same 3 s (cm)", "ratio", "recovery (s)"]
    print("| " + " | ".join(columns) + " |")
    print("|" + "---|" * len(columns))
    for name in ("t1", "t3"):
        others = [log for other, log in logs.items() if other != name]
        variants = {
            "none": logs[name],
            "loo": logs[name].with_testbed(fit_calibration(others).apply(logs[name].testbed)),
        }
        for calibration, log in variants.items():
            t0 = float(log.power.t_s[0]) + FAULT_START_S
            for method in ("firefly", "fusion"):
                localizer = get_localizer(method)
                clean = score(localizer.locate(log), log)
                for fault in FAULTS:
                    estimates = localizer.locate(inject(log, fault, t0))
                    end = fault_end(estimates, fault, t0)
                    r = recovery(clean, score(estimates, log), end)
                    cells = [
                        name,
                        calibration,
                        method,
                        fault,
                        f"{100 * r.clean_mean_m:.1f}",
                        f"{end - t0:.1f}",
                    ]
                    cells += [f"{100 * r.fault_window_m:.1f}", f"{100 * r.clean_window_m:.1f}"]
                    cells += [f"{r.window_ratio:.2f}", f"{r.recovery_s:.1f}"]
                    print("| " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
