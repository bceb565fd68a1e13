"""Streaming localization, and the one replay loop that turns a log into estimates through it.

On board, samples arrive one at a time; a :class:`StreamingLocalizer` takes them in as they
come and answers each received-power epoch at once::

    stream = streaming_localizer(Firefly(), testbed, takeoff_height_m=0.2)
    stream.push_acceleration(t_s, a_mps2)    # (3,) world frame, gravity removed
    stream.push_attitude(t_s, attitude_rad)  # (3,) roll, pitch, yaw
    stream.push_barometer(t_s, altitude_m)
    fix = stream.push_power(t_s, power_w)    # (L,) W -> EpochEstimate

Each method defines its streaming form in its own module, beside its batch form, and says how
to stream with a method ``streaming(testbed, takeoff_height_m) -> StreamingLocalizer``
(:func:`streaming_localizer` asks it; a non-causal method refuses there, with one line).  The
form holds only the method's recursive state, explicitly, so memory does not grow with the
flight, and splits an epoch into three parts:

* ``_prepare(power (n, L))``: what the epochs need that depends on their readings alone,
  vectorised (Firefly: its Indirect-H drift reference), one item per epoch;
* ``_step(t, power (L,), prepared)``: the recursion at the epoch, after every sensor sample
  at or before it (``_on_acceleration``, ``_on_attitude``, ``_on_barometer``); returns what
  the fix needs from the state (Firefly: the fused height, the attitude, a fault flag);
  ``_step_table`` runs the recursion over a whole event table (by default these parts, event
  by event; a method with a compiled recursion hands the table to its compiled dispatch);
* ``_estimates(t (n,), power (n, L), steps)``: the fixes from those, vectorised, screened and
  held (:meth:`StreamingLocalizer.held` carries the last fix from call to call).

:func:`replay` is the one loop that turns a log's event stream (:meth:`FlightLog.events`, with
its documented order at equal time stamps) and a streaming localizer into estimates. Batch
(``per_epoch=False``) it prepares every epoch at once, steps the recursion event by event
(``_step_table``) and makes every fix at once; per epoch it pushes each sample as a drone would,
one epoch prepared, stepped and fixed at a time. Both run the same three parts on the same
kernels (one row or many), so their estimates are the same; the batch path of a recursive method
(Firefly, fusion) is this replay, and a memoryless one (Indirect-H, PSO) keeps its vectorised
kernel, tested equal. :func:`locate_per_epoch` is the per-epoch replay.

Samples must be pushed in time order (a sample older than the last one taken in is refused),
and at equal time stamps in :data:`~firefly_vlp.log.EVENT_ORDER` (sensors, then power) to get
the batch path's estimates exactly.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.localize.base import (
    STATUS_NONE,
    Estimates,
    Localizer,
    check_layout,
    screened_estimates,
)
from firefly_vlp.log import FlightLog
from firefly_vlp.testbed import FloatArray, Testbed


@dataclass(frozen=True)
class EpochEstimate:
    """One power epoch's estimate: as one row of :class:`~firefly_vlp.localize.base.Estimates`.

    t_s; position_m (3,) testbed frame (NaN while status is "none"); evals model evaluations;
    n_leds usable LEDs; status one of :data:`~firefly_vlp.localize.base.STATUSES` (fusion's
    never "held": it keeps estimating).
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

    The base class keeps the time order and the last fix and runs the three parts (module
    docstring); a method's form overrides them.  Sensor samples a method does not use are
    checked and otherwise ignored.
    """

    #: The streams the method reads, power among them (the replay requires them, in this order,
    #: and takes them in in the log's event order).
    reads: tuple[str, ...] = ("power",)

    def __init__(self, testbed: Testbed, name: str) -> None:
        self.testbed = testbed
        self.name = name
        self._t_s = -math.inf
        self._last_fix: FloatArray | None = None
        self._sensors: dict[str, Callable[[float, FloatArray], None]] = {
            "acceleration": self._on_acceleration,
            "attitude": self._on_attitude,
            "barometer": self._on_barometer,
        }

    def push_acceleration(self, t_s: float, acceleration_mps2: FloatArray) -> None:
        """An accelerometer sample: (3,) m/s², world frame, gravity removed."""
        self.take("acceleration", t_s, _vector(acceleration_mps2, 3, "acceleration"))

    def push_attitude(self, t_s: float, attitude_rad: FloatArray) -> None:
        """An attitude sample: (3,) roll, pitch, yaw in rad (ZYX, body to world)."""
        self.take("attitude", t_s, _vector(attitude_rad, 3, "attitude"))

    def push_barometer(self, t_s: float, altitude_m: float | FloatArray) -> None:
        """A barometer altitude (m, any offset)."""
        self.take("barometer", t_s, _vector(altitude_m, 1, "barometer"))

    def push_power(self, t_s: float, power_w: FloatArray) -> EpochEstimate:
        """A received-power epoch, (L,) W (NaN: no reading): its estimate, from samples so far."""
        fix = self.take("power", t_s, _vector(power_w, self.testbed.n_leds, "power", allow_nan=True))
        assert fix is not None
        return fix

    def take(self, stream: str, t_s: float, values: FloatArray) -> EpochEstimate | None:
        """A sample of ``stream`` whose values are already checked (a log's, or a push's):
        taken in, in time order; a power epoch's estimate, None for a sensor sample."""
        t = self._take_time(t_s, stream)
        if stream == "power":
            power = values[None, :]
            step = self._step(t, values, self._prepare(power)[0])
            return _row(self._estimates(np.array([t]), power, [step]))
        if stream in self._sensors:
            self._sensors[stream](t, values)
        return None

    # A method's parts (module docstring): the base ignores the sensors and has no recursion.

    def _on_acceleration(self, t_s: float, acceleration_mps2: FloatArray) -> None:
        pass

    def _on_attitude(self, t_s: float, attitude_rad: FloatArray) -> None:
        pass

    def _on_barometer(self, t_s: float, altitude_m: FloatArray) -> None:
        pass

    def _prepare(self, power_w: FloatArray) -> Sequence[Any]:
        """Per epoch (n, L), in order, what depends on its readings alone (vectorised)."""
        return [None] * len(power_w)

    def _step(self, t_s: float, power_w: FloatArray, prepared: Any) -> Any:
        """The recursion at an epoch (L,): what its fix needs from the state."""
        return None

    def _step_table(
        self,
        names: tuple[str, ...],
        kinds: np.ndarray,
        index: np.ndarray,
        times: FloatArray,
        values: Sequence[FloatArray],
        prepared: Sequence[Any],
    ) -> Sequence[Any]:
        """The recursion over a time-ordered event table (:meth:`~firefly_vlp.log.FlightLog.event_table`:
        ``names`` the streams, ``kinds`` (m,) each event's stream among them, ``index`` (m,) its
        row, ``times`` (m,); ``values`` each stream's samples): each event taken in, in order, by
        the sensor parts or, for a power epoch, :meth:`_step`; the steps of the epochs in order.

        A method whose recursion is compiled takes the whole table into its compiled dispatch
        (Firefly: its height filter's), the same event functions it runs one sample at a time.
        """
        power_kind = names.index("power")
        takes = [self._sensors.get(name) for name in names]
        steps: list[Any] = [None] * len(values[power_kind])
        for kind, i, t in zip(kinds.tolist(), index.tolist(), times.tolist(), strict=True):
            if kind == power_kind:
                steps[i] = self._step(t, values[kind][i], prepared[i])
            elif (take := takes[kind]) is not None:
                take(t, values[kind][i])
        return steps

    def _estimates(self, t_s: FloatArray, power_w: FloatArray, steps: Sequence[Any]) -> Estimates:
        """The epochs' (n,) estimates from their readings (n, L) and steps (vectorised)."""
        raise NotImplementedError

    def held(
        self,
        t_s: FloatArray,
        power_w: FloatArray,
        position_m: FloatArray,
        evals: np.ndarray,
        degraded: np.ndarray | None = None,
        *,
        usable: np.ndarray | None = None,
    ) -> Estimates:
        """Estimates from the epochs' fixes (n, 3), NaN where none: screened, flagged degraded
        on weak geometry or ``degraded`` (n,), held over epochs without one, from the last fix
        of the epochs before (:func:`~firefly_vlp.localize.base.screened_estimates`; ``usable``
        the readings' ``Noise.usable``, if the caller has it)."""
        last = self._last_fix
        estimates = screened_estimates(
            self.testbed, t_s, power_w, position_m, evals, degraded, last, usable=usable
        )
        if len(estimates) and estimates.status[-1] != STATUS_NONE:
            self._last_fix = estimates.position_m[-1].copy()
        return estimates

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


