"""FlightLog: the one log type for real and simulated flights.

A flight is a set of separately time-stamped streams, each at its own rate, plus the testbed it
was flown in.  Every stream is a :class:`Stream`: ``t_s`` of shape (n,) on the log's own clock,
strictly increasing, and ``values`` of shape (n, k), time first.

=============== =========================== ============================================
stream          values (SI)                 meaning
=============== =========================== ============================================
``power``       (n, L) W                    received power per LED, column i for LED i
``acceleration``(n, 3) m/s²                 world frame, gravity removed
``attitude``    (n, 3) rad                  roll, pitch, yaw (ZYX), body to world
``barometer``   (n, 1) m                    altitude, arbitrary offset (only changes matter)
``truth``       (n, 3) m, optional          ground-truth position, testbed frame
``gyroscope``   (n, 3) rad/s, optional      body-frame angular rate
``truth_attitude`` (n, 3) rad, optional     ground-truth roll, pitch, yaw (e.g. motion capture)
=============== =========================== ============================================

Every stream but ``power`` may be absent (None), and ``power`` too: a real log without a
photodiode deck, or without a barometer, still loads; a method that needs a missing stream asks
for it with :meth:`FlightLog.require` and gets a one-line :class:`InputError` naming it.
Power readings may be NaN (no reading for that LED at that epoch); every other value must be
finite.  ``takeoff_height_m`` is the photodiode's height on the take-off pad when it is known.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.testbed import FloatArray, Testbed

if TYPE_CHECKING:
    import pandas as pd


class DataWarning(UserWarning):
    """Something in the input was repaired (and said so), not rejected."""


class TrailingRowsWarning(DataWarning):
    """Rows at the end of a raw table without a time stamp were dropped (they carry nothing)."""


STREAM_WIDTHS = {"acceleration": 3, "attitude": 3, "barometer": 1, "truth": 3}
#: The optional streams beyond the four a localizer reads, with their widths.
EXTRA_STREAM_WIDTHS = {"gyroscope": 3, "truth_attitude": 3}
#: Every stream a FlightLog can hold, in the order they are listed and written.
STREAM_NAMES = ("power", "acceleration", "attitude", "barometer", "truth", *EXTRA_STREAM_WIDTHS)
#: The order in which :meth:`FlightLog.events` gives samples of different streams that share a
#: time stamp: the sensors first, then the power epoch (its estimate uses every sample at or
#: before it: causal, ≤ t), then the truth (never an input to a localizer).
EVENT_ORDER = ("acceleration", "attitude", "barometer", "gyroscope", "power", "truth", "truth_attitude")


class Event(NamedTuple):
    """One sample of a log's event stream (:meth:`FlightLog.events`)."""

    #: Its time stamp (s, log clock).
    t_s: float
    #: The stream it belongs to (one of :data:`STREAM_NAMES`).
    stream: str
    #: Its row in that stream.
    row: int
    #: Its values (k,): that stream's row (a view; do not write to it).
    values: FloatArray


@dataclass(frozen=True, eq=False, repr=False)
class Stream:
    """One time-stamped stream: ``t_s`` (n,) strictly increasing, ``values`` (n, k).

    Two streams are equal when their times and values are (NaN equal to NaN); a stream is not
    hashable.
    """

    t_s: FloatArray
    values: FloatArray

    def __post_init__(self) -> None:
        t = np.asarray(self.t_s, dtype=float)
        v = np.asarray(self.values, dtype=float)
        if v.ndim == 1:
            v = v[:, None]
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "values", v)

    def __len__(self) -> int:
        return len(self.t_s)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Stream):
            return NotImplemented
        return _arrays_equal(self.t_s, other.t_s) and _arrays_equal(self.values, other.values)

    def __repr__(self) -> str:
        n, k = self.values.shape
        span = f", t_s {self.t_s[0]:g}..{self.t_s[-1]:g}" if n else ""
        return f"Stream({n}×{k}{span})"

    def until(self, t_end_s: float) -> Stream:
        """The samples with ``t_s <= t_end_s``."""
        n = int(np.searchsorted(self.t_s, t_end_s, side="right"))
        return Stream(self.t_s[:n], self.values[:n])

    def interpolate(self, t_s: FloatArray) -> FloatArray:
        """Values linearly interpolated at ``t_s`` (held constant outside the stream's span)."""
        return np.stack(
            [np.interp(t_s, self.t_s, self.values[:, j]) for j in range(self.values.shape[1])],
            axis=-1,
        )

    def latest_index(self, t_s: FloatArray) -> np.ndarray:
        """Index of the last sample at or before each time in ``t_s`` (−1 where none)."""
        return np.searchsorted(self.t_s, t_s, side="right") - 1

    def latest(self, t_s: FloatArray, before_first: float = 0.0) -> FloatArray:
        """Values (n, k) of the last sample at or before each time (causal sample-and-hold).

        Times before the first sample get ``before_first``.
        """
        k = self.latest_index(t_s)
        return np.where((k >= 0)[:, None], self.values[np.maximum(k, 0)], before_first)


