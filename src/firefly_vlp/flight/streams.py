"""The flight driver: a trajectory flown by a quadrotor, read by its sensors, as log streams.

:func:`simulate_sensors` flies the trajectory (``quadrotor.fly``: the disturbances are drawn),
stamps each stream on its clock and reads each sensor at its stamps (``sensors.py``).  It returns
the four :class:`~firefly_vlp.log.Stream` objects a :class:`~firefly_vlp.log.FlightLog` takes
besides the received power, and the flown motion, whose :meth:`FlightMotion.pose` gives the true
position and attitude at any other times: the receiver simulation evaluates the channel with it
at its own sample times, so the power agrees with these streams.

The generator is split (``Generator.spawn``) into one child for the motion and one per clock and
per sensor, so a change to one stream's settings leaves every other stream's draws as they were.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from firefly_vlp.errors import InputError
from firefly_vlp.flight.quadrotor import FlightMotion, GroundContact, Quadrotor, fly
from firefly_vlp.flight.sensors import (
    SensorSuite,
    measure_acceleration,
    measure_attitude,
    measure_barometer,
    sample_times,
)
from firefly_vlp.flight.trajectory import Trajectory
from firefly_vlp.log import STREAM_WIDTHS, FlightLog, Stream, validate_stream
from firefly_vlp.testbed import FloatArray, Testbed


@dataclass(frozen=True, kw_only=True, eq=False)
class SensorStreams:
    """The simulated streams (SI: m/s², rad, m, m) and the motion they were read from."""

    acceleration: Stream
    attitude: Stream
    barometer: Stream
    truth: Stream
    motion: FlightMotion

    @property
    def streams(self) -> dict[str, Stream]:
        """The four streams by their FlightLog names."""
        return {
            "acceleration": self.acceleration,
            "attitude": self.attitude,
            "barometer": self.barometer,
            "truth": self.truth,
        }

    def pose(
        self, t_s: ArrayLike, *, windows: tuple[int, float] | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """True position (n, 3) m and attitude (n, 3) rad at any times ``t_s`` (n,); ``windows``
        as :meth:`FlightMotion.pose`'s."""
        return self.motion.pose(t_s, windows=windows)

    def flight_log(self, *, name: str, testbed: Testbed, power: Stream) -> FlightLog:
        """A FlightLog of these streams and the given power readings; the take-off height is
        the trajectory's starting height."""
        trajectory = self.motion.trajectory
        pad = float(trajectory.evaluate(np.array([trajectory.start_s])).position_m[0, 2])
        return FlightLog(name=name, testbed=testbed, power=power, takeoff_height_m=pad, **self.streams)


def sense(
    motion: FlightMotion,
    sensors: SensorSuite,
    rng: np.random.Generator,
    *,
    duration_s: float | None = None,
) -> SensorStreams:
    """Read ``motion`` with ``sensors`` from the trajectory's start for ``duration_s`` (default: all)."""
    start = motion.trajectory.start_s
    duration = motion.trajectory.end_s - start if duration_s is None else duration_s
    if not (np.isfinite(duration) and duration > 0):
        raise InputError(f"flight duration_s must be positive, got {duration}")
    end = start + duration
    acc_clock_rng, state_clock_rng, baro_clock_rng, acc_rng, att_rng, baro_rng = rng.spawn(6)
    t_acc = sample_times(sensors.acceleration_clock, start, end, acc_clock_rng)
    t_state = sample_times(sensors.state_clock, start, end, state_clock_rng)
    t_baro = sample_times(sensors.barometer_clock, start, end, baro_clock_rng)

    true_acceleration, motor_level = _acceleration_and_motor_level(motion, t_acc)
    acceleration = measure_acceleration(
        sensors.accelerometer, true_acceleration, motor_level, sensors.acceleration_clock.rate_hz, acc_rng
    )
    del true_acceleration, motor_level  # a long flight's: not held while the other clocks are read
    position, attitude = motion.pose(t_state)
    attitude_estimate = measure_attitude(sensors.attitude, attitude, att_rng)
    at_baro = motion.kinematics(t_baro)
    barometer = measure_barometer(
        sensors.barometer,
        t_baro,
        at_baro.position_m[:, 2],
        motion.motor_level(t_baro, at_baro),
        motion.height_above_pad_m(t_baro, at_baro),
        baro_rng,
    )
    out = SensorStreams(
        acceleration=Stream(t_acc, acceleration),
        attitude=Stream(t_state, attitude_estimate),
        barometer=Stream(t_baro, barometer),
        truth=Stream(t_state, position),
        motion=motion,
    )
    for name, stream in out.streams.items():
        validate_stream(stream, name, STREAM_WIDTHS[name])
    return out


#: Samples of the accelerometer's clock whose kinematics are evaluated at once.
_KINEMATICS_CHUNK = 1 << 14


def _acceleration_and_motor_level(motion: FlightMotion, t_s: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The true acceleration (n, 3) and motor level (n,) at ``t_s``: the trajectory once per
    time, shared by both, a chunk of times at a time (the same values: each time's own
    arithmetic), so that a long flight's whole kinematics are never held at once."""
    acceleration, level = np.empty((t_s.size, 3)), np.empty(t_s.size)
    for lo in range(0, t_s.size, _KINEMATICS_CHUNK):
        t = t_s[lo : lo + _KINEMATICS_CHUNK]
        at = motion.kinematics(t)
        acceleration[lo : lo + t.size] = at.acceleration_mps2
        level[lo : lo + t.size] = motion.motor_level(t, at)
    return acceleration, level


def simulate_sensors(
    trajectory: Trajectory,
    quadrotor: Quadrotor,
    sensors: SensorSuite,
    *,
    rng: np.random.Generator,
    duration_s: float | None = None,
    ground: GroundContact | None = None,
) -> SensorStreams:
    """Fly ``trajectory`` and read it: acceleration, attitude, barometer and truth streams.

    ``duration_s`` counts from the trajectory's start (default: to its end; beyond it the drone
    rests where the trajectory ends).  ``ground`` overrides the detected lift-off and touchdown
    (``GroundContact.airborne()`` for a trajectory flown entirely in the air).  Same generator
    state, same bytes.
    """
    motion_rng, sensor_rng = rng.spawn(2)
    motion = fly(trajectory, quadrotor, motion_rng, ground=ground)
    return sense(motion, sensors, sensor_rng, duration_s=duration_s)
