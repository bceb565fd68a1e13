"""What a fusion power epoch's update takes from its readings alone (:class:`EpochReadings`),
for many epochs at once (:func:`epoch_readings`: the batch replay's ``_prepare``) or one (a
streamed epoch), by one compiled kernel (:func:`~firefly_vlp.localize.fusion.kernels.epoch_readings`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from firefly_vlp.localize.compiled.arguments import read_only
from firefly_vlp.testbed import Testbed


@dataclass(frozen=True)
class EpochReadings:
    """What a power epoch's update takes from its readings alone (:func:`epoch_readings`):
    the usable readings (L,) bool, their line-of-sight parts (L,) W (channel eq. 1b), and how
    many readings are usable, strong (above ``min_snr`` × the floor) and count towards a fix
    (:func:`~firefly_vlp.localize.base.counts`)."""

    usable: np.ndarray
    line_of_sight_w: np.ndarray
    n_usable: int
    n_strong: int
    n_counted: int


#: A receiver that does not clip: no ceilings.
_NO_CEILINGS = read_only(np.zeros(0))


def epoch_readings(testbed: Testbed, power_w: np.ndarray, min_snr: float) -> list[EpochReadings]:
    """:class:`EpochReadings` of epochs (n, L), all at once (:func:`.kernels.epoch_readings`).

    Strong: the LED's line of sight (the reading less the room's diffuse light, channel eq. 1b)
    above ``min_snr`` × the receiver's noise floor (the 2D solve weights leakage itself)."""
    from firefly_vlp.localize.fusion.kernels import epoch_readings as readings_of  # numba

    power = read_only(power_w)
    noise = testbed.noise
    usable = np.empty(power.shape, dtype=bool)
    line_of_sight = np.empty(power.shape)
    tallies = np.empty((len(power), 3), dtype=np.int64)
    ceilings = _NO_CEILINGS if noise.ceilings_w is None else noise.ceilings_w
    diffuse, floor = read_only(testbed.diffuse_powers_w), noise.floor_w
    readings_of(power, ceilings, diffuse, floor, min_snr * floor, usable, line_of_sight, tallies)
    rows = zip(usable, line_of_sight, *tallies.T.tolist(), strict=True)
    return [EpochReadings(*row) for row in rows]


__all__ = ["EpochReadings", "epoch_readings"]