def _arrays_equal(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=True))


def validate_stream(stream: Stream, name: str, width: int, *, allow_nan: bool = False) -> None:
    """Raise :class:`InputError` unless ``stream`` is usable as the stream ``name``."""
    t, v = stream.t_s, stream.values
    if t.ndim != 1 or v.ndim != 2 or len(v) != len(t):
        raise InputError(f"stream {name}: t_s must be (n,) and values (n, k), got {t.shape}, {v.shape}")
    if v.shape[1] != width:
        raise InputError(f"stream {name}: expected {width} value columns, got {v.shape[1]}")
    if len(t) < 2:
        raise InputError(f"stream {name}: needs at least two samples, has {len(t)}")
    if not np.all(np.isfinite(t)):
        raise InputError(f"stream {name}: time t_s has non-finite values")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise InputError(
            f"stream {name}: time is not strictly increasing at row {i + 1} "
            f"(t_s {float(t[i - 1]):g} then {float(t[i]):g})"
        )
    finite = np.isfinite(v) | (np.isnan(v) if allow_nan else False)
    if not np.all(finite):
        row = int(np.flatnonzero(~finite.all(axis=1))[0])
        column = int(np.flatnonzero(~finite[row])[0])
        raise InputError(
            f"stream {name}: non-finite value in column {column + 1} at row {row + 1} (t_s {float(t[row]):g})"
        )


def drop_trailing_nan_rows(t_s: FloatArray, values: FloatArray, name: str) -> Stream:
    """Drop the rows at the end of a raw table whose time is not finite, with a warning.

    The real Firefly logs end some tables with such a row; any other non-finite time is left
    for :func:`validate_stream` to reject.
    """
    t = np.asarray(t_s, dtype=float)
    n = len(t)
    while n > 0 and not np.isfinite(t[n - 1]):
        n -= 1
    if n < len(t):
        warnings.warn(
            f"stream {name}: dropped {len(t) - n} trailing row(s) without a time stamp",
            TrailingRowsWarning,
            stacklevel=2,
        )
    return Stream(t[:n], np.asarray(values, dtype=float)[:n])


