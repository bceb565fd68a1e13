"""The simulator end to end: flight -> channel -> receiver chain -> FlightLog.

For one trajectory:

1. fly it with the quadrotor model and read the IMU, attitude estimate, barometer and truth on
   their own millisecond clocks (:func:`firefly_vlp.flight.simulate_sensors`);
2. at every ADC sample time of the receiver's windows, take the true pose and evaluate the one
   forward model :func:`firefly_vlp.channel.received_power` per LED;
3. run the receiver chain on those envelopes (:func:`firefly_vlp.receiver.demodulated_power`, a
   chunk of windows at a time with steps 2 and 3 together, so memory is bounded by the chunk):
   square waves, ambient light, photodiode noise, ADC, FFT bin picking — one reading per window,
   time-stamped at the window's end and rounded to the log's millisecond clock;
4. return a :class:`~firefly_vlp.log.FlightLog` like the real ones, with the take-off height.

Randomness: one generator per flight, split into independent children for the flight and the
receiver, so the same seed gives the same bytes.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from firefly_vlp.channel import received_power
from firefly_vlp.errors import InputError
from firefly_vlp.flight import Quadrotor, SensorSuite, check_inside_room, simulate_sensors
from firefly_vlp.flight.trajectory import Trajectory
from firefly_vlp.log import FlightLog, Stream
from firefly_vlp.receiver import ChainParams, demodulated_power_in_chunks, sample_times_s
from firefly_vlp.testbed import FloatArray, Testbed


@dataclass(frozen=True, kw_only=True)
class SimulationParams:
    """Everything but the trajectory: testbed, receiver chain, quadrotor, sensors.

    ``testbed`` is what the log says (what the estimators believe); ``true_testbed``, when given,
    is how the light really behaves — other LED gains or radiation patterns, as real LEDs
    differ from their datasheet — so that a simulation can carry the model error real flights
    have.  It must have the same LEDs, in the same places.
    """

    testbed: Testbed = field(default_factory=Testbed.paper)
    true_testbed: Testbed | None = None
    receiver: ChainParams = field(default_factory=ChainParams.firmware)
    quadrotor: Quadrotor = field(default_factory=Quadrotor)
    sensors: SensorSuite = field(default_factory=SensorSuite)


#: Peak bytes per ADC sample while one flight is simulated, besides 64 per LED: the pose, the
#: channel and the receiver chain's work arrays (measured with tracemalloc on the paper's
#: flights: 398 B per sample with 4 LEDs; this leaves a quarter more).
_BYTES_PER_ADC_SAMPLE = 256


def simulation_bytes(params: SimulationParams, durations_s: Sequence[float]) -> float:
    """Memory (bytes) simulating flights of ``durations_s`` needs: the largest flight's work
    arrays (every ADC sample's pose, channel and chain) plus every flight's log kept."""
    durations = np.asarray(durations_s, dtype=float)
    if durations.size == 0:
        return 0.0
    if not np.all(np.isfinite(durations)) or np.any(durations < 0):
        raise InputError(f"flight durations must be finite and >= 0, got {durations_s}")
    sampling = params.receiver.sampling
    n_leds = params.testbed.n_leds
    adc_per_s = sampling.samples_per_window / sampling.epoch_period_s
    work = float(durations.max()) * adc_per_s * (_BYTES_PER_ADC_SAMPLE + 64 * n_leds)
    sensors = params.sensors
    row_bytes_per_s = 8 * (
        (n_leds + 1) / sampling.epoch_period_s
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
    """Steps 2-3: the received-power readings of ``params``' receiver chain over
    [start_s, start_s + duration_s], with ``pose(t_s)`` giving the true position (n, 3) m and
    attitude (n, 3) rad at the ADC sample times.  Also light onto a real flight's poses."""
    light = params.true_testbed or params.testbed
    if light.n_leds != params.testbed.n_leds or not np.allclose(
        light.led_positions_m, params.testbed.led_positions_m
    ):
        raise InputError("true_testbed must have the testbed's LEDs, in the same places")
    t = sample_times_s(params.receiver.sampling, duration_s, start_s=start_s)

    def channel_w(t_chunk: FloatArray) -> FloatArray:
        position, attitude = pose(t_chunk)
        return received_power(light, position, attitude)

    # A chunk of windows at a time: memory is bounded by a chunk, not the flight (the readings
    # are the whole-flight chain's, to the bit).
    epoch_t, reading = demodulated_power_in_chunks(params.receiver, params.testbed, t, channel_w, rng)
    epoch_t = np.round(epoch_t * 1000.0) / 1000.0  # the log's millisecond clock
    return Stream(epoch_t, reading)


def simulate_flight(
    params: SimulationParams, trajectory: Trajectory, rng: np.random.Generator, *, name: str = "simulated"
) -> FlightLog:
    """One simulated flight along ``trajectory`` (see the module docstring)."""
    check_inside_room(trajectory, params.testbed, step_s=0.01)
    flight_rng, receiver_rng = rng.spawn(2)
    sim = simulate_sensors(trajectory, params.quadrotor, params.sensors, rng=flight_rng)
    duration = trajectory.end_s - trajectory.start_s
    power = synthesise_power(params, sim.pose, trajectory.start_s, duration, receiver_rng)
    return sim.flight_log(name=name, testbed=params.testbed, power=power)
