"""The simulator: flight -> channel -> receiver -> FlightLog, one function for every receiver.

For one trajectory, :func:`simulate_flight`

1. flies it with the quadrotor model and reads the IMU, attitude estimate, barometer and truth on
   their own millisecond clocks (:func:`firefly_vlp.flight.simulate_sensors`);
2. reads the received powers with the receiver ``params.receiver`` is, chosen by its type:

   ========================================= ================================================
   receiver                                  reads
   ========================================= ================================================
   :class:`~firefly_vlp.receiver.ChainParams` the full chain at every ADC sample: square
                                             waves, photodiode, ADC, FFT
                                             (:mod:`~firefly_vlp.simulate.full_chain`)
   :class:`DirectReadings`                   the channel at the true pose times a log-normal
                                             error, on a 10 Hz clock: no chain
                                             (:mod:`~firefly_vlp.simulate.direct_readings`)
   ========================================= ================================================

   both through the one forward model :func:`firefly_vlp.channel.received_power` of the light as
   it really radiates (``true_testbed``, else ``testbed``);
3. returns a :class:`~firefly_vlp.log.FlightLog` like the real ones, with the take-off height.

Randomness: one generator per flight, split into independent children for the flight and the
receiver, so the same seed gives the same bytes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.flight import Quadrotor, SensorSuite, check_inside_room, simulate_sensors
from firefly_vlp.flight.trajectory import Trajectory
from firefly_vlp.log import FlightLog, Stream
from firefly_vlp.receiver import ChainParams
from firefly_vlp.receiver.chain import CHUNK_WINDOWS, NOISE_BLOCK_BYTES, NOISE_ROWS
from firefly_vlp.simulate.direct_readings import DirectReadings, direct_power
from firefly_vlp.simulate.full_chain import chain_power
from firefly_vlp.testbed import FloatArray, Testbed

#: The receivers the simulator reads a flight with.
Receiver = ChainParams | DirectReadings


@dataclass(frozen=True, kw_only=True)
class SimulationParams:
    """Everything but the trajectory: testbed, receiver, quadrotor, sensors.

    ``testbed`` is what the log says (what the estimators believe); ``true_testbed``, when given,
    is how the light really behaves — other LED gains or radiation patterns, as real LEDs
    differ from their datasheet — so that a simulation can carry the model error real flights
    have.  It must have the same LEDs, in the same places.  ``receiver`` chooses how the powers
    are read (module docstring): the firmware's chain by default.
    """

    testbed: Testbed = field(default_factory=Testbed.paper)
    true_testbed: Testbed | None = None
    receiver: Receiver = field(default_factory=ChainParams.firmware)
    quadrotor: Quadrotor = field(default_factory=Quadrotor)
    sensors: SensorSuite = field(default_factory=SensorSuite)

    def __post_init__(self) -> None:
        if not isinstance(self.receiver, ChainParams | DirectReadings):
            raise InputError(
                "simulation receiver must be a ChainParams or a DirectReadings, got "
                f"{type(self.receiver).__name__}"
            )

    def noiseless(self) -> SimulationParams:
        """The same simulation with every noise source and disturbance off."""
        return replace(
            self,
            receiver=self.receiver.noiseless(),
            quadrotor=Quadrotor.ideal(),
            sensors=SensorSuite.noiseless(),
        )


def _rates_per_s(receiver: Receiver) -> tuple[float, float, float]:
    """Poses evaluated and readings made per flight-second by ``receiver``, and how many poses
    it evaluates at once (the chain a chunk of windows at a time, the direct readings all)."""
    if isinstance(receiver, DirectReadings):
        return receiver.rate_hz, receiver.rate_hz, math.inf
    sampling = receiver.sampling
    per_s = sampling.samples_per_window / sampling.epoch_period_s
    return per_s, 1.0 / sampling.epoch_period_s, float(CHUNK_WINDOWS * sampling.samples_per_window)


#: Peak bytes per pose evaluated at once, besides 64 per LED: the pose, the channel and the
#: receiver chain's work arrays, and per pose of the whole flight (its sample time and the
#: chain's bookkeeping).  Measured with tracemalloc on the paper's flights (4 LEDs, 25-36 s):
#: a peak of 2.24-2.34 MB, 2.0 MB for a chunk of 8192 samples plus 15 B per sample of the
#: flight; these leave a half more.
_BYTES_PER_ADC_SAMPLE = 128
_BYTES_PER_FLIGHT_SAMPLE = 24
#: The sensors' work per sample of their clocks (the whole flight's at once: kinematics, motor
#: level, noise): the direct readings' 600 s flight peaks at 6.25 MB, most of it its sensors'.
_BYTES_PER_SENSOR_SAMPLE = 96


def simulation_bytes(params: SimulationParams, durations_s: Sequence[float]) -> float:
    """Memory (bytes) simulating flights of ``durations_s`` needs: the largest flight's work
    arrays (the poses evaluated at once, their channel and chain, and each pose's time) plus
    every flight's log kept."""
    durations = np.asarray(durations_s, dtype=float)
    if durations.size == 0:
        return 0.0
    if not np.all(np.isfinite(durations)) or np.any(durations < 0):
        raise InputError(f"flight durations must be finite and >= 0, got {durations_s}")
    n_leds = params.testbed.n_leds
    samples_per_s, readings_per_s, at_once = _rates_per_s(params.receiver)
    samples = float(durations.max()) * samples_per_s
    work = min(samples, at_once) * (_BYTES_PER_ADC_SAMPLE + 64 * n_leds) + samples * _BYTES_PER_FLIGHT_SAMPLE
    if isinstance(params.receiver, ChainParams):  # a short flight's noise, drawn as one block
        work += min(samples * NOISE_ROWS * 8, NOISE_BLOCK_BYTES)
    sensors = params.sensors
    sensor_per_s = (
        sensors.acceleration_clock.rate_hz + sensors.state_clock.rate_hz + sensors.barometer_clock.rate_hz
    )
    work += float(durations.max()) * sensor_per_s * _BYTES_PER_SENSOR_SAMPLE
    row_bytes_per_s = 8 * (
        (n_leds + 1) * readings_per_s
        + 4 * sensors.acceleration_clock.rate_hz
        + 8 * sensors.state_clock.rate_hz  # attitude and truth
        + 2 * sensors.barometer_clock.rate_hz
    )
    return work + float(durations.sum()) * row_bytes_per_s


def synthesise_power(
    params: SimulationParams,
    pose: Callable[[FloatArray], tuple[FloatArray, FloatArray]],
    start_s: float,
    duration_s: float,
    rng: np.random.Generator,
) -> Stream:
    """Step 2: the received-power readings of ``params``' receiver over [start_s, start_s +
    duration_s], with ``pose(t_s)`` giving the true position (n, 3) m and attitude (n, 3) rad at
    any times.  Also light onto a real flight's poses."""
    light = params.true_testbed or params.testbed
    if light.n_leds != params.testbed.n_leds or not np.allclose(
        light.led_positions_m, params.testbed.led_positions_m
    ):
        raise InputError("true_testbed must have the testbed's LEDs, in the same places")
    receiver = params.receiver
    if isinstance(receiver, DirectReadings):
        return direct_power(receiver, light, pose, start_s, duration_s, rng)
    return chain_power(receiver, params.testbed, light, pose, start_s, duration_s, rng)


def simulate_flight(
    params: SimulationParams, trajectory: Trajectory, rng: np.random.Generator, *, name: str = "simulated"
) -> FlightLog:
    """One simulated flight along ``trajectory`` (see the module docstring)."""
    check_inside_room(trajectory, params.testbed, step_s=0.01)
    flight_rng, receiver_rng = rng.spawn(2)
    sim = simulate_sensors(trajectory, params.quadrotor, params.sensors, rng=flight_rng)
    duration = trajectory.end_s - trajectory.start_s
    windows = None
    if isinstance(params.receiver, ChainParams):  # asked at the ADC's windows: say so
        windows = (params.receiver.sampling.samples_per_window, params.receiver.sampling.sample_rate_hz)

    def pose(t_s: FloatArray) -> tuple[FloatArray, FloatArray]:
        return sim.pose(t_s, windows=windows)

    power = synthesise_power(params, pose, trajectory.start_s, duration, receiver_rng)
    return sim.flight_log(name=name, testbed=params.testbed, power=power)


__all__ = [
    "DirectReadings",
    "Receiver",
    "SimulationParams",
    "simulate_flight",
    "simulation_bytes",
    "synthesise_power",
]
