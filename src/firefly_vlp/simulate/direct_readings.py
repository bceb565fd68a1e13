"""The direct-readings receiver: the channel read at the true pose, without the receiver chain.

A :class:`DirectReadings` receiver reads the received powers straight from the one forward model
:func:`~firefly_vlp.channel.received_power` at the true pose, times a log-normal error, on a
reading clock (10 Hz by default).  Skipping the square waves, photodiode, ADC and FFT leaves a
flight whose powers the estimators' model explains exactly, which is what exact-recovery tests
need; :meth:`DirectReadings.noiseless` turns the error off.  Choose it by giving it as
:attr:`SimulationParams.receiver <firefly_vlp.simulate.simulator.SimulationParams>`; the full
chain is :mod:`firefly_vlp.simulate.full_chain`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from firefly_vlp.channel import received_power
from firefly_vlp.errors import InputError
from firefly_vlp.log import Stream
from firefly_vlp.testbed import FloatArray, Testbed


@dataclass(frozen=True, kw_only=True)
class DirectReadings:
    """Readings every 1/``rate_hz`` s from ``offset_s`` after the flight's start, each the
    channel's power times exp(``log_std``·z), z standard normal."""

    rate_hz: float = 10.0
    offset_s: float = 0.013
    log_std: float = 0.05

    def __post_init__(self) -> None:
        if not self.rate_hz > 0 or not self.log_std >= 0 or not np.isfinite(self.offset_s):
            raise InputError(
                "direct readings rate_hz must be positive, log_std >= 0 and offset_s finite, got "
                f"{self.rate_hz}, {self.log_std}, {self.offset_s}"
            )

    def noiseless(self) -> DirectReadings:
        """The same clock without the log-normal error."""
        return replace(self, log_std=0.0)


def direct_power(
    receiver: DirectReadings,
    light: Testbed,
    pose: Callable[[FloatArray], tuple[FloatArray, FloatArray]],
    start_s: float,
    duration_s: float,
    rng: np.random.Generator,
) -> Stream:
    """The readings over [start_s, start_s + duration_s): ``light``'s channel at ``pose(t_s)``
    (position, attitude (n, 3)) times the log-normal error drawn from ``rng``."""
    t = np.arange(start_s + receiver.offset_s, start_s + duration_s, 1.0 / receiver.rate_hz)
    position, attitude = pose(t)
    power = received_power(light, position, attitude)
    power = power * np.exp(receiver.log_std * rng.standard_normal(power.shape))
    return Stream(t, power)


__all__ = ["DirectReadings", "direct_power"]
