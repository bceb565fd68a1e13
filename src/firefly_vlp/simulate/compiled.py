"""The simulator's compiled channel: the one forward model at every ADC sample of a chunk.

:func:`channel_powers` is :func:`~firefly_vlp.channel.received_power` over many poses, through
the channel's compiled twin (:func:`firefly_vlp.localize.compiled.model.led_power`, compiled
from the channel's own equations, the same operations in the same order, so the same bits)
instead of numpy's (n, L, 3) temporaries.  Compiled on first use, cached on disk with the other
kernels.
"""

from __future__ import annotations

import numpy as np

from firefly_vlp.localize.compiled.model import jit, led_power, model_arrays, up_axis_components
from firefly_vlp.testbed import FloatArray, Testbed


@jit
def _channel_powers(model: tuple, position: np.ndarray, attitude: np.ndarray) -> np.ndarray:
    n, n_leds = position.shape[0], model[0].shape[0]
    out = np.empty((n, n_leds))
    up = np.empty(3)
    for i in range(n):
        up[0], up[1], up[2] = up_axis_components(attitude[i, 0], attitude[i, 1], attitude[i, 2])
        for led in range(n_leds):
            out[i, led] = led_power(model, led, position[i, 0], position[i, 1], position[i, 2], up)[0]
    return out


def channel_powers(testbed: Testbed, position_m: FloatArray, attitude_rad: FloatArray) -> FloatArray:
    """Received power per LED (W), (n, L), at positions and attitudes (n, 3): eq. 1 and 1b."""
    position = np.ascontiguousarray(position_m, dtype=float)
    attitude = np.ascontiguousarray(attitude_rad, dtype=float)
    return _channel_powers(model_arrays(testbed, 0.0), position, attitude)
