"""The attitude's sign convention, per source: the tilt-implied horizontal acceleration against
the truth's second derivative (:mod:`firefly_vlp.analysis.tilt`), axis by axis, on the eight
real Firefly flights (the on-board ``stabilizer.*`` attitude, the on-board position as truth)
and on Bitcraze's uSD flight (the attitude from its IMU, and the motion capture's own, against
the motion capture), through the default mapping and, for comparison, the paper's analysis's
attitude mapping (roll' = pitch, pitch' = -roll, yaw' = yaw - 90°).

Run: python benchmarks/bench_attitude.py

(needs the real flights, via FIREFLY_FLIGHTS_DIR or ../shared/data/firefly-flights, and
Bitcraze's uSD flight with its motion capture, via CRAZYFLIE_USD_DIR or
../shared/data/crazyflie-usd; each part is skipped where its data are absent.)
"""

from __future__ import annotations

import dataclasses
import os
import warnings
from pathlib import Path

from _timing import real_flight_paths  # benchmarks/ is on sys.path when a script runs
from firefly_vlp.analysis.tilt import attitude_motion_correlation
from firefly_vlp.io import load_flight, read_firefly_mat
from firefly_vlp.io.mapping import LogMapping

USD_DIR = Path(
    os.environ.get("CRAZYFLIE_USD_DIR", Path(__file__).parents[1] / "../shared/data/crazyflie-usd")
)


def mappings() -> dict[str, LogMapping]:
    default = LogMapping.firefly_deck()
    paper = dataclasses.replace(
        default,
        frame=dataclasses.replace(
            default.frame, attitude_axes=("-pitch", "-roll", "yaw"), yaw_offset_deg=-90.0
        ),
    )
    return {"default mapping": default, "the paper's attitude mapping": paper}


def main() -> None:
    paths = real_flight_paths()
    print("| flights | attitude | mapping | corr x | corr y |")
    print("|---|---|---|---|---|")
    for name, mapping in mappings().items():
        if paths:
            for path in paths:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # the logs' known trailing rows
                    log = read_firefly_mat(path, mapping=mapping)
                cx, cy = attitude_motion_correlation(log)
                flight = path.stem.removeprefix("logcurve_")
                print(f"| {flight} | stabilizer.* | {name} | {cx:+.2f} | {cy:+.2f} |")
        log_path, mocap = USD_DIR / "flow_carpet_log01", USD_DIR / "flow_carpet_mocap01.npy"
        if log_path.is_file() and mocap.is_file():
            usd = load_flight(log_path, mapping=mapping, mocap=mocap)
            for source, stream in (("from its IMU", usd.attitude), ("motion capture", usd.truth_attitude)):
                cx, cy = attitude_motion_correlation(usd, stream)
                print(f"| uSD flow_carpet_log01 | {source} | {name} | {cx:+.2f} | {cy:+.2f} |", flush=True)


if __name__ == "__main__":
    main()
