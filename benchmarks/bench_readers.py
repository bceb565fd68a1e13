"""Run time of the Crazyflie log readers on the real uSD-card flight, in one run on this machine.

Run: python benchmarks/bench_readers.py
Prints, best of 3: decoding the 4 MB uSD log (events per second), its variables through the
default mapping (with the complementary attitude filter over the 1 kHz IMU), the motion-capture
alignment, and the whole load; each as a share of the whole.  Skips (with the reason) when the
log is not in ``CRAZYFLIE_USD_DIR`` or ``../shared/data/crazyflie-usd``.
"""

from __future__ import annotations

import os
from pathlib import Path

from _timing import best_of  # benchmarks/ is on sys.path when a script runs
from firefly_vlp.io import LogMapping, flight_from_samples, open_flight
from firefly_vlp.io.mocap import align_mocap, read_mocap
from firefly_vlp.io.usd_log import read_usd_log, usd_samples


def main() -> None:
    folder = Path(
        os.environ.get("CRAZYFLIE_USD_DIR", Path(__file__).parents[1] / "../shared/data/crazyflie-usd")
    )
    log_path, mocap_path = folder / "flow_carpet_log01", folder / "flow_carpet_mocap01.npy"
    if not log_path.is_file() or not mocap_path.is_file():
        print(f"skipped: no flow_carpet_log01 and its mocap in {folder} (set CRAZYFLIE_USD_DIR)")
        return
    mapping = LogMapping()
    usd = read_usd_log(log_path)
    samples = usd_samples(usd, str(log_path))
    events = sum(len(t.t_s) for t in usd.tables.values())
    times = {
        "decode": best_of(3, lambda: read_usd_log(log_path)),
        "mapping": best_of(3, lambda: flight_from_samples(samples, mapping, name="f", where="bench")),
        "mocap alignment": best_of(
            3, lambda: align_mocap(read_mocap(mocap_path, mapping), samples, mapping, "b")
        ),
        "whole load": best_of(3, lambda: open_flight(log_path, mocap=mocap_path)),
    }
    print(f"{log_path.name}: {log_path.stat().st_size / 1e6:.1f} MB, {events} events")
    for what, seconds in times.items():
        share = seconds / times["whole load"]
        print(f"{what:>16}: {seconds:7.3f} s ({share:5.1%} of the whole load)")
    print(f"{'decode rate':>16}: {events / times['decode'] / 1e6:.2f} M events/s")


if __name__ == "__main__":
    main()