class EpochwiseStreaming(StreamingLocalizer):
    """The streaming form of a memoryless method: each epoch's fix from its readings alone by
    ``fix(power (n, L), usable (n, L)) -> (positions (n, 3), evaluations (n,))``, the method's
    vectorised kernel (on one row when streaming; ``usable`` the readings' ``Noise.usable``,
    computed once for the fix and the screen), screened and held."""

    def __init__(
        self,
        testbed: Testbed,
        name: str,
        fix: Callable[[FloatArray, np.ndarray], tuple[FloatArray, np.ndarray]],
    ) -> None:
        super().__init__(testbed, name)
        self._fix = fix

    def _estimates(self, t_s: FloatArray, power_w: FloatArray, steps: Sequence[Any]) -> Estimates:
        usable = self.testbed.noise.usable(power_w)
        position, evals = self._fix(power_w, usable)
        return self.held(t_s, power_w, position, evals, usable=usable)


def streaming_localizer(
    localizer: Localizer, testbed: Testbed, takeoff_height_m: float | None = None
) -> StreamingLocalizer:
    """The streaming form of ``localizer`` (with its parameters) for flights in ``testbed``:
    what its own ``streaming`` method builds (a localizer without one does not stream).

    ``takeoff_height_m`` is the photodiode's height on the pad when known (Firefly's height
    filter starts there; see :class:`~firefly_vlp.localize.height.HeightFilter`).
    """
    if takeoff_height_m is not None and not math.isfinite(takeoff_height_m):
        raise InputError(f"streaming: takeoff_height_m must be finite, got {takeoff_height_m!r}")
    build = getattr(localizer, "streaming", None)
    if build is None:
        raise InputError(
            f"method {localizer.name!r} has no streaming path (it has no streaming method; "
            "see firefly_vlp.localize.streaming)"
        )
    check_layout(testbed)
    stream: StreamingLocalizer = build(testbed, takeoff_height_m)
    return stream


