"""The optical parts of a testbed: an LED (where, which way, how bright, its Lambertian order)
and the photodiode (area, field of view, read-out gain, which way it faces).  Frozen,
keyword-only dataclasses in SI units, checked when made; :class:`~firefly_vlp.testbed.Testbed`
puts them in a room.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from typing import Literal

import numpy as np

from firefly_vlp.errors import InputError, check_number


def number_vector(where: str, value: object, length: int = 3) -> tuple[float, ...]:
    """``value`` as a tuple of ``length`` finite floats (a list, tuple or 1-d array), else an InputError."""
    if isinstance(value, np.ndarray) and value.ndim == 1:
        value = list(value)
    if not isinstance(value, tuple | list) or len(value) != length:
        raise InputError(f"{where} must be {length} numbers, got {value!r}")
    return tuple(check_number(where, c, low=-math.inf) for c in value)


@dataclass(frozen=True, kw_only=True)
class Led:
    """One transmitter.

    ``gain`` is a dimensionless per-LED factor on the received power (1 for an ideal LED);
    calibration estimates it.  ``normal`` is the unit emission axis (default straight up).
    ``diffuse_w`` is the power (W, read out as the channel's line-of-sight power is) that this
    LED's light reaches the photodiode with off the room's walls, floor and ceiling: the same
    wherever the drone is (:mod:`~firefly_vlp.channel`, eq. 1b); 0 (the default) is a room
    without reflections, the plain Lambertian channel.  Calibration estimates it.
    ``pattern_shape`` is the shoulder a of the LED's radiation pattern
    |cos ψ|^m·exp(a·(1 − |cos ψ|)²) (:func:`~firefly_vlp.channel.led_pattern`); 0 (the default)
    is the plain Lambertian cos^m.  Calibration estimates it (``firefly calibrate --pattern``).
    """

    position_m: tuple[float, float, float]
    frequency_hz: float
    pt_w: float
    lambertian_order: float
    gain: float = 1.0
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    diffuse_w: float = 0.0
    pattern_shape: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "position_m", number_vector("LED position_m", self.position_m))
        # Stored as Python floats, whatever real number was given (numpy's too).
        object.__setattr__(self, "pt_w", check_number("LED pt_w", self.pt_w))
        object.__setattr__(self, "frequency_hz", check_number("LED frequency_hz", self.frequency_hz))
        order = check_number("LED lambertian_order", self.lambertian_order, allow_low=True)
        object.__setattr__(self, "lambertian_order", order)
        object.__setattr__(self, "gain", check_number("LED gain", self.gain))
        object.__setattr__(self, "diffuse_w", check_number("LED diffuse_w", self.diffuse_w, allow_low=True))
        shape = check_number("LED pattern_shape", self.pattern_shape, low=-math.inf)
        if shape > 2 * order:  # the pattern would rise off the axis somewhere (channel.led_pattern)
            raise InputError(
                f"LED pattern_shape must be at most 2 × lambertian_order ({2 * order:g}), got {shape!r}"
            )
        object.__setattr__(self, "pattern_shape", shape)
        normal = number_vector("LED normal", self.normal)
        norm = math.sqrt(sum(c * c for c in normal))
        if norm == 0:
            raise InputError(f"LED normal must be a non-zero vector, got {self.normal}")
        if abs(norm - 1.0) > 4 * sys.float_info.epsilon:  # leave unit vectors bit-exact
            normal = tuple(c / norm for c in normal)
        object.__setattr__(self, "normal", normal)


@dataclass(frozen=True, kw_only=True)
class Photodiode:
    """The receiver: active area, half-angle field of view, read-out gain, which way it faces.

    ``fov_half_angle_rad`` is Θc: light arriving at an incidence angle above it is not seen.
    ``gain`` multiplies the optical power into the number the receiver reports.
    ``facing`` is the photodiode's axis on the drone: ``"down"`` (body −z, the paper's deck
    under floor LEDs) or ``"up"`` (body +z, under ceiling luminaires).
    """

    area_m2: float
    fov_half_angle_rad: float
    gain: float = 1.0
    facing: Literal["down", "up"] = "down"

    def __post_init__(self) -> None:
        if self.facing not in ("down", "up"):
            raise InputError(f"photodiode facing must be 'down' or 'up', got {self.facing!r}")
        object.__setattr__(self, "area_m2", check_number("photodiode area_m2", self.area_m2))
        fov = check_number("photodiode fov_half_angle_rad", self.fov_half_angle_rad)
        if fov > math.pi / 2:
            raise InputError(
                f"photodiode fov_half_angle_rad must be in (0, pi/2], got {self.fov_half_angle_rad}"
            )
        object.__setattr__(self, "fov_half_angle_rad", fov)
        object.__setattr__(self, "gain", check_number("photodiode gain", self.gain))


def power_constant_w(pt_w: float, gain: float, lambertian_order: float, photodiode: Photodiode) -> float:
    """K = Pt · g · g_pd · (m+1)/(2π) · Ar, eq. 1's scale (W·m²) for an LED of transmit power
    ``pt_w``, gain ``gain`` and order ``lambertian_order`` seen by ``photodiode``: the one place
    it is written (:attr:`~firefly_vlp.testbed.Testbed.power_constants_w`, and the calibration's
    trial values of one LED)."""
    return pt_w * gain * photodiode.gain * (lambertian_order + 1) / (2 * math.pi) * photodiode.area_m2
