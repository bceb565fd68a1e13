"""Streaming localization: samples pushed as they arrive, one estimate back per power epoch.

The batch path, ``localizer.locate(log)``, sees a whole log and is vectorised over its epochs.
On board, samples arrive one at a time; a :class:`StreamingLocalizer` takes them in as they
come and answers each received-power epoch at once::

    stream = streaming_localizer(Firefly(), testbed, takeoff_height_m=0.2)
    stream.push_acceleration(t_s, a_mps2)    # (3,) world frame, gravity removed
    stream.push_attitude(t_s, attitude_rad)  # (3,) roll, pitch, yaw
    stream.push_barometer(t_s, altitude_m)
    fix = stream.push_power(t_s, power_w)    # (L,) W -> EpochEstimate

It holds only the recursive state, explicitly: the height filter's
:class:`~firefly_vlp.localize.height.HeightFilterState` (its barometer window bounded), the latest
attitude, the epoch count modulo Indirect-H's period, PSO's seed sequence, and the last fix
(held over epochs without one).  Memory therefore does not grow with the flight's length.  Each
epoch runs the same kernels as the batch path (on one epoch) and the height filter's same event
functions, so the estimates are the batch's, to rounding.

Samples must be pushed in time order (a sample older than the last one taken in is refused).
At equal time stamps the batch path takes acceleration, attitude, barometer, then power;
pushing in that order gives its estimates exactly.  :func:`locate_per_epoch` is the per-epoch
path over a whole log: it replays the log's samples in that order through a streaming localizer.

``firefly``, ``indirect-h`` (either search), ``pso`` and ``fusion`` stream (fusion's batch
path is itself a replay of its recursive filter, so its streamed estimates are the batch's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.localize.base import (
    STATUS_HELD,
    STATUS_NONE,
    STATUS_OK,
    Estimates,
    Localizer,
    is_causal,
)
from firefly_vlp.localize.firefly import Firefly, drift_reference, fixes
from firefly_vlp.localize.fusion import Fusion, FusionFilter, position_std_m
from firefly_vlp.localize.height import (
    ACCELERATION,
    ATTITUDE,
    BAROMETER,
    event_order,
    initial_state,
    on_acceleration,
    on_attitude,
    on_barometer,
    on_epoch,
)
from firefly_vlp.localize.indirect_h import IndirectH, indirect_h_fix
from firefly_vlp.localize.pso import Pso, pso_epochs
from firefly_vlp.log import FlightLog
from firefly_vlp.testbed import FloatArray, Testbed


@dataclass(frozen=True)
class EpochEstimate:
    """One power epoch's estimate: as one row of :class:`~firefly_vlp.localize.base.Estimates`.

    t_s; position_m (3,) testbed frame (NaN while status is "none"); evals model evaluations;
    n_leds usable LEDs; status "ok" | "held" | "none", or fusion's "ok" | "degraded" | "none";
    sigma_m (3,) the method's own σx, σy, σz (m), or None for a method without them.
    """

    t_s: float
    position_m: FloatArray
    evals: int
    n_leds: int
    status: str
    sigma_m: FloatArray | None = None


class StreamingLocalizer:
    """Push samples in time order; :meth:`push_power` returns that epoch's estimate.

    The base class keeps the time order and the last fix; the subclasses hold their method's
    own state.  Sensor samples a method does not use are checked and otherwise ignored.
    """

    def __init__(self, testbed: Testbed) -> None:
        self.testbed = testbed
        self._t_s = -math.inf
        self._last_fix: FloatArray | None = None

    def push_acceleration(self, t_s: float, acceleration_mps2: FloatArray) -> None:
        """An accelerometer sample: (3,) m/s², world frame, gravity removed."""
        a = _vector(acceleration_mps2, 3, "acceleration")
        self._on_acceleration(self._take_time(t_s, "acceleration"), a)

    def push_attitude(self, t_s: float, attitude_rad: FloatArray) -> None:
        """An attitude sample: (3,) roll, pitch, yaw in rad (ZYX, body to world)."""
        attitude = _vector(attitude_rad, 3, "attitude")
        self._on_attitude(self._take_time(t_s, "attitude"), attitude)

    def push_barometer(self, t_s: float, altitude_m: float) -> None:
        """A barometer altitude (m, any offset)."""
        altitude = _vector(altitude_m, 1, "barometer")
        self._on_barometer(self._take_time(t_s, "barometer"), float(altitude[0]))

    def push_power(self, t_s: float, power_w: FloatArray) -> EpochEstimate:
        """A received-power epoch, (L,) W (NaN: no reading): its estimate, from samples so far."""
        power = _vector(power_w, self.testbed.n_leds, "power", allow_nan=True)
        return self._on_power(self._take_time(t_s, "power"), power)

    # What a method does with a checked, time-ordered sample: the base ignores the sensors and
    # gives a memoryless method's fix, held over epochs without one.

    def _on_acceleration(self, t_s: float, acceleration_mps2: FloatArray) -> None:
        pass

    def _on_attitude(self, t_s: float, attitude_rad: FloatArray) -> None:
        pass

    def _on_barometer(self, t_s: float, altitude_m: float) -> None:
        pass

    def _on_power(self, t: float, power_w: FloatArray) -> EpochEstimate:
        power = power_w[None, :]
        usable = self.testbed.noise.usable(power)
        position, evals = self._fix(t, power, usable)
        n_leds = int(usable.sum())
        if np.all(np.isfinite(position)):
            self._last_fix = position
            return EpochEstimate(t, position, evals, n_leds, STATUS_OK)
        if self._last_fix is not None:
            return EpochEstimate(t, self._last_fix.copy(), evals, n_leds, STATUS_HELD)
        return EpochEstimate(t, np.full(3, np.nan), evals, n_leds, STATUS_NONE)

    def _fix(self, t_s: float, power_w: FloatArray, usable: np.ndarray) -> tuple[FloatArray, int]:
        """This epoch's position (3,) (NaN where none) and model evaluations; (1, L) inputs."""
        raise NotImplementedError

    def _take_time(self, t_s: float, stream: str) -> float:
        """``t_s`` as the time of the sample being taken in, if it keeps the time order."""
        t = float(t_s)
        if not math.isfinite(t):
            raise InputError(f"streaming {stream}: time t_s must be finite, got {t_s!r}")
        if t < self._t_s:
            raise InputError(
                f"streaming {stream}: sample at t_s {t!r} is older than the last one taken in "
                f"({self._t_s!r}); push samples in time order"
            )
        self._t_s = t
        return t


