"""Light synthesised onto a real flight: "what would VLP give on my flight?"

A real log without a photodiode (a uSD-card log with motion capture, say) has true poses and
real barometer, accelerometer and attitude streams.  :func:`simulate_onto` puts a testbed's LEDs
around it and synthesises the received powers through the scenario's receiver
(:func:`firefly_vlp.simulate.simulator.synthesise_power`: the one channel model, then the full
chain — square waves, photodiode, ADC, FFT — or the direct readings) at the flight's true
positions and attitudes, keeping every other stream as logged.

Placement rule: the flight is moved horizontally, never vertically nor turned, so that the
centre of its true track's horizontal bounding box lies over the centre of the testbed's LEDs
(their mean x, y); heights stay as the log's mapping put them (the testbed frame's z is height
above the floor).  The moved track must stay inside the testbed's room.  The truth (and truth
attitude) streams move with it; acceleration, attitude, barometer and gyroscope are unchanged
(a horizontal shift changes none of them).

The true attitude is the log's ``truth_attitude`` stream (motion capture) when it has one, else
its ``attitude`` stream (the on-board estimate), interpolated at the ADC sample times (yaw
unwrapped first).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.log import FlightLog, Stream
from firefly_vlp.simulate.simulator import SimulationParams, synthesise_power
from firefly_vlp.testbed import FloatArray


def placement_shift_m(log: FlightLog, params: SimulationParams) -> FloatArray:
    """The horizontal shift (3,) m of the placement rule (module docstring)."""
    (truth,) = log.require("truth", by="simulate --onto")
    lo, hi = truth.values.min(axis=0), truth.values.max(axis=0)
    centre = params.testbed.led_positions_m[:, :2].mean(axis=0)
    shift = np.array([*(centre - (lo[:2] + hi[:2]) / 2), 0.0])
    room = np.asarray(params.testbed.room_m)
    moved_lo, moved_hi = lo + shift, hi + shift
    for axis, name in enumerate("xyz"):
        if moved_lo[axis] < 0 or moved_hi[axis] > room[axis]:
            raise InputError(
                f"flight {log.name}: its track spans {name} {moved_lo[axis]:.2f} .. {moved_hi[axis]:.2f} m "
                f"placed over the LEDs, outside the room of testbed {params.testbed.name} "
                f"(0 .. {room[axis]:.2f} m)"
            )
    return shift


def simulate_onto(log: FlightLog, params: SimulationParams, rng: np.random.Generator) -> FlightLog:
    """``log`` with received powers synthesised at its true poses (see the module docstring)."""
    (truth,) = log.require("truth", by="simulate --onto")
    if log.truth_attitude is not None:
        true_attitude = log.truth_attitude
    else:
        (true_attitude,) = log.require("attitude", by="simulate --onto (a true attitude)")
    shift = placement_shift_m(log, params)
    unwrapped = Stream(true_attitude.t_s, np.unwrap(true_attitude.values, axis=0))

    def pose(t_s: FloatArray) -> tuple[FloatArray, FloatArray]:
        return truth.interpolate(t_s) + shift, unwrapped.interpolate(t_s)

    start = max(float(truth.t_s[0]), float(true_attitude.t_s[0]))
    end = min(float(truth.t_s[-1]), float(true_attitude.t_s[-1]))
    if not end > start:
        raise InputError(f"flight {log.name}: truth and attitude do not overlap in time")
    power = synthesise_power(params, pose, start, end - start, rng)
    moved = Stream(truth.t_s, truth.values + shift)
    return dataclasses.replace(log, testbed=params.testbed, power=power, truth=moved)


__all__ = ["placement_shift_m", "simulate_onto"]
