"""The attitude reaches the package's frame convention (ZYX roll, pitch, yaw, body to world, in
the testbed frame: DESIGN.md) from every source: a quadrotor's tilt-implied sideways
acceleration is its motion's (analysis.tilt)."""

from __future__ import annotations

import dataclasses

import numpy as np

from firefly_vlp.analysis.tilt import attitude_motion_correlation, tilt_acceleration
from firefly_vlp.flight.quadrotor import attitude_for_acceleration
from firefly_vlp.io.mapped_flight import flight_from_samples
from firefly_vlp.io.mapping import LogMapping
from firefly_vlp.log import FlightLog

#: The paper's analysis's attitude mapping, for contrast: roll' = pitch, pitch' = −roll, yaw' = yaw − 90°.
PAPER = dataclasses.replace(
    LogMapping.firefly_deck(),
    frame=dataclasses.replace(
        LogMapping.firefly_deck().frame, attitude_axes=("-pitch", "-roll", "yaw"), yaw_offset_deg=-90.0
    ),
)


def _crazyflie_circle(mapping: LogMapping) -> tuple[FlightLog, np.ndarray]:
    """A Crazyflie circling at 1 m, heading +y (yaw 90°, as the real logs start), logged as its
    firmware logs it: stateEstimate.x/y/z in its own frame and stabilizer.roll/pitch/yaw in
    degrees, the pitch with its inverted legacy sign (Bitcraze: attitude.pitch is the negative of
    the estimator's pitch).  Its attitude is the one whose thrust gives its acceleration."""
    t = np.arange(0.0, 20.0, 0.05)
    w, radius = 2 * np.pi / 5.0, 0.5
    p = np.stack([radius * np.cos(w * t), radius * np.sin(w * t), np.full_like(t, 0.8)], -1)
    a = -(w**2) * np.stack([p[:, 0], p[:, 1], np.zeros_like(t)], -1)
    roll, pitch, yaw = np.degrees(attitude_for_acceleration(a, np.pi / 2)).T
    logged = {"roll": roll, "pitch": -pitch, "yaw": yaw}
    samples = {f"stateEstimate.{c}": (t, p[:, k]) for k, c in enumerate("xyz")}
    samples |= {f"stabilizer.{name}": (t, v) for name, v in logged.items()}
    return flight_from_samples(samples, mapping, name="circle", where="test"), a


def test_a_crazyflie_s_logged_attitude_tilts_its_thrust_where_it_accelerates() -> None:
    log, a = _crazyflie_circle(LogMapping.firefly_deck())
    assert log.attitude is not None
    np.testing.assert_allclose(tilt_acceleration(log.attitude.values), a[:, :2], atol=1e-9)
    cx, cy = attitude_motion_correlation(log)
    assert cx > 0.99 and cy > 0.99
    # The paper's analysis's mapping mirrors the tilt in x at this heading (the test can fail).
    mirrored, _ = _crazyflie_circle(PAPER)
    cx, cy = attitude_motion_correlation(mirrored)
    assert cx < -0.99 and cy > 0.99


def test_the_real_flights_attitude_tilts_where_they_accelerate(real_logs: dict[str, FlightLog]) -> None:
    """On the eight real flights (stabilizer.*, the on-board position as truth): +0.91 to +0.96
    in x, +0.86 to +0.95 in y (under the paper's mapping x read −0.91 to −0.95)."""
    for name, log in real_logs.items():
        cx, cy = attitude_motion_correlation(log)
        assert cx > 0.8 and cy > 0.75, (name, cx, cy)
