"""Measurement-level synthetic flights: the simulator's flight, read without the receiver chain.

The flight, the IMU, the attitude estimate and the barometer come from :mod:`firefly_vlp.flight`
(the paper's route by default); the received powers come straight from the one forward model
:func:`~firefly_vlp.channel.received_power` at the true pose, times a log-normal error, at a
10 Hz reading clock.  Skipping the FFT chain leaves a flight whose powers the estimators' model
explains exactly, which is what exact-recovery tests need; :meth:`SyntheticFlight.noiseless`
turns every noise and disturbance off.  For the full signal chain use :mod:`firefly_vlp.simulate.full_chain`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from firefly_vlp.channel import received_power
from firefly_vlp.errors import InputError
from firefly_vlp.flight import PaperRoute, Quadrotor, SensorSuite, simulate_sensors
from firefly_vlp.flight.trajectory import Trajectory
from firefly_vlp.log import FlightLog, Stream
from firefly_vlp.testbed import Testbed


@dataclass(frozen=True, kw_only=True)
class SyntheticFlight:
    """The trajectory, quadrotor and sensors, the reading rate and the power error (log std)."""

    trajectory: Trajectory = field(default_factory=PaperRoute)
    quadrotor: Quadrotor = field(default_factory=Quadrotor)
    sensors: SensorSuite = field(default_factory=SensorSuite)
    power_rate_hz: float = 10.0
    power_offset_s: float = 0.013
    power_log_std: float = 0.05

    def __post_init__(self) -> None:
        if not self.power_rate_hz > 0 or self.power_log_std < 0:
            raise InputError("synthetic power_rate_hz must be positive and power_log_std >= 0")

    def noiseless(self) -> SyntheticFlight:
        """The same flight with every noise source and disturbance off."""
        return replace(self, quadrotor=Quadrotor.ideal(), sensors=SensorSuite.noiseless(), power_log_std=0.0)


def synthetic_flight(
    testbed: Testbed,
    rng: np.random.Generator,
    settings: SyntheticFlight | None = None,
    *,
    name: str = "synthetic",
) -> FlightLog:
    """A flight over ``testbed`` with every stream drawn as the module says."""
    s = settings or SyntheticFlight()
    flight_rng, power_rng = rng.spawn(2)
    sim = simulate_sensors(s.trajectory, s.quadrotor, s.sensors, rng=flight_rng)
    start, end = s.trajectory.start_s, s.trajectory.end_s
    t = np.arange(start + s.power_offset_s, end, 1.0 / s.power_rate_hz)
    position, attitude = sim.pose(t)
    power = received_power(testbed, position, attitude)
    power = power * np.exp(s.power_log_std * power_rng.standard_normal(power.shape))
    return sim.flight_log(name=name, testbed=testbed, power=Stream(t, power))
