"""The full-chain receiver: the channel's envelopes through square waves, photodiode, ADC, FFT.

A :class:`~firefly_vlp.receiver.ChainParams` receiver (chosen by giving it as
:attr:`SimulationParams.receiver <firefly_vlp.simulate.simulator.SimulationParams>`) reads a flight as
the deck does:

1. at every ADC sample time of the receiver's windows, take the true pose and evaluate the one
   forward model :func:`firefly_vlp.channel.received_power` per LED (compiled:
   :func:`firefly_vlp.simulate.compiled.channel_powers`);
2. run the receiver chain on those envelopes (:func:`firefly_vlp.receiver.demodulated_power`, a
   chunk of windows at a time with steps 1 and 2 together, so memory is bounded by the chunk):
   square waves, ambient light, photodiode noise, ADC, FFT bin picking — one reading per window,
   time-stamped at the window's end and rounded to the log's millisecond clock.

The shortcut that reads the channel without the chain is :mod:`firefly_vlp.simulate.direct_readings`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from firefly_vlp.log import Stream
from firefly_vlp.receiver import ChainParams
from firefly_vlp.receiver.chain import demodulated_power_over
from firefly_vlp.testbed import FloatArray, Testbed


def chain_power(
    receiver: ChainParams,
    testbed: Testbed,
    light: Testbed,
    pose: Callable[[FloatArray], tuple[FloatArray, FloatArray]],
    start_s: float,
    duration_s: float,
    rng: np.random.Generator,
) -> Stream:
    """The chain's readings over [start_s, start_s + duration_s]: ``light``'s channel at
    ``pose(t_s)`` (position, attitude (n, 3)) at the ADC sample times, read by ``receiver`` as
    tuned for ``testbed`` (its LEDs' frequency IDs and read-out scale)."""
    from firefly_vlp.simulate.compiled import channel_powers  # numba: imported when first needed

    def channel_w(t_chunk: FloatArray) -> FloatArray:
        position, attitude = pose(t_chunk)
        return channel_powers(light, position, attitude)  # the one forward model, compiled

    # A chunk of windows at a time: memory is bounded by a chunk, not the flight (the readings
    # are the whole-flight chain's, to the bit).
    epoch_t, reading = demodulated_power_over(receiver, testbed, duration_s, channel_w, rng, start_s=start_s)
    epoch_t = np.round(epoch_t * 1000.0) / 1000.0  # the log's millisecond clock
    return Stream(epoch_t, reading)


__all__ = ["chain_power"]
