"""The testbed: LEDs, the photodiode, the noise model, the room.

Everything here is a frozen, keyword-only dataclass in SI units (m, W, rad).  Two named presets
describe the Firefly paper's testbed, a third the usual VLP room:

* :meth:`Testbed.paper` — the paper's simulation table (Pt 4.7 W, m = 14, Ar = 5.2 mm²,
  field of view 160°, four floor LEDs at 60/120/240/480 Hz);
* :meth:`Testbed.firefly_logs` — the same room as the real flight logs were flown and analysed:
  Pt = 1.35 W (2.7 W drive × 0.5 duty) and the logs' amplitude convention, in which the logged
  power times π/4 is the square wave's amplitude.  We model that as a photodiode read-out gain
  of 4/π, so the forward model predicts the logged numbers themselves.

* :meth:`Testbed.ceiling` — a 4 × 4 × 3 m room with a 3 × 3 grid of ceiling luminaires facing
  down and a photodiode on top of the drone, facing up.

Frame: origin at a floor corner, z up.  LEDs sit anywhere with their own emission axis (the
paper's face up from the floor); the photodiode faces down (body −z, the paper) or up (body +z).

The parts, :class:`~firefly_vlp.optics.Led` and :class:`~firefly_vlp.optics.Photodiode`, are
:mod:`firefly_vlp.optics`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from firefly_vlp.errors import InputError, check_number
from firefly_vlp.limits import MAX_ROOM_SIDE_M
from firefly_vlp.optics import Led, Photodiode, number_vector, power_constant_w

FloatArray = NDArray[np.float64]

#: The Firefly firmware's leakage between the four frequency IDs (row: the LED read, column: the
#: LED lit), from :func:`firefly_vlp.receiver.crosstalk` on the firmware chain.
_FIRMWARE_CROSSTALK = (
    (0.0, 0.092, 0.059, 0.041),
    (0.136, 0.0, 0.093, 0.056),
    (0.101, 0.097, 0.0, 0.069),
    (0.091, 0.086, 0.072, 0.0),
)

#: The Firefly deck's ceiling per LED (W), from :func:`firefly_vlp.receiver.saturation_reading_w`
#: on the firmware chain; the real logs read at most 5.7 µW.
_FIRMWARE_SATURATION_W = (3.18e-05, 2.71e-05, 2.57e-05, 2.55e-05)

#: LED positions of the Firefly testbed (m, testbed frame) and their frequency IDs (Hz).
_FIREFLY_LEDS = (
    ((0.25, 1.00, 0.0), 60.0),
    ((1.00, 1.75, 0.0), 120.0),
    ((1.75, 1.00, 0.0), 240.0),
    ((1.00, 0.25, 0.0), 480.0),
)

#: The ceiling room's luminaires: a 3 × 3 grid at the centres of a 4 × 4 m room's nine cells,
#: on its 3 m ceiling, and their frequency IDs: :func:`firefly_vlp.receiver.frequency_plan` for
#: nine LEDs from 200 Hz on the room's receiver (4 kHz, 200-sample windows, each LED read at its
#: own bin; ``firefly_vlp.simulate.scenario.ceiling_receiver``): no LED reads more than 2 % of another
#: (a test pins them).
_CEILING_GRID_M = (2.0 / 3.0, 2.0, 10.0 / 3.0)

_CEILING_FREQUENCIES_HZ = (200.0, 220.0, 240.0, 320.0, 340.0, 360.0, 460.0, 900.0, 1240.0)

#: How close to vertical an LED axis must be to count as facing up or down (|n_z| ≥ 1 − this).
VERTICAL_TOLERANCE = 1e-9

#: The :class:`Noise` fields that hold one entry per LED (they follow the LEDs they describe).
PER_LED_NOISE = ("crosstalk", "saturation_w")


@dataclass(frozen=True, kw_only=True)
class Noise:
    """Received-power noise as the estimators model it (per LED, per epoch).

    A reading P of expected power M is log-normal about M with standard deviation ``log_std``
    in log P (gain, pattern and attitude errors scale with the power), plus an additive floor
    ``floor_w`` (W) that matters only near zero.  In log P the standard deviation is
    ``sqrt(log_std² + (F / P)²)``, F the reading's floor (:meth:`reading_log_std`), taken at
    the measured reading P so that the weights of a solve do not move with its estimate.
    The default ``log_std`` is the spread of log(P / model) measured on the real Firefly logs
    (about 0.3 to 0.6 by LED); it sets the weights of the maximum-likelihood solve and its
    reported uncertainty, not the fix itself, when every LED shares it.

    ``crosstalk`` (L × L, or empty for none) is the receiver's leakage between LEDs: entry
    (i, j) is the RMS reading in LED i's bins per watt of LED j alone (the diagonal is ignored).
    A short FFT window leaks a strong LED into every other LED's bins (the Firefly firmware's
    64 points: 4-14 %), so a weak LED beside a strong one reads mostly the strong one's
    leakage; with random phases that adds like noise, and :meth:`reading_floor_w` adds it to
    the floor.  :func:`firefly_vlp.receiver.crosstalk` measures it on a receiver chain.

    ``saturation_w`` (one per LED, or empty for a receiver that never clips) is each LED's
    ceiling: a reading at or above it may have had the photodiode's output at its rail, and then
    says only "at least this bright", so no estimator takes it as a measurement (:meth:`usable`);
    its light still leaks into the other LEDs' bins (:meth:`reading_floor_w` counts it).  An LED
    clipped alone reads at or above its ceiling; clipping by the light of several LEDs together
    (each below its own ceiling, their sum past the rail) reads low and is not caught: the
    readings do not show it.  :func:`firefly_vlp.receiver.saturation_reading_w` measures the
    ceilings on a receiver chain.
    """

    log_std: float = 0.5
    floor_w: float = 0.0
    crosstalk: tuple[tuple[float, ...], ...] = ()
    saturation_w: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        check_number("noise log_std", self.log_std)
        check_number("noise floor_w", self.floor_w, allow_low=True)
        rows = self.crosstalk
        if not isinstance(rows, tuple) or not all(isinstance(r, tuple) and len(r) == len(rows) for r in rows):
            raise InputError("noise crosstalk must be a square table (one row and column per LED)")
        for i, row in enumerate(rows):
            for j, value in enumerate(row):
                check_number(f"noise crosstalk[{i}][{j}]", value, allow_low=True)
        if not isinstance(self.saturation_w, tuple):
            raise InputError(f"noise saturation_w must be one reading per LED, got {self.saturation_w!r}")
        for i, value in enumerate(self.saturation_w):
            check_number(f"noise saturation_w[{i}]", value)

    @cached_property
    def _leakage2(self) -> FloatArray | None:
        """κ_ij² with a zero diagonal (L × L), or None without crosstalk: built once per noise."""
        if not self.crosstalk:
            return None
        kappa2 = np.array(self.crosstalk, dtype=float) ** 2
        np.fill_diagonal(kappa2, 0.0)
        return _frozen(kappa2.tolist())

    def usable(self, readings_w: FloatArray) -> np.ndarray:
        """Readings that measure their LED, (..., L) bool: finite, positive and, where the
        receiver clips, below its ceiling (:attr:`saturation_w`)."""
        readings = np.asarray(readings_w, dtype=float)
        ok = _present(readings)
        if self.ceilings_w is not None:
            ok &= readings < self.ceilings_w
        return ok

    @cached_property
    def ceilings_w(self) -> FloatArray | None:
        """:attr:`saturation_w` as an array (None: no clipping), built once per noise."""
        return _frozen(list(self.saturation_w)) if self.saturation_w else None

    def reading_floor_w(self, readings_w: FloatArray) -> FloatArray:
        """Each reading's floor (W), (..., L) -> (..., L): sqrt(floor² + Σ_j≠i (κ_ij·P_j)²).

        The additive noise a reading holds besides its own LED's light: the receiver's noise
        floor and the other LEDs' leakage, estimated from the epoch's readings themselves.
        Missing readings (NaN or ≤ 0) leak nothing; a clipped one leaks at least what it reads.
        """
        readings = np.asarray(readings_w, dtype=float)
        return self._floor_w(readings, _present(readings))

    def _floor_w(self, readings: FloatArray, present: np.ndarray) -> FloatArray:
        """:meth:`reading_floor_w` of float readings and which of them are present."""
        if self._leakage2 is None:
            return np.sqrt(np.full(readings.shape, self.floor_w**2))
        light = np.where(present, readings, 0.0)
        return np.sqrt(light**2 @ self._leakage2.T + self.floor_w**2)

    def reading_log_std(self, readings_w: FloatArray, log_std: float | None = None) -> FloatArray:
        """Standard deviation of log P for measured readings (..., L): ``log_std`` (default this
        noise's) with each reading's floor (:meth:`reading_floor_w`) relative to the reading; inf
        where a reading is missing (NaN or ≤ 0).  A clipped reading gets one too: :meth:`usable`
        leaves it out."""
        readings = np.asarray(readings_w, dtype=float)
        valid = _present(readings)
        spread = self.log_std if log_std is None else log_std
        floor = self._floor_w(readings, valid)
        return np.where(valid, reading_log_std(spread**2, floor, np.where(valid, readings, 1.0)), np.inf)

    def expected_reading_w(self, power_w: FloatArray) -> FloatArray:
        """Mean reading (W) for channel power ``power_w``: sqrt(M² + floor²).

        An FFT bin holding signal M plus noise of RMS ``floor_w`` reads, on average, about
        sqrt(M² + floor²) (the Rician mean's large-signal form, exact in mean square): a
        drone on the pad, far from every LED, reads the floor, not zero.
        """
        return expected_reading_w(np.asarray(power_w, dtype=float), self.floor_w)


def reading_log_std(log_var: Any, floor_w: Any, reading_w: Any) -> Any:
    """:meth:`Noise.reading_log_std`'s sqrt(σ² + (F / P)²) from σ² (``log_var``), a reading's
    floor F and the reading P, for arrays or floats (the compiled kernels compile it from this
    source)."""
    return np.sqrt(log_var + (floor_w / reading_w) ** 2)


def expected_reading_w(power_w: Any, floor_w: Any) -> Any:
    """:meth:`Noise.expected_reading_w`'s sqrt(M² + floor²), for arrays or floats (the compiled
    kernels compile it from this source)."""
    return np.sqrt(power_w**2 + floor_w**2)


def _present(readings: FloatArray) -> np.ndarray:
    """Readings that exist: finite and positive (NaN or ≤ 0 is no reading)."""
    return np.isfinite(readings) & (readings > 0)


def _frozen(rows: list) -> FloatArray:
    """A read-only float array of ``rows``."""
    array = np.array(rows, dtype=float)
    array.flags.writeable = False
    return array


@dataclass(frozen=True, kw_only=True)
class Testbed:
    """LEDs, photodiode, noise, and the room's extent ``room_m`` (x, y, z from the origin)."""

    __test__ = False  # not a pytest test class, whatever its name says

    name: str
    leds: tuple[Led, ...]
    photodiode: Photodiode
    noise: Noise = field(default_factory=Noise)
    room_m: tuple[float, float, float] = (2.0, 2.0, 2.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "room_m", number_vector("testbed room_m", self.room_m))
        for what, value in (("photodiode", self.photodiode), ("noise", self.noise)):
            if not isinstance(value, Photodiode if what == "photodiode" else Noise):
                raise InputError(f"testbed {what} has the wrong type: {type(value).__name__}")
        if not isinstance(self.leds, tuple) or not all(isinstance(led, Led) for led in self.leds):
            raise InputError("testbed leds must be a tuple of Led")
        if len(self.leds) < 3:
            raise InputError(f"testbed {self.name!r} needs at least three LEDs, has {len(self.leds)}")
        for name in PER_LED_NOISE:
            entries = getattr(self.noise, name)
            if entries and len(entries) != len(self.leds):
                raise InputError(
                    f"testbed {self.name!r}: noise {name} is for {len(entries)} LEDs, "
                    f"the testbed has {len(self.leds)}"
                )
        side, facing = self.led_side, self.photodiode.facing
        if side and (side == 1) != (facing == "down"):
            raise InputError(
                f"testbed {self.name!r}: every LED faces {'up' if side == 1 else 'down'} and so does "
                f"the photodiode (facing = {facing!r}): it would see none of them"
            )
        if not all(0 < r <= MAX_ROOM_SIDE_M for r in self.room_m):  # finite: checked by number_vector
            raise InputError(
                f"testbed room_m must be positive and at most {MAX_ROOM_SIDE_M:g} m, got {self.room_m}"
            )
        for i, led in enumerate(self.leds):
            if not all(0 <= c <= r for c, r in zip(led.position_m, self.room_m, strict=True)):
                raise InputError(
                    f"testbed {self.name!r}: LED {i + 1} at {led.position_m} is outside the room "
                    f"{self.room_m}"
                )

    @property
    def n_leds(self) -> int:
        return len(self.leds)

    # The per-LED arrays are built once per testbed (the localizers read them at every
    # iteration) and are read-only, so a caller cannot change the testbed through them.

    @cached_property
    def led_positions_m(self) -> FloatArray:
        """(L, 3) LED positions."""
        return _frozen([led.position_m for led in self.leds])

    @cached_property
    def led_normals(self) -> FloatArray:
        """(L, 3) unit emission axes."""
        return _frozen([led.normal for led in self.leds])

    @cached_property
    def led_side(self) -> int:
        """+1 if every LED faces straight up, −1 if every LED faces straight down, else 0
        (sideways or mixed axes): which side of the LEDs a receiver sees them from."""
        z = self.led_normals[:, 2]
        if (z >= 1 - VERTICAL_TOLERANCE).all():
            return 1
        if (z <= -1 + VERTICAL_TOLERANCE).all():
            return -1
        return 0

    @cached_property
    def lambertian_orders(self) -> FloatArray:
        """(L,) Lambertian orders m."""
        return _frozen([led.lambertian_order for led in self.leds])

    @cached_property
    def pattern_shapes(self) -> FloatArray:
        """(L,) the LEDs' pattern shoulders a (channel ``led_pattern``; 0: the Lambertian)."""
        return _frozen([led.pattern_shape for led in self.leds])

    @cached_property
    def diffuse_powers_w(self) -> FloatArray:
        """(L,) the LEDs' diffuse (reflected) power at the photodiode, D_i (W): channel eq. 1b."""
        return _frozen([led.diffuse_w for led in self.leds])

    @cached_property
    def transmit_powers_w(self) -> FloatArray:
        """(L,) transmit powers Pt (W)."""
        return _frozen([led.pt_w for led in self.leds])

    @cached_property
    def power_constants_w(self) -> FloatArray:
        """(L,) K_i = Pt · gain_i · gain_pd · (m+1)/(2π) · Ar: the channel's scale per LED (W·m²)."""
        pd = self.photodiode
        return _frozen([power_constant_w(led.pt_w, led.gain, led.lambertian_order, pd) for led in self.leds])

    def with_led_gains(self, gains: FloatArray | tuple[float, ...]) -> Testbed:
        """A copy whose LED gains are replaced by ``gains`` (one per LED)."""
        gains = tuple(float(g) for g in gains)
        if len(gains) != self.n_leds:
            raise InputError(f"need {self.n_leds} LED gains, got {len(gains)}")
        return replace(
            self, leds=tuple(replace(led, gain=g) for led, g in zip(self.leds, gains, strict=True))
        )

    def with_diffuse_powers(self, diffuse_w: FloatArray | tuple[float, ...]) -> Testbed:
        """A copy whose LEDs' diffuse terms D_i (W, channel eq. 1b) are ``diffuse_w`` (one per LED)."""
        diffuse = tuple(float(d) for d in diffuse_w)
        if len(diffuse) != self.n_leds:
            raise InputError(f"need {self.n_leds} LED diffuse powers, got {len(diffuse)}")
        return replace(
            self, leds=tuple(replace(led, diffuse_w=d) for led, d in zip(self.leds, diffuse, strict=True))
        )

    def permuted(self, order: tuple[int, ...] | list[int]) -> Testbed:
        """A copy with the LEDs in ``order`` (used to check that order changes nothing)."""
        table, ceilings = self.noise.crosstalk, self.noise.saturation_w
        noise = replace(
            self.noise,
            crosstalk=tuple(tuple(table[i][j] for j in order) for i in order) if table else (),
            saturation_w=tuple(ceilings[i] for i in order) if ceilings else (),
        )
        return replace(self, leds=tuple(self.leds[i] for i in order), noise=noise)

    @classmethod
    def paper(cls) -> Testbed:
        """The Firefly paper's simulation table."""
        return cls._firefly(name="paper", pt_w=4.7, pd_gain=1.0, noise=Noise())

    @classmethod
    def firefly_logs(cls) -> Testbed:
        """The testbed as the paper's real flight logs were analysed (Pt 1.35 W, π/4 convention)."""
        # Noise floor: RMS of the readings on the pad before take-off of flight t1, where no LED
        # is in view (0.029-0.047 µW by LED).  Crosstalk and ceilings: the Firefly firmware's
        # 64-point window at 1 kHz on the deck, as receiver.crosstalk and
        # receiver.saturation_reading_w measure them on the firmware chain (a test pins them).
        noise = Noise(floor_w=4.0e-8, crosstalk=_FIRMWARE_CROSSTALK, saturation_w=_FIRMWARE_SATURATION_W)
        return cls._firefly(name="firefly-logs", pt_w=1.35, pd_gain=4.0 / math.pi, noise=noise)

    @classmethod
    def ceiling(cls) -> Testbed:
        """A 4 × 4 × 3 m room lit by nine ceiling luminaires facing down, a photodiode facing up.

        The luminaires: a 3 × 3 grid 4/3 m apart on the ceiling (the centres of the room's nine
        cells), plain Lambertian downlights (m = 1, half power at 60°) of 2 W each, at the
        frequency IDs of :data:`_CEILING_FREQUENCIES_HZ`.  The photodiode: the paper's (5.2 mm²,
        160° field of view) on top of the drone.  The noise is the default; the ``ceiling``
        scenario measures the floor, crosstalk and ceilings on its receiver.
        """
        leds = tuple(
            Led(
                position_m=(x, y, 3.0),
                frequency_hz=f,
                pt_w=2.0,
                lambertian_order=1.0,
                normal=(0.0, 0.0, -1.0),
            )
            for (y, x), f in zip(
                ((y, x) for y in _CEILING_GRID_M for x in _CEILING_GRID_M),
                _CEILING_FREQUENCIES_HZ,
                strict=True,
            )
        )
        pd = Photodiode(area_m2=5.2e-6, fov_half_angle_rad=math.radians(80.0), facing="up")
        return cls(name="ceiling", leds=leds, photodiode=pd, room_m=(4.0, 4.0, 3.0))

    @classmethod
    def _firefly(cls, *, name: str, pt_w: float, pd_gain: float, noise: Noise) -> Testbed:
        leds = tuple(
            Led(position_m=pos, frequency_hz=f, pt_w=pt_w, lambertian_order=14.0) for pos, f in _FIREFLY_LEDS
        )
        pd = Photodiode(area_m2=5.2e-6, fov_half_angle_rad=math.radians(80.0), gain=pd_gain)
        return cls(name=name, leds=leds, photodiode=pd, noise=noise)


#: Named presets, as the CLI and flight metadata spell them.
PRESETS = {"paper": Testbed.paper, "firefly-logs": Testbed.firefly_logs, "ceiling": Testbed.ceiling}


def preset(name: object) -> Testbed:
    """The testbed preset called ``name``."""
    if not isinstance(name, str):
        raise InputError(f"testbed preset must be a name, got {name!r}")
    try:
        return PRESETS[name]()
    except KeyError:
        raise InputError(f"unknown testbed preset {name!r}; known: {', '.join(sorted(PRESETS))}") from None
