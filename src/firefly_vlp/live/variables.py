"""Log variables <-> FlightLog streams, one sample at a time, through the log mapping.

The log mapping (:class:`~firefly_vlp.io.mapping.LogMapping`, issue 9) says which logged
variable is which stream, in what unit and frame; :func:`~firefly_vlp.io.mapped_flight.flight_from_samples`
turns a whole recording into a FlightLog.  Live needs the same conversion sample by sample, as
samples arrive (:func:`to_flight`), and the emulator needs its inverse, to log a flight as a
Crazyflie would (:func:`to_logged`).  Both are written with the mapping's own pieces (its units,
its frame's signed permutations) and a test holds :func:`to_flight` equal to
``flight_from_samples`` sample for sample.

Live takes a world-frame acceleration source (``stateEstimate.ax/ay/az``) and a logged attitude:
the mapping's body-frame accelerometer and its attitude-from-IMU estimate need a whole log.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Collection

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.io.mapped_flight import _to_si
from firefly_vlp.io.mapping import (
    STANDARD_GRAVITY_MPS2,
    UNITS,
    AccelerationSource,
    AttitudeSource,
    LogMapping,
    Source,
)
from firefly_vlp.testbed import FloatArray

#: The streams in the order the batch path takes samples at equal time stamps, then those no
#: localizer reads (kept for the record).
STREAMS = ("acceleration", "attitude", "barometer", "power", "truth", "gyroscope")
#: Streams a localizer needs: a Crazyflie without them cannot be flown on.
REQUIRED = ("acceleration", "attitude", "barometer", "power")
#: The log period asked for each stream (10 ms steps): the rates of the paper's logs.
PERIODS_MS = {"power": 100, "acceleration": 20, "attitude": 50, "barometer": 50, "truth": 50, "gyroscope": 20}
_LEGACY = np.array([1.0, -1.0, 1.0])


def live_sources(mapping: LogMapping, available: Collection[str] | None = None) -> dict[str, Source]:
    """Per stream, the source live logs: the mapping's choice among ``available`` names (every
    name the mapping knows when None), among its world-frame acceleration sources only."""
    world = dataclasses.replace(
        mapping, acceleration=tuple(s for s in mapping.acceleration if s.frame == "world")
    )
    return world.choose(world.variables() if available is None else available)


def missing_variables(mapping: LogMapping, available: set[str]) -> list[str]:
    """``name (stream)`` for each variable of a required stream the TOC lacks (of the stream's
    first usable source), empty when live can run."""
    chosen = live_sources(mapping, available)
    out = []
    for stream in REQUIRED:
        if stream not in chosen:
            first = live_sources(mapping).get(stream)
            names = first.variables if first is not None else ()
            out += [f"{v} ({stream})" for v in names if v not in available] or [f"a {stream} source"]
    return out


def to_flight(mapping: LogMapping, stream: str, source: Source, logged: FloatArray) -> FloatArray:
    """Logged values (n, k) of ``stream`` from ``source`` -> FlightLog values (SI, testbed frame),
    exactly as :func:`~firefly_vlp.io.mapped_flight.flight_from_samples` converts them."""
    v = np.asarray(logged, dtype=float)
    frame = mapping.frame
    if stream == "attitude":
        assert isinstance(source, AttitudeSource)
        if source.unit == "deg":  # the degrees as logged, as flight_from_samples does
            deg = v * _LEGACY if source.legacy_pitch else v
            return np.radians(frame.attitude_deg(deg))
        rad = _to_si(v, stream, source.unit)
        return frame.attitude_rad(rad * _LEGACY if source.legacy_pitch else rad)
    si = _to_si(v, stream, source.unit)
    if stream == "acceleration":
        assert isinstance(source, AccelerationSource) and source.frame == "world"
        if source.gravity:
            si = si - np.array([0.0, 0.0, STANDARD_GRAVITY_MPS2])
        return frame.vector(si)
    if stream == "truth":
        return frame.position(si)
    return si


def to_logged(mapping: LogMapping, stream: str, source: Source, values: FloatArray) -> FloatArray:
    """The inverse of :func:`to_flight`: FlightLog values (n, k) -> the logged values."""
    v = np.asarray(values, dtype=float)
    frame = mapping.frame
    if stream == "attitude":
        assert isinstance(source, AttitudeSource)
        deg = np.degrees(v)
        deg[:, 2] = deg[:, 2] - frame.yaw_offset_deg
        deg = _unapply_axes(deg, frame.attitude_axes, ("roll", "pitch", "yaw"))
        deg = deg * _LEGACY if source.legacy_pitch else deg
        return deg if source.unit == "deg" else np.radians(deg)
    if stream == "acceleration":
        assert isinstance(source, AccelerationSource) and source.frame == "world"
        v = _unapply_axes(v, frame.axes, ("x", "y", "z"))
        if source.gravity:
            v = v + np.array([0.0, 0.0, STANDARD_GRAVITY_MPS2])
    elif stream == "truth":
        v = _unapply_axes(v - np.asarray(frame.origin_m), frame.axes, ("x", "y", "z"))
    if source.unit in ("deg", "deg/s"):
        return np.degrees(v)
    return v / UNITS[stream][source.unit]


def position_to_log_frame(mapping: LogMapping, position_m: FloatArray) -> FloatArray:
    """A testbed-frame position (3,) in the Crazyflie's own frame (for an external position)."""
    p = np.asarray(position_m, dtype=float)[None, :] - np.asarray(mapping.frame.origin_m)
    return _unapply_axes(p, mapping.frame.axes, ("x", "y", "z"))[0]


def _unapply_axes(values: FloatArray, axes: tuple[str, ...], names: tuple[str, ...]) -> FloatArray:
    """The inverse of the mapping's signed permutation ``axes``."""
    v = np.asarray(values, dtype=float)
    out = np.empty_like(v)
    for i, a in enumerate(axes):
        out[:, names.index(a.lstrip("+-"))] = -v[:, i] if a.startswith("-") else v[:, i]
    return out


def check_power_width(source: Source, n_leds: int, where: str) -> None:
    """One power variable per LED of the testbed."""
    if len(source.variables) != n_leds:
        raise InputError(
            f"{where}: the log mapping names {len(source.variables)} power variables, the testbed "
            f"has {n_leds} LEDs (give a --mapping with one per LED)"
        )
