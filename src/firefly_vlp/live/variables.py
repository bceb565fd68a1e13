"""Which Crazyflie log variable is which stream of a :class:`~firefly_vlp.log.FlightLog`.

The Firefly deck's defaults (:meth:`LogMapping.firefly_deck`), as in the paper's logs:

============== ====================================== ======= =====================================
stream         log variables                          unit    frame
============== ====================================== ======= =====================================
``power``      ``PD_ADC.Pr_1`` … ``PD_ADC.Pr_L``       µW      LED i is Tx i of the testbed
``acceleration`` ``stateEstimate.ax/ay/az``           g       world frame, gravity removed
``attitude``   ``stabilizer.roll/pitch/yaw``          deg     the log's axes (legacy pitch sign)
``barometer``  ``baro.asl``                           m       any offset
``truth``      ``stateEstimate.x/y/z`` (optional)     m       origin at take-off
============== ====================================== ======= =====================================

The log's frame reaches the testbed frame as :mod:`firefly_vlp.io.firefly_mat` reads the paper's
logs: position + ``origin_m``; attitude (deg) ``roll' = pitch``, ``pitch' = −roll``,
``yaw' = yaw − 90``, written here as a signed permutation plus an offset so that it runs both
ways: the emulator turns a flight back into logged variables with :meth:`LogMapping.to_logged`,
``live`` reads them with :meth:`LogMapping.to_flight`.

TODO(issue 9): the log mapping of the readers (``io/mapping.py``, TOML) replaces this one when it
lands; this module holds only what ``live`` and the emulator need meanwhile.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.io.firefly_mat import LOG_ORIGIN_M, STANDARD_GRAVITY_MPS2
from firefly_vlp.testbed import FloatArray

#: The streams in the order the batch path takes samples at equal time stamps (then truth,
#: which no localizer reads).
STREAMS = ("acceleration", "attitude", "barometer", "power", "truth")
#: Streams a localizer needs: a Crazyflie without them cannot be flown on.
REQUIRED = ("acceleration", "attitude", "barometer", "power")


@dataclass(frozen=True, kw_only=True)
class LogMapping:
    """Log variable names per stream, their units and the log's frame (see the module docstring).

    ``periods_ms``: the log period asked for each stream (10 ms steps), the deck's rates.
    """

    power: tuple[str, ...]
    acceleration: tuple[str, ...] = ("stateEstimate.ax", "stateEstimate.ay", "stateEstimate.az")
    attitude: tuple[str, ...] = ("stabilizer.roll", "stabilizer.pitch", "stabilizer.yaw")
    barometer: tuple[str, ...] = ("baro.asl",)
    truth: tuple[str, ...] = ("stateEstimate.x", "stateEstimate.y", "stateEstimate.z")
    power_unit_w: float = 1e-6
    acceleration_unit_mps2: float = STANDARD_GRAVITY_MPS2
    origin_m: tuple[float, float, float] = LOG_ORIGIN_M
    #: testbed attitude[i] = sign[i] · logged[axis[i]] + offset[i], degrees.
    attitude_axes: tuple[int, int, int] = (1, 0, 2)
    attitude_signs: tuple[float, float, float] = (1.0, -1.0, 1.0)
    attitude_offset_deg: tuple[float, float, float] = (0.0, 0.0, -90.0)
    periods_ms: tuple[tuple[str, int], ...] = (
        ("power", 100),
        ("acceleration", 20),
        ("attitude", 50),
        ("barometer", 50),
        ("truth", 50),
    )

    def __post_init__(self) -> None:
        widths = {"acceleration": 3, "attitude": 3, "barometer": 1, "truth": 3}
        for stream, width in widths.items():
            names = self.variables(stream)
            if len(names) != width:
                raise InputError(f"log mapping: {stream} needs {width} variable(s), got {len(names)}")
        if not self.power:
            raise InputError("log mapping: power needs one variable per LED")
        every = [n for s in STREAMS for n in self.variables(s)]
        for name in every:
            if name.count(".") < 1 or not all(name.split(".", 1)):
                raise InputError(f"log mapping: {name!r} is not a log variable name (group.name)")
        if len(set(every)) != len(every):
            raise InputError("log mapping: a log variable is named twice")
        if sorted(self.attitude_axes) != [0, 1, 2]:
            raise InputError(f"log mapping: attitude_axes {self.attitude_axes} is not a permutation")

    @classmethod
    def firefly_deck(cls, n_leds: int = 4) -> LogMapping:
        """The Firefly deck's variables for ``n_leds`` LEDs (``PD_ADC.Pr_1`` …)."""
        return cls(power=tuple(f"PD_ADC.Pr_{i + 1}" for i in range(n_leds)))

    def variables(self, stream: str) -> tuple[str, ...]:
        """The log variables of ``stream``, in column order."""
        return tuple(getattr(self, stream))

    def period_ms(self, stream: str) -> int:
        """The log period asked for ``stream``."""
        return dict(self.periods_ms)[stream]

    def to_flight(self, stream: str, logged: FloatArray) -> FloatArray:
        """Logged values (n, k) of ``stream`` -> the FlightLog's SI values in the testbed frame."""
        v = np.asarray(logged, dtype=float)
        if stream == "power":
            return v * self.power_unit_w
        if stream == "acceleration":
            return v * self.acceleration_unit_mps2
        if stream == "attitude":
            deg = v[:, list(self.attitude_axes)] * np.array(self.attitude_signs)
            return np.radians(deg + np.array(self.attitude_offset_deg))
        if stream == "truth":
            return v + np.array(self.origin_m)
        return v

    def to_logged(self, stream: str, values: FloatArray) -> FloatArray:
        """The inverse of :meth:`to_flight`: SI values (n, k) -> the Crazyflie's logged values."""
        v = np.asarray(values, dtype=float)
        if stream == "power":
            return v / self.power_unit_w
        if stream == "acceleration":
            return v / self.acceleration_unit_mps2
        if stream == "attitude":
            deg = (np.degrees(v) - np.array(self.attitude_offset_deg)) * np.array(self.attitude_signs)
            logged = np.empty_like(deg)
            logged[:, list(self.attitude_axes)] = deg
            return logged
        if stream == "truth":
            return v - np.array(self.origin_m)
        return v

    def position_to_log_frame(self, position_m: FloatArray) -> FloatArray:
        """A testbed-frame position (3,) in the Crazyflie's own frame (for external positions)."""
        return np.asarray(position_m, dtype=float) - np.array(self.origin_m)
