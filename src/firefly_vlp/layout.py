"""Where the receiver can be, given the LED layout: the LED plane's side and the height range.

The channel (:mod:`~firefly_vlp.channel`) takes LEDs anywhere with any emission axis and a
photodiode facing down or up.  Some estimators need more: Firefly's parallel model (channel
eq. 3, ``d = [K·h^(m+1)/Pr]^(1/(m+3))`` with h the vertical distance to the LED) holds for a level
receiver only when every LED's axis is vertical, all on the same side of the receiver, and the
photodiode faces them: floor LEDs facing up under a photodiode facing down (the paper), or
ceiling luminaires facing down over a photodiode facing up (the usual VLP room).  Then the
receiver lives on the LEDs' lit side of their plane, and a height search has a range::

    LEDs facing up:    z in [max z_i + margin, room height]                   (side +1)
    LEDs facing down:  z in [0, min z_i − margin]                              (side −1)

:attr:`~firefly_vlp.testbed.Testbed.led_side` classifies a testbed; :func:`parallel_side` is the
check the parallel-model estimators (Firefly, Indirect-H, fusion) make, with one line naming why
a layout does not fit;
:func:`height_range` is the range for a height search (the 3D swarm searches the whole room
where the LEDs face sideways).
"""

from __future__ import annotations

from firefly_vlp.errors import InputError
from firefly_vlp.testbed import VERTICAL_TOLERANCE, Testbed


def parallel_side(testbed: Testbed, method: str) -> int:
    """:attr:`Testbed.led_side` for an estimator that needs the parallel model; an InputError naming why
    the layout does not fit it (LEDs facing sideways, or some up and others down).  A photodiode
    facing away from every LED is refused by the testbed itself."""
    side = testbed.led_side
    if side == 0:
        tilted = [i for i, n in enumerate(testbed.led_normals) if abs(n[2]) < 1 - VERTICAL_TOLERANCE]
        why = (
            f"LED {tilted[0] + 1}'s axis is {tuple(float(c) for c in testbed.led_normals[tilted[0]])}"
            if tilted
            else "some LEDs face up and others down"
        )
        raise InputError(
            f"{method}: testbed {testbed.name!r} needs every LED facing straight up or every LED "
            f"straight down (its parallel model), but {why}; use pso for this layout"
        )
    return side


def height_range(testbed: Testbed, margin_m: float, method: str) -> tuple[float, float]:
    """The receiver heights (m, testbed frame) on the LEDs' lit side, ``margin_m`` off their plane.

    LEDs facing up: (highest LED + margin, room height); facing down: (0, lowest LED − margin);
    facing sideways: the whole room (0, room height).  An InputError if the range is empty.
    """
    side = testbed.led_side
    top = float(testbed.room_m[2])
    z = testbed.led_positions_m[:, 2]
    if side == 1:
        low, high = float(z.max()) + margin_m, top
    elif side == -1:
        low, high = 0.0, float(z.min()) - margin_m
    else:
        low, high = 0.0, top
    if not low < high:
        where = "above" if side == 1 else "below"
        raise InputError(
            f"{method}: no room {where} the LEDs in testbed {testbed.name!r} (LEDs at z {float(z.min()):g}"
            f"-{float(z.max()):g} m, margin {margin_m:g} m, room {top:g} m high)"
        )
    return low, high


__all__ = ["height_range", "parallel_side"]