class StreamingFirefly(StreamingLocalizer):
    """Firefly, one epoch at a time: the height filter's state, the latest attitude, k-th epochs."""

    def __init__(self, localizer: Firefly, testbed: Testbed, takeoff_height_m: float | None = None) -> None:
        super().__init__(testbed)
        self.params = localizer.params
        self._height = initial_state(takeoff_height_m)
        self._attitude = np.zeros(3)  # as the batch path: level until the first attitude sample
        self._phase = 0  # epoch count modulo indirect_h_every: Indirect-H runs at phase 0
        self._ceiling_m = float(testbed.room_m[2])

    def _on_acceleration(self, t_s: float, acceleration_mps2: FloatArray) -> None:
        self._height = on_acceleration(self._height, t_s, float(acceleration_mps2[2]), self.params.height)

    def _on_attitude(self, t_s: float, attitude_rad: FloatArray) -> None:
        self._attitude = attitude_rad
        roll, pitch = float(attitude_rad[0]), float(attitude_rad[1])
        self._height = on_attitude(self._height, t_s, roll, pitch, self.params.height)

    def _on_barometer(self, t_s: float, altitude_m: float) -> None:
        self._height = on_barometer(self._height, t_s, altitude_m, self.params.height)

    def _fix(self, t_s: float, power_w: FloatArray, usable: np.ndarray) -> tuple[FloatArray, int]:
        p = self.params
        sweep = np.array([self._phase == 0])
        self._phase = (self._phase + 1) % p.indirect_h_every
        ih_z, ih_evals = drift_reference(self.testbed, power_w, usable, p, sweep)
        self._height, z_m = on_epoch(self._height, t_s, float(ih_z[0]), p.height, self._ceiling_m)
        attitude = self._attitude[None, :] if p.tilt_correction else None
        pos, _, evals = fixes(self.testbed, power_w, usable, np.array([z_m]), attitude, ih_evals)
        return pos[0], int(evals[0])


class StreamingIndirectH(StreamingLocalizer):
    """Indirect-H, one epoch at a time (stateless but for the held fix)."""

    def __init__(self, localizer: IndirectH, testbed: Testbed) -> None:
        super().__init__(testbed)
        self.params = localizer.params

    def _fix(self, t_s: float, power_w: FloatArray, usable: np.ndarray) -> tuple[FloatArray, int]:
        pos, evals = indirect_h_fix(self.testbed, power_w, self.params)
        return pos[0], int(evals[0])


class StreamingPso(StreamingLocalizer):
    """The 3D PSO, one epoch at a time: epoch k swarms with the k-th generator of the seed."""

    def __init__(self, localizer: Pso, testbed: Testbed) -> None:
        super().__init__(testbed)
        self.params = localizer.params
        # Spawning one child per epoch from the seed gives the batch path's k-th child at epoch k;
        # the generator keeps a count of children, not the children.
        self._rng = np.random.default_rng(localizer.params.seed)

    def _fix(self, t_s: float, power_w: FloatArray, usable: np.ndarray) -> tuple[FloatArray, int]:
        pos, evals = pso_epochs(self.testbed, power_w, self.params, self._rng.spawn(1))
        return pos[0], int(evals[0])