@dataclass(frozen=True, kw_only=True, repr=False)
class FlightLog:
    """A flight: its streams and the testbed it was flown in (see the module docstring).

    Equality compares every field by value (streams as :class:`Stream` does); ``repr`` is one
    short line; :meth:`to_dataframe` gives every sample as one time-ordered table.
    """

    name: str
    testbed: Testbed
    power: Stream | None = None
    acceleration: Stream | None = None
    attitude: Stream | None = None
    barometer: Stream | None = None
    truth: Stream | None = None
    gyroscope: Stream | None = None
    truth_attitude: Stream | None = None
    takeoff_height_m: float | None = None

    def __post_init__(self) -> None:
        if self.power is not None:
            validate_stream(self.power, "power", self.testbed.n_leds, allow_nan=True)
        for name, width in (STREAM_WIDTHS | EXTRA_STREAM_WIDTHS).items():
            stream = getattr(self, name)
            if stream is not None:
                validate_stream(stream, name, width)
        if all(getattr(self, name) is None for name in STREAM_NAMES):
            raise InputError(f"flight {self.name}: holds no stream at all")
        top = self.testbed.room_m[2]
        if self.takeoff_height_m is not None and not 0 <= self.takeoff_height_m <= top:
            raise InputError(
                f"flight {self.name}: takeoff_height_m must be within the room (0 to {top:g} m), "
                f"got {self.takeoff_height_m!r}"
            )

    @property
    def streams(self) -> dict[str, Stream]:
        """The streams present, by name."""
        return {name: s for name in STREAM_NAMES if (s := getattr(self, name)) is not None}

    def require(self, *names: str, by: str = "this method") -> tuple[Stream, ...]:
        """The streams ``names``, or a one-line :class:`InputError` naming the first missing one."""
        missing = [name for name in names if getattr(self, name) is None]
        if missing:
            raise InputError(
                f"flight {self.name}: has no {missing[0]} stream, which {by} needs "
                f"(it needs {', '.join(names)}; the flight has {', '.join(self.streams)})"
            )
        return tuple(getattr(self, name) for name in names)

    def event_table(
        self, names: Iterable[str] | None = None, *, by: str = "this method"
    ) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, FloatArray]:
        """The samples of the streams ``names`` (default: every stream present) merged into
        one time order, as arrays: (the streams in :data:`EVENT_ORDER`, each event's stream as
        an index into them (m,), its row in that stream (m,), its time (m,)).

        Ordered by time stamp and, at equal time stamps, by :data:`EVENT_ORDER` (a stream's own
        time stamps are strictly increasing).  A stream named but absent is a one-line
        :class:`InputError` naming it and ``by`` (see :meth:`require`).
        """
        wanted = set(self.streams if names is None else names)
        unknown = wanted - set(EVENT_ORDER)
        if unknown:
            known = ", ".join(EVENT_ORDER)
            raise ValueError(f"unknown stream(s) {', '.join(sorted(unknown))}; streams: {known}")
        ordered = tuple(name for name in EVENT_ORDER if name in wanted)
        streams = self.require(*ordered, by=by)
        times = np.concatenate([np.zeros(0), *(s.t_s for s in streams)])
        kinds = np.concatenate([np.zeros(0, int), *(np.full(len(s), k) for k, s in enumerate(streams))])
        index = np.concatenate([np.zeros(0, int), *(np.arange(len(s)) for s in streams)])
        order = np.lexsort((kinds, times))
        return ordered, kinds[order], index[order], times[order]

    def events(self, names: Iterable[str] | None = None, *, by: str = "this method") -> Iterator[Event]:
        """The log's samples as one time-ordered event stream (see :meth:`event_table` for the
        order and ``names``): what a drone's localizer takes in, one sample after another."""
        ordered, kinds, index, times = self.event_table(names, by=by)
        values = [getattr(self, name).values for name in ordered]
        for kind, i, t in zip(kinds.tolist(), index.tolist(), times.tolist(), strict=True):
            yield Event(t, ordered[kind], i, values[kind][i])

    def until(self, t_end_s: float) -> FlightLog:
        """The log cut at ``t_end_s``: every stream keeps only samples at or before it."""
        cut = {name: s.until(t_end_s) for name, s in self.streams.items()}
        return replace(self, **cut)  # type: ignore[arg-type]

    def with_testbed(self, testbed: Testbed) -> FlightLog:
        """The same streams in another (e.g. calibrated) testbed with the same number of LEDs."""
        return replace(self, testbed=testbed)

    def __repr__(self) -> str:
        streams = ", ".join(f"{name} {len(s)}×{s.values.shape[1]}" for name, s in self.streams.items())
        return f"FlightLog({self.name!r}, testbed {self.testbed.name!r}, {streams})"

    def to_dataframe(self) -> pd.DataFrame:
        """Every sample of every stream in one table, in time order: ``t_s`` then unit-bearing
        columns (those of the canonical folder, e.g. ``pr_tx1_w``, ``az_mps2``, ``altitude_m``);
        samples of different streams at the same time stamp share a row, NaN where a stream has
        no sample at that time."""
        import pandas as pd

        frames = []
        for name, s in self.streams.items():
            columns = stream_columns(name, self.testbed.n_leds)
            frame = pd.DataFrame(s.values, columns=columns)
            frame.insert(0, "t_s", s.t_s)
            frames.append(frame.set_index("t_s"))
        return pd.concat(frames, axis=1, join="outer").sort_index().reset_index()


def stream_columns(name: str, n_leds: int) -> list[str]:
    """Value column names of stream ``name`` (after ``t_s``), with their units."""
    if name == "power":
        return [f"pr_tx{i + 1}_w" for i in range(n_leds)]
    return {
        "acceleration": ["ax_mps2", "ay_mps2", "az_mps2"],
        "attitude": ["roll_rad", "pitch_rad", "yaw_rad"],
        "barometer": ["altitude_m"],
        "truth": ["x_m", "y_m", "z_m"],
        "gyroscope": ["gx_radps", "gy_radps", "gz_radps"],
        "truth_attitude": ["true_roll_rad", "true_pitch_rad", "true_yaw_rad"],
    }[name]