def replay(log: FlightLog, stream: StreamingLocalizer, *, per_epoch: bool = False) -> Estimates:
    """The one replay loop: ``log``'s event stream (the streams ``stream`` reads, in
    :meth:`~firefly_vlp.log.FlightLog.events` order) through ``stream``, into estimates.

    Batch (default): every epoch prepared at once, the recursion stepped event by event, every
    fix made at once.  ``per_epoch``: each sample pushed as a drone would, each epoch's estimate
    made as it arrives.  The same parts on the same kernels, so the same estimates.
    """
    power = log.require(*stream.reads, by=stream.name)[stream.reads.index("power")]
    names, kinds, index, times = log.event_table(stream.reads, by=stream.name)
    values = [log.require(name)[0].values for name in names]
    if not per_epoch:
        # A log's streams are checked and each in time order, so the merged order is too: only
        # the first time is checked, against the samples the stream has taken in before.
        if len(times):
            stream._take_time(float(times[0]), names[int(kinds[0])])
            stream._t_s = float(times[-1])
        prepared = stream._prepare(power.values)
        steps = stream._step_table(names, kinds, index, times, values, prepared)
        return stream._estimates(power.t_s, power.values, steps)
    fixes: list[EpochEstimate] = []
    for kind, i, t in zip(kinds.tolist(), index.tolist(), times.tolist(), strict=True):
        fix = stream.take(names[kind], t, values[kind][i])  # pushed as a drone would: each
        if fix is not None:  # epoch estimated as it arrives
            fixes.append(fix)
    return _joined(fixes)


def locate_per_epoch(localizer: Localizer, log: FlightLog) -> Estimates:
    """The per-epoch path: ``log``'s samples pushed one by one through the streaming form
    (:func:`replay` with ``per_epoch``).  Same call shape and the same estimates as
    ``localizer.locate(log)``."""
    return replay(log, streaming_localizer(localizer, log.testbed, log.takeoff_height_m), per_epoch=True)


def _row(estimates: Estimates) -> EpochEstimate:
    """The one epoch of ``estimates`` as an :class:`EpochEstimate`."""
    sigma = None if estimates.sigma_m is None else estimates.sigma_m[0]
    return EpochEstimate(
        float(estimates.t_s[0]),
        estimates.position_m[0],
        int(estimates.evals[0]),
        int(estimates.n_leds[0]),
        str(estimates.status[0]),
        sigma,
    )


def _joined(fixes: Sequence[EpochEstimate]) -> Estimates:
    """Epoch estimates in order as one :class:`Estimates`."""
    n = len(fixes)
    sigmas = [f.sigma_m for f in fixes]
    return Estimates(
        t_s=np.array([f.t_s for f in fixes], dtype=float),
        position_m=np.array([f.position_m for f in fixes], dtype=float).reshape(n, 3),
        evals=np.array([f.evals for f in fixes], dtype=int),
        n_leds=np.array([f.n_leds for f in fixes], dtype=int),
        status=np.array([f.status for f in fixes], dtype=str) if n else np.zeros(0, dtype=str),
        sigma_m=None if not n or sigmas[0] is None else np.array(sigmas, dtype=float),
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