class StreamingFusion(StreamingLocalizer):
    """The fusion filter as samples arrive: the same :class:`~firefly_vlp.localize.fusion.FusionFilter`
    the batch path replays a log through, so the estimates are the batch's exactly.

    Its status is the filter's own: "none" before the first horizontal fix, then "ok" or
    "degraded" (it keeps estimating through epochs without enough LEDs; nothing is "held").
    """

    def __init__(self, localizer: Fusion, testbed: Testbed, takeoff_height_m: float | None = None) -> None:
        super().__init__(testbed)
        self.params = localizer.params
        self._filter = FusionFilter(testbed, localizer.params, takeoff_height_m)

    def _on_acceleration(self, t_s: float, acceleration_mps2: FloatArray) -> None:
        self._filter.acceleration(t_s, acceleration_mps2)

    def _on_attitude(self, t_s: float, attitude_rad: FloatArray) -> None:
        self._filter.attitude(t_s, attitude_rad)

    def _on_barometer(self, t_s: float, altitude_m: float) -> None:
        self._filter.barometer(t_s, altitude_m)

    def _on_power(self, t: float, power_w: FloatArray) -> EpochEstimate:
        fix = self._filter.power(t, power_w)
        n_leds = int(self.testbed.noise.usable(power_w).sum())
        std = position_std_m(fix.position_cov_m2)
        return EpochEstimate(t, fix.position_m, fix.evals, n_leds, fix.status, std)


def streaming_localizer(
    localizer: Localizer, testbed: Testbed, takeoff_height_m: float | None = None
) -> StreamingLocalizer:
    """The streaming form of ``localizer`` (with its parameters) for flights in ``testbed``.

    ``takeoff_height_m`` is the photodiode's height on the pad when known (Firefly's height
    filter starts there; see :func:`~firefly_vlp.localize.height.initial_state`).
    """
    if takeoff_height_m is not None and not math.isfinite(takeoff_height_m):
        raise InputError(f"streaming: takeoff_height_m must be finite, got {takeoff_height_m!r}")
    if not is_causal(localizer):
        raise InputError(
            f"method {localizer.name!r} is not causal (its estimates use the whole flight): it cannot stream"
        )
    if isinstance(localizer, Firefly):
        return StreamingFirefly(localizer, testbed, takeoff_height_m)
    if isinstance(localizer, IndirectH):
        return StreamingIndirectH(localizer, testbed)
    if isinstance(localizer, Pso):
        return StreamingPso(localizer, testbed)
    if isinstance(localizer, Fusion):
        return StreamingFusion(localizer, testbed, takeoff_height_m)
    raise InputError(
        f"method {localizer.name!r} has no streaming path; "
        "streaming methods: firefly, indirect-h, pso, fusion"
    )


def locate_per_epoch(localizer: Localizer, log: FlightLog) -> Estimates:
    """The per-epoch path: ``log``'s samples replayed in time order through a streaming localizer.

    Same call shape and, to rounding, the same estimates as ``localizer.locate(log)``.
    """
    stream = streaming_localizer(localizer, log.testbed, log.takeoff_height_m)
    acc, att, baro, power = log.require("acceleration", "attitude", "barometer", "power", by=localizer.name)
    n = len(power)
    position = np.full((n, 3), np.nan)
    evals = np.zeros(n, dtype=int)
    n_leds = np.zeros(n, dtype=int)
    status = np.full(n, STATUS_NONE, dtype=object)
    std: FloatArray | None = None
    kinds, index, _ = event_order(acc.t_s, att.t_s, baro.t_s, power.t_s)
    for kind, i in zip(kinds.tolist(), index.tolist(), strict=True):
        if kind == ACCELERATION:
            stream.push_acceleration(acc.t_s[i], acc.values[i])
        elif kind == ATTITUDE:
            stream.push_attitude(att.t_s[i], att.values[i])
        elif kind == BAROMETER:
            stream.push_barometer(baro.t_s[i], baro.values[i])
        else:
            fix = stream.push_power(power.t_s[i], power.values[i])
            position[i], evals[i], n_leds[i], status[i] = fix.position_m, fix.evals, fix.n_leds, fix.status
            if fix.sigma_m is not None:
                std = np.full((n, 3), np.nan) if std is None else std
                std[i] = fix.sigma_m
    return Estimates(
        t_s=power.t_s, position_m=position, evals=evals, n_leds=n_leds, status=status.astype(str), sigma_m=std
    )


def _vector(value: FloatArray | float, width: int, stream: str, *, allow_nan: bool = False) -> FloatArray:
    """``value`` as a float vector (width,) of its own (a copy: the caller may reuse its buffer),
    or an :class:`InputError` naming the stream."""
    v = np.array(value, dtype=float)
    if v.shape != (width,):
        v = v.reshape(-1)  # e.g. a barometer reading given as a scalar
        if v.shape != (width,):
            raise InputError(f"streaming {stream}: expected {width} value(s), got shape {np.shape(value)}")
    bad = ~np.isfinite(v)
    if bad.any() and not (allow_nan and np.isnan(v[bad]).all()):
        raise InputError(f"streaming {stream}: non-finite value {v.tolist()}")
    return v
